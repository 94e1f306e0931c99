"""``mpc``: linear model predictive control with the supply limit as a hard input constraint, solved by OSQP.

Model, estimator and weights are the ``lqr`` design's (``agents.controllers.lqr``, built from the env config: the
sensor delay, the supply limit ``delta_v_max`` and, on the rough task, the rail irregularity class):

* the state is the Kalman filter's estimate of the current augmented state ``z = (x, w)`` (vehicle, coil, the rail
  states on the rough task, the gap integral ``w``), predicted through the sensor delay with the buffered inputs
  (the delay-augmented model of ``lqr``);
* offset-free tracking by the integral state ``w`` of the gap deviation, part of the predicted state;
* cost: the LQR's ``sum_j z_j' Q z_j + R u_j^2`` over the horizon plus the terminal cost ``z_N' P z_N`` with ``P``
  the LQR's Riccati solution; constraint ``|u_j| <= delta_v_max`` for j = 0 .. N-1.

**Formulation: condensed and pre-stabilised.** The input is written ``u_j = -K z_j + delta_v_max c_j`` with ``K``
the LQR gain, and the horizon's states are eliminated (condensed). Because ``P`` solves the Riccati equation of
``(A, B, Q, R)``, the cost of any input sequence is exactly ``z_0' P z_0 + (R + B' P B) delta_v_max^2 sum_j c_j^2``
(completion of squares, one period at a time), so the QP is

    minimise  sum_j c_j^2   subject to   -1 <= F z_0 / delta_v_max + S c <= 1,

with ``F`` (N x nz) the LQR's own predicted inputs and ``S`` (N x N, lower triangular, unit diagonal) how a
correction c_i moves the later inputs through the closed loop ``A - B K``. Why condensed (and not the sparse
form with the states as variables): the decision vector is N numbers instead of N (nz + 1), the Hessian is the
identity (perfectly conditioned), only the bounds change from one period to the next (``update(l=, u=)`` on a
fixed factorisation), and pre-stabilising with ``K`` removes the growth of the open-loop unstable magnet
(pole +13 /s) from the prediction that makes a plain condensed form ill-conditioned over long horizons. It also
makes the property tested in ``tests/agents/controllers/test_mpc.py`` exact: where the LQR's own predicted inputs
stay inside the supply (``c = 0`` feasible) the optimum is ``c = 0`` and the MPC *is* the LQR (that case skips
the solver), for any horizon. The QP is always feasible (each c_j moves u_j one for one).

**Batches.** The harness calls ``predict`` with (N_env, n_obs): one OSQP problem per sub-env (created once per
design: per speed on the rough task), each warm-started from its previous solution shifted by one period (the
step beyond the horizon is the LQR, c = 0). ``solve_times_s`` collects the wall time of every period's solves
(all sub-envs together) for the report of ``benchmarks/mpc_scan.py``.

The first input of the plan is applied, clipped to the supply range (so no step leaves it, even by the
solver's tolerance), and fed to the Kalman filter as the applied input. The integral is not clamped: the MPC
predicts it as a state, and the constraint keeps the plan inside the supply.

**Conditioned reference** (``anti_windup=True``, the default; ``lqr``'s anti-windup (2)): where the LQR's input
*now* lies outside the supply in the large-signal regime (the gap off by more than
``MPCController.large_signal_gap_share``), the plan is made around the gap reference h0 + r that the supply's
limit realises (the equilibrium ``gap_offset_equilibrium`` of the design model, held over the horizon), r
returning to 0 with ``lqr.REFERENCE_TIME_CONSTANT_S``. A short horizon alone cannot see a long saturation through and loses the
unstable magnet after a 1 mm rail step (MG-1, ``benchmarks/lqr_recovery.py``); with the reference it recovers
from 1-4 mm on both vehicles. Elsewhere r stays 0 and the MPC is unchanged (the smooth benchmark's J: the
conditioning without the dead zone measured up to 5 x higher J at 350-450 km/h, where the QP alone does better).
"""
from __future__ import annotations

import contextlib
import ctypes
import os
import sys
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from maglev_env.irregularity import IrregularityParams
from maglev_env.params import VehicleParams

from .lqr import LQGController, LQGDesign, LQRWeights, _sensor_si, effort_scale_V

#: horizon (control periods) chosen by ``benchmarks/mpc_scan.py --task smooth``: the longest horizon whose J stays
#: within 5 % of lqr's at every scanned cell (N = 3: 1.045 at worst; N = 5: 1.11; N = 40: 2.3). The design model is
#: rigid: fed an estimate that holds the beam's deflection, it predicts saturations tens of periods ahead that the
#: loop never meets, and a long horizon then corrects the input when it should not. A disturbance that would hold
#: the supply at its limit for tens of periods (a 1-5 mm rail step) is left to the conditioned reference (below),
#: with which this short horizon recovers (tested; without it N >= 15 was needed, at up to 1.6 x lqr's smooth J).
DEFAULT_HORIZON = 3
#: the weights of the MPC on rough-v0's +-4 V0 supply: the exact J (the constraint, not the effort weight, keeps
#: the supply); elsewhere the lqr design's (``lqr.default_weights``: on MaglevTwoSpanRough-v1 the supply binds
#: rarely, and the MPC is then the LQR)
ROUGH_V0_WEIGHTS = LQRWeights(effort=1e-5, gap=1.0)
OSQP_SETTINGS = dict(verbose=False, eps_abs=1e-6, eps_rel=1e-6, polishing=True, max_iter=1000, warm_starting=True,
                     adaptive_rho=True, check_termination=5)


@contextlib.contextmanager
def _c_stdout_silenced():
    """OSQP 1.1 prints "Polishing not needed - no active set detected at optimal point" from C even with
    ``verbose=False``; it would fill the benchmark's output. Silences the process's file descriptor 1 around a
    solve (libc's buffer flushed before it is restored, so nothing leaks out later); Python's own stdout is flushed
    first and is otherwise untouched."""
    try:
        fd = sys.__stdout__.fileno()
    except (AttributeError, ValueError, OSError):
        yield
        return
    sys.stdout.flush()
    saved, devnull = os.dup(fd), os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
        yield
    finally:
        if _LIBC is not None:
            _LIBC.fflush(None)
        os.dup2(saved, fd)
        os.close(saved)
        os.close(devnull)


try:  # the C library of the process (POSIX); elsewhere no C buffer to flush is reachable this way
    _LIBC = ctypes.CDLL(None)
except (OSError, TypeError):
    _LIBC = None


@dataclass(frozen=True)
class CondensedQP:
    """The horizon's matrices of one design: inputs u = delta_v_max (F z0 / delta_v_max + S c)."""

    F: np.ndarray   # (N, nz) the LQR's predicted inputs u_j = F[j] z0 (V)
    S: np.ndarray   # (N, N) lower triangular, unit diagonal


def condensed_qp(design: LQGDesign, horizon: int) -> CondensedQP:
    A, B, K = design.Ad, design.Bd[:, 0], design.K[0]
    Phi = A - np.outer(B, K)
    nz = A.shape[0]
    F = np.zeros((horizon, nz))
    M = np.eye(nz)
    for j in range(horizon):                 # F[j] = -K Phi^j
        F[j] = -K @ M
        M = Phi @ M
    g = np.zeros(horizon)                    # g[m] = -K Phi^(m-1) B, m >= 1: effect of c_i on u_{i+m}
    v = B.copy()
    for m in range(1, horizon):
        g[m] = -K @ v
        v = Phi @ v
    S = np.eye(horizon)
    for m in range(1, horizon):
        S += np.diag(np.full(horizon - m, g[m]), -m)
    return CondensedQP(F, S)


class MPCController(LQGController):
    """Linear MPC on the ``lqr`` design with the supply limit as a hard constraint (OSQP, warm-started)."""

    def __init__(self, vehicle: VehicleParams, period_s: float, delta_v_max_V: float,
                 weights: LQRWeights | None = None, delay_steps: int = 0,
                 irregularity: IrregularityParams | None = None, horizon: int = DEFAULT_HORIZON,
                 anti_windup: bool = True, **kwargs):
        if weights is None and irregularity is not None and delta_v_max_V <= 1.001 * effort_scale_V(vehicle):
            weights = ROUGH_V0_WEIGHTS
        super().__init__(vehicle, period_s, delta_v_max_V, weights, delay_steps, irregularity, anti_windup=anti_windup,
                         **kwargs)
        if int(horizon) < 1:
            raise ValueError(f"horizon must be >= 1 control period, got {horizon!r}")
        self.horizon = int(horizon)
        self._qps: dict[int, CondensedQP] = {}
        self._solvers: dict[int, object] = {}      # sub-env index -> (design id, OSQP problem)
        self.solve_times_s: list[float] = []
        self.n_solved = 0
        self.last_plan: np.ndarray | None = None   # (N_env, horizon) normalised inputs of the last period's plans

    @classmethod
    def from_scales(cls, scales, weights: LQRWeights | None = None, **kwargs) -> MPCController:
        return cls(scales.vehicle, scales.control_period_s, scales.delta_v_max_V, weights,
                   scales.sensor_delay_steps, scales.irregularity, **kwargs)

    #: the mpc's dead zone of the conditioned reference: wider than lqr's 0.08, since the QP itself handles the
    #: moderate saturations of the rough task (gap up to 0.12 h0 off; conditioning them with lqr's 0.08 measured up
    #: to 1.31 x the QP's J at MG-1 387.5-425 km/h on v1); 1-4 mm rail steps are still recovered (tested)
    large_signal_gap_share = 0.15

    def qp_for(self, design: LQGDesign) -> CondensedQP:
        key = id(design)
        if key not in self._qps:
            self._qps[key] = condensed_qp(design, self.horizon)
        return self._qps[key]

    def reset(self) -> None:
        super().reset()
        self._solvers = {}

    def _solver(self, env: int, design: LQGDesign, qp: CondensedQP, lo: np.ndarray, hi: np.ndarray):
        import osqp

        entry = self._solvers.get(env)
        if entry is None or entry[0] != id(design):
            prob = osqp.OSQP()
            prob.setup(P=sp.identity(self.horizon, format="csc"), q=np.zeros(self.horizon),
                       A=sp.csc_matrix(qp.S), l=lo, u=hi, **OSQP_SETTINGS)
            entry = (id(design), prob, np.zeros(self.horizon), np.zeros(self.horizon))
            self._solvers[env] = entry
        return entry

    def _act(self, obs: np.ndarray, starts: np.ndarray) -> np.ndarray:
        y_all = _sensor_si(obs, self.vehicle)
        n_env = obs.shape[0]
        action = np.zeros(n_env)
        plans = np.zeros((n_env, self.horizon))
        t0 = time.perf_counter()
        for env in np.flatnonzero(starts):
            entry = self._solvers.get(int(env))
            if entry is not None:  # a new episode: the previous plan is no warm start
                entry[2][:] = 0.0
                entry[3][:] = 0.0
        for d, idx in self._groups(obs, starts):
            idx = np.arange(n_env)[idx]
            y = y_all[idx]
            xd, x = self.estimate(y, idx, d)
            z = np.column_stack([x, self.memory["w"][idx]])
            qp = self.qp_for(d)
            r = np.zeros(len(idx))
            if self.anti_windup:  # the lqr's conditioned reference, from the LQR's input now (lqr module docstring)
                r = self.condition_reference(z @ qp.F[0], idx, d, gap_dev_m=x @ d.Cm[0])
            x_r, u_r = d.gap_offset_equilibrium
            z = z - np.outer(r, np.r_[x_r, 0.0])               # deviation from the reference's equilibrium
            # (n, N) the LQR's predicted normalised inputs, the reference held over the horizon
            u_lqr = (z @ qp.F.T + u_r * r[:, None]) / d.delta_v_max_V
            c = np.zeros_like(u_lqr)
            for row in np.flatnonzero(np.abs(u_lqr).max(axis=1) > 1.0):  # c = 0 infeasible: solve
                env = int(idx[row])
                lo, hi = -1.0 - u_lqr[row], 1.0 - u_lqr[row]
                _, prob, x_prev, y_prev = self._solver(env, d, qp, lo, hi)
                prob.update(l=lo, u=hi)
                prob.warm_start(x=np.append(x_prev[1:], 0.0), y=np.append(y_prev[1:], 0.0))
                with _c_stdout_silenced():
                    res = prob.solve(raise_error=False)
                if res.x is None or not np.all(np.isfinite(res.x)):
                    sol = np.zeros(self.horizon)   # solver failure: fall back to the saturated LQR
                else:
                    sol = res.x
                    x_prev[:], y_prev[:] = res.x, res.y
                c[row] = sol
                self.n_solved += 1
            plan = u_lqr + c @ qp.S.T
            plans[idx] = plan
            a = np.clip(plan[:, 0], -1.0, 1.0)
            action[idx] = a
            self.commit(y, idx, d, xd, a * d.delta_v_max_V)
        self.solve_times_s.append(time.perf_counter() - t0)
        self.last_plan = plans
        return action.astype(np.float32)[:, None]
