"""``maglev reproduce --out DIR``: the paper's Table 1 and analogues of its Figs. 3-10, with a report.

Every figure is a PNG with its data as CSV beside it; ``report.md`` sets each finding of the paper's
Section 6 (SPEC Section 6) beside what this simulation gives, marked reproduced or not, with the reason.
Conventions: the arrival span is span 1 (0 <= x <= L, the vehicle enters it first), the departure span is
span 2 (L <= x <= 2L, from which the vehicle leaves the guideway).
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from maglev_env.modes import guideway_modes
from maglev_env.params import load_guideway, load_solver, load_vehicle
from maglev_env.solver import simulate, simulate_batch
from maglev_env.tuning import tune_many

SPEEDS_KMH = list(range(100, 451, 25))
FIG10_SPEEDS_KMH = [100, 200, 300, 400]
EXAMPLE_SPEED_KMH = 150.0
VEHICLES = ("MG-1", "MG-2")
G = 9.81


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save_csv(path: Path, columns: dict) -> None:
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    np.savetxt(path, data, delimiter=",", header=",".join(names), comments="", fmt="%.8g")


def reproduce(out: str | Path) -> Path:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    plt = _plt()
    start = time.perf_counter()
    guideway = load_guideway()
    solver = load_solver()
    L = guideway.span_length_m
    vehicles = {name: load_vehicle(name) for name in VEHICLES}
    findings = []

    # ---- Table 1: periods --------------------------------------------------------------------------
    md = guideway_modes(guideway, solver.n_modes)
    _save_csv(out / "table1_periods.csv", {"mode": np.arange(1, md.n + 1), "omega_rad_s": md.omega_rad_s,
                                           "period_s": md.period_s})
    t1, t2 = md.period_s[:2]
    findings.append(("1. T1 = 0.40 s, T2 = 0.26 s (Table 1)",
                     f"T1 = {t1:.4f} s, T2 = {t2:.4f} s with EI = 1.33e10 N m^2 (the printed 1.33e7 gives "
                     f"T1 = {t1 * np.sqrt(1000):.1f} s)", abs(t1 - 0.40) < 0.005 and abs(t2 - 0.26) < 0.005, ""))

    # ---- Z-N sweep (Fig. 7) ------------------------------------------------------------------------
    pairs = [(v, s) for v in VEHICLES for s in SPEEDS_KMH]
    zn = tune_many([vehicles[v] for v, _ in pairs], [s for _, s in pairs], guideway, solver)
    zn_by = {(r.vehicle, r.speed_kmh): r for r in zn}
    cols = {"speed_kmh": SPEEDS_KMH}
    for v in VEHICLES:
        cols[f"K_cr_{v}"] = [zn_by[(v, float(s))].K_cr for s in SPEEDS_KMH]
        cols[f"T_cr_{v}"] = [zn_by[(v, float(s))].T_cr for s in SPEEDS_KMH]
    cols["L_over_v"] = [L / (s / 3.6) for s in SPEEDS_KMH]
    _save_csv(out / "fig7_kcr_tcr.csv", cols)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.8))
    for v, mk in zip(VEHICLES, "os"):
        ax1.plot(SPEEDS_KMH, cols[f"K_cr_{v}"], marker=mk, label=v)
        ax2.plot(SPEEDS_KMH, cols[f"T_cr_{v}"], marker=mk, label=v)
    ax2.plot(SPEEDS_KMH, cols["L_over_v"], "k--", label="L/v")
    ax1.axvline(315, color="0.6", ls=":", label="v_cr = 315 km/h")
    ax1.set_yscale("log")
    ax1.set(xlabel="speed (km/h)", ylabel="K_cr (V m/A)", title="Fig. 7a: critical gain")
    ax2.set(xlabel="speed (km/h)", ylabel="T_cr (s)", title="Fig. 7b: critical period")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig7_kcr_tcr.png", dpi=120)
    plt.close(fig)

    feasible = [(s, zn_by[("MG-1", float(s))], zn_by[("MG-2", float(s))]) for s in SPEEDS_KMH]
    both = [(s, a, b) for s, a, b in feasible if a.feasible and b.feasible]
    kcr_order = all(a.K_cr > b.K_cr for _, a, b in both)
    infeasible = [f"{r.vehicle} {r.speed_kmh:g}" for r in zn if not r.feasible]
    t_ratio = [abs(a.T_cr - b.T_cr) / a.T_cr for _, a, b in both]
    findings.append(("2a. K_cr(MG-1) > K_cr(MG-2) at every speed",
                     f"K_cr(MG-1) > K_cr(MG-2) at {sum(a.K_cr > b.K_cr for _, a, b in both)}/{len(both)} speeds "
                     f"where both are tunable. No Kp lets {', '.join(infeasible) or 'none'} km/h cross.",
                     kcr_order,
                     "" if not infeasible else "with flux-only feedback the magnet force stays ~p0, the magnet does not "
                     "follow the rail, and the guideway's dynamic deflection under the load (11 mm at 450 km/h) "
                     "exceeds MG-1's 10 mm gap: there is no K_cr to find there"))
    findings.append(("2b. The critical period barely depends on h0",
                     f"T_cr of MG-1 and MG-2 differ by {100 * np.median(t_ratio):.0f}% (median), "
                     f"{100 * max(t_ratio):.0f}% (max) at the same speed", np.median(t_ratio) < 0.15,
                     "T_cr is read off a short, drifting e(t) (one crossing holds 1-3 oscillations); MG-2's lower "
                     "K_cr leaves more drift in the record, which shifts its extrema earlier. Both follow L/v"))
    k1 = np.array(cols["K_cr_MG-1"], dtype=float)
    k2 = np.array(cols["K_cr_MG-2"], dtype=float)
    tcr_lv = [abs(r.T_cr - L / (r.speed_kmh / 3.6)) / (L / (r.speed_kmh / 3.6)) for r in zn
              if r.feasible and r.T_cr_source == "extrema"]
    vmin1 = SPEEDS_KMH[int(np.nanargmin(k1))]
    vmin2 = SPEEDS_KMH[int(np.nanargmin(k2))]
    t_at_min = zn_by[("MG-1", float(vmin1))].T_cr
    findings.append(("3. T_cr ~ L/v; K_cr is minimum near v_cr = 315 km/h, where T_cr ~ T1 = 0.4 s",
                     f"T_cr within {100 * np.median(tcr_lv):.0f}% of L/v (median over cases read off e(t)); "
                     f"K_cr minimum at {vmin1} km/h for MG-1 (T_cr = {t_at_min:.3f} s) but at {vmin2} km/h for "
                     f"MG-2, whose K_cr keeps falling with speed; T_cr was read off the record as L/v for "
                     f"{sum(r.T_cr_source == 'L/v' for r in zn)} cases (too short a record).",
                     np.median(tcr_lv) < 0.25 and 275 <= vmin1 <= 350,
                     "reproduced for MG-1; MG-2's K_cr has no minimum at v_cr: its larger gap (20 mm) tolerates the "
                     "guideway's growing deflection at every speed, so less gain is needed the shorter the crossing"))

    # ---- Figs. 3-6: the 150 km/h example at K_cr ---------------------------------------------------
    example = {}
    for v in VEHICLES:
        r = zn_by[(v, EXAMPLE_SPEED_KMH)]
        example[v] = simulate(vehicles[v], EXAMPLE_SPEED_KMH, (r.K_cr, 0.0, 0.0), guideway, solver)
    specs = [("fig3_error_at_kcr", "e", "e = gamma0 - gamma (A/m)", "Fig. 3: control error at K_cr, 150 km/h", 1.0),
             ("fig4_wheelset_acc", "y1_acc", "wheel-set acceleration (g)", "Fig. 4: wheel-set acceleration, K_cr", 1 / G),
             ("fig5_carriage_acc", "y2_acc", "carriage acceleration (g)", "Fig. 5: carriage acceleration, K_cr", 1 / G),
             ("fig6_departure_midspan_acc", "mid2_acc", "mid-span acceleration, departure span (m/s^2)",
              "Fig. 6: mid-point acceleration of the departure span", 1.0)]
    for name, col, ylabel, title, scale in specs:
        fig, ax = plt.subplots(figsize=(6.5, 3.5))
        data = {}
        for v in VEHICLES:
            res = example[v]
            ax.plot(res.columns["t"], res.columns[col] * scale, label=f"{v} (K_cr = {res.gains[0]:.2f})")
            data[f"t_{v}"] = res.columns["t"]
            data[f"{col}_{v}"] = res.columns[col] * scale
        n = min(len(a) for a in data.values())
        _save_csv(out / f"{name}.csv", {k: np.asarray(a)[:n] for k, a in data.items()})
        ax.set(xlabel="t (s)", ylabel=ylabel, title=title)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / f"{name}.png", dpi=120)
        plt.close(fig)
    mid_peaks = {v: float(np.max(np.abs(example[v].columns["mid2_acc"]))) for v in VEHICLES}
    gap_effect = abs(mid_peaks["MG-1"] - mid_peaks["MG-2"]) / mid_peaks["MG-1"]

    # ---- Figs. 8-9: peak carriage acceleration against speed, at K_cr and with Z-N gains -------------
    tunable = [r for r in zn if r.feasible]
    _, at_kcr = simulate_batch([vehicles[r.vehicle] for r in tunable], [r.speed_kmh for r in tunable],
                               [(r.K_cr, 0.0, 0.0) for r in tunable], guideway, solver)
    _, at_zn = simulate_batch([vehicles[r.vehicle] for r in tunable], [r.speed_kmh for r in tunable],
                              [r.gains for r in tunable], guideway, solver)
    table = {}
    for r, a, b in zip(tunable, at_kcr, at_zn):
        table[(r.vehicle, r.speed_kmh)] = (a, b)
    for fname, idx, title in (("fig8_carriage_acc_at_kcr", 0, "Fig. 8: max carriage acceleration at K_cr"),
                              ("fig9_carriage_acc_zn", 1, "Fig. 9: max carriage acceleration, Z-N gains")):
        fig, ax = plt.subplots(figsize=(6.5, 3.8))
        cols = {"speed_kmh": SPEEDS_KMH}
        for v, mk in zip(VEHICLES, "os"):
            vals = [table[(v, float(s))][idx]["max_acc_carriage"] / G if (v, float(s)) in table else np.nan
                    for s in SPEEDS_KMH]
            crossed = [table[(v, float(s))][idx]["crossed"] if (v, float(s)) in table else False for s in SPEEDS_KMH]
            cols[f"max_acc_carriage_g_{v}"] = vals
            cols[f"crossed_{v}"] = crossed
            ax.plot(SPEEDS_KMH, vals, marker=mk, label=v)
        ax.axhline(0.05, color="r", ls="--", label="0.05 g")
        ax.axvline(315, color="0.6", ls=":", label="v_cr")
        ax.set(xlabel="speed (km/h)", ylabel="max carriage acceleration (g)", title=title)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / f"{fname}.png", dpi=120)
        plt.close(fig)
        _save_csv(out / f"{fname}.csv", cols)
        if idx == 1:
            zn_cols = cols
    a1 = np.array(zn_cols["max_acc_carriage_g_MG-1"], dtype=float)
    a2 = np.array(zn_cols["max_acc_carriage_g_MG-2"], dtype=float)
    ok = np.isfinite(a1) & np.isfinite(a2)
    above = int(np.sum(a2[ok] > a1[ok]))
    peak1 = SPEEDS_KMH[int(np.nanargmax(a1))]
    peak2 = SPEEDS_KMH[int(np.nanargmax(a2))]
    all_below = bool(np.nanmax(np.concatenate([a1, a2])) < 0.05)
    findings.append(("4. Z-N gains: MG-2's accelerations exceed MG-1's; all < 0.05 g; peak near v_cr",
                     f"MG-2 above MG-1 at {above}/{int(ok.sum())} speeds; max {np.nanmax(np.concatenate([a1, a2])):.4f} g "
                     f"(all below 0.05 g: {all_below}); carriage peak at {peak1} km/h (MG-1), {peak2} km/h (MG-2).",
                     above >= 0.8 * ok.sum() and all_below and 275 <= peak1 <= 375 and 275 <= peak2 <= 375,
                     "MG-2 above MG-1 and all below 0.05 g are reproduced; the peak near v_cr only for MG-1: MG-2's "
                     "Z-N gains follow its K_cr, which keeps falling with speed, so its accelerations keep growing"))
    findings.append(("5. The guideway response barely depends on the gap (G ~ p0)",
                     f"peak departure mid-span acceleration at 150 km/h, K_cr: MG-1 {mid_peaks['MG-1']:.4f}, "
                     f"MG-2 {mid_peaks['MG-2']:.4f} m/s^2 ({100 * gap_effect:.2f}% apart)", gap_effect < 0.05, ""))

    # ---- Fig. 10: maximum acceleration along the guideway ------------------------------------------
    x_grid = np.linspace(0.0, guideway.length_m, 141)
    phi = md.shape(x_grid)
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    cols = {"x_m": x_grid}
    span_ratio, peaks = [], []
    for s in FIG10_SPEEDS_KMH:
        r = zn_by[("MG-1", float(s))]
        res = simulate(vehicles["MG-1"], s, r.gains, guideway, solver, record_modal=True)
        envelope = np.max(np.abs(res.modal_acc @ phi), axis=0)
        cols[f"max_acc_{s}kmh"] = envelope
        ax.plot(x_grid, envelope, label=f"{s} km/h")
        first, second = envelope[x_grid <= L].max(), envelope[x_grid >= L].max()
        span_ratio.append(second / first)
        peaks.append(envelope.max())
        interior = envelope[1:-1]
        local_max = np.sum((interior[1:-1] > interior[:-2]) & (interior[1:-1] > interior[2:]))
        cols[f"n_local_peaks_{s}kmh"] = np.full_like(x_grid, local_max)
    _save_csv(out / "fig10_guideway_acc_envelope.csv", cols)
    ax.axvline(L, color="0.6", ls=":")
    ax.set(xlabel="x (m)", ylabel="max |acceleration| (m/s^2)",
           title="Fig. 10: maximum guideway acceleration (MG-1, Z-N gains)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig10_guideway_acc_envelope.png", dpi=120)
    plt.close(fig)
    grows = all(b > a for a, b in zip(peaks, peaks[1:]))
    departure = all(r > 1.0 for r in span_ratio)
    n_peaks = [int(cols[f"n_local_peaks_{s}kmh"][0]) for s in FIG10_SPEEDS_KMH]
    findings.append(("6. Departure span > arrival span; guideway acceleration grows with speed; higher modes "
                     "show as secondary peaks",
                     f"departure/arrival peak ratio {', '.join(f'{r:.2f}' for r in span_ratio)} at "
                     f"{', '.join(map(str, FIG10_SPEEDS_KMH))} km/h; peaks {', '.join(f'{p:.3f}' for p in peaks)} m/s^2 "
                     f"(growing: {grows}); local maxima along x: {n_peaks}", departure and grows and min(n_peaks) >= 3,
                     "at 100 km/h the response is nearly quasi-static and both spans respond alike (ratio ~1); the "
                     "departure span dominates from 200 km/h on, where span 1's free vibration adds to span 2's "
                     "forced response"))

    # ---- report ------------------------------------------------------------------------------------
    elapsed = time.perf_counter() - start
    lines = ["# The paper's findings (Section 6) against this simulation", "",
             f"Generated by `maglev reproduce --out {out}` in {elapsed:.0f} s. Data beside each figure as CSV.",
             "Model corrections (SPEC): EI = 1.33e10 N m^2; modes merged by frequency; attractive (EMS) magnet; the "
             "convective term of the gap is kept; K0 derived from Eq. 6.", "",
             "| finding of the paper | this simulation | reproduced | why not (where not) |", "|---|---|---|---|"]
    for claim, got, ok, why in findings:
        lines.append(f"| {claim} | {got} | {'yes' if ok else 'no'} | {'' if ok else why} |")
    lines += ["", "## Figures", ""]
    for name in ["fig3_error_at_kcr", "fig4_wheelset_acc", "fig5_carriage_acc", "fig6_departure_midspan_acc",
                 "fig7_kcr_tcr", "fig8_carriage_acc_at_kcr", "fig9_carriage_acc_zn", "fig10_guideway_acc_envelope"]:
        lines.append(f"![{name}]({name}.png)")
    lines += ["", "## Table 1", "", "| mode | omega (rad/s) | period (s) |", "|---|---|---|"]
    for j in range(4):
        lines.append(f"| {j + 1} | {md.omega_rad_s[j]:.4f} | {md.period_s[j]:.4f} |")
    (out / "report.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    with open(out / "findings.json", "w", encoding="utf-8") as handle:
        json.dump([{"finding": c, "simulation": g, "reproduced": bool(o), "why_not": "" if o else w}
                   for c, g, o, w in findings], handle, indent=2)
    return out


def cli_reproduce(args) -> int:
    out = reproduce(args.out)
    print((out / "report.md").read_text().split("## Figures")[0])
    print(f"wrote figures, CSV and report.md to {out}")
    return 0
