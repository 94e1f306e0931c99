"""Episode logic shared by the single env and the native vector env (a batch of N, N >= 1).

The episode set-up (vehicle, speed, payload, guideway factors drawn from the env's generator) and the
env's settings are prepared here; one control period of every sub-env is one call of the compiled kernel,
whose physics step (``kernel._physics_step``) is followed by the task (``kernel._observe``, ``_reward``,
``_terminate``, ``_report``) with the settings of ``kernel.TaskSettings`` built here from ``EnvConfig``.
``MaglevTwoSpanEnv`` is this core with N = 1 and ``MaglevTwoSpanVectorEnv`` with N = num_envs.
The physics is ``solver.SystemBatch``. This module knows nothing of SB3.
"""
from __future__ import annotations

import math
from collections import namedtuple
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from . import kernel as K
from .constants import COMFORT_LIMIT_G, DEFAULT_DV_FACTOR, G_M_S2, MAX_SPEED_KMH, MIN_SPEED_KMH  # noqa: F401
from .irregularity import (
    IrregularityParams,
    IrregularityProfile,
    bank_window,
    check_rail_bank,
    episode_generator,
    load_irregularity,
    sample_profile,
)
from .linearization import equilibrium_voltage
from .magnet import Magnet
from .observation import (  # noqa: F401
    COMFORT_ACC_SCALE_M_S2,
    DEFLECTION_SCALE_M,
    GAP_INT_SCALE_S,
    GAP_RATE_SCALE_S,
    NOMINAL_GAP_SCALE_M,
    OBS_LIMIT,
    SENSOR_OBS,
    SPEED_SCALE_KMH,
    WHEEL_ACC_SCALE_M_S2,
)
from .params import (
    DEFAULT_VEHICLE,
    GuidewayParams,
    ParameterError,
    VehicleParams,
    check_range,
    load_guideway,
    load_solver,
    load_vehicle,
)
from .solver import SystemBatch
from .step_outputs import OutputPool

#: the fields of ``kernel.Task`` that one kernel call writes in full for every sub-env it runs
_TASK_OUTPUTS = ("obs", "reward", "info", "flags", "obs32", "iters")

#: the per-sub-env draws of the episode set-up kept beside the kernel's containers (pickled with them)
EpisodeDraws = namedtuple("EpisodeDraws", "payload stiffness_factor damping_factor episodes_started")


class EnvArgumentError(ParameterError):
    """A bad env argument or reset option (a ValueError); a bad algorithm YAML is ``agents.common.errors.ConfigError``."""


def _range_pair(name: str, value: Any, low: float, high: float, low_open: bool = True) -> tuple[float, float]:
    """A fixed number or a (lo, hi) range, both within [low, high]."""
    if isinstance(value, (str, bytes, bool, np.bool_)):
        raise EnvArgumentError(f"{name} must be a number or a (low, high) pair, got {value!r}")
    if isinstance(value, (int, float, np.floating, np.integer)):
        v = check_range(name, value, low, high, low_open=low_open)
        return (v, v)
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise EnvArgumentError(f"{name} must be a number or a (low, high) pair, got {value!r}") from None
    lo = check_range(name, lo, low, high, low_open=low_open)
    hi = check_range(name, hi, low, high, low_open=low_open)
    if hi < lo:
        raise EnvArgumentError(f"{name} must have low <= high, got {value!r}")
    return (lo, hi)


_NUMERIC_ARGS = ("control_substeps", "dt_s", "n_modes", "delta_v_max_V", "sensor_noise", "stiffness_spread",
                 "damping_spread", "gap_weight", "comfort_weight", "effort_weight", "failure_penalty",
                 "loss_gap_factor", "reward_gap_scale", "reward_clip", "max_episode_steps", "sensor_delay_steps",
                 "magnet_length_m", "magnet_quadrature_points", "supply_slew_N_s")


def _no_text(name: str, value: Any) -> None:
    """Refuse a string or bytes where the env wants a number (a typo in a config must not pass as one)."""
    if isinstance(value, (str, bytes)):
        raise EnvArgumentError(f"{name} must be a number, got the text {value!r:.60}")


@dataclass(frozen=True)
class EnvConfig:
    """Validated arguments of MaglevTwoSpan-v0 (see the env docstring for their meaning)."""

    vehicle: Any = DEFAULT_VEHICLE
    speed_kmh: Any = (MIN_SPEED_KMH, MAX_SPEED_KMH)
    control_substeps: int = 1  # 1 kHz control: see the env docstring
    dt_s: float | None = None  # None: time_step_s of configs/solver.yaml
    n_modes: int | None = None  # None: n_modes of configs/solver.yaml
    delta_v_max_V: float | None = None
    privileged_obs: bool = False
    payload_range: Any = (1.0, 1.0)
    sensor_noise: float = 0.0
    stiffness_spread: float = 0.0
    damping_spread: float = 0.0
    gap_weight: float = 0.5    # J-aligned reward (docs/model.md §7): 1 - 0.5 (gap term + comfort term)
    comfort_weight: float = 0.5
    effort_weight: float = 0.0
    failure_penalty: float = 100.0
    loss_gap_factor: float = 3.0
    reward_gap_scale: float = 0.1  # the gap term's scale, in units of h0 (J's 0.1 h0)
    reward_clip: float = 1e6  # each reward term's squared ratio is clipped here (default: no clip in effect)
    reward_form: str = "rational"  # "rational": 1/(1 + cost) - effort; "linear": 1 - cost - effort
    max_episode_steps: int | None = None
    #: how a (low, high) speed range is sampled per episode: "uniform" in speed, or "time": density proportional to
    #: the speed, so that every speed gets the same share of control steps (an episode at v lasts ~1/v steps;
    #: uniform sampling gives 450 km/h 4.5x fewer steps than 100 km/h)
    speed_sampling: str = "uniform"
    speed_schedule: Any = None  # fixed evaluation speeds (km/h), cycled through instead of sampling
    #: with speed_schedule: a reset seed per schedule entry (speeds x vehicles, in the schedule's order); each
    #: scheduled episode then restarts its sub-env's generator from its entry's seed, so an evaluation episode
    #: is the same whichever evaluation it belongs to (a training run's model selection: maglev_env.tasks)
    schedule_seeds: Any = None
    guideway: Any = None
    irregularity: Any = None  # None/"none": the paper's smooth guideway; a class name, IrregularityParams or a fixed IrregularityProfile
    sensor_delay_steps: int = 0
    # the episodes' profiles: windows of one realization of this many metres of track (0: an independent
    # realization per episode, an FFT per reset); see irregularity.bank_window
    irregularity_bank_m: float = 20_000.0
    #: which realization of the rail class the episodes' profiles come from: "test" (every evaluation's and the
    #: benchmark's, today's rails) or "train" (an independent realization only training uses); irregularity.RAIL_BANKS
    rail_bank: str = "test"
    # the magnet's length along the guideway (0: the paper's point magnet), where its gap sensors sit
    # (fractions of the half length, -1 rear end, +1 front end) and the Gauss points of its modal load
    # (maglev_env.magnet, docs/model.md §1)
    magnet_length_m: float = 0.0
    gap_sensor_positions: Any = (-1.0, 1.0)
    magnet_quadrature_points: int = 2
    # the supply limit as the force slew rate it allows (N/s): delta_v_max = slew / gamma0 per vehicle
    # (dG/dt = gamma0 (V - V0) at the operating point, docs/model.md §1); None: delta_v_max_V or 4 V0
    supply_slew_N_s: float | None = None
    vehicles: tuple = field(default=(), repr=False)  # resolved VehicleParams, set in __post_init__
    #: the resolved irregularity: None (smooth), IrregularityParams (one profile drawn per episode) or an
    #: IrregularityProfile (the same profile every episode); set in __post_init__
    irregularity_source: Any = field(default=None, repr=False)
    magnet: Any = field(default=None, repr=False)  # the resolved magnet.Magnet, set in __post_init__

    def __post_init__(self) -> None:
        for name in _NUMERIC_ARGS:  # "0.5" is text, not a number, here (check_range accepts YAML's strings)
            _no_text(name, getattr(self, name))
        names = self.vehicle if isinstance(self.vehicle, (list, tuple)) else [self.vehicle]
        if not names:
            raise EnvArgumentError("vehicle must name at least one vehicle")
        for v in names:
            if not isinstance(v, (str, VehicleParams)):
                raise EnvArgumentError(f"vehicle must be a name (MG-1, MG-2), a VehicleParams or a list of them, "
                                  f"got {self.vehicle!r}")
        resolved = tuple(v if isinstance(v, VehicleParams) else load_vehicle(v) for v in names)
        set_ = lambda k, v: object.__setattr__(self, k, v)
        set_("vehicles", resolved)
        set_("speed_kmh", _range_pair("speed_kmh", self.speed_kmh, 0.0, 1000.0))
        set_("control_substeps", check_range("control_substeps", self.control_substeps, 0, 1000, integer=True))
        if self.dt_s is None or self.n_modes is None:
            solver = load_solver()  # the one source of the solver defaults (params.CONFIG_DIR)
            if self.dt_s is None:
                set_("dt_s", solver.time_step_s)
            if self.n_modes is None:
                set_("n_modes", solver.n_modes)
        set_("dt_s", check_range("dt_s", self.dt_s, 0.0, 0.01))
        set_("n_modes", check_range("n_modes", self.n_modes, 0, 200, integer=True))
        if self.supply_slew_N_s is not None:
            if self.delta_v_max_V is not None:
                raise EnvArgumentError("give delta_v_max_V or supply_slew_N_s, not both")
            set_("supply_slew_N_s", check_range("supply_slew_N_s", self.supply_slew_N_s, 0.0, 1e9))
        if self.delta_v_max_V is not None:
            set_("delta_v_max_V", check_range("delta_v_max_V", self.delta_v_max_V, 0.0, 1e4))
        set_("payload_range", _range_pair("payload_range", self.payload_range, 0.1, 3.0))
        set_("sensor_noise", check_range("sensor_noise", self.sensor_noise, 0.0, 1.0, low_open=False))
        set_("stiffness_spread", check_range("stiffness_spread", self.stiffness_spread, 0.0, 0.9, low_open=False))
        set_("damping_spread", check_range("damping_spread", self.damping_spread, 0.0, 0.9, low_open=False))
        for name in ("gap_weight", "comfort_weight", "effort_weight", "failure_penalty"):
            set_(name, check_range(name, getattr(self, name), 0.0, 1e6, low_open=False))
        set_("loss_gap_factor", check_range("loss_gap_factor", self.loss_gap_factor, 1.0, 100.0))
        set_("reward_gap_scale", check_range("reward_gap_scale", self.reward_gap_scale, 0.0, 100.0))
        set_("reward_clip", check_range("reward_clip", self.reward_clip, 0.0, 1e6))
        if not isinstance(self.speed_sampling, str) or self.speed_sampling not in ("uniform", "time"):
            raise EnvArgumentError(f"speed_sampling must be 'uniform' or 'time', got {self.speed_sampling!r}")
        if not isinstance(self.reward_form, str) or self.reward_form not in ("rational", "linear"):
            raise EnvArgumentError(f"reward_form must be 'rational' or 'linear', got {self.reward_form!r}")
        if self.max_episode_steps is not None:
            set_("max_episode_steps", check_range("max_episode_steps", self.max_episode_steps, 0, 1e9, integer=True))
        if not isinstance(self.privileged_obs, (bool, np.bool_)):
            raise EnvArgumentError(f"privileged_obs must be True or False, got {self.privileged_obs!r}")
        if self.speed_schedule is not None:
            if isinstance(self.speed_schedule, (str, bytes, dict)) or not hasattr(self.speed_schedule, "__iter__"):
                # a string is iterable too: "123" must not run at 1, 2 and 3 km/h
                raise EnvArgumentError(f"speed_schedule must be a list of speeds in km/h, got {self.speed_schedule!r}")
            try:
                schedule = tuple(float(s) for s in self.speed_schedule)
            except (TypeError, ValueError):
                raise EnvArgumentError(f"speed_schedule must be a list of speeds in km/h, got {self.speed_schedule!r}") from None
            if not schedule:
                raise EnvArgumentError("speed_schedule must hold at least one speed")
            for s in schedule:
                check_range("speed_schedule", s, 0.0, 1000.0)
            set_("speed_schedule", schedule)
        if self.schedule_seeds is not None:
            seeds = self.schedule_seeds
            ok = (self.speed_schedule is not None and hasattr(seeds, "__iter__")
                  and not isinstance(seeds, (str, bytes, dict)))
            seeds = tuple(seeds) if ok else ()
            if not ok or not all(isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))
                                 and 0 <= v < 2 ** 63 for v in seeds):
                raise EnvArgumentError(f"schedule_seeds must be a list of integers in [0, 2**63) beside a "
                                       f"speed_schedule, got {self.schedule_seeds!r:.80}")
            set_("schedule_seeds", tuple(int(v) for v in seeds))
        if self.guideway is not None and not isinstance(self.guideway, GuidewayParams):
            if not isinstance(self.guideway, Mapping):
                raise EnvArgumentError(f"guideway must be a GuidewayParams or a dict of its fields, got {self.guideway!r}")
            allowed = {f.name for f in fields(GuidewayParams)}
            unknown = sorted(str(k) for k in self.guideway if k not in allowed)
            if unknown:
                raise EnvArgumentError(f"guideway: unknown key(s) {unknown}; allowed: {sorted(allowed)}")
            set_("guideway", GuidewayParams(**dict(self.guideway)))
        bank = self.irregularity_bank_m
        if not (isinstance(bank, (int, float)) and not isinstance(bank, bool) and (bank == 0 or 1_000.0 <= bank <= 1e6)):
            raise EnvArgumentError(f"irregularity_bank_m must be 0 or a length in [1000, 1e6] m, got {bank!r}")
        set_("irregularity_bank_m", float(bank))
        try:
            check_rail_bank(self.rail_bank)
        except ParameterError as exc:
            raise EnvArgumentError(str(exc)) from None
        set_("sensor_delay_steps", check_range("sensor_delay_steps", self.sensor_delay_steps, 0, 1000, integer=True,
                                               low_open=False))
        set_("irregularity_source", _resolve_irregularity(self.irregularity))
        try:
            magnet = Magnet(self.magnet_length_m, self.gap_sensor_positions, self.magnet_quadrature_points)
        except ParameterError as exc:
            raise EnvArgumentError(str(exc)) from None
        set_("magnet", magnet)
        set_("magnet_length_m", magnet.length_m)
        set_("gap_sensor_positions", magnet.sensor_positions)
        if self.schedule_seeds is not None and len(self.schedule_seeds) != len(self.speed_schedule) * len(resolved):
            raise EnvArgumentError(f"schedule_seeds must hold one seed per speed_schedule entry and vehicle "
                                   f"({len(self.speed_schedule)} x {len(resolved)}), got {len(self.schedule_seeds)}")

    def delta_v_max_for(self, vehicle: VehicleParams) -> float:
        """The action range (V) of ``vehicle`` under this config: ``delta_v_max_V``, or 4 V0 by default."""
        if self.supply_slew_N_s is not None:
            return self.supply_slew_N_s / vehicle.nominal_flux
        return self.delta_v_max_V if self.delta_v_max_V is not None else DEFAULT_DV_FACTOR * vehicle.nominal_voltage_V


def _resolve_irregularity(value: Any) -> IrregularityParams | IrregularityProfile | None:
    """None for a smooth guideway (None, "none" or a class that is zero everywhere), else the class's
    ``IrregularityParams`` or the fixed ``IrregularityProfile`` (checked: starts at x = 0, finite)."""
    if isinstance(value, IrregularityProfile):
        if value.x0_m != 0.0:
            raise EnvArgumentError(f"irregularity: a fixed IrregularityProfile must start at x0_m = 0, got {value.x0_m!r}")
        r, d = np.asarray(value.r_m, dtype=np.float64), np.asarray(value.drdx, dtype=np.float64)
        if r.ndim != 1 or r.shape != d.shape or r.size < 2 or not (np.all(np.isfinite(r)) and np.all(np.isfinite(d))):
            raise EnvArgumentError("irregularity: a fixed IrregularityProfile needs finite r_m and drdx of one equal "
                              f"length >= 2, got shapes {r.shape} and {d.shape}")
        return value
    if value is not None and not isinstance(value, (str, IrregularityParams)):
        raise EnvArgumentError("irregularity must be None, a class name of configs/irregularity.yaml, IrregularityParams "
                          f"or an IrregularityProfile, got {type(value).__name__}")
    params = load_irregularity(value)
    return None if params.is_smooth else params


def task_settings(config: EnvConfig) -> K.TaskSettings:
    """The kernel's task constants of ``config`` (floats), with the observation scales of ``observation.py``."""
    return K.TaskSettings(
        gap_weight=float(config.gap_weight), comfort_weight=float(config.comfort_weight),
        effort_weight=float(config.effort_weight), failure_penalty=float(config.failure_penalty),
        loss_gap_factor=float(config.loss_gap_factor), max_steps=float(config.max_episode_steps or 0),
        privileged=1.0 if config.privileged_obs else 0.0, reward_gap_scale=float(config.reward_gap_scale),
        reward_clip=float(config.reward_clip), reward_rational=1.0 if config.reward_form == "rational" else 0.0,
        gap_rate_scale_s=GAP_RATE_SCALE_S,
        comfort_acc_m_s2=COMFORT_ACC_SCALE_M_S2, wheel_acc_m_s2=WHEEL_ACC_SCALE_M_S2, speed_scale_kmh=SPEED_SCALE_KMH,
        deflection_scale_m=DEFLECTION_SCALE_M, obs_limit=OBS_LIMIT, nominal_gap_scale_m=NOMINAL_GAP_SCALE_M,
        gap_int_scale_s=GAP_INT_SCALE_S)


def make_config(kwargs: dict) -> EnvConfig:
    allowed = {f.name for f in fields(EnvConfig)} - {"vehicles", "irregularity_source", "magnet"}
    unknown = set(kwargs) - allowed
    if unknown:
        raise EnvArgumentError(f"unknown argument(s) {sorted(unknown)} for MaglevTwoSpan-v0; allowed: {sorted(allowed)}")
    return EnvConfig(**kwargs)


class MaglevCore:
    """N episodes of the maglev crossing, advanced together. All arrays are indexed by sub-env.

    One control period of every sub-env (voltage, solver steps, observation, reward, episode end, info)
    is one call of the compiled kernel (``kernel.run_*`` with ``task``); Python only draws the episode
    set-ups. ``copy_state``/``restore_state`` copy everything the episodes' future depends on.
    """

    def __init__(self, num: int, config: EnvConfig):
        self.num = num
        self.cfg = config
        self.guideway = config.guideway or load_guideway()
        self.solver = load_solver(time_step_s=config.dt_s, n_modes=config.n_modes)
        source = config.irregularity_source
        if isinstance(source, IrregularityProfile):
            points, step = source.r_m.size, source.dx_m
            if step * (points - 1) < self.guideway.length_m:
                raise EnvArgumentError(f"irregularity: the fixed profile must cover the guideway, 0..{self.guideway.length_m:g} m, "
                                  f"got 0..{step * (points - 1):g} m")
        elif source is not None:
            # the table of sample_profile(source, 2L, rng): floor(2L/dx) + 2 points
            step = source.grid_step_m
            points = sample_profile(source, self.guideway.length_m, np.random.default_rng(0)).r_m.size
        else:
            points, step = 0, 1.0
        self.batch = SystemBatch(num, self.guideway, self.solver, irregularity_points=points,
                                 irregularity_step_m=step, magnet=config.magnet)
        self.n_modes = self.batch.modes.n
        self.obs_dim = len(SENSOR_OBS) + (1 + 2 * self.n_modes if config.privileged_obs else 0)
        self.vehicle_of = [config.vehicles[0]] * num
        self.settings = task_settings(config)
        delay = config.sensor_delay_steps
        # info and flags are stored one row per key (kernel.Task): the vector env's info arrays are their rows;
        # the info rows are padded (``_row_stride``) so that the kernel's writes of one sub-env's values do
        # not all fall into one cache set
        self._info_stride = _row_stride(num)
        self.task = K.Task(ed=np.zeros((num, K.N_ED)), obs=np.zeros((num, self.obs_dim)),
                           reward=np.zeros(num), info=np.zeros((K.N_INFO, self._info_stride)),
                           flags=np.zeros((K.N_FLAGS, num), dtype=np.bool_),
                           delay=np.zeros((num, delay + 1 if delay else 0, K.N_SENSORS)),
                           obs32=np.zeros((num, self.obs_dim), dtype=np.float32),
                           iters=np.zeros(num, dtype=np.int64))
        self.draws = EpisodeDraws(np.ones(num), np.ones(num), np.ones(num), np.zeros(num, dtype=np.int64))
        self._no_noise = np.zeros((0, 5))
        # the kernel's per-sub-env modes (kernel.Inputs.do_step), read only by it
        self._step_all = np.ones(num, dtype=np.int8)
        self._observe_all = np.zeros(num, dtype=np.int8)
        self._no_action = np.zeros(num)
        # episode-data rows of the configured vehicles, derived once (an autoreset copies one)
        self._ed_rows = [self._episode_row(v) for v in config.vehicles]

    # the containers' arrays by name; info[b, I_*] and flags[b, F_*] are views of the kernel's rows per key
    ed = property(lambda self: self.task.ed)
    obs = property(lambda self: self.task.obs)
    reward = property(lambda self: self.task.reward)
    info_rows = property(lambda self: self.task.info[:, :self.num])  # info_rows[I_*, b]
    info = property(lambda self: self.task.info[:, :self.num].T)
    flags = property(lambda self: self.task.flags.T)
    payload = property(lambda self: self.draws.payload)
    stiffness_factor = property(lambda self: self.draws.stiffness_factor)
    damping_factor = property(lambda self: self.draws.damping_factor)
    episodes_started = property(lambda self: self.draws.episodes_started)

    def copy_state(self) -> dict:
        """Copies of everything the episodes' future depends on: the batch's state, the task's arrays
        (its settings come from the config), the draws and the vehicles."""
        state = {"batch": self.batch.copy_state(), "vehicles": list(self.batch.vehicles),
                 "vehicle_of": list(self.vehicle_of)}
        for name, container in (("task", self.task), ("draws", self.draws)):
            state[name] = {k: v.copy() for k, v in container._asdict().items() if isinstance(v, np.ndarray)}
        return state

    def restore_state(self, state: dict) -> None:
        """Write ``copy_state``'s arrays back in place; the task's outputs (``_TASK_OUTPUTS``) into new arrays
        instead, since the vector env hands the ones of its last step out as its results."""
        batch_state = state["batch"]
        meas = batch_state.get("state.meas")
        if meas is not None and meas.shape[1] < K.N_MEAS:  # saved before M_MID1, M_MID2 (issue 35): read
            batch_state = dict(batch_state)               # only after a control period, which sets them
            batch_state["state.meas"] = np.pad(meas, ((0, 0), (0, K.N_MEAS - meas.shape[1])))
        self.batch.restore_state(batch_state)
        outputs = {}
        for name in ("task", "draws"):
            container = getattr(self, name)
            for key, value in state[name].items():
                target = getattr(container, key)
                if name == "task" and key in _TASK_OUTPUTS:
                    fresh = np.zeros_like(target)
                    if value.shape == target.shape:
                        fresh[...] = value
                    elif value.ndim == 2 and value.shape[0] == self.num and key != "obs":  # saved one row per
                        fresh[:value.shape[1], :self.num] = value.T                       # sub-env (before issue 35)
                    else:  # the info rows saved with another padding, or fewer flags
                        fresh[:value.shape[0], :self.num] = value[:, :self.num]
                    outputs[key] = fresh
                else:
                    target[...] = value
        self.task = self.task._replace(**outputs)
        self.batch.vehicles = list(state["vehicles"])
        self.vehicle_of = list(state["vehicle_of"])

    # views on the per-episode data
    h0 = property(lambda self: self.ed[:, K.ED_H0])
    i0 = property(lambda self: self.ed[:, K.ED_I0])
    v0 = property(lambda self: self.ed[:, K.ED_V0])
    dv_max = property(lambda self: self.ed[:, K.ED_DV])
    speed_kmh = property(lambda self: self.ed[:, K.ED_SPEED_KMH])
    steps = property(lambda self: self.ed[:, K.ED_STEPS])

    # ---- episode set-up ---------------------------------------------------------------------------
    @staticmethod
    def _checked_options(options: dict) -> dict:
        """Validated reset options (vehicle as VehicleParams), checked before any draw: a rejected reset
        leaves the generator untouched."""
        if not isinstance(options, Mapping):
            raise EnvArgumentError(f"options must be a dict of reset options or None, got {options!r}")
        unknown = set(options) - {"vehicle", "speed_kmh", "payload", "stiffness_factor", "damping_factor",
                                  "irregularity_seed"}
        if unknown:
            raise EnvArgumentError(f"unknown reset option(s) {sorted(map(repr, unknown))}; allowed: vehicle, speed_kmh, payload, "
                              f"stiffness_factor, damping_factor, irregularity_seed")
        out = dict(options)
        if "vehicle" in out and not isinstance(out["vehicle"], VehicleParams):
            if not isinstance(out["vehicle"], str):
                raise EnvArgumentError(f"reset option vehicle must be a name (MG-1, MG-2) or a VehicleParams, "
                                  f"got {out['vehicle']!r}")
            out["vehicle"] = load_vehicle(out["vehicle"])
        for key in ("speed_kmh", "payload", "stiffness_factor", "damping_factor"):
            if key in out:
                _no_text(f"reset option {key}", out[key])
        for key, low, high in (("speed_kmh", 0.0, 1000.0), ("payload", 0.1, 3.0), ("stiffness_factor", 0.0, 1e9)):
            if key in out:
                out[key] = check_range(key, out[key], low, high)
        if "damping_factor" in out:
            out["damping_factor"] = check_range("damping_factor", out["damping_factor"], 0.0, 100.0, low_open=False)
        if "irregularity_seed" in out:
            seed = out["irregularity_seed"]
            if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2 ** 63:
                raise EnvArgumentError(f"irregularity_seed must be an integer in [0, 2**63) (the range the env draws "
                                  f"its own from), got {seed!r:.60}")
            out["irregularity_seed"] = int(seed)
        return out

    def _episode_row(self, vehicle: VehicleParams) -> np.ndarray:
        """Per-episode data of ``vehicle`` at the episode start (last action, step count and gap-error
        integral 0; the speed is set by the caller)."""
        row = np.zeros(K.N_ED)
        row[K.ED_H0] = vehicle.nominal_gap_m
        row[K.ED_I0] = vehicle.nominal_current_A
        row[K.ED_FLUX0_NOM] = vehicle.nominal_flux
        row[K.ED_V0] = vehicle.nominal_voltage_V
        # default action range +-4 V0 (a bipolar chopper, -75..125 V): the paper's Z-N PID needs about
        # V0 - 20 V; the gap controller up to ~V0 +- 90 V at 450 km/h (MG-2 touches the limit there), where
        # the coil's inductance limits how fast the magnet force can follow the guideway (with +-V0 it
        # loses the gap there).
        row[K.ED_DV] = self.cfg.delta_v_max_for(vehicle)
        return row

    def reset_one(self, i: int, rng: np.random.Generator, options: dict | None = None) -> None:
        """Draw episode i's set-up from ``rng`` (options fix vehicle and/or speed) and reset its state.

        The autoreset of a vector env calls this for every finished episode, so the path without
        options does no validation (the draws are within the validated config by construction).
        """
        cfg = self.cfg
        if options is not None:
            options = self._checked_options(options)
        if cfg.speed_schedule is not None and cfg.schedule_seeds:
            # a scheduled episode with its entry's own seed (one per (speed, vehicle) entry, checked at set-up):
            # the draws below, and the sensor noise that follows, restart from it
            m = i + int(self.episodes_started[i]) * self.num
            rng.bit_generator.state = np.random.Generator(
                np.random.PCG64(np.random.SeedSequence(cfg.schedule_seeds[m % len(cfg.schedule_seeds)]))
            ).bit_generator.state
        # one draw of five uniforms whatever the options, so that a seed means the same episode
        u_vehicle, u_speed, u_payload, u_stiff, u_damp = rng.random(5).tolist()
        source = cfg.irregularity_source
        if isinstance(source, IrregularityParams):
            # the profile's own seed: one more draw, only on a rough guideway (a smooth env's streams are
            # today's), made whatever the options so that a seed means the same episode
            irregularity_seed = int(rng.integers(0, 2 ** 63 - 1))
        vehicle_draw = min(int(u_vehicle * len(cfg.vehicles)), len(cfg.vehicles) - 1)
        lo, hi = cfg.speed_kmh
        if cfg.speed_sampling == "time":
            speed = math.sqrt(lo * lo + (hi * hi - lo * lo) * u_speed)  # the inverse CDF of a density ~ v
        else:
            speed = lo + (hi - lo) * u_speed
        lo, hi = cfg.payload_range
        payload = lo + (hi - lo) * u_payload
        stiff = 1.0 + cfg.stiffness_spread * (2.0 * u_stiff - 1.0)
        damp = 1.0 + cfg.damping_spread * (2.0 * u_damp - 1.0)
        if cfg.speed_schedule is not None:
            # evaluation schedule: episode k of sub-env i takes entry m = i + k N of speeds x vehicles
            m = i + int(self.episodes_started[i]) * self.num
            speed = cfg.speed_schedule[m % len(cfg.speed_schedule)]
            vehicle_draw = (m // len(cfg.speed_schedule)) % len(cfg.vehicles)
        self.episodes_started[i] += 1
        vehicle = cfg.vehicles[vehicle_draw]
        if options:
            vehicle = options.get("vehicle", vehicle)
            speed = options.get("speed_kmh", speed)
            payload = options.get("payload", payload)
            stiff = options.get("stiffness_factor", stiff)
            damp = options.get("damping_factor", damp)
        self.batch.configure(i, vehicle, speed / 3.6, (0.0, 0.0, 0.0), stiffness_factor=stiff,
                             damping_factor=damp, carriage_mass_factor=payload)
        # the kernel stops the episode at the first solver step past the loss gap, inside the control period
        self.batch.vp[i, K.VP_LOSS_GAP] = cfg.loss_gap_factor
        self.vehicle_of[i] = vehicle
        from_options = bool(options) and "vehicle" in options
        self.ed[i] = self._episode_row(vehicle) if from_options else self._ed_rows[vehicle_draw]
        self.ed[i, K.ED_SPEED_KMH] = speed
        self.payload[i] = payload
        self.stiffness_factor[i] = stiff
        self.damping_factor[i] = damp
        # the state starts in the (loaded) static equilibrium: its voltage is held until the first action
        self.batch.vext[i] = equilibrium_voltage(vehicle, self.batch.vp[i, K.VP_FLUX0])
        if isinstance(source, IrregularityParams):
            if options and "irregularity_seed" in options:
                irregularity_seed = options["irregularity_seed"]
            if cfg.irregularity_bank_m > 0.0:  # a window of a long realization (a slice: cheap resets)
                profile = bank_window(source, self.guideway.length_m, irregularity_seed, cfg.irregularity_bank_m,
                                      cfg.rail_bank)
            else:  # an independent realization per episode (an FFT per reset)
                profile = sample_profile(source, self.guideway.length_m,
                                         episode_generator(irregularity_seed, cfg.rail_bank))
            self.batch.set_irregularity(i, profile.r_m, profile.drdx)
        elif source is not None:
            self.batch.set_irregularity(i, source.r_m, source.drdx)

    # ---- stepping ---------------------------------------------------------------------------------
    def run(self, action: np.ndarray | None, active: np.ndarray | None = None,
            noise: np.ndarray | None = None) -> None:
        """One control period for the ``active`` sub-envs (all when None; ``action`` None: observe only).

        Fills ``obs``, ``reward``, ``info`` and ``flags`` for every sub-env.
        """
        if action is None:
            mode, action = self._observe_all, self._no_action
        else:
            action = np.asarray(action, dtype=np.float64).reshape(self.num)
            if not np.all(np.isfinite(action)):
                raise ValueError(f"action must be finite, got {action[~np.isfinite(action)][:4]} (NaN or inf)")
            mode = self._step_all if active is None else np.asarray(active, dtype=np.bool_).astype(np.int8)
        self.call(mode, action, noise)

    def call(self, mode: np.ndarray, action: np.ndarray, noise: np.ndarray | None = None,
             outputs: K.Task | None = None) -> None:
        """One kernel call without checks: ``mode[b]`` (int8) 1 a control period with the normalised
        ``action[b]`` (float64; ValueError, nothing run, if one of them is not finite), 0 observe only, -1 sub-env
        b left as it is; ``noise`` (N, 5) or None.

        ``outputs``: a ``Task`` of this core's persistent arrays (ed, obs, delay) whose reward, info, flags and
        obs32 nobody else holds (``step_outputs.OutputPool``), written instead of the current ones (no sub-env
        may then be left out), so that those of the previous call, which the vector env hands out as its
        step's results, stay as they were.
        """
        if noise is None:
            noise = self._no_noise
        elif noise.dtype != np.float64 or noise.ndim != 2 or not noise.flags.c_contiguous:
            noise = np.ascontiguousarray(noise, dtype=np.float64).reshape(-1, 5)
        previous = self.task
        if outputs is not None:
            self.task = outputs
        # the kernel's entry point is called without type checks: C-contiguous arrays of its dtypes only
        inputs = K.Inputs(self.cfg.control_substeps, 0, np.ascontiguousarray(mode, dtype=np.int8),
                          np.ascontiguousarray(action, dtype=np.float64), noise)
        if self.batch.call(inputs, self.task, self.settings) >= 0:  # the kernel ran nothing
            self.task = previous
            raise ValueError("actions must be finite, got NaN or inf")

    def output_pool(self) -> OutputPool:
        """A pool of step-output sets for ``call``'s ``outputs`` (the vector env's, one per env)."""
        masks = ["_" + key for key in info_dict(self.info_rows, self.task.flags)]
        return OutputPool(self, K.INFO_KEYS, _FLAG_KEYS, masks)

    def observation(self) -> np.ndarray:
        """A copy of the observations as float32 (the kernel's ``obs32``)."""
        return self.task.obs32.copy()

    def info_arrays(self) -> dict[str, np.ndarray]:
        """Info values per sub-env, one fresh array per key (rows of one copy: the step's cost is per key)."""
        return info_dict(self.info_rows.copy(), self.task.flags.copy())


def _row_stride(num: int) -> int:
    """The row length of the info array for ``num`` sub-envs: an odd number of 64-byte cache lines, so that
    its rows start in different cache sets. Unpadded, 1024 sub-envs put the rows 8 KiB apart, all in one L1
    set, and the kernel's 20 writes per sub-env evicted one another (~35 ns per sub-env, measured)."""
    lines = (num + 7) // 8
    return 8 * (lines if lines % 2 else lines + 1)


#: the info keys that are flags, in the order of their rows of ``kernel.Task.flags`` from F_CROSSED on
#: (solver_converged, also an INFO_KEYS entry, keeps its place there and takes the flag row)
_FLAG_KEYS = ("crossed", "contact", "lost_levitation", "diverged", "solver_converged")
assert (K.F_CROSSED, K.F_CONTACT, K.F_LOST, K.F_DIVERGED, K.F_CONVERGED) == tuple(range(K.F_CROSSED, K.N_FLAGS))


def info_dict(info: np.ndarray, flags: np.ndarray) -> dict[str, np.ndarray]:
    """The vector env's info dict of the kernel's ``info`` (N_INFO, N) and ``flags`` (N_FLAGS, N) arrays:
    their rows (views, no copy; the iterations as int64, the convergence a row of flags).

    Built by iterating the arrays (the row views made in C: the dict is built once per env step, and at
    64 sub-envs its ~25 views are a measurable part of the step, docs/performance_env.md)."""
    out = dict(zip(K.INFO_KEYS, info))
    out["solver_iterations"] = info[K.I_ITER].astype(np.int64)
    out.update(zip(_FLAG_KEYS, flags[K.F_CROSSED:]))
    return out
