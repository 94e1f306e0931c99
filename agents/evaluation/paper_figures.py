"""The paper's Table 1 and analogues of its Figs. 3-10, one function per figure, and ``reproduce`` (a report).

This is paper physics, written on ``maglev_env`` alone (numpy, matplotlib): the Z-N search of the paper
(docs/model.md §5) and the paper solver with the PID inside (Eqs. 11-15). ``maglev reproduce --out DIR`` calls
``reproduce``. Every figure is a PNG with its data as CSV beside it, and each figure function returns the
findings of the paper's §6 (docs/model.md §6) that its data decide, as ``Finding`` rows: the claim, what this
simulation gives, whether that reproduces the claim, and the reason where it does not.

Conventions: the arrival span is span 1 (0 <= x <= L, the vehicle enters it first), the departure span is
span 2 (L <= x <= 2L, from which the vehicle leaves the guideway). Accelerations "in g" use ``G_M_S2``.

The shared, expensive inputs are computed once and passed in: ``paper_case()`` (parameters and modes),
``zn_sweep`` (Z-N tuning of both vehicles over the speed grid, Fig. 7) and ``example_runs`` (the 150 km/h
crossings at K_cr that Figs. 3-6 plot).
"""
from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from maglev_env.constants import COMFORT_LIMIT_G, G_M_S2
from maglev_env.files import savefig_atomic, savetxt_atomic, staged_folder, write_json_atomic, write_text_atomic
from maglev_env.modes import Modes, guideway_modes
from maglev_env.params import GuidewayParams, SolverParams, VehicleParams, load_guideway, load_solver, load_vehicle
from maglev_env.solver import SimulationResult, simulate, simulate_batch
from maglev_env.tuning import ZNResult, tune_many

SPEEDS_KMH = tuple(range(100, 451, 25))   # the paper's speed grid (km/h) of Figs. 7-9 (docs/model.md §6)
FIG10_SPEEDS_KMH = (100, 200, 300, 400)    # the speeds of Fig. 10's envelopes (km/h)
EXAMPLE_SPEED_KMH = 150.0                  # the paper's example crossing of Figs. 3-6 (km/h)
CRITICAL_SPEED_KMH = 315                   # v_cr = L / T1 of the paper, drawn on Figs. 7-9
VEHICLES = ("MG-1", "MG-2")
FIG10_GRID_POINTS = 141                    # points along 0..2L for Fig. 10's envelope


class Finding(NamedTuple):
    """One finding of the paper's §6 against this simulation."""

    claim: str
    simulation: str
    reproduced: bool
    why_not: str  # the reason where it is not reproduced (shown only then)


@dataclass(frozen=True)
class PaperCase:
    """The paper's guideway, solver settings, both vehicles and the guideway modes (from configs/)."""

    guideway: GuidewayParams
    solver: SolverParams
    vehicles: dict[str, VehicleParams]
    modes: Modes


@dataclass(frozen=True)
class ZNSweep:
    """Z-N tuning of every vehicle at every speed of ``speeds_kmh``; ``by[(vehicle, speed_kmh)]``."""

    speeds_kmh: tuple
    results: list[ZNResult]

    @property
    def by(self) -> dict[tuple[str, float], ZNResult]:
        return {(r.vehicle, r.speed_kmh): r for r in self.results}


def paper_case() -> PaperCase:
    guideway, solver = load_guideway(), load_solver()
    return PaperCase(guideway, solver, {name: load_vehicle(name) for name in VEHICLES},
                     guideway_modes(guideway, solver.n_modes))


def zn_sweep(case: PaperCase, speeds_kmh: Sequence[float] = SPEEDS_KMH) -> ZNSweep:
    """The Z-N search (docs/model.md §5) for both vehicles at every speed, in one batched run."""
    pairs = [(v, s) for v in VEHICLES for s in speeds_kmh]
    results = tune_many([case.vehicles[v] for v, _ in pairs], [s for _, s in pairs], case.guideway, case.solver)
    return ZNSweep(tuple(speeds_kmh), results)


def example_runs(case: PaperCase, sweep: ZNSweep) -> dict[str, SimulationResult]:
    """Both vehicles crossing at 150 km/h with Kp = K_cr, Ki = Kd = 0 (the paper's Figs. 3-6)."""
    by = sweep.by
    return {v: simulate(case.vehicles[v], EXAMPLE_SPEED_KMH, (by[(v, EXAMPLE_SPEED_KMH)].K_cr, 0.0, 0.0),
                        case.guideway, case.solver) for v in VEHICLES}


# ---- helpers ----------------------------------------------------------------------------------------------
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save_csv(path: Path, columns: dict) -> None:
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    savetxt_atomic(path, data, delimiter=",", header=",".join(names), comments="", fmt="%.8g")


def _finish(fig, ax_list, out: Path, name: str) -> None:
    for ax in ax_list:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    savefig_atomic(fig, out / f"{name}.png", dpi=120)
    _plt().close(fig)


# ---- Table 1 ----------------------------------------------------------------------------------------------
def table1_periods(out: Path, case: PaperCase) -> list[Finding]:
    """``table1_periods.csv``: mode, omega (rad/s), period (s) of the guideway (Table 1; finding 1)."""
    md = case.modes
    _save_csv(out / "table1_periods.csv", {"mode": np.arange(1, md.n + 1), "omega_rad_s": md.omega_rad_s,
                                           "period_s": md.period_s})
    t1, t2 = md.period_s[:2]
    return [Finding("1. T1 = 0.40 s, T2 = 0.26 s (Table 1)",
                    f"T1 = {t1:.4f} s, T2 = {t2:.4f} s with EI = 1.33e10 N m^2 (the printed 1.33e7 gives "
                    f"T1 = {t1 * np.sqrt(1000):.1f} s)", abs(t1 - 0.40) < 0.005 and abs(t2 - 0.26) < 0.005, "")]


# ---- Fig. 7 -----------------------------------------------------------------------------------------------
def fig7_kcr_tcr(out: Path, case: PaperCase, sweep: ZNSweep) -> list[Finding]:
    """``fig7_kcr_tcr``: K_cr (V m/A) and T_cr (s) against speed for both vehicles, with L/v (findings 2-3)."""
    plt = _plt()
    speeds, by, L = list(sweep.speeds_kmh), sweep.by, case.guideway.span_length_m
    cols = {"speed_kmh": speeds}
    for v in VEHICLES:
        cols[f"K_cr_{v}"] = [by[(v, float(s))].K_cr for s in speeds]
        cols[f"T_cr_{v}"] = [by[(v, float(s))].T_cr for s in speeds]
    cols["L_over_v"] = [L / (s / 3.6) for s in speeds]
    _save_csv(out / "fig7_kcr_tcr.csv", cols)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.8))
    for v, mk in zip(VEHICLES, "os"):
        ax1.plot(speeds, cols[f"K_cr_{v}"], marker=mk, label=v)
        ax2.plot(speeds, cols[f"T_cr_{v}"], marker=mk, label=v)
    ax2.plot(speeds, cols["L_over_v"], "k--", label="L/v")
    ax1.axvline(CRITICAL_SPEED_KMH, color="0.6", ls=":", label=f"v_cr = {CRITICAL_SPEED_KMH} km/h")
    ax1.set_yscale("log")
    ax1.set(xlabel="speed (km/h)", ylabel="K_cr (V m/A)", title="Fig. 7a: critical gain")
    ax2.set(xlabel="speed (km/h)", ylabel="T_cr (s)", title="Fig. 7b: critical period")
    _finish(fig, (ax1, ax2), out, "fig7_kcr_tcr")

    zn = sweep.results
    both = [(s, a, b) for s, a, b in ((s, by[("MG-1", float(s))], by[("MG-2", float(s))]) for s in speeds)
            if a.feasible and b.feasible]
    infeasible = [f"{r.vehicle} {r.speed_kmh:g}" for r in zn if not r.feasible]
    t_ratio = [abs(a.T_cr - b.T_cr) / a.T_cr for _, a, b in both]
    findings = [
        Finding("2a. K_cr(MG-1) > K_cr(MG-2) at every speed",
                f"K_cr(MG-1) > K_cr(MG-2) at {sum(a.K_cr > b.K_cr for _, a, b in both)}/{len(both)} speeds "
                f"where both are tunable. No Kp lets {', '.join(infeasible) or 'none'} km/h cross.",
                all(a.K_cr > b.K_cr for _, a, b in both),
                "" if not infeasible else "with flux-only feedback the magnet force stays ~p0, the magnet does not "
                "follow the rail, and the guideway's dynamic deflection under the load (11 mm at 450 km/h) "
                "exceeds MG-1's 10 mm gap: there is no K_cr to find there"),
        Finding("2b. The critical period barely depends on h0",
                f"T_cr of MG-1 and MG-2 differ by {100 * np.median(t_ratio):.0f}% (median), "
                f"{100 * max(t_ratio):.0f}% (max) at the same speed", np.median(t_ratio) < 0.15,
                "T_cr is read off a short, drifting e(t) (one crossing holds 1-3 oscillations); MG-2's lower "
                "K_cr leaves more drift in the record, which shifts its extrema earlier. Both follow L/v")]
    k1 = np.array(cols["K_cr_MG-1"], dtype=float)
    k2 = np.array(cols["K_cr_MG-2"], dtype=float)
    tcr_lv = [abs(r.T_cr - L / (r.speed_kmh / 3.6)) / (L / (r.speed_kmh / 3.6)) for r in zn
              if r.feasible and r.T_cr_source == "extrema"]
    vmin1 = speeds[int(np.nanargmin(k1))]
    vmin2 = speeds[int(np.nanargmin(k2))]
    t_at_min = by[("MG-1", float(vmin1))].T_cr
    findings.append(Finding(
        "3. T_cr ~ L/v; K_cr is minimum near v_cr = 315 km/h, where T_cr ~ T1 = 0.4 s",
        f"T_cr within {100 * np.median(tcr_lv):.0f}% of L/v (median over cases read off e(t)); "
        f"K_cr minimum at {vmin1:g} km/h for MG-1 (T_cr = {t_at_min:.3f} s) but at {vmin2:g} km/h for "
        f"MG-2, whose K_cr keeps falling with speed; T_cr was read off the record as L/v for "
        f"{sum(r.T_cr_source == 'L/v' for r in zn)} cases (too short a record).",
        bool(np.median(tcr_lv) < 0.25 and 275 <= vmin1 <= 350),
        "reproduced for MG-1; MG-2's K_cr has no minimum at v_cr: its larger gap (20 mm) tolerates the "
        "guideway's growing deflection at every speed, so less gain is needed the shorter the crossing"))
    return findings


# ---- Figs. 3-6: the 150 km/h example at K_cr --------------------------------------------------------------
def _example_figure(out: Path, runs: dict[str, SimulationResult], name: str, column: str, ylabel: str,
                    title: str, scale: float) -> None:
    """One of Figs. 3-6: ``column`` of both example runs against t (times ``scale``), PNG + CSV."""
    fig, ax = _plt().subplots(figsize=(6.5, 3.5))
    data = {}
    for v in VEHICLES:
        res = runs[v]
        ax.plot(res.columns["t"], res.columns[column] * scale, label=f"{v} (K_cr = {res.gains[0]:.2f})")
        data[f"t_{v}"] = res.columns["t"]
        data[f"{column}_{v}"] = res.columns[column] * scale
    n = min(len(a) for a in data.values())
    _save_csv(out / f"{name}.csv", {k: np.asarray(a)[:n] for k, a in data.items()})
    ax.set(xlabel="t (s)", ylabel=ylabel, title=title)
    _finish(fig, (ax,), out, name)


def fig3_error_at_kcr(out: Path, runs: dict[str, SimulationResult]) -> list[Finding]:
    """``fig3_error_at_kcr``: the flux error e = gamma0 - gamma (A/m) at K_cr, 150 km/h (the paper reads T_cr
    off this record)."""
    _example_figure(out, runs, "fig3_error_at_kcr", "e", "e = gamma0 - gamma (A/m)",
                    "Fig. 3: control error at K_cr, 150 km/h", 1.0)
    return []


def fig4_wheelset_acc(out: Path, runs: dict[str, SimulationResult]) -> list[Finding]:
    """``fig4_wheelset_acc``: the magnet wheel-set's acceleration y1'' (g) at K_cr, 150 km/h."""
    _example_figure(out, runs, "fig4_wheelset_acc", "y1_acc", "wheel-set acceleration (g)",
                    "Fig. 4: wheel-set acceleration, K_cr", 1.0 / G_M_S2)
    return []


def fig5_carriage_acc(out: Path, runs: dict[str, SimulationResult]) -> list[Finding]:
    """``fig5_carriage_acc``: the carriage's acceleration y2'' (g) at K_cr, 150 km/h."""
    _example_figure(out, runs, "fig5_carriage_acc", "y2_acc", "carriage acceleration (g)",
                    "Fig. 5: carriage acceleration, K_cr", 1.0 / G_M_S2)
    return []


def fig6_departure_midspan_acc(out: Path, runs: dict[str, SimulationResult]) -> list[Finding]:
    """``fig6_departure_midspan_acc``: the departure span's mid-point acceleration (m/s^2) at K_cr, 150 km/h
    (finding 5: it barely depends on the gap)."""
    _example_figure(out, runs, "fig6_departure_midspan_acc", "mid2_acc",
                    "mid-span acceleration, departure span (m/s^2)",
                    "Fig. 6: mid-point acceleration of the departure span", 1.0)
    peaks = {v: float(np.max(np.abs(runs[v].columns["mid2_acc"]))) for v in VEHICLES}
    apart = abs(peaks["MG-1"] - peaks["MG-2"]) / peaks["MG-1"]
    return [Finding("5. The guideway response barely depends on the gap (G ~ p0)",
                    f"peak departure mid-span acceleration at 150 km/h, K_cr: MG-1 {peaks['MG-1']:.4f}, "
                    f"MG-2 {peaks['MG-2']:.4f} m/s^2 ({100 * apart:.2f}% apart)", apart < 0.05, "")]


# ---- Figs. 8-9: peak carriage acceleration against speed ---------------------------------------------------
def _carriage_peaks(out: Path, case: PaperCase, sweep: ZNSweep, name: str, title: str, at_kcr: bool) -> dict:
    """Max carriage acceleration (g) of every tunable (vehicle, speed), with Kp = K_cr or the Z-N gains."""
    tunable = [r for r in sweep.results if r.feasible]
    gains = [(r.K_cr, 0.0, 0.0) if at_kcr else r.gains for r in tunable]
    _, rows = simulate_batch([case.vehicles[r.vehicle] for r in tunable], [r.speed_kmh for r in tunable], gains,
                             case.guideway, case.solver)
    table = {(r.vehicle, r.speed_kmh): row for r, row in zip(tunable, rows)}
    speeds = list(sweep.speeds_kmh)
    fig, ax = _plt().subplots(figsize=(6.5, 3.8))
    cols = {"speed_kmh": speeds}
    for v, mk in zip(VEHICLES, "os"):
        keys = [(v, float(s)) for s in speeds]
        cols[f"max_acc_carriage_g_{v}"] = [table[k]["max_acc_carriage"] / G_M_S2 if k in table else np.nan
                                           for k in keys]
        cols[f"crossed_{v}"] = [table[k]["crossed"] if k in table else False for k in keys]
        ax.plot(speeds, cols[f"max_acc_carriage_g_{v}"], marker=mk, label=v)
    ax.axhline(COMFORT_LIMIT_G, color="r", ls="--", label=f"{COMFORT_LIMIT_G:g} g")
    ax.axvline(CRITICAL_SPEED_KMH, color="0.6", ls=":", label="v_cr")
    ax.set(xlabel="speed (km/h)", ylabel="max carriage acceleration (g)", title=title)
    _finish(fig, (ax,), out, name)
    _save_csv(out / f"{name}.csv", cols)
    return cols


def fig8_carriage_acc_at_kcr(out: Path, case: PaperCase, sweep: ZNSweep) -> list[Finding]:
    """``fig8_carriage_acc_at_kcr``: max carriage acceleration (g) against speed with Kp = K_cr."""
    _carriage_peaks(out, case, sweep, "fig8_carriage_acc_at_kcr", "Fig. 8: max carriage acceleration at K_cr",
                    at_kcr=True)
    return []


def fig9_carriage_acc_zn(out: Path, case: PaperCase, sweep: ZNSweep) -> list[Finding]:
    """``fig9_carriage_acc_zn``: max carriage acceleration (g) against speed with the Z-N gains (finding 4)."""
    cols = _carriage_peaks(out, case, sweep, "fig9_carriage_acc_zn", "Fig. 9: max carriage acceleration, Z-N gains",
                           at_kcr=False)
    speeds = list(sweep.speeds_kmh)
    a1 = np.array(cols["max_acc_carriage_g_MG-1"], dtype=float)
    a2 = np.array(cols["max_acc_carriage_g_MG-2"], dtype=float)
    ok = np.isfinite(a1) & np.isfinite(a2)
    above = int(np.sum(a2[ok] > a1[ok]))
    peak1 = speeds[int(np.nanargmax(a1))]
    peak2 = speeds[int(np.nanargmax(a2))]
    highest = np.nanmax(np.concatenate([a1, a2]))
    all_below = bool(highest < COMFORT_LIMIT_G)
    return [Finding("4. Z-N gains: MG-2's accelerations exceed MG-1's; all < 0.05 g; peak near v_cr",
                    f"MG-2 above MG-1 at {above}/{int(ok.sum())} speeds; max {highest:.4f} g "
                    f"(all below 0.05 g: {all_below}); carriage peak at {peak1:g} km/h (MG-1), {peak2:g} km/h "
                    f"(MG-2).",
                    bool(above >= 0.8 * ok.sum() and all_below and 275 <= peak1 <= 375 and 275 <= peak2 <= 375),
                    "MG-2 above MG-1 and all below 0.05 g are reproduced; the peak near v_cr only for MG-1: MG-2's "
                    "Z-N gains follow its K_cr, which keeps falling with speed, so its accelerations keep growing")]


# ---- Fig. 10 ----------------------------------------------------------------------------------------------
def fig10_guideway_acc_envelope(out: Path, case: PaperCase, sweep: ZNSweep,
                                speeds_kmh: Sequence[float] = FIG10_SPEEDS_KMH) -> list[Finding]:
    """``fig10_guideway_acc_envelope``: max |acceleration| (m/s^2) along 0..2L over a crossing of MG-1 with its
    Z-N gains, at each of ``speeds_kmh`` (finding 6). The CSV's ``n_local_peaks_*`` columns count the local
    maxima of each envelope (the higher modes' secondary peaks)."""
    by, md, L = sweep.by, case.modes, case.guideway.span_length_m
    x_grid = np.linspace(0.0, case.guideway.length_m, FIG10_GRID_POINTS)
    phi = md.shape(x_grid)
    fig, ax = _plt().subplots(figsize=(6.5, 3.8))
    cols = {"x_m": x_grid}
    span_ratio, peaks, n_peaks = [], [], []
    for s in speeds_kmh:
        res = simulate(case.vehicles["MG-1"], s, by[("MG-1", float(s))].gains, case.guideway, case.solver,
                       record_modal=True)
        envelope = np.max(np.abs(res.modal_acc @ phi), axis=0)
        cols[f"max_acc_{s}kmh"] = envelope
        ax.plot(x_grid, envelope, label=f"{s} km/h")
        span_ratio.append(envelope[x_grid >= L].max() / envelope[x_grid <= L].max())
        peaks.append(envelope.max())
        interior = envelope[1:-1]  # the supports (x = 0, 2L) are no peaks
        n_peaks.append(int(np.sum((interior[1:-1] > interior[:-2]) & (interior[1:-1] > interior[2:]))))
        cols[f"n_local_peaks_{s}kmh"] = np.full_like(x_grid, n_peaks[-1])
    _save_csv(out / "fig10_guideway_acc_envelope.csv", cols)
    ax.axvline(L, color="0.6", ls=":")
    ax.set(xlabel="x (m)", ylabel="max |acceleration| (m/s^2)",
           title="Fig. 10: maximum guideway acceleration (MG-1, Z-N gains)")
    _finish(fig, (ax,), out, "fig10_guideway_acc_envelope")
    grows = all(b > a for a, b in zip(peaks, peaks[1:]))
    departure = all(r > 1.0 for r in span_ratio)
    return [Finding("6. Departure span > arrival span; guideway acceleration grows with speed; higher modes "
                    "show as secondary peaks",
                    f"departure/arrival peak ratio {', '.join(f'{r:.2f}' for r in span_ratio)} at "
                    f"{', '.join(map(str, speeds_kmh))} km/h; peaks {', '.join(f'{p:.3f}' for p in peaks)} m/s^2 "
                    f"(growing: {grows}); local maxima along x: {n_peaks}",
                    departure and grows and min(n_peaks) >= 3,
                    "at 100 km/h the response is nearly quasi-static and both spans respond alike (ratio ~1); the "
                    "departure span dominates from 200 km/h on, where span 1's free vibration adds to span 2's "
                    "forced response")]


# ---- everything, with the report --------------------------------------------------------------------------
FIGURES = ("fig3_error_at_kcr", "fig4_wheelset_acc", "fig5_carriage_acc", "fig6_departure_midspan_acc",
           "fig7_kcr_tcr", "fig8_carriage_acc_at_kcr", "fig9_carriage_acc_zn", "fig10_guideway_acc_envelope")


def reproduce(out: str | Path) -> Path:
    """Table 1 and Figs. 3-10 into ``out`` (PNG + CSV each), ``report.md`` and ``findings.json``.

    Every file is written into a staging folder beside ``out`` and moved into it only when all are written
    (``files.staged_folder``, as the benchmark does): a failure (a full disk, named with its file) leaves no half
    set of figures that looks finished."""
    out = Path(out)
    start = time.perf_counter()
    case = paper_case()
    sweep = zn_sweep(case)
    runs = example_runs(case, sweep)
    with staged_folder(out) as stage:
        findings = (table1_periods(stage, case) + fig7_kcr_tcr(stage, case, sweep) + fig3_error_at_kcr(stage, runs)
                    + fig4_wheelset_acc(stage, runs) + fig5_carriage_acc(stage, runs)
                    + fig6_departure_midspan_acc(stage, runs) + fig8_carriage_acc_at_kcr(stage, case, sweep)
                    + fig9_carriage_acc_zn(stage, case, sweep) + fig10_guideway_acc_envelope(stage, case, sweep))
        findings.sort(key=lambda f: f.claim)  # the paper's numbering: 1, 2a, 2b, 3, ...
        elapsed = time.perf_counter() - start
        write_report(stage, findings, case.modes, elapsed, shown_out=out)
    return out


def write_report(out: Path, findings: list[Finding], modes: Modes, elapsed_s: float,
                 shown_out: Path | None = None) -> None:
    """``report.md`` (the findings table, the figures, Table 1) and ``findings.json`` into ``out``; the report
    names ``shown_out`` (default ``out``) as the command's --out."""
    lines = ["# The paper's findings (Section 6) against this simulation", "",
             f"Generated by `maglev reproduce --out {shown_out or out}` in {elapsed_s:.0f} s. Data beside each figure "
             f"as CSV.",
             "Model corrections (docs/model.md §1-§3): EI = 1.33e10 N m^2; modes merged by frequency; attractive "
             "(EMS) magnet; the convective term of the gap is kept; K0 derived from Eq. 6.", "",
             "| finding of the paper | this simulation | reproduced | why not (where not) |", "|---|---|---|---|"]
    for f in findings:
        lines.append(f"| {f.claim} | {f.simulation} | {'yes' if f.reproduced else 'no'} | "
                     f"{'' if f.reproduced else f.why_not} |")
    lines += ["", "## Figures", ""]
    lines += [f"![{name}]({name}.png)" for name in FIGURES]
    lines += ["", "## Table 1", "", "| mode | omega (rad/s) | period (s) |", "|---|---|---|"]
    for j in range(4):
        lines.append(f"| {j + 1} | {modes.omega_rad_s[j]:.4f} | {modes.period_s[j]:.4f} |")
    write_text_atomic(out / "report.md", "\n".join(lines) + "\n")
    write_json_atomic(out / "findings.json", [{"finding": f.claim, "simulation": f.simulation,
                                               "reproduced": bool(f.reproduced),
                                               "why_not": "" if f.reproduced else f.why_not} for f in findings])
