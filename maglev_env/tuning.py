"""Ziegler-Nichols tuning of the paper's PID as the paper does it (Section 6.1-6.2, docs/model.md §5).

K_cr is the smallest proportional gain (Ki = Kd = 0) for which the vehicle crosses the whole guideway with
h > 0 at every step: a log-spaced scan of Kp, then a k-section of the first failing -> passing transition
(the pass/fail map is not monotone at every speed, so the *first* transition is refined). Every
candidate gain of every (vehicle, speed) pair is one system of a single batched solver call.

T_cr is read off e(t) at K_cr as the paper reads it off its Fig. 3: the mean spacing of successive extrema
of the same kind (extrema of less than 5% of e's range in prominence ignored); with one maximum and one
minimum only, twice their spacing; with fewer, T_cr = L/v (reported as ``T_cr_source = "L/v"``).
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np
from scipy.signal import find_peaks

from .params import (
    GuidewayParams,
    ParameterError,
    SolverParams,
    VehicleParams,
    load_guideway,
    load_solver,
    load_vehicle,
    speed_m_s,
)
from .solver import simulate, simulate_batch

KP_SCAN = np.logspace(-2, 4, 49)   # V m/A; K_cr of both paper vehicles lies in 1..100 at 100-450 km/h
KP_SCAN_LOW = np.logspace(-6, -2, 17)[:-1]  # second scan where Kp = 0 fails but KP_SCAN[0] crosses
NO_KP_CROSSES = "no Kp in the scanned range lets the vehicle cross (the guideway's dynamic deflection exceeds h0)"
ZERO_GAIN_CROSSES = "the vehicle crosses even with Kp = 0 (2L/v is shorter than the magnet's open-loop fall): no K_cr"
REFINE_POINTS = 15                  # interior points per k-section round
REFINE_ROUNDS = 3                   # bracket ratio shrinks to 10^(0.125 / 16^3)
PROMINENCE_FRACTION = 0.05


@dataclass(frozen=True)
class ZNResult:
    """Z-N tuning of one vehicle at one speed. Gains in V m/A, V/A, V s m/A; T_cr in s."""

    vehicle: str
    speed_kmh: float
    K_cr: float
    T_cr: float
    T_cr_source: str  # "extrema", "L/v", or "infeasible" (no Kp crosses: see tune_many)
    Kp: float
    Ki: float
    Kd: float
    reason: str = ""  # why an infeasible case has no K_cr (NO_KP_CROSSES or ZERO_GAIN_CROSSES)

    @property
    def feasible(self) -> bool:
        return self.T_cr_source != "infeasible"

    @property
    def gains(self) -> tuple[float, float, float]:
        return (self.Kp, self.Ki, self.Kd)

    def as_dict(self) -> dict:
        return asdict(self)


def zn_gains(k_cr: float, t_cr: float) -> tuple[float, float, float]:
    """Ziegler-Nichols PID rule (paper Section 6.1): Kp = 0.6 K_cr, Ki = 1.2 K_cr/T_cr, Kd = K_cr T_cr/8."""
    return 0.6 * k_cr, 1.2 * k_cr / t_cr, k_cr * t_cr / 8.0


def critical_period(t_s: np.ndarray, e: np.ndarray, span_length_m: float, speed_m_s: float) -> tuple[float, str]:
    """T_cr from the e(t) record (see the module docstring); returns (T_cr, source)."""
    e = np.asarray(e, dtype=float)
    span = float(np.ptp(e)) if e.size else 0.0
    if span > 0.0:
        prominence = PROMINENCE_FRACTION * span
        maxima, _ = find_peaks(e, prominence=prominence)
        minima, _ = find_peaks(-e, prominence=prominence)
        spacings = [np.diff(t_s[idx]) for idx in (maxima, minima) if idx.size >= 2]
        if spacings:
            return float(np.mean(np.concatenate(spacings))), "extrema"
        if maxima.size == 1 and minima.size == 1:
            return float(2.0 * abs(t_s[maxima[0]] - t_s[minima[0]])), "extrema"
    return span_length_m / speed_m_s, "L/v"


def _passes(summaries: list[dict]) -> np.ndarray:
    return np.array([s["crossed"] and s["min_gap"] > 0.0 for s in summaries])


def _scan(vehicles, speeds_kmh, grid, guideway, solver) -> np.ndarray:
    """(cases, gains) pass/fail map of every case at every gain of ``grid``, in one batched call."""
    _, summ = simulate_batch([v for v in vehicles for _ in grid], [s for s in speeds_kmh for _ in grid],
                             [(kp, 0.0, 0.0) for _ in range(len(vehicles)) for kp in grid], guideway, solver)
    return _passes(summ).reshape(len(vehicles), len(grid))


def tune_many(vehicles: Sequence[VehicleParams | str], speeds_kmh: Sequence[float],
              guideway: GuidewayParams | None = None, solver: SolverParams | None = None,
              refuse_untunable: bool = False) -> list[ZNResult]:
    """Z-N tuning for every (vehicle, speed) pair given as two equal-length lists, all in batches.

    A pair at which the vehicle crosses with Kp = 0 has no critical gain: reported as infeasible
    (``ZERO_GAIN_CROSSES``), or, with ``refuse_untunable`` (``maglev tune``), refused before the search with a
    ParameterError naming the speeds the vehicle can be tuned at (``refuse_untunable_speeds``)."""
    if len(vehicles) != len(speeds_kmh):
        raise ParameterError("vehicles and speeds_kmh must have the same length")
    guideway = guideway or load_guideway()
    solver = solver or load_solver()
    vehicles = [load_vehicle(v) if isinstance(v, str) else v for v in vehicles]
    n_cases = len(vehicles)
    check_tune_memory(speeds_kmh, guideway, solver)
    if refuse_untunable:
        refuse_untunable_speeds(vehicles, speeds_kmh, guideway, solver)
    # 1. scan: every case x every grid gain in one call, Kp = 0 included (column 0)
    grid = np.concatenate([[0.0], KP_SCAN])
    ok = _scan(vehicles, speeds_kmh, grid, guideway, solver)
    low, high = np.full(n_cases, np.nan), np.full(n_cases, np.nan)
    reasons = [""] * n_cases
    below = [c for c in range(n_cases) if ok[c, 1] and not ok[c, 0]]  # K_cr under the scan's smallest gain
    if below:
        fine = np.concatenate([[0.0], KP_SCAN_LOW, KP_SCAN[:1]])
        ok_fine = _scan([vehicles[c] for c in below], [speeds_kmh[c] for c in below], fine, guideway, solver)
    for c in range(n_cases):
        passing = np.flatnonzero(ok[c])
        if passing.size == 0:
            # Physically possible: with flux-only feedback a high gain holds G ~ p0 and the magnet does not
            # follow the rail, so when the guideway's dynamic deflection under the load exceeds h0 (MG-1,
            # h0 = 10 mm, above ~410 km/h) no Kp crosses. Reported as infeasible, never papered over.
            reasons[c] = NO_KP_CROSSES
            continue
        if passing[0] == 0:
            # Kp = 0 crosses: at high speed (MG-2 above ~575 km/h, MG-1 above ~950 km/h) the crossing, 2L/v, is
            # shorter than the magnet's open-loop fall, so there is no critical gain (K_cr = 0) and Z-N has
            # nothing to tune. Reported as infeasible with its own reason.
            reasons[c] = ZERO_GAIN_CROSSES
            continue
        row, scan = (ok_fine[below.index(c)], fine) if c in below else (ok[c], grid)
        first = int(np.flatnonzero(row)[0])
        low[c], high[c] = (scan[first - 1] if first > 1 else scan[first] * 1e-3), scan[first]
    # 2. k-section of the first failing -> passing bracket, all cases together
    feasible = np.flatnonzero(np.isfinite(high))
    for _ in range(REFINE_ROUNDS if feasible.size else 0):
        frac = np.arange(1, REFINE_POINTS + 1) / (REFINE_POINTS + 1)
        lo, hi = low[feasible], high[feasible]
        pts = np.exp(np.log(lo)[:, None] + np.log(hi / lo)[:, None] * frac[None, :])
        _, summ = simulate_batch([vehicles[c] for c in feasible for _ in frac],
                                 [speeds_kmh[c] for c in feasible for _ in frac],
                                 [(kp, 0.0, 0.0) for kp in pts.ravel()], guideway, solver)
        ok = _passes(summ).reshape(feasible.size, frac.size)
        for row, c in enumerate(feasible):
            candidates = np.concatenate([[low[c]], pts[row], [high[c]]])
            flags = np.concatenate([[False], ok[row], [True]])
            first = int(np.argmax(flags))
            low[c], high[c] = candidates[first - 1], candidates[first]
    # 3. T_cr from e(t) at K_cr, and the gains
    results = []
    for c in range(n_cases):
        if not np.isfinite(high[c]):
            nan = float("nan")
            results.append(ZNResult(vehicles[c].name, float(speeds_kmh[c]), nan, nan, "infeasible", nan, nan, nan,
                                    reasons[c]))
            continue
        k_cr = float(high[c])
        run = simulate(vehicles[c], speeds_kmh[c], (k_cr, 0.0, 0.0), guideway, solver)
        t_cr, source = critical_period(run.columns["t"], run.columns["e"], guideway.span_length_m,
                                       speeds_kmh[c] / 3.6)
        kp, ki, kd = zn_gains(k_cr, t_cr)
        results.append(ZNResult(vehicles[c].name, float(speeds_kmh[c]), k_cr, t_cr, source, kp, ki, kd))
    return results


def check_tune_memory(speeds_kmh: Sequence[float], guideway: GuidewayParams, solver: SolverParams) -> None:
    """Tuning records one crossing per case (step 3): refuse a speed/dt whose time history cannot fit, before any
    simulation (``check_record_memory``'s ParameterError)."""
    from .kernel import N_REC
    from .solver import check_record_memory, crossing_steps

    for s in speeds_kmh:
        check_record_memory(1, crossing_steps(guideway.length_m, speed_m_s(s), solver.time_step_s), N_REC,
                            float(s), solver.time_step_s)


def zero_gain_crossing(vehicles: Sequence[VehicleParams], speeds_kmh: Sequence[float],
                       guideway: GuidewayParams | None = None, solver: SolverParams | None = None) -> np.ndarray:
    """Whether each (vehicle, speed) crosses with Kp = 0 (no feedback): then Z-N has no critical gain to find."""
    guideway = guideway or load_guideway()
    solver = solver or load_solver()
    _, summ = simulate_batch(list(vehicles), [float(s) for s in speeds_kmh], [(0.0, 0.0, 0.0)] * len(vehicles),
                             guideway, solver)
    return _passes(summ)


def zero_gain_speed_kmh(vehicle: VehicleParams, crossing_kmh: float, guideway: GuidewayParams | None = None,
                        solver: SolverParams | None = None, failing_kmh: float = 100.0, tol_kmh: float = 1.0) -> float:
    """The lowest speed (to ``tol_kmh``) at which ``vehicle`` crosses with Kp = 0, by bisection between a speed
    where the uncontrolled magnet falls (``failing_kmh``) and ``crossing_kmh``, where it crosses: Z-N tuning takes
    the speeds below it. 0 if the magnet crosses at ``failing_kmh`` too."""
    lo, hi = float(failing_kmh), float(crossing_kmh)
    if zero_gain_crossing([vehicle], [lo], guideway, solver)[0]:
        return 0.0
    while hi - lo > tol_kmh:
        mid = 0.5 * (lo + hi)
        if zero_gain_crossing([vehicle], [mid], guideway, solver)[0]:
            hi = mid
        else:
            lo = mid
    return hi


def refuse_untunable_speeds(vehicles: Sequence[VehicleParams], speeds_kmh: Sequence[float], guideway: GuidewayParams,
                            solver: SolverParams) -> None:
    """ParameterError naming ``speed_kmh`` for the first (vehicle, speed) that crosses with Kp = 0, with the speeds
    the vehicle can be tuned at (``zero_gain_speed_kmh``: by bisection on this guideway and solver)."""
    crosses = zero_gain_crossing(vehicles, speeds_kmh, guideway, solver)
    for vehicle, speed, bad in zip(vehicles, speeds_kmh, crosses):
        if bad:
            limit = zero_gain_speed_kmh(vehicle, speed, guideway, solver)
            allowed = f"below {limit:.0f} km/h" if limit > 0 else "none on this guideway"
            raise ParameterError(f"speed_kmh: {vehicle.name} at {float(speed):g} km/h crosses with Kp = 0 (the "
                                 f"crossing is shorter than the magnet's open-loop fall), so Z-N has no critical gain "
                                 f"to find; the speeds {vehicle.name} can be tuned at: {allowed}")


def tune(vehicle: VehicleParams | str = "MG-1", speed_kmh: float = 150.0, guideway: GuidewayParams | None = None,
         solver: SolverParams | None = None) -> ZNResult:
    """Z-N tuning of one vehicle at one speed (the ``maglev tune`` command)."""
    return tune_many([vehicle], [speed_kmh], guideway, solver)[0]
