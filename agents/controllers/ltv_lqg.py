"""``ltv-lqg``: the causal time-varying LQG, the best controller a real vehicle could run (docs/ltv_lqg.md).

What it knows is what a vehicle's controller can know, and nothing more: the guideway's DESIGN model (the nominal
modes, the moving load's effect through the mode shapes at its own position, the vehicle and coil), the magnet's
footprint and its gap sensors' positions, the sensor delay, the supply, and the rail's STATISTICS (the irregularity
class's spectrum as a shaping filter; the span-periodic camber, which the task defines as a known function of
position). It reads only the observation the env gives every controller (the delayed sensor channels 0-4 and the
speed) and its own past actions. It never reads the env's state, the episode's rail or the perturbed plant.

Design, per (vehicle, speed), cached:

* plant: the 30-state LTV model of vehicle, coil and 12 modes along the crossing (``ltv_model``, the oracle's,
  built on the nominal plant), discretised as the kernel steps; the camber and the moving weight as known inputs;
* rail: a 4-state spatial shaping filter for the random rail as the sensors see it, the rational railway form
  with its low corner at the band's longest wavelength times a 2nd-order low-pass standing for the magnet's and
  the sensors' averaging, its two free constants fitted so that the rail's and its slope's variances equal those
  of the class's band-limited spectrum seen through the sensors (``rail_filter``); in time at the cell's speed;
* LQ: J's quadratic form as stage cost plus ``effort`` (u/dV_max)^2, backward Riccati on the augmented model with
  the affine feedforward of the known inputs (time-varying gains, moving-load and camber feedforward);
* estimator: a time-varying Kalman filter on the delayed sensor channels, gains precomputed along the crossing;
  its prediction steps the plant linearised at the estimate's own flux and gap, and its read-out of the current
  and the magnet's acceleration is the nonlinear one (EKF-style: without these second-order terms the certainty-
  equivalent loop loses levitation at high speed, CAUSAL_LQG_NOTES); the prior puts the vehicle on the rail.

On a smooth guideway the crossing is deterministic given position and speed: the filter then only confirms the
model, and the controller equals the oracle's LQ law; there the effort starts at the oracle's 1e-6 and is raised
tenfold at design time until the nominal plan stays within the supply (a design-time check on the model only).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, fields, replace
from functools import lru_cache
from types import SimpleNamespace

import numpy as np
import scipy.linalg

from maglev_env.constants import COMFORT_LIMIT_G, G_M_S2
from maglev_env.core import EnvConfig
from maglev_env.irregularity import IrregularityParams, periodic_profile, psd
from maglev_env.observation import GAP_RATE_SCALE_S, OBS_LIMIT, OBS_SPEED, SPEED_SCALE_KMH, WHEEL_ACC_SCALE_M_S2

from . import ltv_model as L
from .base import BatchController, PlantScales

#: the effort weight per unit action squared on a rough rail, per vehicle (CAUSAL_LQG_NOTES: 1e-4 to 1e-3 best; a
#: tiny weight saturates most of the time once the estimate is noisy). Chosen on seven rough-v1 cells of the nominal
#: plant (MG-1 100/200/300/400, MG-2 100/150/250/400 km/h; docs/ltv_lqg.md): MG-1 loses at 3e-4 what MG-2 gains
ROUGH_EFFORT = {"MG-1": 1e-3, "MG-2": 1e-4}
DEFAULT_ROUGH_EFFORT = 1e-3
SMOOTH_EFFORT = 1e-6       # the oracle's, escalated tenfold at design time while the nominal plan saturates
EFFORT_STEPS = 8
#: measurement noise floor per observation unit (std): gap, gap rate, current, carriage and magnet
#: accelerations; the gap rate is the channel the rail model represents least well (CAUSAL_LQG_NOTES)
NOISE_FLOOR = np.array([3e-5, 3e-2, 3e-5, 1e-5, 1e-5])
#: with noisy sensors (a known sensor specification: the env's sensor_noise > 0) the design is more cautious: the
#: effort and the noise floors times this (on the perturbed plants, noise 1e-3, the nominal tuning saturated the
#: supply 95 % of the time at MG-1 362.5 km/h and lost the gap; docs/ltv_lqg.md)
NOISY_SENSOR_FACTOR = 3.0
PLANT_NOISE = 1e-13        # process noise variance per period on the plant's states (model error), SI units
N_RAIL = 4
CAMBER_POINTS = 16         # Gauss points of the camber's mean over the magnet


# ---- the rail's statistics as a shaping filter -------------------------------------------------------------
def _filter_matrices(params: IrregularityParams, omega_b: float):
    """Spatial (F, G, C): the railway form sqrt(A) Wc / ((s + W_low)(s + Wc)) times a 2nd-order Butterworth
    low-pass at omega_b, in controllable canonical form (C picks r; r' = C F x since the relative degree is 4)."""
    w_low = 2.0 * math.pi / params.max_wavelength_m
    wc = params.cutoff_rad_per_m
    den = np.polymul(np.polymul([1.0, w_low], [1.0, wc]), [1.0, math.sqrt(2.0) * omega_b, omega_b ** 2])
    a = den[1:] / den[0]
    F = np.zeros((N_RAIL, N_RAIL))
    F[:-1, 1:] = np.eye(N_RAIL - 1)
    F[-1] = -a[::-1]
    G = np.zeros(N_RAIL)
    G[-1] = 1.0
    C = np.zeros(N_RAIL)
    C[0] = 1.0
    return F, G, C


def _stationary(F, G):
    return scipy.linalg.solve_continuous_lyapunov(F, -np.outer(G, G))


@lru_cache(maxsize=8)
def rail_filter(params: IrregularityParams, sensor_offsets: tuple) -> tuple:
    """(F, G, C, q): the shaping filter of the random rail as the sensors at ``sensor_offsets`` (m) see it, with
    white-noise intensity q (m^2 per m of track), fitted to the variances of r and dr/dx of the class's
    band-limited spectrum times the sensors' mean's squared transfer function."""
    omega = np.linspace(2 * math.pi / params.max_wavelength_m, 2 * math.pi / params.min_wavelength_m, 20001)
    s = psd(omega, params)
    if sensor_offsets:
        s = s * np.abs(np.exp(1j * np.outer(omega, sensor_offsets)).mean(axis=1)) ** 2
    var_r = np.trapezoid(s, omega)
    var_s = np.trapezoid(s * omega ** 2, omega)
    target = var_s / var_r

    def ratio(omega_b):
        F, G, C = _filter_matrices(params, omega_b)
        P = _stationary(F, G)
        return (C @ F @ P @ F.T @ C) / (C @ P @ C)

    lo, hi = 0.05, 50.0   # bisection on the low-pass corner (the slope's share grows with it)
    for _ in range(80):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if ratio(mid) < target else (lo, mid)
    F, G, C = _filter_matrices(params, math.sqrt(lo * hi))
    q = var_r / float(C @ _stationary(F, G) @ C)
    return F, G, C, q


# ---- the design of one (vehicle, speed) -------------------------------------------------------------------
@dataclass
class Design:
    model: L.LTVModel
    n: int                     # periods
    nx: int                    # plant states
    nz: int                    # plant + rail states
    K: np.ndarray              # (n, nz) LQ gains
    kff: np.ndarray            # (n,) feedforward
    Lk: np.ndarray             # (n + 1, nz, 5) Kalman gains per measured state index
    Cm: np.ndarray             # (n + 1, 5, nz) linearised read-out
    dm: np.ndarray             # (n + 1, 5) read-out offsets (camber)
    camber_coil: np.ndarray    # (n + 1,) known rail under the magnet at the step positions
    phi_rail: np.ndarray       # (N_RAIL, N_RAIL) rail transition per period
    C_rail: np.ndarray
    x_init: np.ndarray         # (nz,) prior mean
    dv: float
    effort: float
    seconds: float


def _design_env_kwargs(config: EnvConfig, vehicle) -> dict:
    """The nominal plant of ``config``: its task's settings without the episode's rail, spreads or noise."""
    skip = {"vehicles", "irregularity_source", "magnet"}
    kw = {f.name: getattr(config, f.name) for f in fields(EnvConfig) if f.name not in skip}
    kw.update(vehicle=vehicle, irregularity=None, sensor_noise=0.0, stiffness_spread=0.0, damping_spread=0.0,
              payload_range=(1.0, 1.0), speed_schedule=None, schedule_seeds=None, max_episode_steps=None,
              speed_kmh=(100.0, 450.0))
    return kw


def _camber(params: IrregularityParams | None, magnet, x: np.ndarray, length_m: float):
    """(under the magnet, at the sensors, its slope at the sensors) of the span-periodic camber at centre x."""
    z = np.zeros_like(x)
    if params is None or not any(params.periodic_amplitudes_m):
        return z, z, z

    def at(points):
        p = np.clip(points, 0.0, length_m)   # the kernel's table holds the rail at its end values
        r, s = periodic_profile(params, p)
        return np.asarray(r), np.where((points < 0.0) | (points > length_m), 0.0, np.asarray(s))

    if magnet.distributed:
        g, w = np.polynomial.legendre.leggauss(CAMBER_POINTS)
        coil = sum(wi / 2 * at(x + gi * magnet.half_length_m)[0] for gi, wi in zip(g, w))
        offs = magnet.sensor_offsets_m()
        offs = [0.0] if offs is None else offs
    else:
        coil = at(x)[0]
        offs = [0.0]
    sens = sum(at(x + o)[0] for o in offs) / len(offs)
    slope = sum(at(x + o)[1] for o in offs) / len(offs)
    return coil, sens, slope


#: what an ablation removes from the design (docs/ltv_lqg.md): "load" the moving load's path to the beam (the
#: design model's load footprint weighted 0: no moving-load feedforward, no magnet-on-beam coupling), "tv_gains"
#: the time-varying gains (the mid-crossing gains throughout), "rail" the rail's shaping filter (the rail then
#: only the filter's measurement noise; the camber stays a known input)
ABLATIONS = ("load", "tv_gains", "rail")


def build_design(config: EnvConfig, scales: PlantScales, speed_kmh: float, ablate: frozenset = frozenset()) -> Design:
    from maglev_env.privileged import full_state, plant_description
    from maglev_env.vector_env import MaglevTwoSpanVectorEnv

    t0 = time.perf_counter()
    env = MaglevTwoSpanVectorEnv(num_envs=1, **_design_env_kwargs(config, scales.vehicle))
    env.reset(seed=0, options={"speed_kmh": [speed_kmh]})
    desc = plant_description(env, 0)
    x_plant0 = L.state_vector(full_state(env), 0)
    env.close()
    key = L.plant_key(desc)
    if "load" in ablate:
        key = replace(key, load_footprint=L.Footprint(key.load_footprint.offsets_m,
                                                      tuple(0.0 for _ in key.load_footprint.weights)))
    model = L.build_model(key)
    N, nx = model.n_periods, model.nx
    nd = model.n_dof
    k = key
    v = k.speed_m_s
    T = k.dt_s * k.substeps
    dv = float(desc["delta_v_max_V"])
    params = scales.irregularity
    magnet = config.magnet
    camber_coil, camber_sens, camber_slope = _camber(params, magnet, model.x_m, key.guideway.length_m)
    c, g = model.affine(L.Profile(camber_coil, camber_sens, camber_slope))
    rough = params is not None
    nr = N_RAIL if rough and "rail" not in ablate else 0
    nz = nx + nr
    # augmented model
    Az = np.zeros((N, nz, nz))
    Az[:, :nx, :nx] = model.A
    Bz = np.zeros((N, nz))
    Bz[:, :nx] = model.B
    cz = np.zeros((N, nz))
    cz[:, :nx] = c
    Hz = np.zeros((N + 1, 2, nz))
    Hz[:, :, :nx] = model.H
    if nr:
        offs = magnet.sensor_offsets_m() if magnet.distributed else None
        F, G, C_r, q = rail_filter(params, tuple(float(o) for o in offs) if offs is not None else ())
        Ft = v * F
        phi = scipy.linalg.expm(Ft * T)
        # van Loan: the discrete process noise of intensity v q over one period
        M = np.zeros((2 * nr, 2 * nr))
        M[:nr, :nr] = -Ft
        M[:nr, nr:] = v * q * np.outer(G, G)
        M[nr:, nr:] = Ft.T
        E = scipy.linalg.expm(M * T)
        Qr = E[nr:, nr:].T @ E[:nr, nr:]
        Qr = 0.5 * (Qr + Qr.T)
        W = np.add.reduceat(model.w_end, model.period_steps[:-1], axis=0)      # (N, nx) per unit rail, both ends
        Az[:, :nx, nx:] = 2.0 * W[:, :, None] * C_r[None, None, :]
        Az[:, nx:, nx:] = phi
        Hz[1:, 0, nx:] = -C_r / (L.GAP_SCALE * k.h0)
        P_rail = _stationary(F, G) * q
    else:
        phi, C_r, Qr, F = np.zeros((0, 0)), np.zeros(0), np.zeros((0, 0)), np.zeros((0, 0))
    lq = SimpleNamespace(A=Az, B=Bz, H=Hz, n_periods=N, nx=nz)
    x_init = np.concatenate([x_plant0, np.zeros(nr)])
    cautious = NOISY_SENSOR_FACTOR if float(config.sensor_noise) > 0.0 else 1.0
    effort = cautious * ROUGH_EFFORT.get(scales.vehicle.name, DEFAULT_ROUGH_EFFORT) if rough else SMOOTH_EFFORT
    for _ in range(EFFORT_STEPS + 1):
        gains = L.riccati(lq, effort / dv ** 2)
        kff = L.feedforward(lq, gains, cz, g)
        if rough:
            break
        us, _, _ = L.rollout(lq, gains, kff, cz, g, x_init)
        if np.max(np.abs(us)) <= dv:
            break
        effort *= 10.0
    # read-out rows at every state index j = 0..N (obs units), linearised at the nominal point
    h0, flux0 = k.h0, k.flux0
    i0 = scales.vehicle.nominal_current_A
    comfort = COMFORT_LIMIT_G * G_M_S2
    dphi = L.footprint_shapes(model.modes, k.gap_footprint, model.x_m, 1)
    Cm = np.zeros((N + 1, 5, nz))
    dm = np.zeros((N + 1, 5))
    E_ = nd + L.Z                              # the flux error e = gamma0 - gamma (a rate of the z DOF)
    Cm[:, 0, L.Y1] = 1.0 / h0
    Cm[:, 0, L.Q0:nd] = -model.phi_g / h0
    dm[:, 0] = -camber_sens / h0
    rs = GAP_RATE_SCALE_S / h0
    Cm[:, 1, nd + L.Y1] = rs
    Cm[:, 1, nd + L.Q0:nx] = -rs * model.phi_g
    Cm[:, 1, L.Q0:nd] = -rs * v * dphi
    dm[:, 1] = -rs * v * camber_slope
    # current gamma h_c: linear part (gamma0 dh_c - h0 e)/i0 about gamma0 h0; the offset gamma0 h0/i0 - 1
    Cm[:, 2, L.Y1] = flux0 / i0
    Cm[:, 2, L.Q0:nd] = -flux0 * model.phi_g / i0
    Cm[:, 2, E_] = -h0 / i0
    dm[:, 2] = flux0 * h0 / i0 - 1.0 - flux0 * camber_coil / i0
    Cm[:, 3, L.Y1] = k.kv / k.m2 / comfort
    Cm[:, 3, L.Y2] = -k.kv / k.m2 / comfort
    Cm[:, 3, nd + L.Y1] = k.cv / k.m2 / comfort
    Cm[:, 3, nd + L.Y2] = -k.cv / k.m2 / comfort
    Cm[:, 4, L.Y1] = -k.kv / k.m1 / WHEEL_ACC_SCALE_M_S2
    Cm[:, 4, L.Y2] = k.kv / k.m1 / WHEEL_ACC_SCALE_M_S2
    Cm[:, 4, nd + L.Y1] = -k.cv / k.m1 / WHEEL_ACC_SCALE_M_S2
    Cm[:, 4, nd + L.Y2] = k.cv / k.m1 / WHEEL_ACC_SCALE_M_S2
    # m1 y1'' = -kv (y1 - y2) - cv (y1' - y2') - (K0 gamma^2 - p0), K0 gamma^2 = K0 (gamma0 - e)^2
    Cm[:, 4, E_] = 2.0 * k.k0 * flux0 / k.m1 / WHEEL_ACC_SCALE_M_S2
    dm[:, 4] = -(k.k0 * flux0 ** 2 - k.p0) / k.m1 / WHEEL_ACC_SCALE_M_S2
    if nr:
        Cm[:, 0, nx:] = -C_r / h0
        Cm[:, 1, nx:] = -rs * v * (C_r @ F)
        Cm[:, 2, nx:] = -flux0 * C_r / i0
    # the Kalman filter's gains along the crossing (measured index j: x_j from obs y_j)
    noise = np.maximum(cautious * NOISE_FLOOR, float(config.sensor_noise))
    Rm = np.diag(noise ** 2)
    Qz = np.zeros((nz, nz))
    Qz[:nx, :nx] = PLANT_NOISE * np.eye(nx)
    if nr:
        Qz[nx:, nx:] = Qr
    P = np.diag(np.full(nz, 1e-14))
    if nr:   # the vehicle starts on the rail: y1 = y2 = r(0), their rates v dr/dx(0)
        Tm = np.zeros((nz, nr))
        Tm[L.Y1] = Tm[L.Y2] = C_r
        Tm[nd + L.Y1] = Tm[nd + L.Y2] = v * (C_r @ F)
        Tm[nx:] = np.eye(nr)
        P = P + Tm @ P_rail @ Tm.T
    Lk = np.zeros((N + 1, nz, 5))
    for j in range(N + 1):
        Cj = Cm[j]
        S = Cj @ P @ Cj.T + Rm
        Lj = np.linalg.solve(S, Cj @ P).T
        Lk[j] = Lj
        if j == N:
            break
        IK = np.eye(nz) - Lj @ Cj
        P = IK @ P @ IK.T + Lj @ Rm @ Lj.T
        P = Az[j] @ P @ Az[j].T + Qz
        P = 0.5 * (P + P.T)
    K_gains = np.array(gains.K)
    if "tv_gains" in ablate:
        K_gains[:] = K_gains[N // 2]
    return Design(model, N, nx, nz, K_gains, kff, Lk, Cm, dm, camber_coil, phi, C_r, x_init, dv, effort,
                  time.perf_counter() - t0)


_DESIGNS: dict = {}
MAX_CACHED_DESIGNS = 64    # ~20 MB each at 100 km/h (the gains and read-out rows of 2600 periods)


class LTVLQGController(BatchController):
    """See the module docstring. ``designs``: the cached designs per speed (km/h); ``seconds``: their build time."""

    def __init__(self, scales: PlantScales, config: EnvConfig, ablate=()):
        super().__init__()
        unknown = set(ablate) - set(ABLATIONS)
        if unknown:
            raise ValueError(f"ablate must name some of {', '.join(ABLATIONS)}, got {sorted(unknown)}")
        self.ablate = frozenset(ablate)
        if config.control_substeps < 1:
            raise ValueError("ltv-lqg needs control_substeps >= 1")
        self.scales = scales
        self.config = config
        self.delay = int(scales.sensor_delay_steps)
        self.designs: dict[float, Design] = {}
        self.subenv: list = []

    def reset(self) -> None:
        super().reset()
        self.subenv = []

    def design(self, speed_kmh: float) -> Design:
        speed = round(float(speed_kmh), 4)
        if speed not in self.designs:
            # the design depends on the nominal plant and the rail's statistics only (and the sensor noise level,
            # the filter's): shared by every controller instance with the same of these, as the oracle's models
            key = (repr(_design_env_kwargs(self.config, self.scales.vehicle)), repr(self.scales), speed,
                   float(self.config.sensor_noise), self.ablate)
            if key not in _DESIGNS:
                if len(_DESIGNS) >= MAX_CACHED_DESIGNS:
                    _DESIGNS.pop(next(iter(_DESIGNS)))
                _DESIGNS[key] = build_design(self.config, self.scales, speed, self.ablate)
            self.designs[speed] = _DESIGNS[key]
        return self.designs[speed]

    # ---- the estimator's steps ------------------------------------------------------------------------
    def _step(self, d: Design, z: np.ndarray, u: float, j: int) -> np.ndarray:
        """z_{j+1} from z_j under u (V against the action's zero): the plant linearised at z's own flux and gap,
        the coil's rail = camber + the rail states' estimate, the rail states by their filter."""
        m, k, nx, nd = d.model, d.model.key, d.nx, d.model.n_dof
        x = z[:nx]
        xi = z[nx:]
        r0 = d.camber_coil[j] + (d.C_rail @ xi if xi.size else 0.0)
        xi1 = d.phi_rail @ xi if xi.size else xi
        r1 = d.camber_coil[j + 1] + (d.C_rail @ xi1 if xi.size else 0.0)
        flux = k.flux0 - x[nd + L.Z]
        gap = k.h0 + x[L.Y1] - m.phi_g[j] @ x[L.Q0:nd] - r0
        A, B, c, w = L._step_maps(k, m.phi_g[j:j + 2], m.phi_l[j:j + 2], np.full(2, flux), np.full(2, gap))
        out = np.empty_like(z)
        out[:nx] = A[0] @ x + B[0] * u + c[0] + w[0] * (r0 + r1)
        out[nx:] = xi1
        return out

    def _readout(self, d: Design, z: np.ndarray, j: int) -> np.ndarray:
        """The predicted observation channels 0-4 at state index j: linear rows plus the second-order terms of
        the current (gamma h_c) and the magnet's force (K0 gamma^2)."""
        k, nd = d.model.key, d.model.n_dof
        y = d.Cm[j] @ z + d.dm[j]
        e = z[nd + L.Z]
        dh_c = z[L.Y1] - d.model.phi_g[j] @ z[L.Q0:nd] - d.camber_coil[j] - (
            d.C_rail @ z[d.nx:] if d.nz > d.nx else 0.0)
        y[2] += -e * dh_c / self.scales.vehicle.nominal_current_A
        y[4] -= k.k0 * e * e / k.m1 / WHEEL_ACC_SCALE_M_S2
        return y

    def _act(self, obs: np.ndarray, starts: np.ndarray) -> np.ndarray:
        n = obs.shape[0]
        if len(self.subenv) != n:
            self.subenv = [None] * n
        out = np.zeros(n)
        for i in range(n):
            s = self.subenv[i]
            if starts[i] or s is None:
                d = self.design(float(obs[i, OBS_SPEED]) * SPEED_SCALE_KMH)
                s = self.subenv[i] = {"d": d, "k": 0, "ju": -1, "zu": None, "u": []}
            d, k = s["d"], s["k"]
            if k >= d.n:
                out[i] = 0.0
                s["k"] += 1
                continue
            jm = max(k - self.delay, 0)
            if jm > s["ju"]:                                     # a new measurement: of state index jm
                prior = d.x_init if s["ju"] < 0 else self._step(d, s["zu"], s["u"][s["ju"]], s["ju"])
                y = np.clip(np.asarray(obs[i, :5], dtype=np.float64), -OBS_LIMIT, OBS_LIMIT)
                s["zu"] = prior + d.Lk[jm] @ (y - self._readout(d, prior, jm))
                s["ju"] = jm
            z = s["zu"]
            for j in range(s["ju"], k):                          # the delay: predict to now with the inputs sent
                z = self._step(d, z, s["u"][j], j)
            u = -(d.K[k] @ z) - d.kff[k]
            a = min(1.0, max(-1.0, u / d.dv))
            s["u"].append(a * d.dv)
            s["k"] += 1
            out[i] = a
        return out.astype(np.float32)[:, None]
