"""The one compiled physics kernel: Newmark incremental-iterative steps of N vehicle-guideway systems.

Unknowns per system (batch-first arrays, index b):

* modal coordinates ``q_n`` of the guideway, ``u(x, t) = sum_n q_n phi_n(x)`` (positive downward);
* vehicle DOFs ``(y1, y2, z)``: wheel-set/magnet and carriage displacements (m, downward, from static
  equilibrium) and ``z = int e dt`` with ``e = gamma0 - gamma`` the flux error (docs/model.md §5), so that
  ``z' = e``, ``z'' = -gamma'``.

Equations (residual form, all zero at the solution):

* wheel-set (Eq. 4):   r1 = m1 y1'' + cv (y1' - y2') + kv (y1 - y2) + G - p0,      G = K0 gamma^2 (Eq. 5)
* carriage  (Eq. 4):   r2 = m2 y2'' - cv (y1' - y2') - kv (y1 - y2)
* coil + PID (Eqs. 8-9, derivative term resolved exactly, docs/model.md §5):
                        r3 = (Gamma0 + Kd) z'' + Kp z' + Ki z + V_ext - R0 h gamma,
  with ``h = h0 + y1 - u(vt, t)`` the true gap under the moving magnet (this carries the convective
  term v du/dx that the paper's Eq. 10 drops); on a rough guideway ``h = h0 + y1 - u(vt, t) - r(vt)``
  with the rail irregularity r (docs/model.md §1), looked up once per step (it depends on x only). ``V_ext = V0`` with the paper's gains is the paper's
  closed loop (Eqs. 11-15); gains 0 and ``V_ext`` = the applied voltage is the env's open plant.
* modes (Eq. 23):      r_n = M_n q_n'' + C_n q_n' + K_n q_n - G phi_n(vt)  while 0 <= vt <= length;
  for a distributed magnet (``magnet.py``) phi_n(vt) is the mean of phi_n over the magnet, which also
  weights q_n in the magnet's mean deflection (the coil's gap) and the rail r its mean over the magnet.

Time integration: Newmark average acceleration (beta = 1/4, gamma = 1/2; coefficients a0..a7 of Eq. 32).
Each step is the paper's incremental-iterative scheme (Section 5.2) in residual form: the predictor starts
from a zero increment (Eq. 40), the corrector recovers velocities/accelerations from the increment
(Eqs. 30-31) and the full nonlinear internal forces, and the equilibrium check (Eq. 43) stops when

    beta_tol = sqrt(r1^2 + r2^2 + r3^2 + sum_n (r_n / int phi_n^2)^2) <= tol,

i.e. the unbalanced forces in the paper's units (N for the vehicle, V for the coil, N/m for the modal
equations as written in Eq. 23). The increments are solved with the constant effective stiffness of
Eq. 27 (modified Newton-Raphson): the beam's diagonal ``a0 M_n + a1 C_n + K_n`` and the vehicle's 3x3
``a0 [m_v] + a1 [c_v] + [k_v]`` linearised at the nominal point (``linearization.py``); the beam and the
vehicle are coupled through G inside the iterations only (as in the paper). A step that reaches
``max_iter`` unbalanced is counted as not converged.

Data (namedtuples of arrays, which numba compiles like separate arguments):

* ``Params``: solver settings, the per-system parameter rows (set when a system is configured) and the
  guideway's mode-shape constants;
* ``State``: what a step changes (modal and vehicle coordinates, step count, status, held voltage,
  summary accumulators, sensor read-out); copying it (with the per-system rows of ``Params``) copies a
  system;
* ``Records``: the recorded time histories; ``Scratch``: per-thread work rows; ``StepOutputs``: one accepted
  step's outputs, built inside the step for ``_record``;
* ``Inputs``: what one call asks (steps, record offset, and for the env: which sub-envs step, actions,
  sensor noise);
* ``Task``: the env's per-episode rows and outputs (observation / reward / info / flags), and
  ``TaskSettings`` its constants.

One call of ``run_serial`` / ``run_parallel`` is either a pure physics advance (``task`` and ``settings``
None) or one control period of the env: the physics step (``_physics_step``: advance + measure) followed
by the task (``_task_step``: ``_terminate``, ``_reward``, ``_observe``, ``_report``), all inside the one
compiled call.

This module knows nothing of Gymnasium; ``solver.py`` and ``core.py`` build its containers.

Why one file: numba's on-disk cache (``cache=True``) keys each compiled function on its own source file's
timestamp, while helpers inlined from other modules, and module constants, are frozen into the caller's
cached machine code. Every function of the compiled step therefore lives here, so that editing any of them
invalidates the cache; the only outside values it compiles in are the observation channel indices of
``observation.py`` (touch this file after changing them).
"""
from __future__ import annotations

import math
from collections import namedtuple

import numba as nb
import numpy as np

from .observation import (
    N_SENSOR_CHANNELS,
    OBS_ACC_CARRIAGE,
    OBS_ACC_WHEEL,
    OBS_CURRENT_DEV,
    OBS_FLUX_ERROR,
    OBS_GAP_DEV,
    OBS_GAP_ERROR_INTEGRAL,
    OBS_GAP_RATE,
    OBS_LAST_ACTION,
    OBS_MODAL_Q,
    OBS_NOMINAL_GAP,
    OBS_POSITION,
    OBS_SPEED,
)

# ---- containers ---------------------------------------------------------------------------------------
# (numba's parallel loops accept flat namedtuples only: no container holds another)
#: solver settings (dt_s, tol, max_iter); per-system rows (vp[b, VP_*], kinv_v[b] the vehicle's inverse
#: effective stiffness, modal[b] = (M_n, C_n, K_n), keq_inv_q[b] the inverse modal effective stiffness);
#: the guideway's mode-shape constants shared by every system: kind (0 sine, 1 symmetric), a = lambda pi,
#: sin(a) (0 for sine modes), 1 - exp(-2a), span and total length (m), phi_n at the two mid-spans
#: (2, n), 1/int phi_n^2 (1/m)
#: and the guideway irregularity tables (docs/model.md §1): irr[b, i, 0], irr[b, i, 1] = r and dr/dx at
#: x_i = irr_x0 + i dx (m, positive down; m/m; irr_x0 = 0 but for a distributed magnet), float32 and interleaved so that one lookup reads one cache line
#: most of the time (a batch's tables are tens of MB: the lookups miss the cache; float32 rounds r to
#: ~1e-10 m), irr_inv_dx = 1/dx (1/m), irr_on[b] (False: a smooth guideway, no lookup at all)
#: the magnet (docs/model.md §1, distributed magnet): quadrature offsets mag_off[k] (m, from the magnet's
#: centre, which is the vehicle position x) and weights mag_w[k] (summing to 1) of the average over its
#: length; one point at offset 0 with weight 1: the paper's point magnet; mag_exit_m: the position of the
#: centre at which the run counts as crossed (length_m + half the magnet length); mag_reach_m = max |off|
#: and the per-mode factors mag_ct[n] = sum_k w_k cos(a_n off_k / L), mag_ch[n] = sum_k w_k cosh(a_n off_k / L)
#: of the mean over a magnet that lies within one span (symmetric offsets). With a distributed
#: magnet irr[b, i, 2:4] hold the rail as the gap sensors see it (their mean; irr[b, i, 0:2] the magnet's)
Params = namedtuple("Params", "dt_s tol max_iter vp kinv_v modal keq_inv_q kind a sin_a denom span_m length_m "
                              "phi_mid resid_w irr irr_x0 irr_inv_dx irr_on mag_off mag_w mag_exit_m mag_reach_m mag_ct mag_ch")
#: q[b, (0 q, 1 q', 2 q''), n], veh[b, (0 value, 1 rate, 2 acceleration), (y1, y2, z)], step_count[b],
#: status[b], vext[b] (held V_ext), summary[b, S_*], meas[b, M_*]
State = namedtuple("State", "q veh step_count status vext summary meas")
#: rec[b, step, R_*], rec_qdd[b, step, n] (zero-length second axis: not recorded)
Records = namedtuple("Records", "rec rec_qdd")
#: rows of one thread's scratch: ``modal[W_*, n]`` and ``vehicle[V_*, (y1, y2, z)]``
Scratch = namedtuple("Scratch", "modal vehicle")
#: one accepted step's outputs (built inside the step, never passed in from Python): time t (s), magnet
#: position x (m), gap (m), beam deflection u and acceleration acc_u under the magnet, mid-span accelerations
#: mid1, mid2, coil voltage (V), equilibrium flux flux0, iterations (``_record`` writes them)
StepOutputs = namedtuple("StepOutputs", "t x gap u acc_u mid1 mid2 voltage flux0 iters")
#: n_steps solver steps per system and the first record row; for the env do_step[b] (int8: 1 a control
#: period, 0 observe only, -1 leave system b as it is), the normalised action[b] and the sensor noise[b, 5]
#: (zero rows: none)
Inputs = namedtuple("Inputs", "n_steps rec_offset do_step action noise")
#: the env's task constants (floats; see MaglevTwoSpanEnv): reward weights and scales, failure penalty,
#: loss-of-levitation factor, step limit (0: none), privileged flag (1.0/0.0) and the observation scales
TaskSettings = namedtuple("TaskSettings", (
    "gap_weight comfort_weight effort_weight failure_penalty loss_gap_factor max_steps privileged "
    "reward_gap_scale reward_clip reward_rational gap_rate_scale_s comfort_acc_m_s2 wheel_acc_m_s2 speed_scale_kmh "
    "deflection_scale_m obs_limit nominal_gap_scale_m gap_int_scale_s"))
#: per-episode rows ed[b, ED_*], and the outputs obs[b, :], reward[b], info[I_*, b], flags[F_*, b] (one row per
#: info key and flag: the vector env's info arrays are these rows, with no transpose);
#: delay[b, j, 0:5]: the ring buffer of the k + 1 latest scaled sensor channels (k = sensor_delay_steps;
#: a zero-length second axis: no delay); obs32[b, :]: the observation as float32 (what the env returns);
#: iters[b]: info's solver iterations as int64 (the vector env's ``solver_iterations``, no cast per step)
Task = namedtuple("Task", "ed obs reward info flags delay obs32 iters")

# ---- layout of the packed rows ------------------------------------------------------------------------
# vehicle parameters, vp[b, :]
(VP_M1, VP_M2, VP_CV, VP_KV, VP_K0, VP_GAMMA0, VP_R0, VP_H0, VP_FLUX0, VP_P0, VP_KP, VP_KI, VP_KD, VP_SPEED,
 VP_X0, VP_MOVING_FORCE, VP_LOSS_GAP) = range(17)
N_VP = 17
# VP_X0: position at t = 0 (m); VP_MOVING_FORCE = 1: the beam carries the constant force p0 (Fryba's
# moving-force model, for validation) and contact is not checked.
# VP_LOSS_GAP: the env's loss-of-levitation factor f (the run stops with LOST at the first solver step with
# h >= f h0, so a long control period cannot hide the loss and then cross); 0 for the paper solver (not checked).
# status codes
RUNNING, CROSSED, CONTACT, DIVERGED, LOST = 0, 1, 2, 3, 4
STATUS_NAMES = {RUNNING: "running", CROSSED: "crossed", CONTACT: "contact", DIVERGED: "diverged",
                LOST: "lost_levitation"}
# summary accumulators, summary[b, :]
(S_MIN_GAP, S_MAX_GAP_DEV, S_MAX_ACC1, S_MAX_ACC2, S_MAX_MID1, S_MAX_MID2, S_N_UNCONVERGED, S_MAX_ITER,
 S_SUM_GAP_ERR2, S_SUM_V2, S_N_STEPS, S_LAST_ITER, S_LAST_UNCONVERGED) = range(13)
N_SUMMARY = 13
# recorded channels, rec[b, step, :]  (the CSV of `maglev simulate` plus iterations)
(R_T, R_X, R_GAP, R_Y1, R_Y2, R_ACC1, R_ACC2, R_E, R_CURRENT, R_VOLTAGE, R_MID1, R_MID2, R_ITER,
 R_FLUX, R_Z, R_EDOT, R_Y1D, R_Y2D, R_U, R_ACC_U) = range(20)
N_REC = 20
# sensor read-out after each call, meas[b, :]
# M_GAP: the gap as the sensors read it; M_GAP_COIL: the magnet's mean gap, the coil's h (the same for the
# point magnet); M_IRR, M_IRR_SLOPE: the rail as the sensors see it
# (M_IRR_SENSED, M_IRR_SENSED_SLOPE: the sensors' rail at the end of a full advance, distributed magnet only)
# M_MID1, M_MID2: the guideway accelerations at the mid-spans after the call's last solver step (as the
# summary's envelope saw them; the env's info reports them after a control period without computing them again)
(M_GAP, M_GAP_RATE, M_CURRENT, M_ACC1, M_ACC2, M_FLUX, M_X, M_VOLTAGE, M_U, M_Z, M_IRR, M_IRR_SLOPE,
 M_GAP_COIL, M_IRR_SENSED, M_IRR_SENSED_SLOPE, M_MID1, M_MID2) = range(17)
N_MEAS = 17

# rows of the modal scratch ``Scratch.modal[row, n]``
W_PHI = 0    # phi_n at the magnet's position
W_DPHI = 1   # d phi_n / dx there (filled on the last step of a call only, for the gap rate)
W_Q0 = 2     # q_n at the start of the step
W_QD0 = 3    # q_n' at the start of the step
W_QDD0 = 4   # q_n'' at the start of the step
W_DQ = 5     # increment of q_n in this step (the unknown of the iterations)
W_RES = 6    # unbalanced modal force r_n of the current iterate
W_TMP = 7    # phi_n (and, in W_TMP + 1, d phi_n / dx) at one quadrature point of a distributed magnet
N_WORK = 9
# rows of the vehicle scratch ``Scratch.vehicle[row, (y1, y2, z)]``
V_Y0 = 0     # displacements at the start of the step
V_YD0 = 1    # velocities at the start of the step
V_YDD0 = 2   # accelerations at the start of the step
V_DY = 3     # increment in this step (the unknown of the iterations)
V_Y = 4      # displacements of the current iterate
V_YD = 5     # velocities of the current iterate (Eq. 31)
V_YDD = 6    # accelerations of the current iterate (Eq. 30)
V_RES = 7    # unbalanced forces (r1, r2, r3) of the current iterate
N_VWORK = 8
# columns of the vehicle DOFs
Y1, Y2, Z = 0, 1, 2

INV_PI = 1.0 / math.pi


def entry_point(dispatcher, args):
    """The compiled entry point of ``dispatcher`` for the argument types of ``args`` (already compiled).

    Calling it skips numba's type dispatch, which for namedtuple arguments runs in Python on every call
    (several microseconds, a large part of one single-env step). The caller must pass arguments of the
    same types again (same dtypes, dimensions and contiguity): the entry point does not check them.
    """
    signature = tuple(dispatcher.typeof_pyval(a) for a in args)
    return dispatcher.overloads[signature].entry_point


# ---- small expressions used in several places ---------------------------------------------------------
@nb.njit(cache=True, inline="always")
def _gap(h0, y1, u):
    """h = h0 + y1 - u: the true gap under the magnet (m), with u the guideway deflection there."""
    return h0 + y1 - u


@nb.njit(cache=True, inline="always")
def _irregularity_at(b, x, par, c):
    """(r, dr/dx) of system b's irregularity table at x (m), channels c, c + 1 (0: under the magnet, 2: as
    the gap sensors see it): linear interpolation on the uniform grid x_i = i dx, held at the end values
    outside it (docs/model.md §1; ``irregularity.interpolate``)."""
    t = par.irr
    last = t.shape[1] - 1
    u = (x - par.irr_x0) * par.irr_inv_dx
    if u <= 0.0:
        return np.float64(t[b, 0, c]), np.float64(t[b, 0, c + 1])
    i = int(u)
    if i >= last:
        return np.float64(t[b, last, c]), np.float64(t[b, last, c + 1])
    w = u - i
    r0 = np.float64(t[b, i, c]); r1 = np.float64(t[b, i + 1, c])
    s0 = np.float64(t[b, i, c + 1]); s1 = np.float64(t[b, i + 1, c + 1])
    return r0 * (1.0 - w) + r1 * w, s0 * (1.0 - w) + s1 * w


@nb.njit(cache=True, inline="always")
def _coil_voltage(v_ext, kp, ki, kd, e, z, e_dot):
    """V = V_ext + Kp e + Ki z + Kd e' (V): the coil voltage with the PID of Eq. 9 (e = gamma0 - gamma)."""
    return v_ext + kp * e + ki * z + kd * e_dot


@nb.njit(cache=True, inline="always")
def _modal_sum(coef, b, level, shapes, row):
    """sum_n coef[b, level, n] shapes[row, n]: a modal expansion (deflection or acceleration at a point)."""
    s = 0.0
    for j in range(coef.shape[2]):
        s += coef[b, level, j] * shapes[row, j]
    return s


@nb.njit(cache=True, inline="always")
def _measure(b, par, st, scr, shapes_ready):
    """Sensor values of system b now into ``st.meas``: gap, its rate along the path (u_t + v u_x), current...

    ``shapes_ready``: the scratch rows W_PHI and W_DPHI already hold phi and dphi/dx at the current
    position (left by a full ``_advance_one`` call).
    """
    vp = par.vp
    q = st.q
    veh = st.veh
    meas = st.meas
    work = scr.modal
    n = q.shape[2]
    speed = vp[b, VP_SPEED]
    x = vp[b, VP_X0] + speed * st.step_count[b] * par.dt_s
    if not shapes_ready:
        _magnet_shapes_at(x, par, work, True)
    u = _modal_sum(q, b, 0, work, W_PHI)
    du = 0.0
    for j in range(n):
        du += q[b, 1, j] * work[W_PHI, j] + speed * q[b, 0, j] * work[W_DPHI, j]
    gap = _gap(vp[b, VP_H0], veh[b, 0, Y1], u)
    gap_rate = veh[b, 1, Y1] - du
    gap_coil = gap
    irr = 0.0
    slope = 0.0
    if par.irr_on[b]:
        # the rail surface r(x) under the magnet: h -= r, h' -= v dr/dx (docs/model.md §1); after a full
        # advance its last step left them in meas (the same position: one lookup fewer per call)
        if shapes_ready:
            irr = meas[b, M_IRR]
            slope = meas[b, M_IRR_SLOPE]
        else:
            irr, slope = _irregularity_at(b, x, par, 0)
        gap_coil = gap - irr
        if par.irr.shape[2] > 2:   # a distributed magnet: the sensors see their own mean of the rail
            if shapes_ready:
                irr = meas[b, M_IRR_SENSED]
                slope = meas[b, M_IRR_SENSED_SLOPE]
            else:
                irr, slope = _irregularity_at(b, x, par, 2)
        gap -= irr
        gap_rate -= speed * slope
    flux = vp[b, VP_FLUX0] - veh[b, 1, Z]
    meas[b, M_GAP] = gap
    meas[b, M_GAP_COIL] = gap_coil
    meas[b, M_GAP_RATE] = gap_rate
    meas[b, M_IRR] = irr
    meas[b, M_IRR_SLOPE] = slope
    meas[b, M_CURRENT] = flux * gap_coil
    meas[b, M_ACC1] = veh[b, 2, Y1]
    meas[b, M_ACC2] = veh[b, 2, Y2]
    meas[b, M_FLUX] = flux
    meas[b, M_X] = x
    meas[b, M_VOLTAGE] = _coil_voltage(st.vext[b], vp[b, VP_KP], vp[b, VP_KI], vp[b, VP_KD], veh[b, 1, Z],
                                       veh[b, 0, Z], veh[b, 2, Z])
    meas[b, M_U] = u
    meas[b, M_Z] = veh[b, 0, Z]


@nb.njit(cache=True, inline="always")
def _apply_voltage(b, v_new, par, st):
    """Hold the voltage ``v_new`` from now on (zero-order hold) for system b.

    The coil DOF carries z'' = -gamma' in its state, and the trapezoidal rule averages the rates at both
    ends of a step; a voltage that jumps must therefore also restart z'' from the coil equation with the
    new voltage, or the first step of every hold would apply the mean of the old and the new voltage
    (half a step of extra delay). ``st.meas`` must hold the current gap and flux.
    """
    vp = par.vp
    veh = st.veh
    meas = st.meas
    st.vext[b] = v_new
    veh[b, 2, Z] = (vp[b, VP_R0] * meas[b, M_GAP_COIL] * meas[b, M_FLUX] - v_new - vp[b, VP_KP] * veh[b, 1, Z]
                    - vp[b, VP_KI] * veh[b, 0, Z]) / (vp[b, VP_GAMMA0] + vp[b, VP_KD])


@nb.njit(cache=True)
def apply_voltages(v_new, par, st):
    """``_apply_voltage`` for every system (``SystemBatch.advance`` with a voltage)."""
    for b in range(st.vext.shape[0]):
        _apply_voltage(b, v_new[b], par, st)


@nb.njit(cache=True, inline="always")
def _exp_small(y):
    """exp(y) for |y| < 1e-3 by its Taylor series (error below 1e-21)."""
    return 1.0 + y * (1.0 + y / 2.0 * (1.0 + y / 3.0 * (1.0 + y / 4.0 * (1.0 + y / 5.0))))


@nb.njit(cache=True, fastmath={"contract"}, inline="always")
def _shapes_at(x, gw, out, row, want_slope):
    """phi_n(x) of the mode-shape constants of ``gw`` (``Params``) into out[row] (and d phi_n/dx into out[row + 1] if
    ``want_slope``); zeros off the guideway (``_shapes_body`` without the magnet's mean)."""
    _shapes_body(x, gw, out, row, want_slope, False)


@nb.njit(cache=True, fastmath={"contract"}, inline="always")
def _shapes_body(x, gw, out, row, want_slope, mean):
    """phi_n(x) into out[row] (and d phi_n/dx into out[row + 1] if ``want_slope``); zeros off the guideway.

    ``mean``: instead the mean of phi_n over the magnet's quadrature points x + off_k, for a magnet that lies
    within one span. Each shape is there a sum of sin/cos(a xi) and sinh/cosh(a xi) terms (xi = x/L on
    the span), and the mean over symmetric offsets of sin(a (xi + d)) is sin(a xi) sum_k w_k cos(a d_k), of
    sinh(a (xi + d)) sinh(a xi) sum_k w_k cosh(a d_k): the shape at x with its trigonometric and hyperbolic
    parts scaled by ``gw.mag_ct``, ``gw.mag_ch`` (one evaluation instead of one per point).

    Rows of a 2-D scratch array rather than 1-D views: a view per call costs reference counting.

    Eight transcendental calls whatever the number of modes (the step's hot spot):
    * sine family sin(k theta), theta = pi x/L, k = 1, 2, ... (consecutive in sorted order): angle addition;
    * symmetric family, a = lambda pi with lambda = m + 1/4 + eps (m = 1, 2, ... consecutive, |eps| < 2e-4):
      sin/cos(a xi) from the rotations by m psi (psi = pi xi), psi/4 and the tiny eps psi (Taylor), and
      exp(a (xi - 1)), exp(-2 a xi) as products of powers of exp(psi - pi), exp(-2 psi) and small-argument
      series. ``tests/maglev_env/test_kernel_shapes.py`` checks it against the direct closed form.
    """
    kind = gw.kind
    a = gw.a
    sin_a = gw.sin_a
    denom = gw.denom
    span = gw.span_m
    length = gw.length_m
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
            if mean:
                ct = gw.mag_ct[j]
                out[row, j] = ct * sk
                if want_slope:
                    out[row + 1, j] = k * (ct * ck)
            else:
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
            if mean:
                ct = gw.mag_ct[j]
                ch = gw.mag_ch[j]
                out[row, j] = ct * sin_axi - ch * amp * (1.0 - e2)
                if want_slope:
                    cos_axi = base_c * cd - base_s * sd
                    out[row + 1, j] = mirror * k * (ct * cos_axi - ch * amp * (1.0 + e2))
            else:
                out[row, j] = sin_axi - amp * (1.0 - e2)
                if want_slope:
                    cos_axi = base_c * cd - base_s * sd
                    out[row + 1, j] = mirror * k * (cos_axi - amp * (1.0 + e2))


@nb.njit(cache=True, fastmath={"contract"}, inline="always")
def _magnet_shapes_at(x, gw, out, want_slope):
    """The mode shapes as the magnet centred at x sees them, into out[W_PHI] (and out[W_DPHI]): phi_n(x)
    for the point magnet; for a distributed one the average over its length by the quadrature
    ``gw.mag_off``/``gw.mag_w``, sum_k w_k phi_n(x + off_k), which is at once the modal load per unit
    force (the force spread evenly over the magnet) and the weight of q_n in the magnet's mean deflection."""
    n_q = gw.mag_off.shape[0]
    if n_q == 1:
        _shapes_at(x + gw.mag_off[0], gw, out, W_PHI, want_slope)
        return
    lo = x - gw.mag_reach_m
    hi = x + gw.mag_reach_m
    span = gw.span_m
    if lo >= 0.0 and hi <= gw.length_m and not (lo < span < hi):   # (a guideway has one or two spans)
        _shapes_body(x, gw, out, W_PHI, want_slope, True)   # within one span: the closed-form mean
        return
    n = out.shape[1]
    for j in range(n):
        out[W_PHI, j] = 0.0
        out[W_DPHI, j] = 0.0
    for k in range(n_q):
        w = gw.mag_w[k]
        _shapes_at(x + gw.mag_off[k], gw, out, W_TMP, want_slope)
        for j in range(n):
            out[W_PHI, j] += w * out[W_TMP, j]
        if want_slope:
            for j in range(n):
                out[W_DPHI, j] += w * out[W_TMP + 1, j]


# Newmark coefficients a0, a2, a3, a6, a7 of Eq. 32 with beta = 1/4, gamma = 1/2
_BETA = 0.25
_GAMMA = 0.5


@nb.njit(cache=True, fastmath={"contract"}, inline="always")
def _newmark_coefficients(dt):
    """(a0, a2, a3, a6, a7) of Eq. 32 for the average-acceleration rule (beta = 1/4, gamma = 1/2)."""
    a0 = 1.0 / (_BETA * dt * dt)
    a2 = 1.0 / (_BETA * dt)
    a3 = 1.0 / (2.0 * _BETA) - 1.0
    a6 = (1.0 - _GAMMA) * dt
    a7 = _GAMMA * dt
    return a0, a2, a3, a6, a7


@nb.njit(cache=True, fastmath={"contract"}, inline="always")
def _begin_step(b, st, scr):
    """The start of a step for system b: the state into the scratch rows, zero increments (Eq. 40)."""
    q = st.q
    veh = st.veh
    work = scr.modal
    vw = scr.vehicle
    for j in range(q.shape[2]):
        work[W_Q0, j] = q[b, 0, j]; work[W_QD0, j] = q[b, 1, j]; work[W_QDD0, j] = q[b, 2, j]
        work[W_DQ, j] = 0.0
    for i in range(3):
        vw[V_Y0, i] = veh[b, 0, i]; vw[V_YD0, i] = veh[b, 1, i]; vw[V_YDD0, i] = veh[b, 2, i]
        vw[V_DY, i] = 0.0


@nb.njit(cache=True, fastmath={"contract"}, inline="always")
def _iterate(b, co, r_irr, v_in, moving_force, par, scr):
    """The equilibrium iterations of one step of system b (Section 5.2): corrector, unbalanced forces,
    predictor, until Eq. 43 holds or ``max_iter`` is reached.

    ``co``: the Newmark coefficients; ``r_irr``: the rail irregularity under the magnet (fixed during the
    iterations); ``v_in``: the held V_ext. Returns (converged, iterations, squared residual norm); the
    accepted increments are left in the scratch rows W_DQ, V_DY and the iterate's totals in V_Y.. V_YDD.
    """
    a0, a2, a3, a6, a7 = co
    vp = par.vp
    kinv_v = par.kinv_v
    modal = par.modal
    keq_inv_q = par.keq_inv_q
    resid_w = par.resid_w
    tol = par.tol
    max_iter = par.max_iter
    work = scr.modal
    vw = scr.vehicle
    n = work.shape[1]
    m1 = vp[b, VP_M1]; m2 = vp[b, VP_M2]; cv = vp[b, VP_CV]; kv = vp[b, VP_KV]
    K0 = vp[b, VP_K0]; R0 = vp[b, VP_R0]; h0 = vp[b, VP_H0]
    flux0 = vp[b, VP_FLUX0]; p0 = vp[b, VP_P0]
    Kp = vp[b, VP_KP]; Ki = vp[b, VP_KI]
    m3 = vp[b, VP_GAMMA0] + vp[b, VP_KD]
    converged = False
    iters = 0
    norm2 = 0.0
    while True:
        # corrector: totals from the increments (Eqs. 30-31)
        for i in range(3):
            vw[V_YDD, i] = a0 * vw[V_DY, i] - a2 * vw[V_YD0, i] - a3 * vw[V_YDD0, i]
            vw[V_YD, i] = vw[V_YD0, i] + a6 * vw[V_YDD0, i] + a7 * vw[V_YDD, i]
            vw[V_Y, i] = vw[V_Y0, i] + vw[V_DY, i]
        u = 0.0   # deflection under the magnet of the current iterate q0 + dq
        for j in range(n):
            u += (work[W_Q0, j] + work[W_DQ, j]) * work[W_PHI, j]
        flux = flux0 - vw[V_YD, Z]
        G = K0 * flux * flux                      # Eq. 5 with gamma = i/h
        h = _gap(h0, vw[V_Y, Y1], u) - r_irr
        rel_d = vw[V_YD, Y1] - vw[V_YD, Y2]
        rel = vw[V_Y, Y1] - vw[V_Y, Y2]
        # equilibrium check: unbalanced forces (Eqs. 35-39)
        vw[V_RES, 0] = m1 * vw[V_YDD, Y1] + cv * rel_d + kv * rel + G - p0
        vw[V_RES, 1] = m2 * vw[V_YDD, Y2] - cv * rel_d - kv * rel
        vw[V_RES, 2] = m3 * vw[V_YDD, Z] + Kp * vw[V_YD, Z] + Ki * vw[V_Y, Z] + v_in - R0 * h * flux
        if moving_force:
            # Fryba's moving-force model: the vehicle is only a constant load p0 and stays at rest
            vw[V_RES, 0] = 0.0
            vw[V_RES, 1] = 0.0
            vw[V_RES, 2] = 0.0
        norm2 = vw[V_RES, 0] * vw[V_RES, 0] + vw[V_RES, 1] * vw[V_RES, 1] + vw[V_RES, 2] * vw[V_RES, 2]
        for j in range(n):
            qdd_j = a0 * work[W_DQ, j] - a2 * work[W_QD0, j] - a3 * work[W_QDD0, j]
            qd_j = work[W_QD0, j] + a6 * work[W_QDD0, j] + a7 * qdd_j
            work[W_RES, j] = (modal[b, 0, j] * qdd_j + modal[b, 1, j] * qd_j
                              + modal[b, 2, j] * (work[W_Q0, j] + work[W_DQ, j])
                              - (p0 if moving_force else G) * work[W_PHI, j])
            norm2 += (work[W_RES, j] * resid_w[j]) ** 2
        if norm2 <= tol * tol:                    # Eq. 43
            converged = True
            break
        if iters >= max_iter or not (norm2 < 1e300):
            break
        # predictor of the next iteration (Eqs. 33-34), constant effective stiffness (Eq. 27)
        for i in range(3):
            vw[V_DY, i] -= (kinv_v[b, i, 0] * vw[V_RES, 0] + kinv_v[b, i, 1] * vw[V_RES, 1]
                            + kinv_v[b, i, 2] * vw[V_RES, 2])
        for j in range(n):
            work[W_DQ, j] -= work[W_RES, j] * keq_inv_q[b, j]
        iters += 1
    return converged, iters, norm2


@nb.njit(cache=True, fastmath={"contract"}, inline="always")
def _commit(b, co, k_new, st, scr):
    """Accept the step of system b: modal and vehicle coordinates from the increments (Eqs. 30-31)."""
    a0, a2, a3, a6, a7 = co
    q = st.q
    veh = st.veh
    work = scr.modal
    vw = scr.vehicle
    for j in range(q.shape[2]):
        qdd_j = a0 * work[W_DQ, j] - a2 * work[W_QD0, j] - a3 * work[W_QDD0, j]
        q[b, 2, j] = qdd_j
        q[b, 1, j] = work[W_QD0, j] + a6 * work[W_QDD0, j] + a7 * qdd_j
        q[b, 0, j] = work[W_Q0, j] + work[W_DQ, j]
    for i in range(3):
        veh[b, 0, i] = vw[V_Y, i]; veh[b, 1, i] = vw[V_YD, i]; veh[b, 2, i] = vw[V_YDD, i]
    st.step_count[b] = k_new


@nb.njit(cache=True, fastmath={"contract"}, inline="always")
def _summarise(b, gap, h0, mid1, mid2, voltage, R0, flux0, converged, iters, st, scr):
    """Fold the accepted step of system b into its summary accumulators (extremes, counts, sums)."""
    summary = st.summary
    vw = scr.vehicle
    dev = abs(gap - h0)
    if gap < summary[b, S_MIN_GAP]:
        summary[b, S_MIN_GAP] = gap
    if dev > summary[b, S_MAX_GAP_DEV]:
        summary[b, S_MAX_GAP_DEV] = dev
    if abs(vw[V_YDD, Y1]) > summary[b, S_MAX_ACC1]:
        summary[b, S_MAX_ACC1] = abs(vw[V_YDD, Y1])
    if abs(vw[V_YDD, Y2]) > summary[b, S_MAX_ACC2]:
        summary[b, S_MAX_ACC2] = abs(vw[V_YDD, Y2])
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
    summary[b, S_SUM_V2] += (voltage - R0 * flux0 * h0) ** 2   # about the nominal voltage R0 i0
    summary[b, S_N_STEPS] += 1.0


@nb.njit(cache=True, fastmath={"contract"}, inline="always")
def _record(b, row, out, st, recs, scr):
    """The accepted step of system b (its outputs ``out``, a ``StepOutputs``) into record row ``row`` (nothing
    past the records' length)."""
    rec = recs.rec
    rec_qdd = recs.rec_qdd
    vw = scr.vehicle
    if row < rec.shape[1]:
        gap = out.gap
        flux0 = out.flux0
        rec[b, row, R_T] = out.t
        rec[b, row, R_X] = out.x
        rec[b, row, R_GAP] = gap
        rec[b, row, R_Y1] = vw[V_Y, Y1]
        rec[b, row, R_Y2] = vw[V_Y, Y2]
        rec[b, row, R_ACC1] = vw[V_YDD, Y1]
        rec[b, row, R_ACC2] = vw[V_YDD, Y2]
        rec[b, row, R_E] = vw[V_YD, Z]
        rec[b, row, R_CURRENT] = (flux0 - vw[V_YD, Z]) * gap
        rec[b, row, R_VOLTAGE] = out.voltage
        rec[b, row, R_MID1] = out.mid1
        rec[b, row, R_MID2] = out.mid2
        rec[b, row, R_ITER] = out.iters
        rec[b, row, R_FLUX] = flux0 - vw[V_YD, Z]
        rec[b, row, R_Z] = vw[V_Y, Z]
        rec[b, row, R_EDOT] = vw[V_YDD, Z]
        rec[b, row, R_Y1D] = vw[V_YD, Y1]
        rec[b, row, R_Y2D] = vw[V_YD, Y2]
        rec[b, row, R_U] = out.u
        rec[b, row, R_ACC_U] = out.acc_u
    if row < rec_qdd.shape[1]:
        q = st.q
        for j in range(q.shape[2]):
            rec_qdd[b, row, j] = q[b, 2, j]


@nb.njit(cache=True, inline="always")
def _status_after(norm2, gap, x, length, loss_gap, moving_force):
    """The run status after an accepted step: diverged, contact, lost levitation, crossed or running."""
    if not (norm2 < 1e300) or not (gap == gap):
        return DIVERGED
    if gap <= 0.0 and not moving_force:
        return CONTACT
    if loss_gap > 0.0 and gap >= loss_gap:
        return LOST
    if x >= length:
        return CROSSED
    return RUNNING


@nb.njit(cache=True, fastmath={"contract"}, inline="always")
def _advance_one(b, n_steps, rec_offset, par, st, recs, scr):
    """Advance system b by up to ``n_steps`` Newmark steps (fewer if it stops running).

    Per step: the mode shapes and the rail under the magnet at the step's end position, the iterations
    (``_iterate``), the accepted state (``_commit``), then the step's outputs into the summaries
    (``_summarise``), the records (``_record``) and the status (``_status_after``).

    Returns True when all ``n_steps`` ran: the last one left phi and dphi/dx at the end position in the
    scratch rows W_PHI, W_DPHI (``_measure`` then reuses them instead of evaluating the shapes again).
    """
    dt = par.dt_s
    vp = par.vp
    phi_mid = par.phi_mid
    exit_x = par.mag_exit_m
    q = st.q
    status = st.status
    work = scr.modal
    vw = scr.vehicle
    co = _newmark_coefficients(dt)
    h0 = vp[b, VP_H0]
    flux0 = vp[b, VP_FLUX0]
    Kp = vp[b, VP_KP]; Ki = vp[b, VP_KI]; Kd = vp[b, VP_KD]; speed = vp[b, VP_SPEED]
    x_start = vp[b, VP_X0]
    moving_force = vp[b, VP_MOVING_FORCE] != 0.0
    loss_gap = vp[b, VP_LOSS_GAP] * h0  # 0: not checked
    irr_on = par.irr_on[b]
    v_in = st.vext[b]

    st.summary[b, S_LAST_ITER] = 0.0
    st.summary[b, S_LAST_UNCONVERGED] = 0.0
    done = 0
    mid1 = 0.0
    mid2 = 0.0
    for s in range(n_steps):
        if status[b] != RUNNING:
            break
        done += 1
        k_new = st.step_count[b] + 1
        t_new = k_new * dt
        x = x_start + speed * t_new
        _magnet_shapes_at(x, par, work, s == n_steps - 1)
        # the rail irregularity under the magnet at the end of the step: fixed during the iterations
        # (it depends on x = vt only); 0.0 on a smooth guideway, where h - 0.0 == h exactly
        r_irr = 0.0
        if irr_on:
            r_irr, slope_irr = _irregularity_at(b, x, par, 0)
            if s == n_steps - 1:   # for _measure after the call (shapes_ready)
                st.meas[b, M_IRR] = r_irr
                st.meas[b, M_IRR_SLOPE] = slope_irr
                if par.irr.shape[2] > 2:   # the sensors' channels of the same (cached) table rows
                    r_sen, slope_sen = _irregularity_at(b, x, par, 2)
                    st.meas[b, M_IRR_SENSED] = r_sen
                    st.meas[b, M_IRR_SENSED_SLOPE] = slope_sen
        _begin_step(b, st, scr)
        converged, iters, norm2 = _iterate(b, co, r_irr, v_in, moving_force, par, scr)
        _commit(b, co, k_new, st, scr)

        u = _modal_sum(q, b, 0, work, W_PHI)
        acc_u = _modal_sum(q, b, 2, work, W_PHI)
        mid1 = _modal_sum(q, b, 2, phi_mid, 0)
        mid2 = _modal_sum(q, b, 2, phi_mid, 1)
        gap = _gap(h0, vw[V_Y, Y1], u) - r_irr
        voltage = _coil_voltage(v_in, Kp, Ki, Kd, vw[V_YD, Z], vw[V_Y, Z], vw[V_YDD, Z])
        _summarise(b, gap, h0, mid1, mid2, voltage, vp[b, VP_R0], flux0, converged, iters, st, scr)
        _record(b, rec_offset + s, StepOutputs(t_new, x, gap, u, acc_u, mid1, mid2, voltage, flux0, iters), st, recs,
                scr)
        code = _status_after(norm2, gap, x, exit_x, loss_gap, moving_force)
        if code != RUNNING:
            status[b] = code
    if done == 0:   # no step ran (the run had ended): the mid-span accelerations of the state as it is
        mid1 = _modal_sum(q, b, 2, phi_mid, 0)
        mid2 = _modal_sum(q, b, 2, phi_mid, 1)
    st.meas[b, M_MID1] = mid1
    st.meas[b, M_MID2] = mid2
    return done > 0 and done == n_steps


@nb.njit(cache=True, inline="always")
def _physics_step(b, n_steps, rec_offset, par, st, recs, scr):
    """The physics of one call for system b: up to ``n_steps`` solver steps, then the sensor read-out."""
    shapes_ready = _advance_one(b, n_steps, rec_offset, par, st, recs, scr)
    _measure(b, par, st, scr, shapes_ready)


# ---- the env's task: observation, reward, episode end (one control period) -----------------------------
# per-sub-env episode data, ed[b, :]
# (ED_SAT_STEPS: the episode's control periods with the action at its limit, |a| >= 1: the supply saturated)
ED_V0, ED_DV, ED_H0, ED_I0, ED_FLUX0_NOM, ED_SPEED_KMH, ED_LAST_ACTION, ED_STEPS, ED_GAP_INT, ED_SAT_STEPS = range(10)
N_ED = 10
# info values, info[:, b]
(I_GAP, I_GAP_RATE, I_CURRENT, I_ACC2, I_ACC1, I_X, I_SPEED, I_ITER, I_CONVERGED, I_Y1, I_Y2, I_FLUX_ERR,
 I_MID1, I_MID2, I_EP_MID1, I_EP_MID2, I_VOLTAGE, I_IRR, I_DV, I_SAT_STEPS) = range(20)
N_INFO = 20
INFO_KEYS = ("gap_m", "gap_rate_m_s", "current_A", "acc_carriage_m_s2", "acc_wheel_m_s2", "x_m", "speed_kmh",
             "solver_iterations", "solver_converged", "y1_m", "y2_m", "flux_error", "mid1_acc_m_s2",
             "mid2_acc_m_s2", "episode_max_mid1_acc_m_s2", "episode_max_mid2_acc_m_s2", "voltage_V",
             "irregularity_m", "delta_v_max_V", "episode_saturated_steps")
N_SENSORS = N_SENSOR_CHANNELS  # the sensor channels of the observation (gap, gap rate, current, accelerations)
# flags[:, b]
# (F_CONVERGED: every solver step of the period met the tolerance, info's solver_converged as a bool row)
F_TERMINATED, F_TRUNCATED, F_CROSSED, F_CONTACT, F_LOST, F_DIVERGED, F_CONVERGED = range(7)
N_FLAGS = 7


@nb.njit(cache=True, inline="always")
def _apply_action(b, action, par, st, task):
    """Saturate sub-env b's normalised action to [-1, 1] and hold V = V0 + a delta_v_max (zero-order hold)."""
    ed = task.ed
    act = min(1.0, max(-1.0, action))
    _apply_voltage(b, ed[b, ED_V0] + act * ed[b, ED_DV], par, st)
    if abs(action) >= 1.0:
        ed[b, ED_SAT_STEPS] += 1.0
    ed[b, ED_LAST_ACTION] = act
    ed[b, ED_STEPS] += 1.0


@nb.njit(cache=True, inline="always")
def _terminate(b, gap, h0, st, task, s):
    """Episode-end flags of sub-env b into ``task.flags``; returns True on a failure (contact, loss,
    divergence). ``s``: the ``TaskSettings``."""
    flags = task.flags
    status = st.status[b]
    crossed = status == CROSSED
    contact = status == CONTACT or gap <= 0.0
    diverged = status == DIVERGED
    lost = status == LOST or gap >= s.loss_gap_factor * h0
    failed = contact or diverged or lost
    terminated = crossed or failed
    truncated = (s.max_steps > 0.0 and task.ed[b, ED_STEPS] >= s.max_steps) and not terminated
    flags[F_TERMINATED, b] = terminated
    flags[F_TRUNCATED, b] = truncated
    flags[F_CROSSED, b] = crossed
    flags[F_CONTACT, b] = contact
    flags[F_LOST, b] = lost and not contact
    flags[F_DIVERGED, b] = diverged
    return failed


@nb.njit(cache=True, inline="always")
def _reward(b, gap, h0, failed, st, task, s):
    """Reward of sub-env b (see MaglevTwoSpanEnv): bounded per step, the failure penalty instead on failure."""
    act = task.ed[b, ED_LAST_ACTION]
    gap_term = min(((gap - h0) / (s.reward_gap_scale * h0)) ** 2, s.reward_clip)
    comfort_term = min((st.meas[b, M_ACC2] / s.comfort_acc_m_s2) ** 2, s.reward_clip)
    cost = s.gap_weight * gap_term + s.comfort_weight * comfort_term
    # rational form 1 / (1 + cost): = 1 - cost to first order (aligned with J near a good controller), and in
    # (0, 1] however far off, so that holding on is always worth more than failing early; linear form 1 - cost
    r = (1.0 / (1.0 + cost) if s.reward_rational != 0.0 else 1.0 - cost) - s.effort_weight * act * act
    task.reward[b] = -s.failure_penalty if failed else r


@nb.njit(cache=True, inline="always")
def _sense(b, gap, h0, stepped, st, task, s):
    """The scaled sensor channels of sub-env b as the controller sees them, into ``task.obs[b, 0:N_SENSORS]``
    (before noise and saturation): now, or with ``sensor_delay_steps`` k > 0 (``task.delay`` of length
    k + 1) those of k control periods ago. The buffer slot of period n is n mod (k + 1); an observe-only
    call on a fresh episode (step count 0) fills every slot with the initial read-out, so the first k
    observations repeat it; one on a running episode shows the same delayed values again and writes
    nothing."""
    ed = task.ed
    obs = task.obs
    meas = st.meas
    obs[b, OBS_GAP_DEV] = (gap - h0) / h0
    obs[b, OBS_GAP_RATE] = meas[b, M_GAP_RATE] * s.gap_rate_scale_s / h0
    obs[b, OBS_CURRENT_DEV] = (meas[b, M_CURRENT] - ed[b, ED_I0]) / ed[b, ED_I0]
    obs[b, OBS_ACC_CARRIAGE] = meas[b, M_ACC2] / s.comfort_acc_m_s2
    obs[b, OBS_ACC_WHEEL] = meas[b, M_ACC1] / s.wheel_acc_m_s2
    buf = task.delay
    slots = buf.shape[1]
    if slots > 0:
        steps = int(ed[b, ED_STEPS])
        if steps == 0:
            for j in range(slots):
                for c in range(N_SENSORS):
                    buf[b, j, c] = obs[b, c]
        else:
            # period n: the newest read-out into slot n mod (k + 1), the oldest, of period n - k, out of
            # slot (n + 1) mod (k + 1)
            if stepped:
                new = steps % slots
                for c in range(N_SENSORS):
                    buf[b, new, c] = obs[b, c]
            old = (steps + 1) % slots
            for c in range(N_SENSORS):
                obs[b, c] = buf[b, old, c]


@nb.njit(cache=True, inline="always")
def _observe(b, gap, h0, noise, par, st, task, s):
    """Observation of sub-env b (``observation.py``): scaled to O(1) and saturated like a sensor.

    ``task.obs[b, 0:N_SENSORS]`` already holds the (delayed) sensor channels of ``_sense``."""
    ed = task.ed
    obs = task.obs
    meas = st.meas
    q = st.q
    modal = par.modal
    lim = s.obs_limit
    if noise.shape[0] > 0:   # noise[b, c] on the sensor channel c (0 .. N_SENSORS - 1)
        for c in range(N_SENSORS):
            obs[b, c] = obs[b, c] + noise[b, c]
    obs[b, OBS_POSITION] = meas[b, M_X] / par.length_m
    obs[b, OBS_SPEED] = ed[b, ED_SPEED_KMH] / s.speed_scale_kmh
    obs[b, OBS_LAST_ACTION] = ed[b, ED_LAST_ACTION]
    obs[b, OBS_NOMINAL_GAP] = h0 / s.nominal_gap_scale_m
    obs[b, OBS_GAP_ERROR_INTEGRAL] = ed[b, ED_GAP_INT] / s.gap_int_scale_s
    if s.privileged != 0.0:
        n = q.shape[2]
        obs[b, OBS_FLUX_ERROR] = _flux_error(b, st, task)
        for j in range(n):
            obs[b, OBS_MODAL_Q + j] = q[b, 0, j] / s.deflection_scale_m
            obs[b, OBS_MODAL_Q + n + j] = q[b, 1, j] / (s.deflection_scale_m
                                                         * math.sqrt(modal[b, 2, j] / modal[b, 0, j]))
    out = task.obs32
    for k in range(obs.shape[1]):
        v = min(lim, max(-lim, obs[b, k]))
        obs[b, k] = v
        out[b, k] = v   # rounded to float32 as numpy's astype rounds


@nb.njit(cache=True, inline="always")
def _flux_error(b, st, task):
    """(gamma0 - gamma)/gamma0 of sub-env b against its vehicle's nominal flux."""
    flux0 = task.ed[b, ED_FLUX0_NOM]
    return (flux0 - st.meas[b, M_FLUX]) / flux0


@nb.njit(cache=True, inline="always")
def _report(b, gap, stepped, par, st, task):
    """The info values of sub-env b into ``task.info`` (keys ``INFO_KEYS``) and its convergence flag; after a
    control period (``stepped``) the mid-span accelerations are those its physics step left in ``st.meas``."""
    info = task.info
    meas = st.meas
    summary = st.summary
    phi_mid = par.phi_mid
    info[I_GAP, b] = gap
    info[I_GAP_RATE, b] = meas[b, M_GAP_RATE]
    info[I_CURRENT, b] = meas[b, M_CURRENT]
    info[I_ACC2, b] = meas[b, M_ACC2]
    info[I_ACC1, b] = meas[b, M_ACC1]
    info[I_X, b] = meas[b, M_X]
    info[I_SPEED, b] = task.ed[b, ED_SPEED_KMH]
    info[I_ITER, b] = summary[b, S_LAST_ITER]
    task.iters[b] = np.int64(summary[b, S_LAST_ITER])
    converged = summary[b, S_LAST_UNCONVERGED] == 0.0
    info[I_CONVERGED, b] = 1.0 if converged else 0.0
    task.flags[F_CONVERGED, b] = converged
    info[I_Y1, b] = st.veh[b, 0, Y1]
    info[I_Y2, b] = st.veh[b, 0, Y2]
    info[I_FLUX_ERR, b] = _flux_error(b, st, task)
    if stepped:
        info[I_MID1, b] = meas[b, M_MID1]
        info[I_MID2, b] = meas[b, M_MID2]
    else:
        info[I_MID1, b] = _modal_sum(st.q, b, 2, phi_mid, 0)
        info[I_MID2, b] = _modal_sum(st.q, b, 2, phi_mid, 1)
    info[I_EP_MID1, b] = summary[b, S_MAX_MID1]
    info[I_EP_MID2, b] = summary[b, S_MAX_MID2]
    info[I_VOLTAGE, b] = st.vext[b]
    info[I_IRR, b] = meas[b, M_IRR]
    info[I_DV, b] = task.ed[b, ED_DV]
    info[I_SAT_STEPS, b] = task.ed[b, ED_SAT_STEPS]


@nb.njit(cache=True, inline="always")
def _task_step(b, stepped, inp, par, st, task, settings):
    """The task of one control period for sub-env b, after its physics step: sensor read-out (delayed),
    gap-error integral, episode end, reward, observation, info."""
    h0 = task.ed[b, ED_H0]
    gap = st.meas[b, M_GAP]
    _sense(b, gap, h0, stepped, st, task, settings)
    if stepped:
        # the controller-side integral of the measured (delayed) gap error (what gap-pid keeps as memory)
        task.ed[b, ED_GAP_INT] += task.obs[b, OBS_GAP_DEV] * inp.n_steps * par.dt_s
    failed = _terminate(b, gap, h0, st, task, settings)
    _reward(b, gap, h0, failed, st, task, settings)
    _observe(b, gap, h0, inp.noise, par, st, task, settings)
    _report(b, gap, stepped, par, st, task)


# ---- the one range function and its two drivers ---------------------------------------------------------
CHUNK = 16  # systems per scratch allocation in the parallel driver (small: a batch of 64 still spans both cores)

# Why ``_run_range`` is compiled with ``_nrt=False`` (numba's switch for its reference-counted memory
# manager): with it on, every inlined call of the helpers above increments and decrements the reference
# count of each array it is handed (the refcount pruner cannot remove them across the solver's loops),
# which cost as much as a solver step, and more when both cores touch the same counters. The range
# function allocates nothing (the drivers hand it its scratch rows), so it needs no memory manager; the
# drivers keep it and call it once per chunk of systems.


@nb.njit(cache=True, _nrt=False)
def _run_range(lo, hi, inp, par, st, recs, task, settings, scr):
    """One call for systems lo..hi-1: the physics advance alone (``task`` None) or the env's control period
    with the ``TaskSettings`` ``settings`` (``inp.do_step[b]`` > 0: a control period, 0: observe only, < 0:
    left as it is, its state and outputs untouched)."""
    for b in range(lo, hi):
        if task is None:
            _physics_step(b, inp.n_steps, inp.rec_offset, par, st, recs, scr)
        else:
            mode = inp.do_step[b]
            if mode < 0:
                continue
            stepped = mode > 0
            if stepped:
                _apply_action(b, inp.action[b], par, st, task)
                _physics_step(b, inp.n_steps, inp.rec_offset, par, st, recs, scr)
            else:
                _measure(b, par, st, scr, False)
            _task_step(b, stepped, inp, par, st, task, settings)


@nb.njit(cache=True, inline="always")
def _new_scratch(n_modes):
    return Scratch(np.empty((N_WORK, n_modes)), np.empty((N_VWORK, 3)))


@nb.njit(cache=True, inline="always")
def _first_bad_action(inp, task, n_sys):
    """-1, or the first system whose control period (``do_step`` > 0) has an action that is not finite: the
    env's check of its actions, made here before any system is touched (one pass over what the call reads
    anyway instead of two NumPy reductions in Python, docs/performance_env.md)."""
    if task is None:
        return -1
    for b in range(n_sys):
        if inp.do_step[b] > 0 and not np.isfinite(inp.action[b]):
            return b
    return -1


@nb.njit(cache=True)
def run_serial(inp, par, st, recs, task, settings):
    """``_run_range`` over every system, one after another (no thread start-up cost). Returns -1, or (nothing
    run) the first system given a non-finite action (``_first_bad_action``)."""
    bad = _first_bad_action(inp, task, st.q.shape[0])
    if bad >= 0:
        return bad
    # lo as a run-time int64 (a literal 0 would compile _run_range a second time, for Literal[int](0), beside the
    # parallel driver's int64 one: one specialisation, ~25-40 s of a cold start, serves both drivers)
    _run_range(st.q.shape[0] * 0, st.q.shape[0], inp, par, st, recs, task, settings, _new_scratch(st.q.shape[2]))
    return -1


@nb.njit(cache=True, parallel=True)
def run_parallel(inp, par, st, recs, task, settings):
    """``_run_range`` over chunks of ``CHUNK`` systems spread over the CPU cores; returns as ``run_serial``."""
    n_sys = st.q.shape[0]
    bad = _first_bad_action(inp, task, n_sys)
    if bad >= 0:
        return bad
    n_chunks = (n_sys + CHUNK - 1) // CHUNK
    for c in nb.prange(n_chunks):
        _run_range(c * CHUNK, min(n_sys, (c + 1) * CHUNK), inp, par, st, recs, task, settings,
                   _new_scratch(st.q.shape[2]))
    return -1
