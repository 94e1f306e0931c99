"""``lqr``: a discrete-time LQR with integral action and a steady-state Kalman filter (LQG), the model-based anchor,
designed for the task it runs on: the sensor delay, the supply limit and the rail irregularity of the env config.

Design model (docs/model.md §1, §5): the vehicle-coil equations (Eqs. 4-8) linearised at the nominal point
(``maglev_env.linearization.linear_vehicle_coil_plant``), states ``x = (y1, y2, y1', y2', d gamma)`` (m, m, m/s,
m/s, A/m), input the coil voltage deviation ``dV`` (V); discretised exactly for the env's zero-order hold of one
control period (matrix exponential); augmented with the integral of the gap deviation ``w_{k+1} = w_k + T (h_k -
h0)`` (integral action: no steady gap offset whatever the payload).

* **Smooth task** (no irregularity): the rail is rigid in the model and its motion (the guideway's deflection)
  is process noise on the gap channel; the design is exactly the one before the rough task existed (same
  matrices, same gains: the smooth-task J is unchanged).
* **Rough task** (``irregularity`` a class of ``configs/irregularity.yaml``): a disturbance model of the rail as
  seen by the magnet. The gap is ``h - h0 = y1 - r`` with ``r`` the rail's vertical position under the magnet
  (irregularity + deflection, positive downward); ``r`` is the output of a second-order shaping filter
  ``r'' = -(a + b) r' - a b r + xi`` whose PSD in time at the speed v matches the class's band-limited spatial
  PSD: ``b = v Omega_c`` (the class's cut-off), ``a = v Omega_lo`` with ``Omega_lo`` fitted so that the filter's
  variance equals the band's variance (``rail_shaping_filter``; for the german family Omega_lo comes out between
  its corner Omega_r and the band's low edge 2 pi / max_wavelength), and the white ``xi`` of intensity
  ``pi A' Omega_c^2 v^3`` (A' the PSD's amplitude). The deterministic span-periodic camber is left to the
  filter (its wavelengths, 35 and 17.5 m, lie inside the fitted band). The rail states are uncontrollable
  and stable; the LQR on the augmented model acts on them as a feed-forward: the magnet follows the rail where
  that lowers the cost and filters it where following would shake the carriage. The design depends on the
  speed (read from the observation): one design per speed, cached.
* **Sensor delay** ``k = sensor_delay_steps``: the observation at period n is the read-out of period n - k. The
  design model carries the delayed measurements as extra states (a shift register ``y_{n-1} .. y_{n-k}``,
  ``delayed_model``); the measurement is the last one. Its steady-state Kalman filter is computed in the equivalent
  compact form that costs O(k) instead of O((5k)^3): the filter of the delayed state ``x_{n-k}`` from
  ``y_{n-k}`` followed by the exact k-step prediction through the last k applied inputs (a ring buffer), which
  is the conditional mean of ``x_n`` given the measurements (the process noise after n - k has mean 0); the LQR
  gain acts on that prediction (certainty equivalence; the delay line itself is not controllable and costs
  nothing). ``closed_loop_eigenvalues`` builds the full delay-augmented loop and is tested stable for every
  delay up to ``MAX_DESIGN_DELAY_S`` of delay time (at the env's 1 ms and 2 ms periods).
* **Anti-windup** (the supply limit ``delta_v_max`` of the config): three parts. (1) The filter is fed the
  *saturated* input that the env applies (observer-based anti-windup: the state estimate never winds up).
  (2) Hanus's conditioning technique (the "realisable reference", Hanus, Kinnaert & Henrotte, Automatica 1987):
  the law regulates to a gap reference ``h0 + r`` (``r`` per sub-env, 0 in normal operation). Where the voltage
  the law asks for lies outside the supply while the gap is off by more than ``LARGE_SIGNAL_GAP_SHARE`` of h0
  (the large-signal regime; activation by a dead zone, as anti-windup compensators often are), ``r`` is moved
  to the value for which the law asks exactly the supply's limit, i.e. to the reference the saturated input
  *realises*; afterwards ``r`` returns to 0 with the
  time constant ``REFERENCE_TIME_CONSTANT_S`` unless that would saturate again. The state feedback then stays
  linear around a reference the magnet can follow, instead of driving the unstable magnet bang-bang into a
  growing limit cycle (what the saturated LQR does after a rail step of 1 mm at MG-1's +-4 V0 supply: the
  failure is the saturated state feedback, not the slow integral). The equilibrium of the design model at a gap
  offset (``LQGDesign.gap_offset_equilibrium``) gives the reference state and its steady voltage.
  (3) The gap integral integrates the deviation from that reference, so it accumulates nothing while the
  reference is displaced (conditional integration (clamping) as a second guard where the law still saturates).
  Chosen over back-calculation because it has no tuning constant beyond the return time, never changes the
  unsaturated loop (``r`` stays exactly 0 while the law's voltage is inside the supply or the gap within the dead
  zone: the smooth benchmark's J is unchanged) and it addresses the actual mechanism of failure.

Weights (``LQRWeights``) are the headline cost J of the benchmark written as a quadratic form, so that the LQR
minimises (the infinite-horizon linear analogue of) J itself:

    sum_k  ((h - h0)/(0.1 h0))^2 + (a2/(0.05 g))^2 + rho (dV/dV_max)^2 + q_int (w/(0.1 h0 * 1 s))^2

with ``a2 = C_a2 x`` the carriage acceleration (a linear output of the state), the gap term multiplied by
``q_gap``. How the free numbers were chosen on the smooth task (``benchmarks/lqr_weights.py`` prints the scan):
J of both vehicles on the model-selection speeds (118.75 ... 443.75 km/h, none of the benchmark's) and at
450 km/h, nominal and perturbed plants, over rho in 1e-6..1e-3, q_gap in 1e-4..1, q_int in 1e-2..10. The smooth
design model is rigid: it does not know that holding the gap on a deflecting guideway shakes the carriage, so
the exact J weights (q_gap = 1) track the rail too tightly and MG-2 saturates the +-4 V0 supply at 450 km/h;
q_gap = 0.1 keeps it inside. rho = 1e-5: smaller (1e-6) amplifies the sensor noise of the perturbed plants
until the loop fails; larger raises J at every speed. q_int = 0.1 (integral pole near -0.3 /s): J hardly
depends on it. On the rough task (``ROUGH_WEIGHTS``, ``benchmarks/mpc_scan.py --lqr``) the rail model lets the
design know what following the rail costs, so the gap weight is the exact J's. On MaglevTwoSpanRough-v1 (the
"medium" rail, a supply above +-4 V0, the catalogue vehicles) a gain schedule replaces that one set: one weight
set per speed band (below 175, 175-300, from 300 km/h) per vehicle, from ``configs/lqr_rough_v1_schedule.yaml``
(``rough_weight_schedule``), tuned by ``benchmarks/rough_lqr_schedule.py`` at speeds off the benchmark's grid on
plants the benchmark does not use, because re-weighting per cell (``benchmarks/rough_room.py``) showed the one
set 10-21 % above the LQG family's best at high speed. Explicit ``weights`` switch the schedule off.

Estimator: the Kalman filter's measurements are the env's five sensor channels (gap deviation, gap rate along the
path, current deviation, carriage and wheel-set accelerations, decoded to SI by ``maglev_env.observation``). Its
process noise models what the design model leaves out: the guideway's motion under the magnet enters the
gap like an unmodelled acceleration of the magnet relative to the rail (of the rail state on the rough task),
so the filter tracks the gap and the gap rate closely and estimates the carriage states from the accelerometers.
The filter runs in the predictor-corrector ("current estimator") form with the saturated input actually applied,
Riccati equations from ``scipy.linalg.solve_discrete_are``.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.optimize

from maglev_env.constants import COMFORT_LIMIT_G, DEFAULT_DV_FACTOR, J_GAP_SCALE
from maglev_env.constants import G_M_S2 as STANDARD_GRAVITY_M_S2
from maglev_env.irregularity import FRA_K, IrregularityParams, band_variance_m2
from maglev_env.linearization import equilibrium_flux
from maglev_env.linearization import linear_vehicle_coil_plant as rigid_vehicle_coil_plant
from maglev_env.observation import decode_sensors
from maglev_env.params import CONFIG_DIR, ParameterError, VehicleParams, load_vehicle

from .base import BatchController

#: the largest sensor delay (s) the design is stated (and tested) for: beyond it the open-loop magnet
#: (unstable pole 13 /s for MG-1) grows by more than e^2.6 during the delay and the prediction through the delay
#: amplifies model error beyond what the perturbed plants tolerate
MAX_DESIGN_DELAY_S = 0.2
#: speeds are rounded to this step (km/h) for the cache of the rough task's speed-dependent designs
SPEED_STEP_KMH = 0.01
#: time constant (s) with which the conditioned gap reference returns to the nominal gap after a saturation
#: (``python benchmarks/lqr_recovery.py`` scans it: rail steps of 0.5-4 mm at 30 km/h, both vehicles)
REFERENCE_TIME_CONSTANT_S = 0.1
#: the conditioned reference acts only in the large-signal regime, where the predicted gap is off by more than this
#: share of the nominal gap (a 1 mm rail step on MG-1 gives 0.10): beyond every gap deviation of normal operation
#: on the smooth task (0.064 at most in the benchmark, MG-2 at 450 km/h), whose brief saturations (pier kicks,
#: up to 58 periods at MG-2 450 km/h) the plain clip handles better (conditioning them measured up to 7 % higher J)
LARGE_SIGNAL_GAP_SHARE = 0.08


@dataclass(frozen=True)
class LQRWeights:
    """Free numbers of the design (see the module docstring): voltage-effort and integral weights, and the
    Kalman filter's noise model (standard deviations per control period, SI units)."""

    effort: float = 1e-5
    integral: float = 0.1
    gap: float = 0.1          # multiplier of the gap term of J in the state weight (see choose_weights)
    comfort: float = 1.0      # multiplier of the carriage-acceleration term
    # process noise: an unmodelled relative acceleration of the magnet against the rail (m/s^2) and of the coil
    # flux (A/m per s); measurement noise of the five channels (m, m/s, A, m/s^2, m/s^2)
    rail_acc_m_s2: float = 20.0
    carriage_acc_m_s2: float = 0.0
    flux_rate: float = 1.0
    # gap and current at the benchmark's sensor-noise level (0.001 of the observation scales), the gap rate 10x
    # that; the accelerometers trusted little (the rigid model's a1 and a2 differ most from the flexible plant's)
    sensor_sd: tuple = (1e-5, 1e-3, 2.5e-2, 0.5, 5.0)
    # rough task: multiplier of the shaping filter's noise intensity (1 = the class's PSD)
    rail_psd_scale: float = 1.0


#: the weights of a rough task (a rail irregularity class in the config), chosen by ``benchmarks/mpc_scan.py --lqr
#: --task rough``: on MaglevTwoSpanRough-v1's slew-rate supply the J-exact weights with a gap term x 3 (crosses and
#: beats gap-pid at every scanned cell); on the +-4 V0 supply of rough-v0 the heavier effort weight, without which
#: the design saturates that supply and loses the gap
ROUGH_WEIGHTS = LQRWeights(effort=1e-4, gap=3.0)
ROUGH_V0_WEIGHTS = LQRWeights(effort=1e-2, gap=0.1)


def default_weights(irregularity: IrregularityParams | None, vehicle: VehicleParams | None = None,
                    delta_v_max_V: float | None = None) -> LQRWeights:
    """The design's weights for the task: smooth, rough on the default +-4 V0 supply, or rough on a larger one."""
    if irregularity is None:
        return LQRWeights()
    if vehicle is not None and delta_v_max_V is not None and delta_v_max_V <= 1.001 * effort_scale_V(vehicle):
        return ROUGH_V0_WEIGHTS
    return ROUGH_WEIGHTS


#: the rough task's gain schedule: per vehicle, one weight set per speed band, tuned by
#: ``benchmarks/rough_lqr_schedule.py`` on MaglevTwoSpanRough-v1's "medium" rail and slew-rate supply, at speeds off
#: the benchmark's grid and on plants the benchmark does not use; the fixed ``ROUGH_WEIGHTS`` understated the LQG by
#: 10-21 % at high speed there (``benchmarks/rough_room.py``)
ROUGH_SCHEDULE_FILE = "lqr_rough_v1_schedule.yaml"
ROUGH_SCHEDULE_CLASS = "medium"
_TUNED = ("effort", "gap", "comfort", "integral", "rail_psd_scale", "rail_acc_m_s2")


@functools.lru_cache(maxsize=8)
def rough_weight_schedule(vehicle_name: str) -> tuple[tuple[float, LQRWeights], ...]:
    """((band's lower edge in km/h, LQRWeights), ...) of ``vehicle_name`` from ``CONFIG_DIR/ROUGH_SCHEDULE_FILE``,
    sorted by edge; () if the file or the vehicle is absent. A band sets the six tuned weights (``_TUNED``), the other
    LQRWeights fields keep their defaults; its other keys (training speeds, J) are for the record."""
    import yaml

    path = CONFIG_DIR / ROUGH_SCHEDULE_FILE
    if not path.is_file():
        return ()
    table = (yaml.safe_load(path.read_text(encoding="utf-8")) or {}).get("vehicles", {}).get(vehicle_name, [])
    bands = []
    for band in table:
        values = {k: band.get(k) for k in _TUNED}
        for name, value in values.items():
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise ParameterError(f"{path}: {vehicle_name} from {band.get('from_kmh')} km/h: {name} must be a "
                                     f"positive number, got {value!r}")
        edge = band.get("from_kmh")
        if not (isinstance(edge, (int, float)) and math.isfinite(edge) and edge >= 0.0):
            raise ParameterError(f"{path}: {vehicle_name}: from_kmh must be a speed >= 0 km/h, got {edge!r}")
        bands.append((float(edge), LQRWeights(**{k: float(v) for k, v in values.items()})))
    return tuple(sorted(bands, key=lambda band: band[0]))


def scheduled_weights(schedule, speed_kmh: float) -> LQRWeights:
    """The weights of the band holding ``speed_kmh`` (the last band whose lower edge is at or below it; below every
    edge, the first band's)."""
    chosen = schedule[0][1]
    for edge, weights in schedule:
        if speed_kmh >= edge:
            chosen = weights
    return chosen


def _is_schedule_class(irregularity: IrregularityParams | None) -> bool:
    from maglev_env.irregularity import load_irregularity

    return irregularity is not None and irregularity == load_irregularity(ROUGH_SCHEDULE_CLASS)


def _catalogue_vehicle(name: str) -> VehicleParams | None:
    try:
        return load_vehicle(name)
    except (KeyError, ValueError, ParameterError):
        return None


def rail_shaping_filter(irregularity: IrregularityParams, speed_m_s: float) -> tuple[float, float, float]:
    """(a, b, q) of the rail model r'' = -(a + b) r' - a b r + xi, E xi(t) xi(s) = q delta(t - s): the time-domain
    PSD at ``speed_m_s`` of the spatial PSD A' Wc^2 / ((W^2 + W_lo^2)(W^2 + Wc^2)), with W_lo fitted so that the
    variance equals the class's band variance (``band_variance_m2``), b = v Wc, a = v W_lo, q = pi A' Wc^2 v^3."""
    p = irregularity
    amp = p.amplitude_m2_rad_per_m * (FRA_K if p.family == "fra" else 1.0)
    wc = p.cutoff_rad_per_m
    target = band_variance_m2(p)
    variance = lambda wlo: amp * wc * math.pi / (2.0 * wlo * (wlo + wc))  # integral over 0..inf
    wlo = scipy.optimize.brentq(lambda w: variance(w) - target, 1e-6 * wc, 1e3 * wc, xtol=1e-14, rtol=1e-12)
    v = max(float(speed_m_s), 1e-3)
    return v * wlo, v * wc, math.pi * amp * wc ** 2 * v ** 3


def _zoh(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = scipy.linalg.expm(M * T)
    return E[:n, :n], E[:n, n:]


def _van_loan(A: np.ndarray, Gq: np.ndarray, T: float) -> np.ndarray:
    """Discrete covariance int_0^T e^{A s} Gq e^{A' s} ds of continuous white noise of covariance rate Gq."""
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n], M[:n, n:], M[n:, n:] = -A, Gq, A.T
    E = scipy.linalg.expm(M * T)
    Q = E[n:, n:].T @ E[:n, n:]
    return 0.5 * (Q + Q.T)


def design_plant(vehicle: VehicleParams, irregularity: IrregularityParams | None = None,
                 speed_m_s: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple | None]:
    """Continuous (A, B, C, rail) of the design model: the rigid-rail plant (5 states) on the smooth task, with the
    rail states (r, r') of the shaping filter appended on the rough task (rail = (a, b, q), else None)."""
    A, B, C, _ = rigid_vehicle_coil_plant(vehicle)
    if irregularity is None:
        return A, B, C, None
    a, b, q = rail_shaping_filter(irregularity, speed_m_s)
    v = vehicle
    flux0 = equilibrium_flux(v.weight_N, v.coupling_factor)
    A7 = np.zeros((7, 7))
    A7[:5, :5] = A
    A7[4, 5] = v.coil_resistance_ohm * flux0 / v.inductance_factor   # the coil sees the gap y1 - r
    A7[5, 6] = 1.0
    A7[6, 5], A7[6, 6] = -a * b, -(a + b)
    B7 = np.vstack([B, np.zeros((2, 1))])
    C7 = np.zeros((5, 7))
    C7[:, :5] = C
    C7[0, 5] = -1.0                  # gap y1 - r
    C7[1, 6] = -1.0                  # gap rate y1' - r'
    C7[2, 5] = -flux0                # current gamma0 (y1 - r) + h0 d gamma
    C7[3], C7[4] = A7[3], A7[2]      # accelerations y2'', y1''
    return A7, B7, C7, (a, b, q)


@dataclass(frozen=True)
class LQGDesign:
    """Discrete-time matrices of one design (one vehicle, control period, delay, irregularity class and speed).

    The state is ``x`` (5 states, 7 with the rail's (r, r')), the augmented state ``z = (x, w)``."""

    Ad: np.ndarray        # (nx+1, nx+1) augmented state (x, w)
    Bd: np.ndarray        # (nx+1, 1)
    Cm: np.ndarray        # (5, nx) measurement matrix on x
    K: np.ndarray         # (1, nx+1) state feedback, dV = -K [x; w]
    L: np.ndarray         # (nx, 5) Kalman gain of the current estimator on x (of the delayed state when delayed)
    period_s: float
    delta_v_max_V: float
    delay_steps: int = 0
    P: np.ndarray | None = None       # (nx+1, nx+1) the LQR's Riccati solution (cost to go z' P z)
    R: float = 0.0                    # the input weight (per V^2)
    Q: np.ndarray | None = None       # (nx+1, nx+1) the state weight

    @property
    def nx(self) -> int:
        return self.Cm.shape[1]

    @property
    def prediction(self) -> tuple[np.ndarray, np.ndarray]:
        """(A^k, M) of the k-step prediction x_n = A^k x_{n-k} + sum_j M[j] u_{n-k+j} (M: (k, nx))."""
        return _prediction(self)

    @property
    def gap_offset_equilibrium(self) -> tuple[np.ndarray, float]:
        """(x_r, u_r): the design model's equilibrium per metre of gap offset, x = x_r r and dV = u_r r hold the
        gap at h0 + r (from (I - A) x = B u, C_gap x = r; the rail states, if any, at rest)."""
        cached = getattr(self, "_eq", None)
        if cached is None:
            n = self.nx
            A, B = self.Ad[:n, :n], self.Bd[:n, 0]
            M = np.zeros((n + 1, n + 1))
            M[:n, :n] = np.eye(n) - A
            M[:n, n] = -B
            M[n, :n] = self.Cm[0]
            sol = np.linalg.solve(M, np.r_[np.zeros(n), 1.0])
            cached = (sol[:n], float(sol[n]))
            object.__setattr__(self, "_eq", cached)
        return cached

    @property
    def reference_gain_V_per_m(self) -> float:
        """d dV / d r (V per m): how the law's voltage changes with its gap reference h0 + r, u_r + K_x x_r
        (computed once per design: the conditioned reference asks for it every control period)."""
        cached = getattr(self, "_ref_gain", None)
        if cached is None:
            x_r, u_r = self.gap_offset_equilibrium
            cached = float(u_r + self.K[0, :self.nx] @ x_r)
            object.__setattr__(self, "_ref_gain", cached)
        return cached

    def closed_loop_matrix(self) -> np.ndarray:
        """One period of the full LQG loop on the delay-augmented design model, unsaturated: states plant x,
        the delay line of the k past outputs (5k), the filter's a priori estimate of x_{n-k}, the k buffered
        inputs, the integral w (integrating the measured, delayed gap as the controller does)."""
        n, k = self.nx, self.delay_steps
        A, B = self.Ad[:n, :n], self.Bd[:n, 0]
        C, L = self.Cm, self.L
        Kx, Kw = self.K[0, :n], self.K[0, n]
        Ak, M = self.prediction
        dim = n + 5 * k + n + k + 1
        cols = []
        for j in range(dim):
            s = np.zeros(dim)
            s[j] = 1.0
            x, dl, xbar, buf, w = np.split(s, np.cumsum([n, 5 * k, n, k]))
            dl = dl.reshape(k, 5)
            y_obs = dl[k - 1] if k else C @ x
            xd = xbar + L @ (y_obs - C @ xbar)
            xh = Ak @ xd + (buf @ M if k else 0.0)
            u = -(Kx @ xh) - Kw * w[0]
            xbar_new = A @ xd + B * (buf[0] if k else u)
            buf_new = np.concatenate([buf[1:], [u]]) if k else buf
            dl_new = np.vstack([C @ x, dl[:-1]]) if k else dl
            cols.append(np.concatenate([A @ x + B * u, dl_new.ravel(), xbar_new, buf_new, [w[0] + self.period_s * y_obs[0]]]))
        return np.array(cols).T

    def closed_loop_eigenvalues(self) -> np.ndarray:
        """Eigenvalues of the full LQG loop (plant + delay line + estimator + integrator) on the design model."""
        return np.linalg.eigvals(self.closed_loop_matrix())


def _prediction(d: LQGDesign) -> tuple[np.ndarray, np.ndarray]:
    cached = getattr(d, "_pred", None)
    if cached is None:
        n, k = d.nx, d.delay_steps
        A, B = d.Ad[:n, :n], d.Bd[:n, 0]
        M = np.zeros((k, n))
        P = np.eye(n)
        for j in range(k - 1, -1, -1):      # M[j] = A^(k-1-j) B
            M[j] = P @ B
            P = A @ P
        cached = (P, M)
        object.__setattr__(d, "_pred", cached)
    return cached


def delayed_model(design: LQGDesign) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C) of the delay-augmented design model: state (x, y_{n-1}, ..., y_{n-k}), measurement y_{n-k}."""
    n, k = design.nx, design.delay_steps
    A, B, C = design.Ad[:n, :n], design.Bd[:n], design.Cm
    if k == 0:
        return A, B, C
    N = n + 5 * k
    Aa = np.zeros((N, N))
    Aa[:n, :n] = A
    Aa[n:n + 5, :n] = C
    for j in range(1, k):
        Aa[n + 5 * j:n + 5 * (j + 1), n + 5 * (j - 1):n + 5 * j] = np.eye(5)
    Ba = np.vstack([B, np.zeros((5 * k, 1))])
    Ca = np.zeros((5, N))
    Ca[:, n + 5 * (k - 1):] = np.eye(5)
    return Aa, Ba, Ca


def effort_scale_V(vehicle: VehicleParams) -> float:
    """The voltage (V) that the effort weight is normalised by: 4 V0, the env's default supply range."""
    return DEFAULT_DV_FACTOR * vehicle.nominal_voltage_V


def design_lqg(vehicle: VehicleParams, period_s: float, delta_v_max_V: float,
               weights: LQRWeights | None = None, delay_steps: int = 0,
               irregularity: IrregularityParams | None = None, speed_kmh: float = 0.0) -> LQGDesign:
    """LQR with integral action and steady-state Kalman filter for ``vehicle`` at control period ``period_s``,
    for a sensor delay of ``delay_steps`` periods and (rough task) the rail class ``irregularity`` at ``speed_kmh``."""
    w = weights or default_weights(irregularity, vehicle, delta_v_max_V)
    A, B, C, rail = design_plant(vehicle, irregularity, speed_kmh / 3.6)
    Ad, Bd = _zoh(A, B, period_s)
    n = A.shape[0]
    h0 = vehicle.nominal_gap_m
    # augmented with the gap-error integral w (m s)
    Aa = np.zeros((n + 1, n + 1))
    Aa[:n, :n] = Ad
    Aa[n, :n] = period_s * C[0]
    Aa[n, n] = 1.0
    Ba = np.vstack([Bd, [[0.0]]])
    gap_scale = J_GAP_SCALE * h0
    acc_scale = COMFORT_LIMIT_G * STANDARD_GRAVITY_M_S2
    Q = np.zeros((n + 1, n + 1))
    Q[:n, :n] = (w.gap * np.outer(C[0], C[0]) / gap_scale ** 2
                 + w.comfort * np.outer(C[3], C[3]) / acc_scale ** 2)
    Q[n, n] = w.integral / gap_scale ** 2
    # the effort weight is per volt^2 at the scale of the paper's +-4 V0 chopper, NOT of the supply: a larger
    # supply (MaglevTwoSpanRough-v1's slew-rate supply, 1-2 kV) must not make the design a higher-gain one that
    # then saturates it; on the +-4 V0 supply of the smooth task and rough-v0 the scale is the supply itself
    R = np.array([[w.effort / effort_scale_V(vehicle) ** 2]])
    P = scipy.linalg.solve_discrete_are(Aa, Ba, Q, R)
    K = np.linalg.solve(R + Ba.T @ P @ Ba, Ba.T @ P @ Aa)
    # Kalman filter: the rail's unmodelled motion drives the gap channel (y1'' relative to the rail; r'' on the
    # rough task) and optionally an unmodelled carriage force (payload, the suspension's spread); 0 by default: it
    # measured worse on J (the accelerometers then pull the estimate towards the flexible plant's vibrations)
    G = np.zeros((n, 3))
    gap_pos, gap_vel = (0, 2) if rail is None else (5, 6)
    G[gap_vel, 0] = period_s * w.rail_acc_m_s2
    G[gap_pos, 0] = 0.5 * period_s ** 2 * w.rail_acc_m_s2
    G[3, 1] = period_s * w.carriage_acc_m_s2
    G[1, 1] = 0.5 * period_s ** 2 * w.carriage_acc_m_s2
    G[4, 2] = period_s * w.flux_rate
    Wn = G @ G.T + 1e-18 * np.eye(n)
    if rail is not None:  # the irregularity's shaping-filter noise, exactly discretised
        Gq = np.zeros((n, n))
        Gq[6, 6] = w.rail_psd_scale * rail[2]
        Wn = Wn + _van_loan(A, Gq, period_s)
    Vn = np.diag(np.square(w.sensor_sd))
    Pf = scipy.linalg.solve_discrete_are(Ad.T, C.T, Wn, Vn)  # a priori error covariance
    L = Pf @ C.T @ np.linalg.inv(C @ Pf @ C.T + Vn)
    return LQGDesign(Aa, Ba, C, K, L, period_s, delta_v_max_V, int(delay_steps), P, float(R[0, 0]), Q)


def _sensor_si(obs: np.ndarray, vehicle: VehicleParams) -> np.ndarray:
    """(N, 5) SI deviations (h - h0, h', i - i0, a2, a1) from a batch of env observations."""
    s = decode_sensors(obs, vehicle.nominal_gap_m, vehicle.nominal_current_A)
    return np.column_stack([s["gap_m"] - vehicle.nominal_gap_m, s["gap_rate_m_s"],
                            s["current_A"] - vehicle.nominal_current_A, s["acc_carriage_m_s2"],
                            s["acc_wheel_m_s2"]])


class LQGController(BatchController):
    """LQR + steady-state Kalman filter through the env's voltage action (SB3's ``predict`` signature).

    Per sub-env memory: the a priori estimate ``x_pred`` of the (delayed) state, the last k applied inputs
    ``u_buf`` (k = the sensor delay) and the gap-error integral ``w``, cleared on ``episode_start``. On the rough
    task each sub-env uses the design of its episode's speed (read at the episode's first observation).
    ``anti_windup=False`` gives the plain saturated LQR with its plain integrator (for comparison); with it, the
    conditioned gap reference ``r`` (m, per sub-env) of the module docstring's anti-windup.
    """

    def __init__(self, vehicle: VehicleParams, period_s: float, delta_v_max_V: float,
                 weights: LQRWeights | None = None, delay_steps: int = 0,
                 irregularity: IrregularityParams | None = None, anti_windup: bool = True,
                 reference_time_constant_s: float = REFERENCE_TIME_CONSTANT_S):
        super().__init__()
        if not (math.isfinite(reference_time_constant_s) and reference_time_constant_s > 0.0):
            raise ValueError(f"reference_time_constant_s must be a positive number of seconds, got "
                             f"{reference_time_constant_s!r}")
        self.reference_decay = math.exp(-period_s / reference_time_constant_s)
        self.vehicle = vehicle
        self.period_s, self.delta_v_max_V = period_s, delta_v_max_V
        self.delay_steps, self.irregularity = int(delay_steps), irregularity
        self.weights = weights or default_weights(irregularity, vehicle, delta_v_max_V)
        # the rough task's speed schedule replaces the fixed ROUGH_WEIGHTS where it was tuned: its rail class, its
        # vehicles exactly as vehicles.yaml has them, and a supply above the +-4 V0 of rough-v0
        self.schedule = ()
        if weights is None and self.weights is ROUGH_WEIGHTS and _is_schedule_class(irregularity):
            if vehicle == _catalogue_vehicle(vehicle.name):
                self.schedule = rough_weight_schedule(vehicle.name)
        self.anti_windup = anti_windup
        self._designs: dict[float, LQGDesign] = {}
        # the smooth task's only design; on the rough task the designs are per episode speed (none at speed 0: the
        # rail model degenerates there, a = b = q = 0, and the filter's Riccati equation has no stabilising solution)
        self.design = self.design_for(0.0) if irregularity is None else None
        nx = design_plant(vehicle, irregularity, 1.0)[0].shape[0]
        self.memory_shapes = {"x_pred": (nx,), "w": (), "u_buf": (self.delay_steps,), "design_key": (),
                              "r": ()}

    @classmethod
    def from_scales(cls, scales, weights: LQRWeights | None = None, **kwargs) -> LQGController:
        return cls(scales.vehicle, scales.control_period_s, scales.delta_v_max_V, weights,
                   scales.sensor_delay_steps, scales.irregularity, **kwargs)

    def weights_for(self, speed_kmh: float) -> LQRWeights:
        """The design weights at ``speed_kmh``: the schedule's band where there is one, else ``weights``."""
        return scheduled_weights(self.schedule, speed_kmh) if self.schedule else self.weights

    def design_for(self, speed_kmh: float) -> LQGDesign:
        key = 0.0 if self.irregularity is None else round(float(speed_kmh) / SPEED_STEP_KMH) * SPEED_STEP_KMH
        if key not in self._designs:
            self._designs[key] = design_lqg(self.vehicle, self.period_s, self.delta_v_max_V, self.weights_for(key),
                                            self.delay_steps, self.irregularity, key)
        return self._designs[key]

    def _groups(self, obs: np.ndarray, starts: np.ndarray):
        """[(design, index array)] of the batch: sub-envs grouped by their episode's design."""
        keys = self.memory["design_key"]
        if self.irregularity is not None and starts.any():
            speeds = decode_sensors(obs[starts], self.vehicle.nominal_gap_m, self.vehicle.nominal_current_A)["speed_kmh"]
            keys[starts] = np.round(speeds / SPEED_STEP_KMH) * SPEED_STEP_KMH
        if self.irregularity is None:
            return [(self.design, slice(None))]
        return [(self.design_for(k), np.flatnonzero(keys == k)) for k in np.unique(keys)]

    def estimate(self, y: np.ndarray, idx, d: LQGDesign) -> tuple[np.ndarray, np.ndarray]:
        """(corrected estimate of the delayed state x_{n-k}, prediction of the current state x_n) of sub-envs idx."""
        xd = self.memory["x_pred"][idx] + (y - self.memory["x_pred"][idx] @ d.Cm.T) @ d.L.T
        if d.delay_steps == 0:
            return xd, xd
        Ak, M = d.prediction
        return xd, xd @ Ak.T + self.memory["u_buf"][idx] @ M

    def commit(self, y: np.ndarray, idx, d: LQGDesign, xd: np.ndarray, dv_applied: np.ndarray,
               dv_wanted: np.ndarray | None = None) -> None:
        """Advance the memory of sub-envs idx by one period with the applied (saturated) input ``dv_applied``;
        ``dv_wanted``: the voltage the law asked for (clamping of the integral where given)."""
        n, k = d.nx, d.delay_steps
        A, B = d.Ad[:n, :n], d.Bd[:n, 0]
        if k:
            buf = self.memory["u_buf"][idx]
            self.memory["x_pred"][idx] = xd @ A.T + np.outer(buf[:, 0], B)
            self.memory["u_buf"][idx] = np.column_stack([buf[:, 1:], dv_applied])
        else:
            self.memory["x_pred"][idx] = xd @ A.T + np.outer(dv_applied, B)
        increment = d.period_s * (y[:, 0] - self.memory["r"][idx])
        if dv_wanted is not None:
            # conditional integration: frozen where saturated and the increment would drive the voltage further out
            push = -d.K[0, n] * increment
            saturated = np.abs(dv_wanted) > d.delta_v_max_V
            increment = np.where(saturated & (push * dv_wanted > 0.0), 0.0, increment)
        self.memory["w"][idx] = self.memory["w"][idx] + increment

    def conditioned_voltage(self, x: np.ndarray, idx, d: LQGDesign) -> np.ndarray:
        """The law's voltage (V) for sub-envs idx at the predicted state x, with the conditioned gap reference
        (module docstring, anti-windup (2)); updates the reference ``r`` in memory."""
        # the law at r = 0, as one product of the augmented state (the same rounding as the law without the reference)
        dv_nominal = -(np.column_stack([x, self.memory["w"][idx]]) @ d.K.T)[:, 0]
        if not self.anti_windup:
            return dv_nominal
        r = self.condition_reference(dv_nominal, idx, d, gap_dev_m=x @ d.Cm[0])
        return dv_nominal + d.reference_gain_V_per_m * r

    #: the dead zone of the conditioned reference (share of h0; ``LARGE_SIGNAL_GAP_SHARE``, the mpc's own is wider)
    large_signal_gap_share = LARGE_SIGNAL_GAP_SHARE

    def condition_reference(self, dv_nominal: np.ndarray, idx, d: LQGDesign,
                            gap_dev_m: np.ndarray) -> np.ndarray:
        """The conditioned gap reference r (m) of sub-envs idx, given the law's voltage at r = 0 and the predicted
        gap deviation (m): the previous r decayed towards 0, moved, where the law would then leave the supply in
        the large-signal regime (``LARGE_SIGNAL_GAP_SHARE``), to the r the supply's limit realises; bounded to half
        the nominal gap (beyond it the linear design means nothing; the voltage's clip takes over)."""
        gain = d.reference_gain_V_per_m
        r = self.reference_decay * self.memory["r"][idx]
        dv = dv_nominal + gain * r
        limit = d.delta_v_max_V
        large_signal = np.abs(gap_dev_m) > self.large_signal_gap_share * self.vehicle.nominal_gap_m
        outside = (np.abs(dv) > limit) & large_signal
        if outside.any() and gain != 0.0:
            h_bound = 0.5 * self.vehicle.nominal_gap_m
            r = np.where(outside, np.clip(r + (np.clip(dv, -limit, limit) - dv) / gain, -h_bound, h_bound), r)
        self.memory["r"][idx] = r
        return r

    def _act(self, obs: np.ndarray, starts: np.ndarray) -> np.ndarray:
        y_all = _sensor_si(obs, self.vehicle)
        action = np.zeros(obs.shape[0])
        for d, idx in self._groups(obs, starts):
            y = y_all[idx]
            xd, x = self.estimate(y, idx, d)
            dv = self.conditioned_voltage(x, idx, d)
            a = np.clip(dv / d.delta_v_max_V, -1.0, 1.0)   # the env saturates the same way
            action[idx] = a
            self.commit(y, idx, d, xd, a * d.delta_v_max_V, dv if self.anti_windup else None)
        return action.astype(np.float32)[:, None]
