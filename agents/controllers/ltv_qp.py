"""The input-constrained finite-horizon optimum of J on the LTV model: the oracle's plan where the supply binds.

The unconstrained LQ optimum (``ltv_model.riccati`` + ``feedforward``) gives the inputs u*_k = -K_k x*_k - kff_k
along its trajectory x*. Any other input sequence can be written in the optimum's own feedback form,

    u_k = -K_k x_k - kff_k + v_k,    x_k = x*_k + dx_k,   dx_{k+1} = (A_k - B_k K_k) dx_k + B_k v_k,  dx_{k0} = 0,

and the cost (J's quadratic form + R u^2, summed over the periods) of such a sequence is, exactly, the optimum's
plus sum_k (R + B_k' P_{k+1} B_k) v_k^2: the completion of squares of the Riccati recursion (the value function
x'Px + 2p'x + const is what the sum of the later stage costs is under the optimal feedback). So the constrained
problem, min sum_k s_k v_k^2 subject to |u*_k - K_k dx_k + v_k| <= dV_max, has a diagonal, positive Hessian
whatever the scales of the modal states: it is the well-conditioned sparse QP (variables v and dx, the closed
loop's dynamics as equalities) solved here with OSQP. The result is returned in the same feedback form, a
corrected feedforward kff_k - v_k, so the oracle's (and its students') controller law is unchanged: exact on
the planned trajectory, the LQ feedback about it elsewhere.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .ltv_model import LQGains, LTVModel

#: OSQP's tolerances on the scaled problem (variables in units of the supply): the plan's J to ~1e-9 relative
OSQP_SETTINGS = {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iter": 100_000, "polishing": True, "polish_refine_iter": 10,
                 "verbose": False, "scaling": 10}


class ConstrainedPlanError(RuntimeError):
    """OSQP did not solve the constrained plan (status named); the caller reports it, never uses the result."""


def _inputs(model: LTVModel, gains: LQGains, kff: np.ndarray, c: np.ndarray, x: np.ndarray, k0: int) -> np.ndarray:
    """The unclipped inputs u_k = -K_k x_k - kff_k of periods k0..N-1 on the model from x."""
    N = model.n_periods
    us = np.empty(N - k0)
    xs = np.array(x, dtype=np.float64)
    for j in range(N - k0):
        k = k0 + j
        us[j] = -(gains.K[k] @ xs) - kff[k]
        xs = model.A[k] @ xs + model.B[k] * us[j] + c[k]
    return us


def _window_qp(model: LTVModel, gains: LQGains, u_star: np.ndarray, k0: int, window: np.ndarray, tail: int,
               u_limit: float) -> np.ndarray:
    """v on the periods ``window`` (sorted, absolute) minimising sum s_k v_k^2 subject to the supply on every
    period from the window's first to ``tail`` periods after its last (u = u* + T v, T the closed loop's
    input-to-input response, propagated over that range in one pass)."""
    import osqp  # loads only when a plan binds the supply

    N = model.n_periods
    A, B, Kg = model.A, model.B, gains.K
    lo_k, hi_k = int(window[0]), min(N, int(window[-1]) + tail + 1)
    col = {int(k): n for n, k in enumerate(window)}
    n_w = window.size
    T = np.zeros((hi_k - lo_k, n_w))
    X = np.zeros((model.nx, n_w))
    for k in range(lo_k, hi_k):
        T[k - lo_k] = -(Kg[k] @ X)
        n = col.get(k)
        if n is not None:
            T[k - lo_k, n] += 1.0
        X = A[k] @ X - np.outer(B[k], Kg[k] @ X)
        if n is not None:
            X[:, n] += B[k]
    T[np.abs(T) < 1e-12 * np.abs(T).max()] = 0.0
    s_cost = 1.0 / gains.s_inv[window]
    u_rows = u_star[lo_k - k0:hi_k - k0]
    solver = osqp.OSQP()
    weight = s_cost / s_cost.mean()   # the argmin does not depend on the cost's scale; ADMM converges on O(1)
    solver.setup(sp.diags(2.0 * weight, format="csc"), np.zeros(n_w), sp.csc_matrix(T * u_limit),
                 -u_limit - u_rows, u_limit - u_rows, **OSQP_SETTINGS)
    res = solver.solve()
    status = str(res.info.status)
    if "solved" not in status or "inaccurate" in status:
        raise ConstrainedPlanError(f"the oracle's constrained plan: OSQP status {status!r}")
    return res.x * u_limit


def constrained_feedforward(model: LTVModel, gains: LQGains, kff: np.ndarray, c: np.ndarray, x: np.ndarray,
                            k0: int, u_limit: float, lead: int = 200, tail: int = 400,
                            max_rounds: int = 20) -> tuple[np.ndarray, float]:
    """The feedforward (n_periods,) of the input-constrained optimum from state ``x`` at period ``k0`` (periods
    before k0 keep ``kff``), and its extra cost sum_k s_k v_k^2 over the unconstrained optimum's (a sum over
    periods, not yet divided by their count). ``u_limit``: |u_k| <= u_limit (V).

    The corrections v sit where they act: at and up to ``lead`` periods before each period where the supply
    binds (the clairvoyant optimum anticipates; v_i = sum_j T_ji lambda_j / (2 s_i) is non-zero only before an
    active constraint j, decaying with the closed loop). So the QP is solved on that window, with the supply
    imposed up to ``tail`` periods after it, and the window grows by every period of the corrected plan that
    still exceeds the supply until none does."""
    u_star = _inputs(model, gains, kff, c, x, k0)
    tol = u_limit * (1.0 + 1e-7)
    window = np.zeros(0, dtype=np.int64)
    out = np.array(kff)
    extra = 0.0
    us = u_star
    for _ in range(max_rounds):
        over = np.flatnonzero(np.abs(us) > tol) + k0
        if over.size == 0:
            return out, extra
        grown = np.concatenate([window] + [np.arange(max(k0, k - lead), k + 1) for k in over])
        window = np.unique(grown)
        for _attempt in range(4):
            try:
                v = _window_qp(model, gains, u_star, k0, window, tail, u_limit)
                break
            except ConstrainedPlanError:
                # the window's corrections cannot keep the periods after it within the supply: give those
                # periods their own corrections too (the window spans its tail) and solve again
                window = np.arange(int(window[0]), min(model.n_periods, int(window[-1]) + tail + 1))
        else:
            raise ConstrainedPlanError("the oracle's constrained plan: infeasible on every window tried")
        out = np.array(kff)
        out[window] -= v
        extra = float(np.sum(v * v / gains.s_inv[window]))
        us = _inputs(model, gains, out, c, x, k0)
    raise ConstrainedPlanError(f"the oracle's constrained plan still exceeds the supply after {max_rounds} rounds")
