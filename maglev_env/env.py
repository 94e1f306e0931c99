"""MaglevTwoSpan-v0: levitation control of a maglev vehicle crossing a flexible two-span guideway."""
from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import kernel as K
from .core import MaglevCore, make_config
from .observation import OBS_LIMIT
from .params import check_seed, short_repr
from .render import playback_metadata


def checked_action(name: str, action) -> np.ndarray:
    """``action`` as a float64 array if it holds real numbers; TypeError naming ``name`` otherwise.

    Refused before any cast: a string ("0.5" would become 0.5), a complex number (its imaginary part would be
    dropped), booleans, objects.
    """
    if isinstance(action, (str, bytes)):
        raise TypeError(f"{name} must be real numbers, got the string {action!r}")
    try:
        arr = np.asarray(action)
    except (ValueError, TypeError) as exc:  # ragged nested lists
        raise TypeError(f"{name} must be an array of real numbers, got {short_repr(action)}") from exc
    if arr.dtype.kind not in "iuf":
        raise TypeError(f"{name} must be real numbers (int or float), got dtype {arr.dtype} from {short_repr(action)}")
    return arr.astype(np.float64)


class MaglevTwoSpanEnv(gym.Env):
    r"""
    ## Description

    A 2-DOF maglev oscillator (wheel-set/magnet m1 under a carriage m2, secondary spring kv and damper cv)
    crosses a two-span continuous guideway (2 x 35 m, EI = 1.33e10 N m^2) at constant speed. An attractive
    (EMS-type) magnet holds it under the rail with the force G = K0 (i/h)^2; the agent sets the coil
    voltage V, which drives the flux gamma = i/h through Gamma0 gamma' + R0 h gamma = V (paper Eqs. 5-8).
    The guideway deflects under the moving magnet force (12 modes by default) and the gap
    h = h0 + y1 - u(vt) follows both. The open loop is unstable: with no action the magnet drifts into the
    rail or falls away. The physics is the paper's Newmark incremental-iterative solver (docs/model.md §4;
    dt = 1 ms by default, ``dt_s``), advanced ``control_substeps`` steps per action with the voltage held
    (zero-order hold). The default,
    one step, is 1 kHz control, the rate of levitation controllers on real EMS vehicles (a sampled loop
    must be fast against the magnet's open-loop instability and the coil's time constant).

    ## Action Space

    ``Box(-1, 1, (1,), float32)``: the normalised coil voltage, V = V0 + a * delta_v_max_V, with a
    saturated to [-1, 1]. V0 = R0 i0 = 25 V holds the nominal equilibrium; the default delta_v_max_V = 4 V0
    = 100 V (a bipolar chopper, -75..125 V) is sized for the paper's Z-N PID and for the gap controller at
    the highest speeds, where the coil's inductance limits how fast the magnet force can follow the
    deflecting guideway (the measured voltage ranges are in docs/environment.md, the action).

    ## Observation Space

    ``Box(-10, 10, (10,), float32)`` of what sensors on a vehicle measure, the vehicle's own nominal gap (which
    a controller is designed for) and the integral of the measured gap error (the memory a gap PID keeps,
    reset at each episode start), each scaled to O(1) and saturated to [-10, 10]:

    | index | observation | scaling | unit of the raw value |
    |-------|-------------|---------|-----------------------|
    | 0 | gap deviation | (h - h0) / h0 | m |
    | 1 | gap rate along the path | (dh/dt) * 0.1 s / h0 | m/s |
    | 2 | coil current deviation | (i - i0) / i0 | A |
    | 3 | carriage acceleration | a2 / (0.05 g) | m/s^2 |
    | 4 | wheel-set acceleration | a1 / (0.5 g) | m/s^2 |
    | 5 | position along the guideway | x / (2L) | m |
    | 6 | speed | v / (450 km/h) | km/h |
    | 7 | previous action | a | - |
    | 8 | nominal gap of the vehicle | h0 / 20 mm | m |
    | 9 | integral of the gap error | (int (h - h0)/h0 dt) / 0.1 s | s |

    The integral is why a memoryless policy can hold the gap without offset: the steady gap is set by the
    voltage balance R0 i, so 1 % of the action range is 4 % of h0 (MG-1).
    With ``privileged_obs=True`` 1 + 2 n_modes entries follow: the flux error (gamma0 - gamma)/gamma0, the
    modal coordinates q_n / 5 mm and the modal velocities q_n' / (5 mm * omega_n).
    ``sensor_noise`` adds N(0, sensor_noise^2) to channels 0-4 (in the scaled units).

    ## Rewards

    Per step, with the step cost C = w_gap min(((h - h0)/(s_gap h0))^2, c) + w_comf min((a2/(0.05 g))^2, c):

    r = 1 / (1 + C) - w_eff a^2      (``reward_form="rational"``, the default; in (0, 1] for w_eff = 0)
    r = 1 - C - w_eff a^2            (``reward_form="linear"``)

    with w_gap = w_comf = 0.5, w_eff = 0 (``gap_weight``, ``comfort_weight``, ``effort_weight``), s_gap = 0.1
    (``reward_gap_scale``), no clip in effect (``reward_clip`` c = 1e6) and g = 9.80665 m/s^2. With these defaults
    C = J_k / 2, J_k the step's term of the benchmark's ride-and-gap cost
    J = mean_k [((h - h0)/(0.1 h0))^2 + (a2/(0.05 g))^2] (docs/model.md §7): the reward is 1 - J_k / 2 to first
    order, so near a good controller a crossing's return is N (1 - J / 2) for N control steps. The rational form
    stays positive however far the gap is off (the linear form with J's scales would make failing early cheaper
    than holding on: a plain PPO then learned to crash in 0.1 s).
    A step that ends in contact (h <= 0), loss of levitation (h >= ``loss_gap_factor`` h0) or solver
    divergence gives -``failure_penalty`` (default -100) instead.

    ## Starting State

    The beam at rest and undeflected, the vehicle at x = 0 in static equilibrium (y = y' = 0, gamma = gamma0
    or, with a payload, the loaded equilibrium flux) under its equilibrium voltage; the first action acts from
    the first solver step of the first period.
    The episode's vehicle, speed (uniform in ``speed_kmh``), payload, guideway stiffness and damping
    factors are drawn from the env's ``np_random``; ``reset(options=...)`` can fix ``vehicle``,
    ``speed_kmh``, ``payload``, ``stiffness_factor``, ``damping_factor`` for one episode.

    ## Episode End

    * terminated, ``info["crossed"] = True``: the vehicle reaches x = 2L;
    * terminated (failure): contact h <= 0, loss of levitation, or the solver diverged;
    * truncated: ``max_episode_steps`` reached (none by default: the crossing itself ends the episode).

    ``env.spec.max_episode_steps`` is None on purpose, and the registration adds no ``TimeLimit``: at its constant
    speed every episode ends by itself, at x = 2L (terminated, crossed) or earlier (failure), after
    N = ceil(2L / (v T)) control periods of T = ``control_substeps`` ``dt_s``, which depends on the speed drawn
    for the episode (560 at 450 km/h, 2520 at 100 km/h with the defaults; 252 000 at 1 km/h). No single limit
    fits every speed: one set from the slowest default speed would never fire and would report a bound that
    ``speed_kmh`` changes. To cut episodes short anyway: ``gym.make(..., max_episode_steps=N)`` wraps the env in
    Gymnasium's ``TimeLimit`` (``spec.max_episode_steps`` = N); ``MaglevTwoSpanEnv(max_episode_steps=N)`` and
    the vector env's argument of that name truncate inside the kernel (no wrapper).

    ``info`` (one value per key; the vector env gives an array per key):

    | key | value | unit |
    |-----|-------|------|
    | ``gap_m`` | gap h = h0 + y1 - u(x) - r(x) under the magnet, at the end of the period | m |
    | ``gap_rate_m_s`` | dh/dt along the path | m/s |
    | ``current_A`` | coil current i = h gamma | A |
    | ``voltage_V`` | coil voltage held during the period (after saturation) | V |
    | ``acc_carriage_m_s2`` | carriage acceleration a2 (y2'', positive down) | m/s^2 |
    | ``acc_wheel_m_s2`` | wheel-set/magnet acceleration a1 (y1'', positive down) | m/s^2 |
    | ``y1_m``, ``y2_m`` | wheel-set and carriage displacements from the static equilibrium (positive down) | m |
    | ``flux_error`` | (gamma0 - gamma) / gamma0 against the vehicle's nominal flux | - |
    | ``x_m`` | position of the magnet along the guideway (0 .. 2L) | m |
    | ``speed_kmh`` | the episode's speed | km/h |
    | ``mid1_acc_m_s2``, ``mid2_acc_m_s2`` | guideway acceleration at the mid-points of span 1 and 2, now | m/s^2 |
    | ``episode_max_mid1_acc_m_s2``, ``episode_max_mid2_acc_m_s2`` | largest absolute mid-span acceleration so far, over every solver step | m/s^2 |
    | ``irregularity_m`` | rail irregularity r under the magnet (0 on the smooth rail) | m |
    | ``solver_iterations`` | most Newmark iterations any solver step of the period took (int) | - |
    | ``solver_converged`` | every solver step of the period met the tolerance (bool) | - |
    | ``delta_v_max_V`` | the supply limit: the voltage stays within V0 +- delta_v_max_V | V |
    | ``episode_saturated_steps`` | control periods so far with the voltage at the supply limit (int) | - |
    | ``crossed``, ``contact``, ``lost_levitation``, ``diverged`` | how the episode ended, all False while running (bool) | - |
    | ``vehicle`` | the episode's vehicle name (str) | - |

    ## Arguments

    ``gym.make("MaglevTwoSpan-v0", vehicle="MG-1", speed_kmh=(100, 450), control_substeps=1, dt_s=None,
    n_modes=None, delta_v_max_V=None, privileged_obs=False, payload_range=(1, 1), sensor_noise=0.0,
    stiffness_spread=0.0, damping_spread=0.0, gap_weight=0.5, comfort_weight=0.5, effort_weight=0.0,
    failure_penalty=100, loss_gap_factor=3, reward_gap_scale=0.1, reward_clip=1e6, reward_form="rational",
    max_episode_steps=None, speed_sampling="uniform",
    speed_schedule=None, guideway=None, irregularity=None, sensor_delay_steps=0, irregularity_bank_m=20000,
    rail_bank="test", magnet_length_m=0.0, gap_sensor_positions=(-1, 1), magnet_quadrature_points=2,
    supply_slew_N_s=None, render_mode=None)``

    ``dt_s`` and ``n_modes`` None take ``time_step_s`` and ``n_modes`` of ``configs/solver.yaml`` (1 ms,
    12 modes); ``guideway`` None takes ``configs/guideway.yaml`` and a vehicle name ``configs/vehicles.yaml``.
    The YAML files are read from ``maglev_env.params.CONFIG_DIR`` when the env is made (point it at
    another folder, e.g. with pytest's ``monkeypatch.setattr``, to use other defaults).

    ``vehicle`` is "MG-1", "MG-2", a ``VehicleParams`` or a list (one drawn per episode); ``speed_kmh`` a
    number or a (low, high) range; ``payload_range`` the carriage-mass factor range; ``stiffness_spread``
    and ``damping_spread`` the relative half-width of the guideway EI and damping factors;
    ``speed_sampling`` how a range is sampled: "uniform" in speed, or "time" (density proportional to the speed, so
    that every speed gets the same share of control steps: an episode at v lasts ~1/v steps, and uniform sampling
    gives 450 km/h 4.5x fewer steps than 100 km/h; a lever for training);
    ``speed_schedule`` a list of speeds cycled through episode by episode (all vehicles in turn) instead
    of sampled, for evaluation on fixed held-out speeds; ``guideway`` a ``GuidewayParams`` or a dict of its
    fields (default: Table 1 from ``configs/guideway.yaml``). Bad values raise ``ValueError`` naming the
    argument.

    ``irregularity``: the rail's vertical profile r(x) (docs/model.md §1), None or "none" (the paper's
    smooth rail, the default), a class name of ``configs/irregularity.yaml`` ("low", "medium", "high",
    "fra6"; one seeded profile per episode, fixed by ``reset(options={"irregularity_seed": k})``, else drawn
    from ``np_random``; the profile is the window, at a start hashed from that seed, of one realization of
    ``irregularity_bank_m`` = 20 km of track sampled once per process, so a reset is a slice; 0 samples an
    independent realization per episode, an FFT per reset; ``rail_bank`` "test", the default, is the realization every
    evaluation and the benchmark use, "train" an independent one that only training draws from, so that no training
    episode sees an evaluation rail), an ``IrregularityParams``, or a fixed
    ``IrregularityProfile`` covering 0..2L (the same profile every episode). r enters the gap (h = h0 + y1 - u - r) and its rate (- v dr/dx), not the
    beam load; ``info["irregularity_m"]`` is r under the magnet. On a rough rail the vehicle starts moved
    with it (y1 = y2 = r(0), y1' = y2' = v dr/dx(0)): gap h0 and gap rate 0 at x = 0.
    ``sensor_delay_steps`` = k: observation channels 0-4 show the sensors of k control periods ago and
    channel 9 integrates that delayed gap; the reset observation is the initial read-out, repeated for the
    first k steps. ``MaglevTwoSpanRough-v0`` is this env with ``irregularity="medium"``,
    ``sensor_delay_steps=1``.

    ``magnet_length_m`` = l > 0: a distributed magnet (docs/model.md §1, ``maglev_env.magnet``): its force
    is spread evenly over [x - l/2, x + l/2] around its centre x (modal load by ``magnet_quadrature_points``
    Gauss points), the coil's gap is the magnet's mean gap (mean deflection and mean rail), and the gap
    sensors at ``gap_sensor_positions`` (fractions of l/2 from the centre; None: the magnet's mean) report
    their mean: channels 0-2, ``info["gap_m"]``, ``info["irregularity_m"]`` are the sensors' (the current is
    the coil's). The centre runs from -l/2 (front at the guideway's start) to 2L + l/2; 0 is the paper's
    point magnet, bit for bit. ``supply_slew_N_s`` = S sets delta_v_max_V = S / gamma0 per vehicle (the
    voltage that lets the force change at S N/s: dG/dt = gamma0 (V - V0) at the operating point); give it
    or ``delta_v_max_V``. ``info["delta_v_max_V"]`` is the episode's supply limit and
    ``info["episode_saturated_steps"]`` its control periods so far with |a| >= 1 (the supply at its limit).
    ``MaglevTwoSpanRough-v1`` takes its settings from ``configs/rough_v1.yaml`` (``maglev_env.ROUGH_V1_KWARGS``).

    ## Version History

    * v0: initial version; ``irregularity``, ``sensor_delay_steps`` and ``info["irregularity_m"]`` added
      (defaults: the unchanged smooth task); the distributed magnet, ``supply_slew_N_s`` and the info keys
      ``delta_v_max_V``, ``episode_saturated_steps`` added (defaults: unchanged).
    * MaglevTwoSpanRough-v1: the rough task with the distributed magnet and the slew-rate supply (v0 kept).
    """

    # render_fps: a recording (RecordVideo) holds one frame per control period and plays at 50 fps, or the control
    # rate if lower; render_slowdown states the slow motion (20x at the default 1 kHz; each instance sets both from
    # control_substeps x dt_s: maglev_env.render.playback_metadata). maglev evaluate --video decimates instead.
    metadata = {"render_modes": ["rgb_array"], **playback_metadata(1e-3)}

    def __init__(self, render_mode: str | None = None, **kwargs: Any):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        self._kwargs = dict(kwargs)
        self.config = make_config(kwargs)
        self.metadata = {**self.metadata, **playback_metadata(self.config.dt_s * self.config.control_substeps)}
        self.core = MaglevCore(1, self.config)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.observation_space = spaces.Box(-OBS_LIMIT, OBS_LIMIT, (self.core.obs_dim,), np.float32)
        self._renderer = None
        self._needs_reset = True

    # pickling: rebuild from the constructor arguments and restore the state containers
    def __getstate__(self):
        return {"render_mode": self.render_mode, "kwargs": self._kwargs, "np_random": self._np_random,
                "np_random_seed": self._np_random_seed, "spec": self.spec,
                "core_state": self.core.copy_state(), "needs_reset": self._needs_reset}

    def __setstate__(self, state):
        self.__init__(render_mode=state["render_mode"], **state["kwargs"])
        self._np_random = state["np_random"]
        self._np_random_seed = state.get("np_random_seed")
        self.spec = state.get("spec")
        self.core.restore_state(state["core_state"])
        self._needs_reset = state["needs_reset"]

    def _noise(self) -> np.ndarray | None:
        if self.config.sensor_noise <= 0.0:
            return None
        return self.np_random.normal(0.0, self.config.sensor_noise, size=(1, 5))

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        # everything validated before the generator is re-seeded: a refused reset changes nothing
        seed = check_seed("seed", seed)
        if options is not None:
            options = self.core._checked_options(options)
        super().reset(seed=seed)
        self.core.reset_one(0, self.np_random, options)
        self.core.run(None, noise=self._noise())
        self._needs_reset = False
        return self.core.task.obs32[0].copy(), self._info()

    def step(self, action):
        if self._needs_reset:
            raise RuntimeError("call reset() before step() (and after an episode ends)")
        action = checked_action("action", action).reshape(-1)
        if action.shape != (1,):
            raise ValueError(f"action must have shape (1,), got {np.shape(action)}")
        if not np.isfinite(action[0]):
            raise ValueError(f"action must be finite, got {action[0]} (NaN or inf)")
        core = self.core
        core.call(core._step_all, action, self._noise())  # the action checked above
        flags = core.task.flags
        terminated, truncated = bool(flags[K.F_TERMINATED, 0]), bool(flags[K.F_TRUNCATED, 0])
        self._needs_reset = terminated or truncated
        return core.task.obs32[0].copy(), float(core.reward[0]), terminated, truncated, self._info()

    def _info(self) -> dict:
        task = self.core.task
        info = dict(zip(K.INFO_KEYS, task.info[:, 0].tolist()))
        info["solver_iterations"] = int(info["solver_iterations"])
        info["solver_converged"] = info["solver_converged"] != 0.0
        crossed, contact, lost, diverged = task.flags[K.F_CROSSED:K.F_DIVERGED + 1, 0].tolist()
        info["crossed"] = crossed
        info["contact"] = contact
        info["lost_levitation"] = lost
        info["diverged"] = diverged
        info["vehicle"] = self.core.vehicle_of[0].name
        return info

    def render(self):
        """An rgb_array frame of (the first) sub-env; None unless render_mode="rgb_array"."""
        if self.render_mode != "rgb_array":
            return None
        from .render import playback_caption, render_frame  # matplotlib only when a picture is asked for

        if self._renderer is None:
            self._renderer = {}
        return render_frame(self.core, 0, self._renderer, caption=playback_caption(self.metadata))

    def close(self):
        self._renderer = None
