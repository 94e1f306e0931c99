"""The benchmark's tables: ``episodes.csv`` and ``summary.md``."""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from maglev_env.files import atomic_path, write_text_atomic

from .aggregates import ANCHORS

CSV_KEYS = ["controller", "group", "train_seed", "task", "vehicle", "speed_kmh", "on_grid", "seed", "reset_seed", "cost", "score", "crossed",
            "end", "rms_gap_dev", "rms_acc_carriage_g", "min_gap_m", "max_gap_dev", "rms_gap_err_m",
            "max_acc_carriage_g", "max_acc_wheel_g", "voltage_effort_V", "return", "max_mid1_acc_m_s2",
            "max_mid2_acc_m_s2", "steps", "delta_v_max_V", "saturation_fraction", "j_over_oracle", "ceiling_score",
            "gap_closed", "model_sha256", "env_sha256", "solver_converged"]


def _write_csv(path: Path, rows: list[dict]) -> None:
    with atomic_path(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as handle:  # errors name path
        writer = csv.DictWriter(handle, fieldnames=CSV_KEYS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)


def ranked_labels(rows, labels) -> list[str]:
    """``labels`` ranked by J, best first: the median J over each label's episodes (a failed crossing's J is inf),
    ties in the order given."""
    median = {label: float(np.median([r["cost"] for r in rows if r["controller"] == label] or [math.inf]))
              for label in labels}
    return sorted(labels, key=lambda label: (median[label], labels.index(label)))


def _fmt_cost(j: float) -> str:
    return "failed" if math.isinf(j) else f"{j:.4g}"


def _ceiling_lines(aggregates) -> list[str]:
    """The summary's lead: how far every controller is from the ceiling (the privileged oracle)."""
    ceiling = {g: a["ceiling"] for g, a in aggregates.items() if "ceiling_score" in str(a.get("ceiling", {}))}
    if not ceiling:
        return []
    fmt = lambda v: "-" if v is None else f"{v:.3g}"
    lines = ["## How far from the ceiling", "",
             "The ceiling is `oracle`: a privileged, clairvoyant finite-horizon LQ on the linear time-varying model of "
             "the coupled system, knowing the episode in advance and reading the full state — no real vehicle has "
             "it; it bounds what any controller can reach. Per episode, J / J_oracle (1 = at the ceiling), the "
             "ceiling score J_oracle / J (1 = at the ceiling, 0 = failed) and the share of gap-pid's distance to "
             "the ceiling closed, c = (J_gap-pid - J) / (J_gap-pid - J_oracle) (1 = at the ceiling, 0 = gap-pid, "
             "floored at -1 for a failed crossing); IQM over runs x tasks with 95 % stratified-bootstrap CIs.", "",
             "| controller | median J / J_oracle | worst J / J_oracle | IQM ceiling score [95 % CI] | "
             "IQM gap closed c [95 % CI] |", "|---|---|---|---|---|"]
    order = sorted(ceiling, key=lambda g: (ceiling[g].get("median_j_over_oracle") is None,
                                           ceiling[g].get("median_j_over_oracle") or 0.0))
    for group in order:  # ranked by J: the median J / J_oracle, best first
        c = ceiling[group]
        lo, hi = c.get("ci95_ceiling_score", [None, None])
        glo, ghi = c.get("ci95_gap_closed", [None, None])
        lines.append(f"| {group} | {fmt(c.get('median_j_over_oracle'))} | {fmt(c.get('worst_j_over_oracle'))} | "
                     f"{fmt(c.get('iqm_ceiling_score'))} [{fmt(lo)}, {fmt(hi)}] | "
                     f"{fmt(c.get('iqm_gap_closed'))} [{fmt(glo)}, {fmt(ghi)}] |")
    return lines + [""]


def _write_summary(path: Path, rows, labels, group_of, aggregates, timings, title, notes, classic) -> None:
    """``summary.md``; every table ranked by J, best first (the aggregate table by its IQM score s = J_gap-pid / J,
    the ceiling table by the median J / J_oracle, the others by the median J; the per-speed columns alike)."""
    speeds = sorted({r["speed_kmh"] for r in rows})
    labels = ranked_labels(rows, list(labels))
    lines = [f"# Benchmark ({title})", "",
             "Headline metric, per crossing: the ride-and-gap cost J = mean((h - h0)/(0.1 h0))^2 + "
             "mean(a2/(0.05 g))^2 over the control steps (h the gap, h0 the nominal gap, a2 the carriage "
             "acceleration, g = 9.80665 m/s^2); lower is better; a crossing that does not reach x = 2L has "
             "J = inf (\"failed\"). Score s = J_gap-pid / J on the same plant: 1 = as good as gap-pid, higher "
             "is better, 0 = failed. Every table is ranked by J, best first.", ""]
    lines += [f"> note: {n}" for n in notes] + ([""] if notes else [])
    lines += _ceiling_lines(aggregates)
    lines += ["## Aggregate score over runs x tasks (rliable)", "",
              "Task = (vehicle, speed); a run's task score is the mean of s over the plant seeds; IQM = "
              "interquartile mean over runs x tasks, 95 % stratified-bootstrap CI (a classic controller is one "
              "deterministic run, so its interval has no width); P(> X) = probability of improvement over X.", "",
              "| controller | runs | tasks | IQM score [95 % CI] | " + " | ".join(f"P(> {b})" for b in ANCHORS) + " |",
              "|---|---|---|---|" + "---|" * len(ANCHORS)]
    for group, a in sorted(aggregates.items(), key=lambda item: -item[1]["iqm_score"]):  # ranked: s = J_gap-pid / J
        poi = a.get("probability_of_improvement", {})
        cells = [f"{poi[b]:.3f}" if b in poi else "-" for b in ANCHORS]
        lines.append(f"| {group} | {a['n_runs']} | {a['n_tasks']} | {a['iqm_score']:.3f} "
                     f"[{a['ci95'][0]:.3f}, {a['ci95'][1]:.3f}] | " + " | ".join(cells) + " |")
    lines += ["", "## J per controller and vehicle", "",
              "Median and worst over the episodes (speeds x plant seeds); RMS values are means over the episodes "
              "that crossed; worst = largest.", "",
              "| controller | algorithm | vehicle | median J | worst J | crossed | RMS gap dev | RMS carriage acc (g) "
              "| worst max gap dev | worst carriage acc (g) | RMS voltage (V) | eval time (s) |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for label in labels:
        for vehicle in sorted({r["vehicle"] for r in rows}):
            sel = [r for r in rows if r["controller"] == label and r["vehicle"] == vehicle]
            ok = [r for r in sel if r["crossed"]] or sel
            cost = np.array([r["cost"] for r in sel])
            lines.append(
                f"| {label} | {group_of[label]} | {vehicle} | {_fmt_cost(float(np.median(cost)))} | "
                f"{_fmt_cost(float(cost.max()))} | {sum(r['crossed'] for r in sel)}/{len(sel)} | "
                f"{np.mean([r['rms_gap_dev'] for r in ok]):.4f} | {np.mean([r['rms_acc_carriage_g'] for r in ok]):.4f} | "
                f"{max(r['max_gap_dev'] for r in sel):.3f} | {max(r['max_acc_carriage_g'] for r in sel):.4f} | "
                f"{np.mean([r['voltage_effort_V'] for r in sel]):.1f} | {timings.get(label, 0.0):.0f} |")
    lines += ["", "## Worst J per speed (over plant seeds); failed = did not cross", "",
              "| vehicle | km/h | " + " | ".join(labels) + " |", "|---|---|" + "---|" * len(labels)]
    for vehicle in sorted({r["vehicle"] for r in rows}):
        for speed in speeds:
            cells = []
            for label in labels:
                sel = [r["cost"] for r in rows if r["controller"] == label and r["vehicle"] == vehicle
                       and r["speed_kmh"] == speed]
                cells.append(_fmt_cost(max(sel)))
            lines.append(f"| {vehicle} | {speed:g} | " + " | ".join(cells) + " |")
    write_text_atomic(path, "\n".join(lines) + "\n")
