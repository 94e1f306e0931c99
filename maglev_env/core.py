"""Episode logic shared by the single env and the native vector env (a batch of N, N >= 1).

Sampling of the episode set-up, the voltage action, the observation, the reward and the episode end
are written once here and applied to arrays; ``MaglevTwoSpanEnv`` is this core with N = 1 and
``MaglevTwoSpanVectorEnv`` with N = num_envs. The physics is ``solver.SystemBatch`` (the compiled kernel).
This module knows nothing of SB3.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, Sequence

import numpy as np

from . import kernel as K
from .params import (GuidewayParams, ParameterError, VehicleParams, check_range, load_guideway, load_solver,
                     load_vehicle)
from .solver import SystemBatch

G_M_S2 = 9.81          # for accelerations in g (ride comfort limit 0.05 g)
COMFORT_LIMIT_G = 0.05
GAP_RATE_SCALE_S = 0.1  # gap rate observed as dh/dt * 0.1 s / h0
DEFLECTION_SCALE_M = 0.005

SENSOR_OBS = ["gap_dev", "gap_rate", "current_dev", "acc_carriage", "acc_wheel", "position", "speed",
              "last_action"]
OBS_LIMIT = 10.0
DEFAULT_DV_FACTOR = 4.0  # delta_v_max_V = 4 V0 unless given  # every observation channel is saturated to [-10, 10] (a sensor's range)


class ConfigError(ParameterError):
    """Bad env argument or reset option (a ValueError)."""


def _range_pair(name: str, value: Any, low: float, high: float, low_open: bool = True) -> tuple[float, float]:
    """A fixed number or a (lo, hi) range, both within [low, high]."""
    if isinstance(value, (int, float, np.floating, np.integer)):
        v = check_range(name, value, low, high, low_open=low_open)
        return (v, v)
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a number or a (low, high) pair, got {value!r}") from None
    lo = check_range(name, lo, low, high, low_open=low_open)
    hi = check_range(name, hi, low, high, low_open=low_open)
    if hi < lo:
        raise ConfigError(f"{name} must have low <= high, got {value!r}")
    return (lo, hi)


@dataclass(frozen=True)
class EnvConfig:
    """Validated arguments of MaglevTwoSpan-v0 (see the env docstring for their meaning)."""

    vehicle: Any = "MG-1"
    speed_kmh: Any = (100.0, 450.0)
    control_substeps: int = 2
    dt_s: float = 1e-3
    n_modes: int = 12
    delta_v_max_V: float | None = None
    privileged_obs: bool = False
    payload_range: Any = (1.0, 1.0)
    sensor_noise: float = 0.0
    stiffness_spread: float = 0.0
    damping_spread: float = 0.0
    gap_weight: float = 0.5
    comfort_weight: float = 0.25
    effort_weight: float = 0.05
    failure_penalty: float = 100.0
    loss_gap_factor: float = 3.0
    max_episode_steps: int | None = None
    guideway: Any = None
    vehicles: tuple = field(default=(), repr=False)  # resolved VehicleParams, set in __post_init__

    def __post_init__(self) -> None:
        names = self.vehicle if isinstance(self.vehicle, (list, tuple)) else [self.vehicle]
        if not names:
            raise ConfigError("vehicle must name at least one vehicle")
        resolved = tuple(v if isinstance(v, VehicleParams) else load_vehicle(v) for v in names)
        set_ = lambda k, v: object.__setattr__(self, k, v)
        set_("vehicles", resolved)
        set_("speed_kmh", _range_pair("speed_kmh", self.speed_kmh, 0.0, 1000.0))
        set_("control_substeps", check_range("control_substeps", self.control_substeps, 0, 1000, integer=True))
        set_("dt_s", check_range("dt_s", self.dt_s, 0.0, 0.01))
        set_("n_modes", check_range("n_modes", self.n_modes, 0, 200, integer=True))
        if self.delta_v_max_V is not None:
            set_("delta_v_max_V", check_range("delta_v_max_V", self.delta_v_max_V, 0.0, 1e4))
        set_("payload_range", _range_pair("payload_range", self.payload_range, 0.1, 3.0))
        set_("sensor_noise", check_range("sensor_noise", self.sensor_noise, 0.0, 1.0, low_open=False))
        set_("stiffness_spread", check_range("stiffness_spread", self.stiffness_spread, 0.0, 0.9, low_open=False))
        set_("damping_spread", check_range("damping_spread", self.damping_spread, 0.0, 0.9, low_open=False))
        for name in ("gap_weight", "comfort_weight", "effort_weight", "failure_penalty"):
            set_(name, check_range(name, getattr(self, name), 0.0, 1e6, low_open=False))
        set_("loss_gap_factor", check_range("loss_gap_factor", self.loss_gap_factor, 1.0, 100.0))
        if self.max_episode_steps is not None:
            set_("max_episode_steps", check_range("max_episode_steps", self.max_episode_steps, 0, 1e9, integer=True))
        if not isinstance(self.privileged_obs, (bool, np.bool_)):
            raise ConfigError(f"privileged_obs must be True or False, got {self.privileged_obs!r}")
        if self.guideway is not None and not isinstance(self.guideway, GuidewayParams):
            set_("guideway", GuidewayParams(**dict(self.guideway)))


def make_config(kwargs: dict) -> EnvConfig:
    allowed = {f.name for f in fields(EnvConfig)} - {"vehicles"}
    unknown = set(kwargs) - allowed
    if unknown:
        raise ConfigError(f"unknown argument(s) {sorted(unknown)} for MaglevTwoSpan-v0; allowed: {sorted(allowed)}")
    return EnvConfig(**kwargs)


class MaglevCore:
    """N episodes of the maglev crossing, advanced together. All arrays are indexed by sub-env."""

    def __init__(self, num: int, config: EnvConfig):
        self.num = num
        self.cfg = config
        self.guideway = config.guideway or load_guideway()
        self.solver = load_solver(time_step_s=config.dt_s, n_modes=config.n_modes)
        self.batch = SystemBatch(num, self.guideway, self.solver)
        self.n_modes = self.batch.modes.n
        self.obs_dim = len(SENSOR_OBS) + (1 + 2 * self.n_modes if config.privileged_obs else 0)
        self.vehicle_of = [config.vehicles[0]] * num
        self.h0 = np.zeros(num)
        self.i0 = np.zeros(num)
        self.flux0_nominal = np.zeros(num)
        self.v0 = np.zeros(num)
        self.dv_max = np.zeros(num)
        self.speed_kmh = np.zeros(num)
        self.payload = np.ones(num)
        self.stiffness_factor = np.ones(num)
        self.damping_factor = np.ones(num)
        self.last_action = np.zeros(num)
        self.steps = np.zeros(num, dtype=np.int64)
        self.omega = self.batch.modes.omega_rad_s

    # ---- episode set-up ---------------------------------------------------------------------------
    def _option_vehicle(self, value) -> VehicleParams:
        return value if isinstance(value, VehicleParams) else load_vehicle(value)

    def reset_one(self, i: int, rng: np.random.Generator, options: dict | None = None) -> None:
        """Draw episode i's set-up from ``rng`` (options fix vehicle and/or speed) and reset its state."""
        cfg = self.cfg
        options = dict(options or {})
        unknown = set(options) - {"vehicle", "speed_kmh", "payload", "stiffness_factor", "damping_factor"}
        if unknown:
            raise ConfigError(f"unknown reset option(s) {sorted(unknown)}; allowed: vehicle, speed_kmh, payload, "
                              f"stiffness_factor, damping_factor")
        # draws happen in a fixed order whatever the options, so that a seed means the same episode
        vehicle_draw = int(rng.integers(len(cfg.vehicles)))
        speed_draw = float(rng.uniform(*cfg.speed_kmh))
        payload_draw = float(rng.uniform(*cfg.payload_range))
        stiff_draw = float(rng.uniform(1.0 - cfg.stiffness_spread, 1.0 + cfg.stiffness_spread))
        damp_draw = float(rng.uniform(1.0 - cfg.damping_spread, 1.0 + cfg.damping_spread))
        vehicle = self._option_vehicle(options["vehicle"]) if "vehicle" in options else cfg.vehicles[vehicle_draw]
        speed = check_range("speed_kmh", options.get("speed_kmh", speed_draw), 0.0, 1000.0)
        payload = check_range("payload", options.get("payload", payload_draw), 0.1, 3.0)
        stiff = check_range("stiffness_factor", options.get("stiffness_factor", stiff_draw), 0.0, 10.0)
        damp = check_range("damping_factor", options.get("damping_factor", damp_draw), 0.0, 100.0, low_open=False)
        self.batch.configure(i, vehicle, speed / 3.6, (0.0, 0.0, 0.0), stiffness_factor=stiff,
                             damping_factor=damp, carriage_mass_factor=payload)
        self.vehicle_of[i] = vehicle
        self.h0[i] = vehicle.nominal_gap_m
        self.i0[i] = vehicle.nominal_current_A
        self.flux0_nominal[i] = vehicle.nominal_flux
        self.v0[i] = vehicle.nominal_voltage_V
        # default action range +-4 V0 (a bipolar chopper, -75..125 V): the paper's Z-N PID needs about
        # V0 - 20 V; the gap controller needs up to ~V0 +- 90 V at 450 km/h, where the coil's inductance
        # limits how fast the magnet force can follow the guideway (with +-V0 it loses the gap there).
        self.dv_max[i] = cfg.delta_v_max_V if cfg.delta_v_max_V is not None else DEFAULT_DV_FACTOR * vehicle.nominal_voltage_V
        self.speed_kmh[i] = speed
        self.payload[i] = payload
        self.stiffness_factor[i] = stiff
        self.damping_factor[i] = damp
        self.last_action[i] = 0.0
        self.steps[i] = 0
        # the state starts in the (loaded) static equilibrium: hold its voltage for the first step
        self.batch.vext[i] = vehicle.coil_resistance_ohm * vehicle.nominal_gap_m * self.batch.vp[i, K.VP_FLUX0]

    # ---- stepping ---------------------------------------------------------------------------------
    def voltage_of(self, action: np.ndarray) -> np.ndarray:
        """V = V0 + a dV_max with a saturated to [-1, 1] (V)."""
        return self.v0 + np.clip(action, -1.0, 1.0) * self.dv_max

    def step(self, action: np.ndarray, active: np.ndarray | None = None):
        """Advance every sub-env by one control period with the given actions (shape (N,))."""
        action = np.asarray(action, dtype=np.float64).reshape(self.num)
        if not np.all(np.isfinite(action)):
            raise ValueError(f"action must be finite, got {action[~np.isfinite(action)][:4]} (NaN or inf)")
        clipped = np.clip(action, -1.0, 1.0)
        voltage = self.v0 + clipped * self.dv_max
        if active is not None:  # sub-envs waiting for their autoreset are left untouched
            voltage = np.where(active, voltage, self.batch.vext)
        self.batch.advance(self.cfg.control_substeps, voltage)
        self.last_action[:] = clipped if active is None else np.where(active, clipped, self.last_action)
        self.steps += 1 if active is None else active.astype(np.int64)
        meas = self.batch.meas
        gap = meas[:, K.M_GAP]
        status = self.batch.status
        crossed = status == K.CROSSED
        contact = (status == K.CONTACT) | (gap <= 0.0)
        diverged = status == K.DIVERGED
        lost = gap >= self.cfg.loss_gap_factor * self.h0
        failed = contact | diverged | lost
        terminated = crossed | failed
        truncated = np.zeros(self.num, dtype=bool)
        if self.cfg.max_episode_steps is not None:
            truncated = (self.steps >= self.cfg.max_episode_steps) & ~terminated
        reward = self.reward(meas, clipped)
        reward = np.where(failed, -self.cfg.failure_penalty, reward)
        extra = {"crossed": crossed, "contact": contact, "lost_levitation": lost & ~contact, "diverged": diverged,
                 "voltage_V": voltage}
        return reward, terminated, truncated, extra

    def reward(self, meas: np.ndarray, action: np.ndarray) -> np.ndarray:
        """r = 1 - w_gap min((h-h0)^2/(0.3 h0)^2, 4) - w_comf min((a2/0.05g)^2, 4) - w_eff a^2 (per step)."""
        gap_term = np.minimum(((meas[:, K.M_GAP] - self.h0) / (0.3 * self.h0)) ** 2, 4.0)
        comfort_term = np.minimum((meas[:, K.M_ACC2] / (COMFORT_LIMIT_G * G_M_S2)) ** 2, 4.0)
        cfg = self.cfg
        return 1.0 - cfg.gap_weight * gap_term - cfg.comfort_weight * comfort_term - cfg.effort_weight * action ** 2

    # ---- observation ------------------------------------------------------------------------------
    def observe(self, noise: np.ndarray | None = None) -> np.ndarray:
        """Scaled sensor readings (float32, shape (N, obs_dim)); ``noise`` (N, 5) is added to channels 0-4."""
        meas = self.batch.meas
        obs = np.empty((self.num, self.obs_dim), dtype=np.float64)
        obs[:, 0] = (meas[:, K.M_GAP] - self.h0) / self.h0
        obs[:, 1] = meas[:, K.M_GAP_RATE] * GAP_RATE_SCALE_S / self.h0
        obs[:, 2] = (meas[:, K.M_CURRENT] - self.i0) / self.i0
        obs[:, 3] = meas[:, K.M_ACC2] / (COMFORT_LIMIT_G * G_M_S2)
        obs[:, 4] = meas[:, K.M_ACC1] / (10.0 * COMFORT_LIMIT_G * G_M_S2)
        obs[:, 5] = meas[:, K.M_X] / self.guideway.length_m
        obs[:, 6] = self.speed_kmh / 450.0
        obs[:, 7] = self.last_action
        if noise is not None:
            obs[:, :5] += noise
        if self.cfg.privileged_obs:
            n = self.n_modes
            obs[:, 8] = (self.flux0_nominal - meas[:, K.M_FLUX]) / self.flux0_nominal
            obs[:, 9:9 + n] = self.batch.q[:, 0, :] / DEFLECTION_SCALE_M
            obs[:, 9 + n:9 + 2 * n] = self.batch.q[:, 1, :] / (DEFLECTION_SCALE_M * self.omega)
        np.clip(obs, -OBS_LIMIT, OBS_LIMIT, out=obs)
        return obs.astype(np.float32)

    def info_arrays(self) -> dict[str, np.ndarray]:
        meas = self.batch.meas
        return {
            "gap_m": meas[:, K.M_GAP].copy(),
            "gap_rate_m_s": meas[:, K.M_GAP_RATE].copy(),
            "current_A": meas[:, K.M_CURRENT].copy(),
            "acc_carriage_m_s2": meas[:, K.M_ACC2].copy(),
            "acc_wheel_m_s2": meas[:, K.M_ACC1].copy(),
            "x_m": meas[:, K.M_X].copy(),
            "speed_kmh": self.speed_kmh.copy(),
            "solver_iterations": self.batch.summary[:, K.S_LAST_ITER].astype(np.int64),
            "solver_converged": self.batch.summary[:, K.S_LAST_UNCONVERGED] == 0,
            # for traces and metrics (not observations): vehicle displacements, flux error, guideway
            "y1_m": self.batch.veh[:, 0, 0].copy(),
            "y2_m": self.batch.veh[:, 0, 1].copy(),
            "flux_error": self.flux0_nominal - meas[:, K.M_FLUX],
            "mid1_acc_m_s2": self.batch.q[:, 2, :] @ self.batch.phi_mid[0],
            "mid2_acc_m_s2": self.batch.q[:, 2, :] @ self.batch.phi_mid[1],
            "episode_max_mid1_acc_m_s2": self.batch.summary[:, K.S_MAX_MID1].copy(),
            "episode_max_mid2_acc_m_s2": self.batch.summary[:, K.S_MAX_MID2].copy(),
        }
