"""The one compiled physics kernel: Newmark incremental-iterative steps of N vehicle-guideway systems.

Unknowns per system (batch-first arrays, index b):

* modal coordinates ``q_n`` of the guideway, ``u(x, t) = sum_n q_n phi_n(x)`` (positive downward);
* vehicle DOFs ``(y1, y2, z)``: wheel-set/magnet and carriage displacements (m, downward, from static
  equilibrium) and ``z = int e dt`` with ``e = gamma0 - gamma`` the flux error (SPEC Section 5), so that
  ``z' = e``, ``z'' = -gamma'``.

Equations (residual form, all zero at the solution):

* wheel-set (Eq. 4):   r1 = m1 y1'' + cv (y1' - y2') + kv (y1 - y2) + G - p0,      G = K0 gamma^2 (Eq. 5)
* carriage  (Eq. 4):   r2 = m2 y2'' - cv (y1' - y2') - kv (y1 - y2)
* coil + PID (Eqs. 8-9, derivative term resolved exactly, SPEC Section 5):
                        r3 = (Gamma0 + Kd) z'' + Kp z' + Ki z + V_ext - R0 h gamma,
  with ``h = h0 + y1 - u(vt, t)`` the true gap under the moving magnet (this carries the convective
  term v du/dx that the paper's Eq. 10 drops). ``V_ext = V0`` with the paper's gains is the paper's
  closed loop (Eqs. 11-15); gains 0 and ``V_ext`` = the applied voltage is the env's open plant.
* modes (Eq. 23):      r_n = M_n q_n'' + C_n q_n' + K_n q_n - G phi_n(vt)  while 0 <= vt <= length.

Time integration: Newmark average acceleration (beta = 1/4, gamma = 1/2; coefficients a0..a7 of Eq. 32).
Each step is the paper's incremental-iterative scheme (Section 5.2) in residual form: the predictor starts
from a zero increment (Eq. 40), the corrector recovers velocities/accelerations from the increment
(Eqs. 30-31) and the full nonlinear internal forces, and the equilibrium check (Eq. 43) stops when

    beta_tol = sqrt(r1^2 + r2^2 + r3^2 + sum_n (r_n / int phi_n^2)^2) <= tol,

i.e. the unbalanced forces in the paper's units (N for the vehicle, V for the coil, N/m for the modal
equations as written in Eq. 23). The increments are solved with the constant effective stiffness of
Eq. 27 (modified Newton-Raphson): the beam's diagonal ``a0 M_n + a1 C_n + K_n`` and the vehicle's 3x3
``a0 [m_v] + a1 [c_v] + [k_v]`` linearised at the nominal point; the beam and the vehicle are coupled
through G inside the iterations only (as in the paper). A step that reaches ``max_iter`` unbalanced is
counted as not converged.

This module knows nothing of Gymnasium; ``solver.py`` builds its arrays.
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

# ---- layout of the packed arrays --------------------------------------------------------------------
# vehicle parameters, vp[b, :]
(VP_M1, VP_M2, VP_CV, VP_KV, VP_K0, VP_GAMMA0, VP_R0, VP_H0, VP_FLUX0, VP_P0, VP_KP, VP_KI, VP_KD, VP_SPEED,
 VP_X0, VP_MOVING_FORCE) = range(16)
N_VP = 16
# VP_X0: position at t = 0 (m); VP_MOVING_FORCE = 1: the beam carries the constant force p0 (Fryba's
# moving-force model, for validation) and contact is not checked.
# status codes
RUNNING, CROSSED, CONTACT, DIVERGED = 0, 1, 2, 3
STATUS_NAMES = {RUNNING: "running", CROSSED: "crossed", CONTACT: "contact", DIVERGED: "diverged"}
# summary accumulators, summary[b, :]
(S_MIN_GAP, S_MAX_GAP_DEV, S_MAX_ACC1, S_MAX_ACC2, S_MAX_MID1, S_MAX_MID2, S_N_UNCONVERGED, S_MAX_ITER,
 S_SUM_GAP_ERR2, S_SUM_V2, S_N_STEPS, S_LAST_ITER, S_LAST_UNCONVERGED) = range(13)
N_SUMMARY = 13
# recorded channels, rec[b, step, :]  (the CSV of `maglev simulate` plus iterations)
(R_T, R_X, R_GAP, R_Y1, R_Y2, R_ACC1, R_ACC2, R_E, R_CURRENT, R_VOLTAGE, R_MID1, R_MID2, R_ITER,
 R_FLUX, R_Z, R_EDOT, R_Y1D, R_Y2D, R_U, R_ACC_U) = range(20)
N_REC = 20
# sensor read-out after each advance call, meas[b, :]
M_GAP, M_GAP_RATE, M_CURRENT, M_ACC1, M_ACC2, M_FLUX, M_X, M_VOLTAGE, M_U, M_Z = range(10)
N_MEAS = 10
INV_PI = 1.0 / math.pi


@nb.njit(cache=True, inline="always")
def _measure(b, vp, vext, kind, a, sin_a, denom, span, length, q, veh, step_count, dt, meas, work, shapes_ready):
    """Sensor values of system b now: gap, its rate along the path (u_t + v u_x), current, ...

    ``shapes_ready``: work[0] and work[1] already hold phi and dphi/dx at the current position (left by a
    full ``_advance_one`` call).
    """
    n = q.shape[2]
    speed = vp[b, VP_SPEED]
    x = vp[b, VP_X0] + speed * step_count[b] * dt
    if not shapes_ready:
        _shapes_at(x, kind, a, sin_a, denom, span, length, work, 0, True)
    u = 0.0
    du = 0.0
    for j in range(n):
        u += q[b, 0, j] * work[0, j]
        du += q[b, 1, j] * work[0, j] + speed * q[b, 0, j] * work[1, j]
    gap = vp[b, VP_H0] + veh[b, 0, 0] - u
    flux = vp[b, VP_FLUX0] - veh[b, 1, 2]
    meas[b, M_GAP] = gap
    meas[b, M_GAP_RATE] = veh[b, 1, 0] - du
    meas[b, M_CURRENT] = flux * gap
    meas[b, M_ACC1] = veh[b, 2, 0]
    meas[b, M_ACC2] = veh[b, 2, 1]
    meas[b, M_FLUX] = flux
    meas[b, M_X] = x
    meas[b, M_VOLTAGE] = (vext[b] + vp[b, VP_KP] * veh[b, 1, 2] + vp[b, VP_KI] * veh[b, 0, 2]
                          + vp[b, VP_KD] * veh[b, 2, 2])
    meas[b, M_U] = u
    meas[b, M_Z] = veh[b, 0, 2]


@nb.njit(cache=True, inline="always")
def _apply_voltage(b, v_new, vp, vext, veh, meas):
    """Hold the voltage ``v_new`` from now on (zero-order hold) for system b.

    The coil DOF carries z'' = -gamma' in its state, and the trapezoidal rule averages the rates at both
    ends of a step; a voltage that jumps must therefore also restart z'' from the coil equation with the
    new voltage, or the first step of every hold would apply the mean of the old and the new voltage
    (half a step of extra delay). ``meas`` must hold the current gap and flux.
    """
    vext[b] = v_new
    veh[b, 2, 2] = (vp[b, VP_R0] * meas[b, M_GAP] * meas[b, M_FLUX] - v_new - vp[b, VP_KP] * veh[b, 1, 2]
                    - vp[b, VP_KI] * veh[b, 0, 2]) / (vp[b, VP_GAMMA0] + vp[b, VP_KD])


@nb.njit(cache=True)
def apply_voltages(v_new, vp, vext, veh, meas):
    """``_apply_voltage`` for every system (``SystemBatch.advance`` with a voltage)."""
    for b in range(vext.shape[0]):
        _apply_voltage(b, v_new[b], vp, vext, veh, meas)


@nb.njit(cache=True, inline="always")
def _exp_small(y):
    """exp(y) for |y| < 1e-3 by its Taylor series (error below 1e-21)."""
    return 1.0 + y * (1.0 + y / 2.0 * (1.0 + y / 3.0 * (1.0 + y / 4.0 * (1.0 + y / 5.0))))


@nb.njit(cache=True, fastmath={"contract"}, inline="always")
def _shapes_at(x, kind, a, sin_a, denom, span, length, out, row, want_slope):
    """phi_n(x) into out[row] (and d phi_n/dx into out[row + 1] if ``want_slope``); zeros off the guideway.

    Rows of a 2-D scratch array rather than 1-D views: a view per call costs reference counting.

    Eight transcendental calls whatever the number of modes (the step's hot spot):
    * sine family sin(k theta), theta = pi x/L, k = 1, 2, ... (consecutive in sorted order): angle addition;
    * symmetric family, a = lambda pi with lambda = m + 1/4 + eps (m = 1, 2, ... consecutive, |eps| < 2e-4):
      sin/cos(a xi) from the rotations by m psi (psi = pi xi), psi/4 and the tiny eps psi (Taylor), and
      exp(a (xi - 1)), exp(-2 a xi) as products of powers of exp(psi - pi), exp(-2 psi) and small-argument
      series. ``tests/test_kernel_shapes.py`` checks it against the direct closed form.
    """
    n = out.shape[1]
    if x < 0.0 or x > length:
        for j in range(n):
            out[row, j] = 0.0
            out[row + 1, j] = 0.0
        return
    theta = math.pi * x / span
    s1 = math.sin(theta)
    c1 = math.cos(theta)
    if x > span:           # psi = pi xi = 2 pi - theta on the second span (mirrored shape)
        xi = (2.0 * span - x) / span
        mirror = -1.0
        sps = -s1
    else:
        xi = x / span
        mirror = 1.0
        sps = s1
    cps = c1
    psi = math.pi * xi
    sq = math.sin(0.25 * psi)
    cq = math.cos(0.25 * psi)
    g1 = math.exp(psi - math.pi)          # exp(pi (xi - 1))
    gq = math.exp(0.25 * (psi - math.pi))
    h1 = math.exp(-2.0 * psi)             # exp(-2 pi xi)
    hq = math.exp(-0.5 * psi)
    sk = 0.0   # sin(k theta), cos(k theta) of the last sine mode (k = 0 before the first)
    ck = 1.0
    sm = 0.0   # sin(m psi), cos(m psi) of the last symmetric mode, and g1^m, h1^m
    cm = 1.0
    gm = 1.0
    hm = 1.0
    m = 0
    inv_span = 1.0 / span   # multiplications in the loop below, not divisions (a division costs ~5 products)
    for j in range(n):
        k = a[j] * inv_span
        if kind[j] == 0:
            s_next = sk * c1 + ck * s1
            ck = ck * c1 - sk * s1
            sk = s_next
            out[row, j] = sk
            if want_slope:
                out[row + 1, j] = k * ck
        else:
            m += 1
            s_next = sm * cps + cm * sps
            cm = cm * cps - sm * sps
            sm = s_next
            gm *= g1
            hm *= h1
            eps = a[j] * INV_PI - m - 0.25
            d = eps * psi
            d2 = d * d
            sd = d * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0))
            cd = 1.0 - d2 / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0))
            base_s = sm * cq + cm * sq
            base_c = cm * cq - sm * sq
            sin_axi = base_s * cd + base_c * sd
            growth = gm * gq * _exp_small(eps * (psi - math.pi))
            e2 = hm * hq * _exp_small(-2.0 * eps * psi)
            amp = sin_a[j] * growth / denom[j]
            out[row, j] = sin_axi - amp * (1.0 - e2)
            if want_slope:
                cos_axi = base_c * cd - base_s * sd
                out[row + 1, j] = mirror * k * (cos_axi - amp * (1.0 + e2))


@nb.njit(cache=True, fastmath={"contract"}, inline="always")
def _advance_one(b, n_steps, dt, tol, max_iter, vp, vext, kinv_v, modal, keq_inv_q, resid_w,
                 kind, a, sin_a, denom, span, length, phi_mid,
                 q, veh, step_count, status, summary, rec, rec_qdd, rec_offset, work, vwork):
    n = q.shape[2]
    # Newmark coefficients, Eq. 32 with beta = 1/4, gamma = 1/2
    beta = 0.25
    gam = 0.5
    a0 = 1.0 / (beta * dt * dt)
    a2 = 1.0 / (beta * dt)
    a3 = 1.0 / (2.0 * beta) - 1.0
    a6 = (1.0 - gam) * dt
    a7 = gam * dt

    m1 = vp[b, VP_M1]; m2 = vp[b, VP_M2]; cv = vp[b, VP_CV]; kv = vp[b, VP_KV]
    K0 = vp[b, VP_K0]; G0 = vp[b, VP_GAMMA0]; R0 = vp[b, VP_R0]; h0 = vp[b, VP_H0]
    flux0 = vp[b, VP_FLUX0]; p0 = vp[b, VP_P0]
    Kp = vp[b, VP_KP]; Ki = vp[b, VP_KI]; Kd = vp[b, VP_KD]; speed = vp[b, VP_SPEED]
    x_start = vp[b, VP_X0]
    moving_force = vp[b, VP_MOVING_FORCE] != 0.0
    v_in = vext[b]
    m3 = G0 + Kd

    # scratch rows of ``work`` (modal: phi, dphi/dx, q0, qd0, qdd0, dq, rq) and ``vwork`` (vehicle: v0, vd0,
    # vdd0, dv, vcur, vdcur, vddcur, r), allocated once per chunk by the driver and indexed in place (no views).
    # The last step also leaves the slopes in work[1], so that ``_measure`` reuses the shapes at the end
    # position instead of evaluating them again (``shapes_ready``).

    summary[b, S_LAST_ITER] = 0.0
    summary[b, S_LAST_UNCONVERGED] = 0.0
    done = 0
    for s in range(n_steps):
        if status[b] != RUNNING:
            break
        done += 1
        k_new = step_count[b] + 1
        t_new = k_new * dt
        x = x_start + speed * t_new
        _shapes_at(x, kind, a, sin_a, denom, span, length, work, 0, s == n_steps - 1)
        for j in range(n):
            work[2, j] = q[b, 0, j]; work[3, j] = q[b, 1, j]; work[4, j] = q[b, 2, j]; work[5, j] = 0.0
        for i in range(3):
            vwork[0, i] = veh[b, 0, i]; vwork[1, i] = veh[b, 1, i]; vwork[2, i] = veh[b, 2, i]; vwork[3, i] = 0.0

        converged = False
        iters = 0
        norm2 = 0.0
        while True:
            # corrector: totals from the increments (Eqs. 30-31)
            for i in range(3):
                vwork[6, i] = a0 * vwork[3, i] - a2 * vwork[1, i] - a3 * vwork[2, i]
                vwork[5, i] = vwork[1, i] + a6 * vwork[2, i] + a7 * vwork[6, i]
                vwork[4, i] = vwork[0, i] + vwork[3, i]
            u = 0.0
            for j in range(n):
                u += (work[2, j] + work[5, j]) * work[0, j]
            flux = flux0 - vwork[5, 2]
            G = K0 * flux * flux                      # Eq. 5 with gamma = i/h
            h = h0 + vwork[4, 0] - u                      # true gap under the magnet
            rel_d = vwork[5, 0] - vwork[5, 1]
            rel = vwork[4, 0] - vwork[4, 1]
            # equilibrium check: unbalanced forces (Eqs. 35-39)
            vwork[7, 0] = m1 * vwork[6, 0] + cv * rel_d + kv * rel + G - p0
            vwork[7, 1] = m2 * vwork[6, 1] - cv * rel_d - kv * rel
            vwork[7, 2] = m3 * vwork[6, 2] + Kp * vwork[5, 2] + Ki * vwork[4, 2] + v_in - R0 * h * flux
            if moving_force:
                # Fryba's moving-force model: the vehicle is only a constant load p0 and stays at rest
                vwork[7, 0] = 0.0
                vwork[7, 1] = 0.0
                vwork[7, 2] = 0.0
            norm2 = vwork[7, 0] * vwork[7, 0] + vwork[7, 1] * vwork[7, 1] + vwork[7, 2] * vwork[7, 2]
            for j in range(n):
                qdd_j = a0 * work[5, j] - a2 * work[3, j] - a3 * work[4, j]
                qd_j = work[3, j] + a6 * work[4, j] + a7 * qdd_j
                work[6, j] = (modal[b, 0, j] * qdd_j + modal[b, 1, j] * qd_j + modal[b, 2, j] * (work[2, j] + work[5, j])
                         - (p0 if moving_force else G) * work[0, j])
                norm2 += (work[6, j] * resid_w[j]) ** 2
            if norm2 <= tol * tol:                    # Eq. 43
                converged = True
                break
            if iters >= max_iter or not (norm2 < 1e300):
                break
            # predictor of the next iteration (Eqs. 33-34), constant effective stiffness (Eq. 27)
            for i in range(3):
                vwork[3, i] -= kinv_v[b, i, 0] * vwork[7, 0] + kinv_v[b, i, 1] * vwork[7, 1] + kinv_v[b, i, 2] * vwork[7, 2]
            for j in range(n):
                work[5, j] -= work[6, j] * keq_inv_q[b, j]
            iters += 1
        # --- commit the accepted increments -------------------------------------------------------
        for j in range(n):
            qdd_j = a0 * work[5, j] - a2 * work[3, j] - a3 * work[4, j]
            q[b, 2, j] = qdd_j
            q[b, 1, j] = work[3, j] + a6 * work[4, j] + a7 * qdd_j
            q[b, 0, j] = work[2, j] + work[5, j]
        for i in range(3):
            veh[b, 0, i] = vwork[4, i]; veh[b, 1, i] = vwork[5, i]; veh[b, 2, i] = vwork[6, i]
        step_count[b] = k_new

        # --- outputs of the step -----------------------------------------------------------------
        u = 0.0
        acc_u = 0.0
        mid1 = 0.0
        mid2 = 0.0
        for j in range(n):
            u += q[b, 0, j] * work[0, j]
            acc_u += q[b, 2, j] * work[0, j]
            mid1 += q[b, 2, j] * phi_mid[0, j]
            mid2 += q[b, 2, j] * phi_mid[1, j]
        gap = h0 + vwork[4, 0] - u
        voltage = v_in + Kp * vwork[5, 2] + Ki * vwork[4, 2] + Kd * vwork[6, 2]
        dev = abs(gap - h0)
        if gap < summary[b, S_MIN_GAP]:
            summary[b, S_MIN_GAP] = gap
        if dev > summary[b, S_MAX_GAP_DEV]:
            summary[b, S_MAX_GAP_DEV] = dev
        if abs(vwork[6, 0]) > summary[b, S_MAX_ACC1]:
            summary[b, S_MAX_ACC1] = abs(vwork[6, 0])
        if abs(vwork[6, 1]) > summary[b, S_MAX_ACC2]:
            summary[b, S_MAX_ACC2] = abs(vwork[6, 1])
        if abs(mid1) > summary[b, S_MAX_MID1]:
            summary[b, S_MAX_MID1] = abs(mid1)
        if abs(mid2) > summary[b, S_MAX_MID2]:
            summary[b, S_MAX_MID2] = abs(mid2)
        if not converged:
            summary[b, S_N_UNCONVERGED] += 1.0
            summary[b, S_LAST_UNCONVERGED] += 1.0
        if iters > summary[b, S_MAX_ITER]:
            summary[b, S_MAX_ITER] = iters
        if iters > summary[b, S_LAST_ITER]:
            summary[b, S_LAST_ITER] = iters
        summary[b, S_SUM_GAP_ERR2] += (gap - h0) ** 2
        summary[b, S_SUM_V2] += (voltage - vp[b, VP_R0] * flux0 * h0) ** 2
        summary[b, S_N_STEPS] += 1.0

        row = rec_offset + s
        if row < rec.shape[1]:
            rec[b, row, R_T] = t_new
            rec[b, row, R_X] = x
            rec[b, row, R_GAP] = gap
            rec[b, row, R_Y1] = vwork[4, 0]
            rec[b, row, R_Y2] = vwork[4, 1]
            rec[b, row, R_ACC1] = vwork[6, 0]
            rec[b, row, R_ACC2] = vwork[6, 1]
            rec[b, row, R_E] = vwork[5, 2]
            rec[b, row, R_CURRENT] = (flux0 - vwork[5, 2]) * gap
            rec[b, row, R_VOLTAGE] = voltage
            rec[b, row, R_MID1] = mid1
            rec[b, row, R_MID2] = mid2
            rec[b, row, R_ITER] = iters
            rec[b, row, R_FLUX] = flux0 - vwork[5, 2]
            rec[b, row, R_Z] = vwork[4, 2]
            rec[b, row, R_EDOT] = vwork[6, 2]
            rec[b, row, R_Y1D] = vwork[5, 0]
            rec[b, row, R_Y2D] = vwork[5, 1]
            rec[b, row, R_U] = u
            rec[b, row, R_ACC_U] = acc_u
        if row < rec_qdd.shape[1]:
            for j in range(n):
                rec_qdd[b, row, j] = q[b, 2, j]

        if not (norm2 < 1e300) or not (gap == gap):
            status[b] = DIVERGED
        elif gap <= 0.0 and not moving_force:
            status[b] = CONTACT
        elif x >= length:
            status[b] = CROSSED
    # True when all n_steps ran: the last one left phi and dphi/dx at the end position in work[0:2]
    return done > 0 and done == n_steps


CHUNK = 16  # systems per scratch allocation in the drivers (small: a batch of 64 still spans both cores)

# Why the range functions below are compiled with ``_nrt=False`` (numba's switch for its reference-counted
# memory manager): with it on, every inlined call of ``_advance_one``/``_measure``/``_shapes_at`` increments
# and decrements the reference count of each of its ~25 array arguments (the refcount pruner cannot remove
# them across the solver's loops), which cost as much as a solver step, and more when both cores touch the
# same counters. These functions allocate nothing (the drivers hand them their scratch rows), so they need
# no memory manager; the drivers keep it and call them once per chunk of systems.


@nb.njit(cache=True, _nrt=False)
def _advance_range(lo, hi, n_steps, dt, tol, max_iter, vp, vext, kinv_v, modal, keq_inv_q, resid_w,
                   kind, a, sin_a, denom, span, length, phi_mid,
                   q, veh, step_count, status, summary, rec, rec_qdd, rec_offset, meas, work, vwork):
    """Advance systems lo..hi-1 by up to ``n_steps`` steps each and read their sensors."""
    for b in range(lo, hi):
        shapes_ready = _advance_one(b, n_steps, dt, tol, max_iter, vp, vext, kinv_v, modal, keq_inv_q,
                                    resid_w, kind, a, sin_a, denom, span, length, phi_mid,
                                    q, veh, step_count, status, summary, rec, rec_qdd, rec_offset, work, vwork)
        _measure(b, vp, vext, kind, a, sin_a, denom, span, length, q, veh, step_count, dt, meas, work,
                 shapes_ready)


@nb.njit(cache=True)
def advance_serial(n_steps, dt, tol, max_iter, vp, vext, kinv_v, modal, keq_inv_q, resid_w,
                   kind, a, sin_a, denom, span, length, phi_mid,
                   q, veh, step_count, status, summary, rec, rec_qdd, rec_offset, meas):
    """Advance every system by up to ``n_steps`` steps, one after another (no thread start-up cost)."""
    work = np.empty((7, q.shape[2]))
    vwork = np.empty((8, 3))
    _advance_range(0, q.shape[0], n_steps, dt, tol, max_iter, vp, vext, kinv_v, modal, keq_inv_q, resid_w,
                   kind, a, sin_a, denom, span, length, phi_mid, q, veh, step_count, status, summary, rec,
                   rec_qdd, rec_offset, meas, work, vwork)


@nb.njit(cache=True, parallel=True)
def advance_parallel(n_steps, dt, tol, max_iter, vp, vext, kinv_v, modal, keq_inv_q, resid_w,
                     kind, a, sin_a, denom, span, length, phi_mid,
                     q, veh, step_count, status, summary, rec, rec_qdd, rec_offset, meas):
    """Advance every system by up to ``n_steps`` steps, chunks of systems spread over the CPU cores."""
    n_sys = q.shape[0]
    n_chunks = (n_sys + CHUNK - 1) // CHUNK
    for c in nb.prange(n_chunks):
        work = np.empty((7, q.shape[2]))
        vwork = np.empty((8, 3))
        _advance_range(c * CHUNK, min(n_sys, (c + 1) * CHUNK), n_steps, dt, tol, max_iter, vp, vext, kinv_v,
                       modal, keq_inv_q, resid_w, kind, a, sin_a, denom, span, length, phi_mid, q, veh,
                       step_count, status, summary, rec, rec_qdd, rec_offset, meas, work, vwork)


# ---- one control period of the env (voltage action in, observation / reward / flags out) ---------------
# env scalars, ep[:]
(EP_SUBSTEPS, EP_W_GAP, EP_W_COMFORT, EP_W_EFFORT, EP_PENALTY, EP_LOSS_FACTOR, EP_MAX_STEPS, EP_PRIVILEGED,
 EP_GAP_RATE_SCALE, EP_COMFORT_ACC, EP_WHEEL_ACC, EP_SPEED_SCALE, EP_DEFL_SCALE, EP_OBS_LIMIT, EP_GAP_SCALE,
 EP_GAP_INT_SCALE) = range(16)
N_EP = 16
# per-sub-env episode data, ed[b, :]
ED_V0, ED_DV, ED_H0, ED_I0, ED_FLUX0_NOM, ED_SPEED_KMH, ED_LAST_ACTION, ED_STEPS, ED_GAP_INT = range(9)
N_ED = 9
# info values, info[b, :]
(I_GAP, I_GAP_RATE, I_CURRENT, I_ACC2, I_ACC1, I_X, I_SPEED, I_ITER, I_CONVERGED, I_Y1, I_Y2, I_FLUX_ERR,
 I_MID1, I_MID2, I_EP_MID1, I_EP_MID2, I_VOLTAGE) = range(17)
N_INFO = 17
INFO_KEYS = ("gap_m", "gap_rate_m_s", "current_A", "acc_carriage_m_s2", "acc_wheel_m_s2", "x_m", "speed_kmh",
             "solver_iterations", "solver_converged", "y1_m", "y2_m", "flux_error", "mid1_acc_m_s2",
             "mid2_acc_m_s2", "episode_max_mid1_acc_m_s2", "episode_max_mid2_acc_m_s2", "voltage_V")
# flags[b, :]
F_TERMINATED, F_TRUNCATED, F_CROSSED, F_CONTACT, F_LOST, F_DIVERGED = range(6)
N_FLAGS = 6


@nb.njit(cache=True, _nrt=False)
def _control_range(lo, hi, do_step, action, ep, ed, noise, dt, tol, max_iter, vp, vext, kinv_v, modal,
                   keq_inv_q, resid_w, kind, a, sin_a, denom, span, length, phi_mid, q, veh, step_count, status,
                   summary, rec, rec_qdd, meas, obs, reward, info, flags, work, vwork):
    """One control period for sub-envs lo..hi-1 (``do_step[b]`` False: observe only).

    One call per range rather than per sub-env, compiled without the memory manager (see
    ``_advance_range``): a call of a compiled function increments and decrements the reference count of
    each of its ~30 array arguments, which cost more than the observation itself.
    """
    for b in range(lo, hi):
        shapes_ready = False
        if do_step[b]:
            act = min(1.0, max(-1.0, action[b]))
            _apply_voltage(b, ed[b, ED_V0] + act * ed[b, ED_DV], vp, vext, veh, meas)
            ed[b, ED_LAST_ACTION] = act
            ed[b, ED_STEPS] += 1.0
            shapes_ready = _advance_one(b, int(ep[EP_SUBSTEPS]), dt, tol, max_iter, vp, vext, kinv_v, modal,
                                        keq_inv_q, resid_w, kind, a, sin_a, denom, span, length, phi_mid, q, veh,
                                        step_count, status, summary, rec, rec_qdd, 0, work, vwork)
        _measure(b, vp, vext, kind, a, sin_a, denom, span, length, q, veh, step_count, dt, meas, work,
                 shapes_ready)
        h0 = ed[b, ED_H0]
        gap = meas[b, M_GAP]
        if do_step[b]:
            # the controller-side integral of the measured gap error (what gap-pid keeps as memory)
            ed[b, ED_GAP_INT] += (gap - h0) / h0 * ep[EP_SUBSTEPS] * dt
        act = ed[b, ED_LAST_ACTION]
        st = status[b]
        crossed = st == CROSSED
        contact = st == CONTACT or gap <= 0.0
        diverged = st == DIVERGED
        lost = gap >= ep[EP_LOSS_FACTOR] * h0
        failed = contact or diverged or lost
        terminated = crossed or failed
        truncated = (ep[EP_MAX_STEPS] > 0.0 and ed[b, ED_STEPS] >= ep[EP_MAX_STEPS]) and not terminated
        # reward (see MaglevTwoSpanEnv): bounded per step, failure penalty instead on the last step
        gap_term = min(((gap - h0) / (0.3 * h0)) ** 2, 4.0)
        comfort_term = min((meas[b, M_ACC2] / ep[EP_COMFORT_ACC]) ** 2, 4.0)
        r = 1.0 - ep[EP_W_GAP] * gap_term - ep[EP_W_COMFORT] * comfort_term - ep[EP_W_EFFORT] * act * act
        reward[b] = -ep[EP_PENALTY] if failed else r
        # observation, scaled to O(1) and saturated like a sensor
        lim = ep[EP_OBS_LIMIT]
        o0 = (gap - h0) / h0
        o1 = meas[b, M_GAP_RATE] * ep[EP_GAP_RATE_SCALE] / h0
        o2 = (meas[b, M_CURRENT] - ed[b, ED_I0]) / ed[b, ED_I0]
        o3 = meas[b, M_ACC2] / ep[EP_COMFORT_ACC]
        o4 = meas[b, M_ACC1] / ep[EP_WHEEL_ACC]
        if noise.shape[0] > 0:
            o0 += noise[b, 0]; o1 += noise[b, 1]; o2 += noise[b, 2]; o3 += noise[b, 3]; o4 += noise[b, 4]
        obs[b, 0] = o0; obs[b, 1] = o1; obs[b, 2] = o2; obs[b, 3] = o3; obs[b, 4] = o4
        obs[b, 5] = meas[b, M_X] / length
        obs[b, 6] = ed[b, ED_SPEED_KMH] / ep[EP_SPEED_SCALE]
        obs[b, 7] = act
        obs[b, 8] = h0 / ep[EP_GAP_SCALE]
        obs[b, 9] = ed[b, ED_GAP_INT] / ep[EP_GAP_INT_SCALE]
        n = q.shape[2]
        flux_err = (ed[b, ED_FLUX0_NOM] - meas[b, M_FLUX]) / ed[b, ED_FLUX0_NOM]
        if ep[EP_PRIVILEGED] != 0.0:
            obs[b, 10] = flux_err
            for j in range(n):
                obs[b, 11 + j] = q[b, 0, j] / ep[EP_DEFL_SCALE]
                obs[b, 11 + n + j] = q[b, 1, j] / (ep[EP_DEFL_SCALE] * math.sqrt(modal[b, 2, j] / modal[b, 0, j]))
        for k in range(obs.shape[1]):
            obs[b, k] = min(lim, max(-lim, obs[b, k]))
        mid1 = 0.0
        mid2 = 0.0
        for j in range(n):
            mid1 += q[b, 2, j] * phi_mid[0, j]
            mid2 += q[b, 2, j] * phi_mid[1, j]
        info[b, I_GAP] = gap
        info[b, I_GAP_RATE] = meas[b, M_GAP_RATE]
        info[b, I_CURRENT] = meas[b, M_CURRENT]
        info[b, I_ACC2] = meas[b, M_ACC2]
        info[b, I_ACC1] = meas[b, M_ACC1]
        info[b, I_X] = meas[b, M_X]
        info[b, I_SPEED] = ed[b, ED_SPEED_KMH]
        info[b, I_ITER] = summary[b, S_LAST_ITER]
        info[b, I_CONVERGED] = 1.0 if summary[b, S_LAST_UNCONVERGED] == 0.0 else 0.0
        info[b, I_Y1] = veh[b, 0, 0]
        info[b, I_Y2] = veh[b, 0, 1]
        info[b, I_FLUX_ERR] = flux_err
        info[b, I_MID1] = mid1
        info[b, I_MID2] = mid2
        info[b, I_EP_MID1] = summary[b, S_MAX_MID1]
        info[b, I_EP_MID2] = summary[b, S_MAX_MID2]
        info[b, I_VOLTAGE] = vext[b]
        flags[b, F_TERMINATED] = terminated
        flags[b, F_TRUNCATED] = truncated
        flags[b, F_CROSSED] = crossed
        flags[b, F_CONTACT] = contact
        flags[b, F_LOST] = lost and not contact
        flags[b, F_DIVERGED] = diverged


@nb.njit(cache=True)
def control_step_serial(do_step, action, ep, ed, noise, dt, tol, max_iter, vp, vext, kinv_v, modal, keq_inv_q,
                        resid_w, kind, a, sin_a, denom, span, length, phi_mid, q, veh, step_count, status,
                        summary, rec, rec_qdd, meas, obs, reward, info, flags):
    """One control period for every sub-env (``do_step`` False: observe only), one after another."""
    work = np.empty((7, q.shape[2]))
    vwork = np.empty((8, 3))
    _control_range(0, q.shape[0], do_step, action, ep, ed, noise, dt, tol, max_iter, vp, vext, kinv_v, modal,
                   keq_inv_q, resid_w, kind, a, sin_a, denom, span, length, phi_mid, q, veh, step_count, status,
                   summary, rec, rec_qdd, meas, obs, reward, info, flags, work, vwork)


@nb.njit(cache=True, parallel=True)
def control_step_parallel(do_step, action, ep, ed, noise, dt, tol, max_iter, vp, vext, kinv_v, modal, keq_inv_q,
                          resid_w, kind, a, sin_a, denom, span, length, phi_mid, q, veh, step_count, status,
                          summary, rec, rec_qdd, meas, obs, reward, info, flags):
    """One control period for every sub-env, chunks of sub-envs spread over the CPU cores."""
    n_sys = q.shape[0]
    n_chunks = (n_sys + CHUNK - 1) // CHUNK
    for c in nb.prange(n_chunks):
        work = np.empty((7, q.shape[2]))
        vwork = np.empty((8, 3))
        _control_range(c * CHUNK, min(n_sys, (c + 1) * CHUNK), do_step, action, ep, ed, noise, dt, tol, max_iter,
                       vp, vext, kinv_v, modal, keq_inv_q, resid_w, kind, a, sin_a, denom, span, length, phi_mid,
                       q, veh, step_count, status, summary, rec, rec_qdd, meas, obs, reward, info, flags, work,
                       vwork)
