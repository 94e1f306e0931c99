"""The linear time-varying (LTV) model of one crossing: vehicle, coil and guideway modes, discretised as the
kernel steps them, and the finite-horizon LQ optimum on it (the ``oracle`` of ``agents/controllers/oracle.py``).

**Model** (docs/model.md §1, §3; the kernel's residuals of ``kernel.py``). DOFs d = (y1, y2, z, q_1..q_n) with
z' = e = gamma0 - gamma the flux error (z itself enters nothing with the env's open plant, Kp = Ki = Kd = 0),
state x = (d, d') of size 2 (3 + n). The nonlinear terms are linearised at the nominal point (flux gamma0 of
the loaded vehicle, gap h0): G = K0 gamma^2 ~ p0 - 2 K0 gamma0 e and R0 h gamma ~ R0 (h0 gamma0 + gamma0 dh -
h0 e), with the gap seen by the magnet

    dh = h - h0 = y1 - sum_n phi_g,n(vt) q_n - r_g(vt),   phi_g(x) = sum_j w_j phi(x + s_j),  r_g likewise,

a weighted sum of point evaluations (offsets s_j, weights w_j: the ``Footprint``; today's kernel is the point
magnet s = 0, w = 1, and an averaging kernel over a distributed magnet plugs in here). The beam load is
G phi_l(vt) with the load footprint (the same point today). Written as M d'' + C(t) d' + K(t) d = f(t) + b u:

    m1 y1'' + cv (y1' - y2') + kv (y1 - y2) - 2 K0 gamma0 e                      = 0
    m2 y2'' - cv (y1' - y2') - kv (y1 - y2)                                      = 0
    Gamma0 e' + R0 h0 e - R0 gamma0 y1 + R0 gamma0 sum phi_g,n q_n                = -(V_a0 - R0 h0 gamma0) - R0 gamma0 r_g - u
    M_n q_n'' + C_n q_n' + K_n q_n + 2 K0 gamma0 phi_l,n e                         = p0 phi_l,n        (the moving weight)

with u = V - V_a0 the voltage against the action's zero V_a0 (= R0 i0; the loaded equilibrium needs R0 h0
gamma0: the difference is a known input), phi = 0 off the guideway. The moving weight p0 phi_l(vt) and, on a
rough guideway, the profile r_g(vt) (the episode's table, interpolated as the kernel does) are KNOWN inputs.

**Discretisation = the kernel's step.** Newmark average acceleration (beta = 1/4, gamma = 1/2) with the
equilibrium enforced at the end of the step, at x_{n+1} = x0 + v (n+1) dt, and the accelerations at its start
those of the equilibrium at t_n with the voltage now held (``kernel._apply_voltage`` restarts z'' so). Then
the step is the trapezoidal rule, exactly:

    Keff_{n+1} Dd = f_{n+1} + f_n + 2 b u - (K_{n+1} + K_n) d_n + (4/dt M + C_{n+1} - C_n) d'_n,
    d_{n+1} = d_n + Dd,   d'_{n+1} = (2/dt) Dd - d'_n,   Keff = 4/dt^2 M + 2/dt C + K.

A control period is ``control_substeps`` such steps with u held; the last one ends at the first step with
x >= 2L (the kernel's CROSSED), which may cut the last period short.

**Cost** = J's quadratic form (docs/model.md §7, ``agents/evaluation/cost.py``): per control period k = 1..N, on the
state at its end, ((h_k - h0)/(0.1 h0))^2 + (a2_k/(0.05 g))^2 with a2 = (kv (y1 - y2) + cv (y1' - y2'))/m2
(the kernel's carriage acceleration, a linear function of the state), plus rho (u_k/dV_max)^2 for the inputs
k = 0..N-1 (``effort``). The finite-horizon optimum is the backward Riccati recursion with affine terms
(``riccati``: feedback gains, which depend only on vehicle, speed, guideway and solver settings, cached;
``feedforward``: the episode's known inputs).

Sizes: 30 states with 12 modes; building the model and the gains of a crossing is a few batched 15x15 solves
and one 30x30 recursion per control period (``benchmarks/oracle_ceiling.py`` reports the seconds).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from maglev_env.constants import COMFORT_LIMIT_G, G_M_S2
from maglev_env.constants import J_GAP_SCALE as GAP_SCALE
from maglev_env.modes import guideway_modes
from maglev_env.params import GuidewayParams

# DOF indices of d
Y1, Y2, Z, Q0 = 0, 1, 2, 3


@dataclass(frozen=True)
class Footprint:
    """Where the magnet reads the gap (or loads the beam): the weighted sum of point evaluations at
    x = vt + offsets_m[j] with weights[j] (the point magnet: one point at 0 with weight 1)."""

    offsets_m: tuple = (0.0,)
    weights: tuple = (1.0,)

    def __post_init__(self) -> None:
        object.__setattr__(self, "offsets_m", tuple(float(s) for s in self.offsets_m))
        object.__setattr__(self, "weights", tuple(float(w) for w in self.weights))
        if not self.offsets_m or len(self.offsets_m) != len(self.weights):
            raise ValueError(f"a footprint needs as many weights as offsets (at least one), got "
                             f"{len(self.offsets_m)} and {len(self.weights)}")

    @classmethod
    def of(cls, value: Any) -> Footprint:
        if value is None:
            return cls()
        if isinstance(value, Footprint):
            return value
        return cls(tuple(value["offsets_m"]), tuple(value["weights"]))


@dataclass(frozen=True)
class PlantKey:
    """Everything the model's matrices depend on (hashable: the cache key), profile excluded."""

    m1: float
    m2: float
    cv: float
    kv: float
    k0: float
    gamma_coil: float
    r0: float
    h0: float
    flux0: float
    p0: float
    speed_m_s: float
    x0_m: float
    action_zero_V: float
    modal: tuple          # (M_1..M_n, C_1..C_n, K_1..K_n)
    guideway: GuidewayParams
    n_modes: int
    dt_s: float
    substeps: int
    gap_footprint: Footprint = Footprint()
    load_footprint: Footprint = Footprint()
    #: the centre position at which the kernel declares the crossing (None: the guideway's length)
    crossing_x_m: float | None = None


def plant_key(desc: dict, gap_footprint: Any = None, load_footprint: Any = None) -> PlantKey:
    """The ``PlantKey`` of a ``maglev_env.privileged.plant_description`` (footprints: the description's
    unless given). Reads the vehicle by name (``desc["vehicle"]``), never the kernel's columns."""
    v = desc["vehicle"]
    modal = np.asarray(desc["modal"], dtype=np.float64)
    if int(desc["control_substeps"]) < 1:
        raise ValueError("the LTV model needs control_substeps >= 1")
    return PlantKey(
        m1=v["m1"], m2=v["m2"], cv=v["cv"], kv=v["kv"], k0=v["k0"], gamma_coil=v["gamma_coil"], r0=v["r0"],
        h0=v["h0"], flux0=v["flux0"], p0=v["p0"], speed_m_s=v["speed_m_s"], x0_m=v["x0_m"],
        action_zero_V=float(desc["action_zero_V"]),
        modal=tuple(modal.reshape(-1).tolist()), guideway=desc["guideway"], n_modes=int(modal.shape[1]),
        dt_s=float(desc["dt_s"]), substeps=int(desc["control_substeps"]),
        gap_footprint=Footprint.of(gap_footprint if gap_footprint is not None else desc.get("gap_footprint")),
        load_footprint=Footprint.of(load_footprint if load_footprint is not None else desc.get("load_footprint")),
        crossing_x_m=desc.get("crossing_x_m"))


def _shapes(modes, x: np.ndarray, derivative: int = 0) -> np.ndarray:
    """phi_n (or d phi_n/dx) at x, shape (len(x), n); zero off the guideway [0, length] as in the kernel."""
    x = np.asarray(x, dtype=np.float64)
    on = (x >= 0.0) & (x <= modes.length_m)
    out = np.zeros((x.size, modes.n))
    if on.any():
        out[on] = modes._eval(x[on], derivative).T
    return out


def footprint_shapes(modes, footprint: Footprint, x: np.ndarray, derivative: int = 0) -> np.ndarray:
    """sum_j w_j phi(x + s_j): (len(x), n)."""
    x = np.asarray(x, dtype=np.float64)
    return sum(w * _shapes(modes, x + s, derivative) for s, w in zip(footprint.offsets_m, footprint.weights))


def profile_at(table, x0_m: float, dx_m: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(r, dr/dx) at x of a rail table (rows j at x0_m + j dx_m, columns r, dr/dx; float32 as the kernel holds
    it) read exactly as ``kernel._irregularity_at`` reads it: linear interpolation at u = (x - x0)/dx, held at
    the end values outside the table (the entry padding of a distributed magnet included)."""
    x = np.asarray(x, dtype=np.float64)
    t = np.asarray(table).astype(np.float64)
    last = t.shape[0] - 1
    u = (x - x0_m) * (1.0 / dx_m)
    i = np.clip(np.floor(np.maximum(u, 0.0)).astype(np.int64), 0, last)
    w = u - i
    i1 = np.minimum(i + 1, last)
    r = t[i, 0] * (1.0 - w) + t[i1, 0] * w
    s = t[i, 1] * (1.0 - w) + t[i1, 1] * w
    low, high = u <= 0.0, i >= last
    r = np.where(low, t[0, 0], np.where(high, t[last, 0], r))
    s = np.where(low, t[0, 1], np.where(high, t[last, 1], s))
    return r, s


@dataclass(frozen=True)
class Profile:
    """An episode's rail at the model's step positions x_m (n_steps + 1,): ``coil`` under the magnet (its mean;
    the coil's gap), ``sensors`` as the gap sensors see it (their mean: the measured gap and J), and the sensors'
    slope dr/dx (the measured gap rate's convective term)."""

    coil: np.ndarray
    sensors: np.ndarray
    sensors_slope: np.ndarray


def rail_profile(rail, x: np.ndarray) -> Profile:
    """The ``Profile`` at positions x of a ``maglev_env.privileged.RailTables`` (None: a smooth guideway)."""
    x = np.asarray(x, dtype=np.float64)
    if rail is None:
        z = np.zeros_like(x)
        return Profile(z, z, z)
    coil = profile_at(rail.coil, rail.x0_m, rail.dx_m, x)[0]
    sensors, slope = profile_at(rail.sensors, rail.x0_m, rail.dx_m, x)
    return Profile(coil, sensors, slope)


def _step_maps(k: PlantKey, phi_g: np.ndarray, phi_l: np.ndarray, flux_lin: np.ndarray, gap_lin: np.ndarray):
    """The solver-step maps between consecutive positions (rows j, j + 1 of the arrays, j = 0..len - 2) of the
    equations linearised at the flux ``flux_lin`` and gap ``gap_lin`` (per position; nominal: gamma0, h0):

    G ~ K0 g*^2 + 2 K0 g* (gamma - g*),  R0 h gamma ~ R0 (g* h + h* gamma - h* g*).

    Returns (A, B, c, w): x_{j+1} = A x_j + B u + c + w (r_g,j + r_g,j+1) per step (module docstring).
    """
    n = phi_g.shape[1]
    nd = 3 + n
    m = phi_g.shape[0] - 1
    dt = k.dt_s
    modal = np.asarray(k.modal).reshape(3, n)
    gs = np.asarray(flux_lin, dtype=np.float64)
    hs = np.asarray(gap_lin, dtype=np.float64)
    coup_c = 2.0 * k.k0 * gs                                   # -dG/de (e = gamma0 - gamma)
    force0 = k.k0 * gs ** 2 + coup_c * (k.flux0 - gs) - k.p0   # G - p0 at e = 0 of the linearisation
    M = np.diag(np.concatenate([[k.m1, k.m2, k.gamma_coil], modal[0]]))
    C = np.zeros((m + 1, nd, nd))
    Kmat = np.zeros((m + 1, nd, nd))
    C[:, Y1, Y1] = C[:, Y2, Y2] = k.cv
    C[:, Y1, Y2] = C[:, Y2, Y1] = -k.cv
    C[:, Y1, Z] = -coup_c
    C[:, Z, Z] = k.r0 * hs
    idx = np.arange(n)
    C[:, Q0 + idx, Q0 + idx] = modal[1]
    C[:, Q0:, Z] = coup_c[:, None] * phi_l
    Kmat[:, Y1, Y1] = Kmat[:, Y2, Y2] = k.kv
    Kmat[:, Y1, Y2] = Kmat[:, Y2, Y1] = -k.kv
    Kmat[:, Z, Y1] = -k.r0 * gs
    Kmat[:, Z, Q0:] = (k.r0 * gs)[:, None] * phi_g
    Kmat[:, Q0 + idx, Q0 + idx] = modal[2]
    f = np.zeros((m + 1, nd))
    f[:, Y1] = -force0
    f[:, Z] = -k.action_zero_V + k.r0 * (gs * k.h0 + hs * k.flux0 - hs * gs)
    f[:, Q0:] = (k.p0 + force0)[:, None] * phi_l
    b = np.zeros(nd)
    b[Z] = -1.0
    e_r = np.zeros((m, nd, 1))
    e_r[:, Z, 0] = -k.r0 * gs[1:]          # the coil row's force per metre of r_g (linearised at the step's end)
    a0, a1 = 4.0 / dt ** 2, 2.0 / dt
    keff = a0 * M + a1 * C[1:] + Kmat[1:]                                     # (m, nd, nd)
    rhs = np.concatenate([
        -(Kmat[1:] + Kmat[:-1]),                                              # on d_j
        (2.0 * a1) * M + C[1:] - C[:-1],                                      # on d'_j (4/dt M)
        np.broadcast_to((2.0 * b)[None, :, None], (m, nd, 1)),                # on u
        (f[1:] + f[:-1])[:, :, None],                                         # known smooth inputs
        e_r,                                                                  # unit profile, both ends
    ], axis=2)
    sol = np.linalg.solve(keff, rhs)                                          # Dd per column
    eye = np.eye(nd)
    A = np.empty((m, 2 * nd, 2 * nd))
    A[:, :nd, :nd] = eye + sol[:, :, :nd]
    A[:, :nd, nd:] = sol[:, :, nd:2 * nd]
    A[:, nd:, :nd] = a1 * sol[:, :, :nd]
    A[:, nd:, nd:] = a1 * sol[:, :, nd:2 * nd] - eye

    def lift(col):  # Dd -> (Dd, 2/dt Dd)
        return np.concatenate([col, a1 * col], axis=1)
    return A, lift(sol[:, :, 2 * nd]), lift(sol[:, :, 2 * nd + 1]), lift(sol[:, :, 2 * nd + 2])


class LTVModel:
    """The LTV model of one crossing (module docstring). Built by ``build_model`` (cached per ``PlantKey``).

    Solver steps n = 0..n_steps-1 go from t_n to t_{n+1}; ``x_m[n]`` = x0 + v n dt (n = 0..n_steps). Control
    periods k = 0..n_periods-1 cover the steps ``period_steps[k]``..``period_steps[k+1]``-1. Arrays:

    * ``step_A`` (n_steps, nx, nx), ``step_B``, ``step_c``, ``step_w`` (n_steps, nx): one solver step
      x_{n+1} = A x_n + B u + c + w (r_g(x_n) + r_g(x_{n+1})) (c: the moving weight and V_a0's offset; w: the
      response to a unit profile at both ends of the step);
    * ``A``, ``B``, ``c`` per control period, ``w_end`` (n_steps, nx): step n's profile response carried to
      its period's end;
    * ``H`` (n_periods + 1, 2, nx), ``g`` (n_periods + 1, 2): the scaled cost outputs (gap, a2) of the state at
      each period's end (row 0 unused) are H x + g, minus r_g(x_end)/(0.1 h0) in the gap row.
    """

    def __init__(self, key: PlantKey):
        self.key = k = key
        self.modes = modes = guideway_modes(key.guideway, key.n_modes)
        n = modes.n
        nd = 3 + n
        self.n_dof = nd
        self.nx = nx = 2 * nd
        dt = k.dt_s
        length = key.guideway.length_m if key.crossing_x_m is None else key.crossing_x_m
        if k.speed_m_s <= 0.0:
            raise ValueError("the LTV model needs a positive speed")
        # the kernel's positions x = x0 + v (n dt) and its end of the crossing: the first step with x >= 2L
        guess = int(math.ceil((length - k.x0_m) / (k.speed_m_s * dt))) + 2
        xs = k.x0_m + k.speed_m_s * (np.arange(guess + 1) * dt)
        self.n_steps = n_steps = int(np.argmax(xs[1:] >= length)) + 1
        self.x_m = xs = xs[:n_steps + 1]
        self.phi_g = phi_g = footprint_shapes(modes, k.gap_footprint, xs)      # (n_steps + 1, n)
        self.phi_l = phi_l = footprint_shapes(modes, k.load_footprint, xs)
        nominal = (np.full(n_steps + 1, k.flux0), np.full(n_steps + 1, k.h0))
        A, B, c, w = _step_maps(k, phi_g, phi_l, *nominal)
        self.step_A, self.step_B, self.step_c, self.step_w = A, B, c, w
        # control periods
        S = k.substeps
        self.period_steps = ps = np.append(np.arange(0, n_steps, S), n_steps)
        self.n_periods = n_periods = ps.size - 1
        if S == 1:
            self.A, self.B, self.c, self.w_end = A, self.step_B, self.step_c, self.step_w
        else:
            self.A = np.empty((n_periods, nx, nx))
            self.B = np.empty((n_periods, nx))
            self.c = np.empty((n_periods, nx))
            self.w_end = np.empty((n_steps, nx))
            for p in range(n_periods):
                Ap, Bp, cp = np.eye(nx), np.zeros(nx), np.zeros(nx)
                for s in range(ps[p], ps[p + 1]):
                    Ap = A[s] @ Ap
                    Bp = A[s] @ Bp + self.step_B[s]
                    cp = A[s] @ cp + self.step_c[s]
                self.A[p], self.B[p], self.c[p] = Ap, Bp, cp
                psi = np.eye(nx)
                for s in range(ps[p + 1] - 1, ps[p] - 1, -1):
                    self.w_end[s] = psi @ self.step_w[s]
                    psi = psi @ A[s]
        # cost outputs at the period ends (steps ps[1:]); row 0 of H, g unused
        ends = ps[1:]
        self.H = np.zeros((n_periods + 1, 2, nx))
        gs = 1.0 / (GAP_SCALE * k.h0)
        as_ = 1.0 / (COMFORT_LIMIT_G * G_M_S2)
        self.H[1:, 0, Y1] = gs
        self.H[1:, 0, Q0:nd] = -gs * phi_g[ends]
        self.H[1:, 1, Y1] = as_ * k.kv / k.m2
        self.H[1:, 1, Y2] = -as_ * k.kv / k.m2
        self.H[1:, 1, nd + Y1] = as_ * k.cv / k.m2
        self.H[1:, 1, nd + Y2] = -as_ * k.cv / k.m2
        self.g = np.zeros((n_periods + 1, 2))
        for arr in (self.step_A, self.step_B, self.step_c, self.step_w, self.A, self.B, self.c, self.w_end,
                    self.H, self.g, self.x_m, self.phi_g, self.phi_l):
            arr.setflags(write=False)

    # ---- the episode's known inputs --------------------------------------------------------------
    def profile(self, rail) -> Profile | None:
        """The episode's rail (``maglev_env.privileged.RailTables``, None: smooth) at the step positions x_m."""
        return None if rail is None else rail_profile(rail, self.x_m)

    def affine(self, r: Profile | None) -> tuple[np.ndarray, np.ndarray]:
        """(c, g) of an episode: the periods' known inputs (n_periods, nx) and cost offsets (n_periods + 1, 2),
        ``r`` = ``profile(...)`` (None: a smooth guideway). The coil's rail drives the state; J's gap is the
        sensors' (as the kernel's cost reads the measured gap)."""
        if r is None or not (np.any(r.coil) or np.any(r.sensors)):
            return self.c, self.g
        pair = r.coil[:-1] + r.coil[1:]
        contrib = self.w_end * pair[:, None]
        c = self.c + np.add.reduceat(contrib, self.period_steps[:-1], axis=0)
        g = self.g.copy()
        g[1:, 0] -= r.sensors[self.period_steps[1:]] / (GAP_SCALE * self.key.h0)
        return c, g

    # ---- single steps and outputs (for checks against the kernel) ---------------------------------
    def step(self, n: int, x: np.ndarray, u: float, r: Profile | None = None) -> np.ndarray:
        """The state after solver step n (t_n -> t_{n+1}) from x with the voltage u = V - V_a0 held."""
        out = self.step_A[n] @ x + self.step_B[n] * u + self.step_c[n]
        if r is not None:
            out = out + self.step_w[n] * (r.coil[n] + r.coil[n + 1])
        return out

    def step_about(self, n: int, x: np.ndarray, u: float, r: Profile | None = None) -> np.ndarray:
        """Solver step n from x with the equations linearised at x's own flux and gap (instead of the nominal
        point): the LTV model along the actual trajectory, whose one-step error against the kernel is only
        of second order in the step's increments (``tests/agents/controllers/test_oracle.py``)."""
        k, nd = self.key, self.n_dof
        rn = 0.0 if r is None else r.coil[n]
        flux = k.flux0 - x[nd + Z]
        gap = k.h0 + x[Y1] - self.phi_g[n] @ x[Q0:nd] - rn
        A, B, c, w = _step_maps(k, self.phi_g[n:n + 2], self.phi_l[n:n + 2], np.full(2, flux), np.full(2, gap))
        out = A[0] @ x + B[0] * u + c[0]
        if r is not None:
            out = out + w[0] * (r.coil[n] + r.coil[n + 1])
        return out

    def gap_dev(self, n: int, x: np.ndarray, r: Profile | None = None) -> float:
        """h - h0 as the sensors read it at step n's position: y1 - phi_g . q - r_sensors."""
        nd = self.n_dof
        return float(x[Y1] - self.phi_g[n] @ x[Q0:nd] - (0.0 if r is None else r.sensors[n]))

    def gap_rate(self, n: int, x: np.ndarray, r: Profile | None = None) -> float:
        """dh/dt along the path as the sensors read it: y1' - sum (q' phi + v q dphi/dx) - v dr_s/dx."""
        k, nd = self.key, self.n_dof
        xn = self.x_m[n:n + 1]
        dphi = footprint_shapes(self.modes, k.gap_footprint, xn, 1)[0]
        slope = 0.0 if r is None else r.sensors_slope[n]
        return float(x[nd + Y1] - self.phi_g[n] @ x[nd + Q0:] - k.speed_m_s * (dphi @ x[Q0:nd])
                     - k.speed_m_s * slope)

    def carriage_acc(self, x: np.ndarray) -> float:
        k, nd = self.key, self.n_dof
        return float((k.kv * (x[Y1] - x[Y2]) + k.cv * (x[nd + Y1] - x[nd + Y2])) / k.m2)


@lru_cache(maxsize=16)
def build_model(key: PlantKey) -> LTVModel:
    """The LTV model of ``key`` (cached: it depends only on vehicle, speed, guideway and solver settings)."""
    return LTVModel(key)


def state_vector(full: dict, i: int) -> np.ndarray:
    """The model's state x = (y1, y2, z, q, y1', y2', e, q') of sub-env i from
    ``maglev_env.privileged.full_state``."""
    veh, q = full["veh"][i], full["q"][i]
    return np.concatenate([veh[0], q[0], veh[1], q[1]])


# ---- the finite-horizon LQ optimum -------------------------------------------------------------------
@dataclass(frozen=True)
class LQGains:
    """Feedback of the finite-horizon LQ optimum: u_k = -K[k] x_k - kff[k]; ``P`` (n_periods + 1, nx, nx) the
    value's quadratic part, ``s_inv`` = 1/(R + B'PB) per period, ``R`` the input weight (1/V^2)."""

    K: np.ndarray
    P: np.ndarray
    s_inv: np.ndarray
    R: float


def riccati(model: LTVModel, R: float) -> LQGains:
    """Backward Riccati recursion of sum_{k=1..N} |H_k x_k + g_k|^2 + sum_{k=0..N-1} R u_k^2 on ``model``."""
    N, nx = model.n_periods, model.nx
    A, B, H = model.A, model.B, model.H
    P = np.empty((N + 1, nx, nx))
    Kg = np.empty((N, nx))
    s_inv = np.empty(N)
    P[N] = H[N].T @ H[N]
    for k in range(N - 1, -1, -1):
        Pn = P[k + 1]
        PB = Pn @ B[k]
        si = 1.0 / (R + B[k] @ PB)
        Kk = si * (PB @ A[k])
        PA = Pn @ A[k]
        Pk = A[k].T @ (PA - np.outer(PB, Kk))
        if k > 0:
            Pk += H[k].T @ H[k]
        P[k] = 0.5 * (Pk + Pk.T)
        Kg[k] = Kk
        s_inv[k] = si
    for arr in (P, Kg, s_inv):
        arr.setflags(write=False)
    return LQGains(Kg, P, s_inv, float(R))


@lru_cache(maxsize=16)
def cached_gains(key: PlantKey, R: float) -> LQGains:
    return riccati(build_model(key), R)


def feedforward(model: LTVModel, gains: LQGains, c: np.ndarray, g: np.ndarray) -> np.ndarray:
    """kff[k] of the episode's known inputs (c, g of ``LTVModel.affine``): the affine part of the optimum."""
    N = model.n_periods
    A, B, H, P, Kg = model.A, model.B, model.H, gains.P, gains.K
    kff = np.empty(N)
    p = H[N].T @ g[N]
    for k in range(N - 1, -1, -1):
        m = P[k + 1] @ c[k] + p
        kff[k] = gains.s_inv[k] * (B[k] @ m)
        p = A[k].T @ m - Kg[k] * (B[k] @ m)
        if k > 0:
            p = p + H[k].T @ g[k]
    return kff


def rollout(model: LTVModel, gains: LQGains, kff: np.ndarray, c: np.ndarray, g: np.ndarray, x: np.ndarray,
            k0: int = 0, u_limit: float = math.inf, u_perturbation: np.ndarray | None = None):
    """The closed loop u_k = clip(-K x - kff (+ perturbation)) on the linear model from x at period k0.

    Returns (us, J, J_with_effort): the inputs of periods k0..N-1, J = mean of the stage costs of periods
    k0 + 1..N (the cost of a full crossing from k0 = 0) and J plus the effort term R u^2 over the same count.
    """
    N = model.n_periods
    us = np.empty(N - k0)
    cost = 0.0
    effort = 0.0
    for k in range(k0, N):
        u = -(gains.K[k] @ x) - kff[k]
        if u_perturbation is not None:
            u += u_perturbation[k - k0]
        u = min(u_limit, max(-u_limit, u))
        us[k - k0] = u
        effort += gains.R * u * u
        x = model.A[k] @ x + model.B[k] * u + c[k]
        e = model.H[k + 1] @ x + g[k + 1]
        cost += float(e @ e)
    count = max(N - k0, 1)
    return us, cost / count, (cost + effort) / count
