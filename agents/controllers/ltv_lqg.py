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
* rail: a 7-state spatial shaping filter of the random rail at a point (a 3rd-order high-pass at the band's long
  edge, the class's rational form, a 2nd-order low-pass at 1.5x its highest wavenumber; the high-pass corner and
  the noise intensity fitted to the variances of r and dr/dx of the class's band-limited spectrum,
  ``rail_filter``), in time at the cell's speed, driving a delay line of taps every v T along the magnet
  (``rail_model``): the coil's rail (the magnet's mean), the sensors' mean and their slope are then fixed rows
  over the rail states, as the kernel reads them (CAUSAL_LQG_NOTES);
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

#: the effort weight per unit action squared on a rough rail, per vehicle (CAUSAL_LQG_NOTES: a tiny weight saturates
#: most of the time once the estimate is noisy), selected on the training rails at speeds between the benchmark's
#: cells (``benchmarks/ltv_lqg_effort.py``, docs/benchmark/rough/ltv_lqg_effort.md): the most cautious within 1 % of
#: the best, every crossing kept
ROUGH_EFFORT = {"MG-1": 1e-2, "MG-2": 3e-3}
DEFAULT_ROUGH_EFFORT = 1e-2
SMOOTH_EFFORT = 1e-6       # the oracle's, escalated tenfold at design time while the nominal plan saturates
EFFORT_STEPS = 8
#: on a rough rail the effort is raised (x sqrt(10) a step) while the loop is expected to ride the supply on more
#: than this share of the periods (``_expected_saturation``): on rough v1 only MG-2 at the top speeds (450 km/h:
#: 3e-3 -> 9.5e-3), on rough-v0 (+-100 V) most cells
SATURATION_LIMIT = 0.05
#: measurement noise floor per observation unit (std): gap, gap rate, current, carriage and magnet
#: accelerations; the gap rate is the channel the rail model represents least well (CAUSAL_LQG_NOTES)
NOISE_FLOOR = np.array([3e-5, 3e-2, 3e-5, 1e-5, 1e-5])
#: with noisy sensors (a known sensor specification: the env's sensor_noise > 0) the effort and the noise floors
#: times this; the noise itself enters the filter as its std (the larger of it and the floor). 1: selected on the
#: perturbed plants of the training rails (``benchmarks/ltv_lqg_effort.py --noisy``, ltv_lqg_noisy.md); the
#: earlier 3 was needed by the 4-state rail design, which the delay line replaced (docs/ltv_lqg.md)
NOISY_SENSOR_FACTOR = 1.0
#: the supply-constrained step (``LTVLQGController._constrained``): the horizon in control periods (0: off),
#: selected on the training rails at off-grid speeds where the supply binds (``benchmarks/ltv_lqg_horizon.py``,
#: docs/benchmark/rough/ltv_lqg_horizon.md: 10, 20 and 40 equal, below the clipped law), and the share of the
#: supply the law's input must reach for the horizon to be predicted at all (the prediction costs ~0.3 ms)
HORIZON = 10
TRIGGER = 0.5
QP_SETTINGS = dict(verbose=False, eps_abs=1e-7, eps_rel=1e-7, polishing=True, max_iter=2000, warm_starting=True)
PLANT_NOISE = 1e-13        # process noise variance per period on the plant's states (model error), SI units
CAMBER_POINTS = 16         # Gauss points of the camber's mean over the magnet


# ---- the rail's statistics as a shaping filter and a delay line along the magnet ----------------------------
N_FILTER = 7
COIL_POINTS = 64           # Gauss points of the coil's mean over the magnet on the delay line
LOW_PASS_FACTOR = 1.5      # the filter's low-pass corner over the band's highest wavenumber (CAUSAL_LQG_NOTES)


def _filter_matrices(params: IrregularityParams, omega_hp: float):
    """Spatial (F, G, C) of the rail at one point: a 3rd-order Butterworth high-pass at omega_hp standing for the
    band's long-wavelength edge, the class's rational form (poles at its corner and cutoff) and a 2nd-order
    Butterworth low-pass at 1.5 times the band's highest wavenumber, in controllable canonical form (C picks
    r = x_4, the high-pass's s^3; r' = C F x, the relative degree being 4)."""
    w_lp = LOW_PASS_FACTOR * 2.0 * math.pi / params.min_wavelength_m
    corner = params.corner_rad_per_m if params.family == "german" else 2.0 * math.pi / params.max_wavelength_m
    high = np.polymul([1.0, omega_hp], [1.0, omega_hp, omega_hp ** 2])
    den = np.polymul(np.polymul(high, [1.0, corner]),
                     np.polymul([1.0, params.cutoff_rad_per_m], [1.0, math.sqrt(2.0) * w_lp, w_lp ** 2]))
    a = den[1:] / den[0]
    F = np.zeros((N_FILTER, N_FILTER))
    F[:-1, 1:] = np.eye(N_FILTER - 1)
    F[-1] = -a[::-1]
    G = np.zeros(N_FILTER)
    G[-1] = 1.0
    C = np.zeros(N_FILTER)
    C[3] = 1.0
    return F, G, C


def _stationary(F, G):
    return scipy.linalg.solve_continuous_lyapunov(F, -np.outer(G, G))


@lru_cache(maxsize=8)
def rail_filter(params: IrregularityParams) -> tuple:
    """(F, G, C, q): the shaping filter of the random rail at a point, with white-noise intensity q (m^2 per m of
    track), fitted to the variances of r and dr/dx of the class's band-limited spectrum (the high-pass corner by
    bisection on their ratio, then q)."""
    omega = np.linspace(2 * math.pi / params.max_wavelength_m, 2 * math.pi / params.min_wavelength_m, 20001)
    s = psd(omega, params)
    var_r = np.trapezoid(s, omega)
    target = np.trapezoid(s * omega ** 2, omega) / var_r

    def ratio(omega_hp):
        F, G, C = _filter_matrices(params, omega_hp)
        P = _stationary(F, G)
        return (C @ F @ P @ F.T @ C) / (C @ P @ C)

    lo, hi = 1e-4, 10.0    # bisection on the high-pass corner (the slope's share grows with it)
    for _ in range(80):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if ratio(mid) < target else (lo, mid)
    F, G, C = _filter_matrices(params, math.sqrt(lo * hi))
    q = var_r / float(C @ _stationary(F, G) @ C)
    return F, G, C, q


@dataclass
class RailModel:
    """The random rail in the design's state: the filter's states (the rail at the delay line's front point, a
    = l/2 + v T ahead of the magnet's centre) and the taps r(x + a - i v T), i = 1..M, of the rail already passed
    there, shifted once per period. Every rail the model reads is then a fixed row over these states."""

    S: np.ndarray          # (nr, nr) transition per period
    Q: np.ndarray          # (nr, nr) process noise per period
    coil: np.ndarray       # (nr,) the coil's rail: the mean over the magnet
    sensors: np.ndarray    # (nr,) the sensors' mean
    slope: np.ndarray      # (nr,) the sensors' mean slope dr/dx
    start: np.ndarray      # (nr, nf) the rail states at the start from the filter's: every tap = r(0)
    P_filter: np.ndarray   # (nf, nf) the filter's stationary covariance
    C: np.ndarray          # (nf,) the filter's read-out of the rail at its front point
    phi: np.ndarray        # (nf, nf) the filter's transition per period


def rail_model(params: IrregularityParams, magnet, speed_m_s: float, period_s: float,
               point: bool = False) -> RailModel:
    """The ``RailModel`` at one speed and control period; ``point``: the "delay_line" ablation, every rail read at
    the magnet's centre (no averaging over the magnet or the sensors)."""
    F, G, C, q = rail_filter(params)
    v, h = speed_m_s, speed_m_s * period_s
    hl = magnet.half_length_m if magnet.distributed and not point else 0.0
    a = hl + h
    n_taps = int(math.ceil((2.0 * a) / h)) + 2
    nf = N_FILTER
    nr = nf + n_taps

    def row(p: float) -> np.ndarray:        # the rail at offset p (m) from the centre, linear between taps
        s = (a - p) / h
        i = int(math.floor(s))
        w = s - i
        taps = np.zeros(n_taps + 1)
        taps[i] += 1.0 - w
        taps[i + 1] += w
        out = np.zeros(nr)
        out[:nf] = taps[0] * C
        out[nf:] = taps[1:]
        return out

    if magnet.distributed and not point:
        g, w = np.polynomial.legendre.leggauss(COIL_POINTS)
        coil = sum(wi / 2.0 * row(gi * hl) for gi, wi in zip(g, w))
        offs = magnet.sensor_offsets_m()
    else:
        coil, offs = row(0.0), None
    if offs is None:
        sensors = coil
        slope = (row(hl + 0.5 * h) - row(-hl - 0.5 * h)) / max(2.0 * hl, h) if hl else (
            row(0.5 * h) - row(-0.5 * h)) / h
    else:
        sensors = sum(row(float(o)) for o in offs) / len(offs)
        slope = sum((row(float(o) + 0.5 * h) - row(float(o) - 0.5 * h)) / h for o in offs) / len(offs)
    Ft = v * F
    phi = scipy.linalg.expm(Ft * period_s)
    M = np.zeros((2 * nf, 2 * nf))          # van Loan: the discrete noise of intensity v q over one period
    M[:nf, :nf] = -Ft
    M[:nf, nf:] = v * q * np.outer(G, G)
    M[nf:, nf:] = Ft.T
    E = scipy.linalg.expm(M * period_s)
    Qf = E[nf:, nf:].T @ E[:nf, nf:]
    S = np.zeros((nr, nr))
    S[:nf, :nf] = phi
    S[nf, :nf] = C
    S[nf + 1:, nf:-1] = np.eye(n_taps - 1)
    Q = np.zeros((nr, nr))
    Q[:nf, :nf] = 0.5 * (Qf + Qf.T)
    T = np.zeros((nr, nf))                  # the start: the magnet over the held rail, every tap = r(0)
    T[:nf] = np.eye(nf)
    T[nf:] = C
    return RailModel(S, Q, coil, sensors, slope, T, _stationary(F, G) * q, C, phi)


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
    rail: RailModel | None     # the random rail's states (None: a smooth rail, or the "rail" ablation)
    x_init: np.ndarray         # (nz,) prior mean
    dv: float
    effort: float
    expected_saturation: float     # the share of periods the design expects to ride the supply (rough rails)
    seconds: float
    hw: np.ndarray             # (n,) the LQ's curvature R + B' P_{k+1} B per period (V^-2): a deviation c_k from the
                               # law, the law followed after it, costs hw[k] c_k^2 (the constrained step's weights)
    blocks: _Blocks            # the augmented model the LQ was designed on (the constrained step predicts with it)
    c_aff: np.ndarray          # (n, nx) the known inputs' affine term per period (camber, moving weight)


def _design_env_kwargs(config: EnvConfig, vehicle) -> dict:
    """The nominal plant of ``config``: its task's settings without the episode's rail, spreads or noise."""
    skip = {"vehicles", "irregularity_source", "magnet", "rail_bank"}   # no rail in the design: either bank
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
#: only the filter's measurement noise; the camber stays a known input), "delay_line" the delay line along the
#: magnet (the coil's and the sensors' rail both the rail at the magnet's centre)
ABLATIONS = ("load", "tv_gains", "rail", "delay_line")


class _Blocks:
    """The augmented model (plant, rail) of period k built on demand: its (nz, nz) matrices per period would
    take ~0.5 GB at 100 km/h, where the delay line holds ~120 taps."""

    def __init__(self, model: L.LTVModel, W: np.ndarray, rail: RailModel | None, h0: float):
        self.m, self.W, self.rail = model, W, rail
        self.nx = model.nx
        self.nz = model.nx + (0 if rail is None else rail.S.shape[0])
        if rail is not None:   # the coil's rail at both ends of the period: coil (rho_k + S rho_k)
            self.coil_pair = rail.coil + rail.coil @ rail.S
            self.H_rail = -rail.sensors / (L.GAP_SCALE * h0)

    def A(self, k: int) -> np.ndarray:
        """The dense transition of period k (for checks; the passes use ``left`` and ``left_t``)."""
        return self.left(k, np.eye(self.nz))

    def left(self, k: int, X: np.ndarray) -> np.ndarray:
        """A_k X, with the rail's transition applied as the filter's step and the delay line's shift."""
        nx = self.nx
        if self.rail is None:
            return self.m.A[k] @ X
        out = np.empty_like(X)
        xr = X[nx:]
        out[:nx] = self.m.A[k] @ X[:nx] + np.multiply.outer(self.W[k], self.coil_pair @ xr)
        nf = self.rail.C.size
        out[nx:nx + nf] = self.rail.phi @ xr[:nf]
        out[nx + nf] = self.rail.C @ xr[:nf]
        out[nx + nf + 1:] = xr[nf:-1]
        return out

    def left_t(self, k: int, X: np.ndarray) -> np.ndarray:
        """A_k^T X (the transpose's structure as in ``left``)."""
        nx = self.nx
        if self.rail is None:
            return self.m.A[k].T @ X
        out = np.empty_like(X)
        xx, xr = X[:nx], X[nx:]
        out[:nx] = self.m.A[k].T @ xx
        nf = self.rail.C.size
        out[nx:] = np.multiply.outer(self.coil_pair, self.W[k] @ xx)
        out[nx:nx + nf] += self.rail.phi.T @ xr[:nf] + np.multiply.outer(self.rail.C, xr[nf])
        out[nx + nf:-1] += xr[nf + 1:]
        return out

    def pad(self, x: np.ndarray) -> np.ndarray:
        return x if self.rail is None else np.concatenate([x, np.zeros(self.nz - self.nx)])

    def H(self, k: int) -> np.ndarray:
        if self.rail is None:
            return self.m.H[k]
        out = np.zeros((2, self.nz))
        out[:, :self.nx] = self.m.H[k]
        out[0, self.nx:] = self.H_rail
        return out


def _lq(b: _Blocks, R: float, c: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(K, kff) of sum_{k=1..N} |H_k z_k + g_k|^2 + R u_k^2 on the augmented model with the known inputs c, g:
    the backward Riccati recursion and the affine feedforward in one pass (``ltv_model.riccati`` and
    ``feedforward`` store every period's P, which the delay line's size forbids)."""
    N = b.m.n_periods
    K = np.empty((N, b.nz))
    kff = np.empty(N)
    hw = np.empty(N)
    HN = b.H(N)
    P = HN.T @ HN
    p = HN.T @ g[N]
    for k in range(N - 1, -1, -1):
        B, ck = b.pad(b.m.B[k]), b.pad(c[k])
        PB = P @ B
        hw[k] = R + B @ PB
        si = 1.0 / hw[k]
        Kk = si * b.left_t(k, PB)
        m = P @ ck + p
        Bm = B @ m
        kff[k] = si * Bm
        p = b.left_t(k, m) - Kk * Bm
        Pk = b.left_t(k, b.left_t(k, P).T - np.outer(PB, Kk))
        if k > 0:
            Hk = b.H(k)
            Pk += Hk.T @ Hk
            p = p + Hk.T @ g[k]
        P = 0.5 * (Pk + Pk.T)
        K[k] = Kk
    return K, kff, hw


def _expected_saturation(b: _Blocks, K: np.ndarray, kff: np.ndarray, c: np.ndarray, x0: np.ndarray,
                         P0: np.ndarray, Q: np.ndarray, dv: float) -> float:
    """The mean over the crossing of P(|u_k| > dv) for the LQ law u = -K z - kff with the state known, z Gaussian
    from (x0, P0) under the process noise Q: u_k ~ N(mean, K Sigma K^T) (the estimate's error, ignored here, only
    adds to it)."""
    from scipy.special import ndtr

    N = b.m.n_periods
    mean, S = x0.copy(), P0.copy()
    total = 0.0
    for k in range(N):
        Kk = K[k]
        u = -(Kk @ mean) - kff[k]
        sd = math.sqrt(max(float(Kk @ S @ Kk), 1e-30))
        total += float(ndtr((-dv - u) / sd) + ndtr((u - dv) / sd))
        B = b.pad(b.m.B[k])
        mean = b.left(k, mean) + B * u + b.pad(c[k])
        AS = b.left(k, S) - np.outer(B, Kk @ S)          # (A - B K) S
        S = b.left(k, AS.T) - np.outer(B, Kk @ AS.T) + Q
        S = 0.5 * (S + S.T)
    return total / N


def horizon_inputs(d: Design, z: np.ndarray, k: int, u0: float, H: int) -> tuple[np.ndarray, np.ndarray]:
    """(u, S) over the H periods from index k on the design model from the state z: u[j] the LQ law's input (V) at
    k + j with the law followed throughout (u[0] = u0, the law's input now), S[j, i] (H x H, lower triangular, unit
    diagonal) how a deviation c_i from the law at k + i moves the input at k + j through the closed loop."""
    b, m = d.blocks, d.model
    u = np.empty(H)
    S = np.eye(H)
    V = np.zeros((d.nz, 0))                 # columns: the state's response at k + j to a unit deviation at k + i
    zj = z
    for j in range(H):
        kk = k + j
        Kk = d.K[kk]
        u[j] = u0 if j == 0 else -(Kk @ zj) - d.kff[kk]
        B = b.pad(m.B[kk])
        KV = Kk @ V
        S[j, :j] = -KV
        if j == H - 1:
            break
        zj = b.left(kk, zj) + B * u[j] + b.pad(d.c_aff[kk])
        V = np.column_stack([b.left(kk, V) - np.outer(B, KV), B])
    return u, S


def supply_deviations(s: dict, hw: np.ndarray, S: np.ndarray, u: np.ndarray, dv: float) -> np.ndarray | None:
    """The deviations c (V) from the law over the horizon that minimise sum_j hw_j c_j^2 subject to
    |u + S c| <= dv elementwise: for an LQ law, deviating by c_j at one period and following the law after costs
    exactly hw_j c_j^2 more (completion of squares, hw_j = R + B_j' P_{j+1} B_j), so this is the constrained
    problem's exact cost over the horizon (always feasible: S has a unit diagonal). One OSQP problem per sub-env
    and horizon length in ``s``, updated in place (the pattern of S is the same each period); None if OSQP
    returns no solution."""
    import osqp
    import scipy.sparse as sp

    H = len(u)
    rows, cols = _lower_pattern(H)
    scale = float(np.mean(hw))             # the weights' scale: only their ratios matter
    lo, hi = (-dv - u) / dv, (dv - u) / dv  # in units of the supply
    key = ("qp", H)
    prob = s.get(key)
    if prob is None:
        prob = osqp.OSQP()
        prob.setup(P=sp.diags(hw / scale, format="csc"), q=np.zeros(H),
                   A=sp.csc_matrix((S[rows, cols], (rows, cols)), shape=(H, H)), l=lo, u=hi, **QP_SETTINGS)
        s[key] = prob
    else:
        prob.update(Px=hw / scale, Ax=S[rows, cols], l=lo, u=hi)
    res = prob.solve(raise_error=False)
    if res.x is None or not np.all(np.isfinite(res.x)):
        return None
    return res.x * dv


@lru_cache(maxsize=8)
def _lower_pattern(H: int) -> tuple[np.ndarray, np.ndarray]:
    """The (row, column) indices of an H x H lower triangle in CSC order (by column, then row), zeros included,
    so that every period's S has the same sparsity pattern for OSQP's in-place update."""
    rows, cols = np.tril_indices(H)
    order = np.lexsort((rows, cols))
    return rows[order], cols[order]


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
    rail = rail_model(params, magnet, v, T, "delay_line" in ablate) if rough and "rail" not in ablate else None
    nr = 0 if rail is None else rail.S.shape[0]
    nz = nx + nr
    W = np.add.reduceat(model.w_end, model.period_steps[:-1], axis=0)     # (N, nx) per unit rail, both ends
    x_init = np.concatenate([x_plant0, np.zeros(nr)])
    cautious = NOISY_SENSOR_FACTOR if float(config.sensor_noise) > 0.0 else 1.0
    effort = cautious * ROUGH_EFFORT.get(scales.vehicle.name, DEFAULT_ROUGH_EFFORT) if rough else SMOOTH_EFFORT
    blocks = _Blocks(model, W, rail, k.h0)
    Qz = np.zeros((nz, nz))
    Qz[:nx, :nx] = PLANT_NOISE * np.eye(nx)
    P_init = np.diag(np.full(nz, 1e-14))
    if rail is not None:
        Qz[nx:, nx:] = rail.Q
        # the vehicle starts on the held rail: y1 = y2 = r(0), at rest relative to it
        Tm = np.zeros((nz, rail.C.size))
        Tm[L.Y1] = Tm[L.Y2] = rail.C
        Tm[nx:] = rail.start
        P_init = P_init + Tm @ rail.P_filter @ Tm.T
    saturation = 0.0
    for _ in range(EFFORT_STEPS + 1):
        K_gains, kff, hw = _lq(blocks, effort / dv ** 2, c, g)
        if rough:
            # the share of periods the loop is expected to ride the supply, on the model under the rail's
            # statistics: a supply too small for this effort (rough-v0's +-100 V) raises it
            saturation = _expected_saturation(blocks, K_gains, kff, c, x_init, P_init, Qz, dv)
            if saturation <= SATURATION_LIMIT:
                break
            effort *= math.sqrt(10.0)
            continue
        us, _, _ = L.rollout(model, SimpleNamespace(K=K_gains, R=effort / dv ** 2), kff, c, g, x_plant0)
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
    if rail is not None:
        Cm[:, 0, nx:] = -rail.sensors / h0
        Cm[:, 1, nx:] = -rs * v * rail.slope
        Cm[:, 2, nx:] = -flux0 * rail.coil / i0
    # the Kalman filter's gains along the crossing (measured index j: x_j from obs y_j)
    noise = np.maximum(cautious * NOISE_FLOOR, float(config.sensor_noise))
    Rm = np.diag(noise ** 2)
    P = P_init
    Lk = np.zeros((N + 1, nz, 5))
    for j in range(N + 1):
        Cj = Cm[j]
        S = Cj @ P @ Cj.T + Rm
        Lj = np.linalg.solve(S, Cj @ P).T
        Lk[j] = Lj
        if j == N:
            break
        P = P - Lj @ S @ Lj.T
        AP = blocks.left(j, P)
        P = blocks.left(j, AP.T) + Qz
        P = 0.5 * (P + P.T)
    K_gains = np.array(K_gains)
    if "tv_gains" in ablate:
        K_gains[:] = K_gains[N // 2]
    return Design(model, N, nx, nz, K_gains, kff, Lk, Cm, dm, camber_coil, rail, x_init, dv, effort,
                  saturation, time.perf_counter() - t0, hw, blocks, c)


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
        self.horizon = HORIZON
        self.trigger = TRIGGER
        self.n_solved = 0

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
        rho = z[nx:]
        r0, r1 = d.camber_coil[j], d.camber_coil[j + 1]
        rho1 = rho
        if d.rail is not None:
            rho1 = np.concatenate([d.rail.phi @ rho[:d.rail.C.size], [d.rail.C @ rho[:d.rail.C.size]], rho[
                d.rail.C.size:-1]])
            r0 += d.rail.coil @ rho
            r1 += d.rail.coil @ rho1
        flux = k.flux0 - x[nd + L.Z]
        gap = k.h0 + x[L.Y1] - m.phi_g[j] @ x[L.Q0:nd] - r0
        A, B, c, w = L._step_maps(k, m.phi_g[j:j + 2], m.phi_l[j:j + 2], np.full(2, flux), np.full(2, gap))
        out = np.empty_like(z)
        out[:nx] = A[0] @ x + B[0] * u + c[0] + w[0] * (r0 + r1)
        out[nx:] = rho1
        return out

    def _readout(self, d: Design, z: np.ndarray, j: int) -> np.ndarray:
        """The predicted observation channels 0-4 at state index j: linear rows plus the second-order terms of
        the current (gamma h_c) and the magnet's force (K0 gamma^2)."""
        k, nd = d.model.key, d.model.n_dof
        y = d.Cm[j] @ z + d.dm[j]
        e = z[nd + L.Z]
        dh_c = z[L.Y1] - d.model.phi_g[j] @ z[L.Q0:nd] - d.camber_coil[j] - (
            d.rail.coil @ z[d.nx:] if d.rail is not None else 0.0)
        y[2] += -e * dh_c / self.scales.vehicle.nominal_current_A
        y[4] -= k.k0 * e * e / k.m1 / WHEEL_ACC_SCALE_M_S2
        return y

    def _constrained(self, s: dict, d: Design, z: np.ndarray, k: int, u0: float) -> float:
        """The input now (V) of the supply-constrained LQ on the estimate z (index k): the law's own predicted
        inputs over the horizon (``horizon_inputs``), and where one leaves the supply the deviations from the law
        that keep every one inside at the least extra cost (``supply_deviations``); the law's u0 where none does."""
        u_pred, S = horizon_inputs(d, z, k, u0, min(self.horizon, d.n - k))
        if np.max(np.abs(u_pred)) <= d.dv:
            return u0
        c = supply_deviations(s, d.hw[k:k + len(u_pred)], S, u_pred, d.dv)
        if c is None:
            return u0   # no solution (never seen): the law's input, clipped by the caller
        self.n_solved += 1
        return u0 + float(c[0])

    def _act(self, obs: np.ndarray, starts: np.ndarray) -> np.ndarray:
        n = obs.shape[0]
        if len(self.subenv) != n:
            self.subenv = [None] * n
        out = np.zeros(n)
        for i in range(n):
            s = self.subenv[i]
            if starts[i] or s is None:
                d = self.design(float(obs[i, OBS_SPEED]) * SPEED_SCALE_KMH)
                s = self.subenv[i] = {"d": d, "k": 0, "ju": -1, "zu": None, "u": [], "ahead": None}
            d, k = s["d"], s["k"]
            if k >= d.n:
                out[i] = 0.0
                s["k"] += 1
                continue
            jm = max(k - self.delay, 0)
            if jm > s["ju"]:                                     # a new measurement: of state index jm
                if s["ju"] < 0:
                    prior = d.x_init
                else:  # the step from the last update, which the previous period's prediction made first
                    prior = s["ahead"] if s["ahead"] is not None else self._step(d, s["zu"], s["u"][s["ju"]], s["ju"])
                y = np.clip(np.asarray(obs[i, :5], dtype=np.float64), -OBS_LIMIT, OBS_LIMIT)
                s["zu"] = prior + d.Lk[jm] @ (y - self._readout(d, prior, jm))
                s["ju"] = jm
                s["ahead"] = None
            z = s["zu"]
            for j in range(s["ju"], k):                          # the delay: predict to now with the inputs sent
                z = self._step(d, z, s["u"][j], j)
                if j == s["ju"]:
                    # the same step (same estimate, input and index) is the next measurement's prior: kept, it
                    # halves the estimator's work at one period of delay and changes no bit
                    s["ahead"] = z
            u = -(d.K[k] @ z) - d.kff[k]
            if self.horizon and abs(u) >= self.trigger * d.dv:
                u = self._constrained(s, d, z, k, u)
            a = min(1.0, max(-1.0, u / d.dv))
            s["u"].append(a * d.dv)
            s["k"] += 1
            out[i] = a
        return out.astype(np.float32)[:, None]
