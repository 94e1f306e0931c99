"""The benchmark's per-speed plots: one panel per vehicle, one line per controller run, the worst value over the
plant seeds at each speed, and the figure style the performance profile shares (``method_styles``).

* One name per method in every output: the controller's group (``ppo``, ``ppo+lqr``, ``gap-pid``), as the
  summary's tables, aggregates.json and the performance profile name it; a group that pools several runs draws
  them all in its style under one legend entry (the legend's title says so; the tables give the run count).
* One colour, line style and marker per method in every figure and every benchmark (``FIXED_STYLES`` for the
  shipped controllers and groups, a stable pick from ``_EXTRA_STYLES`` by name for any other), so a method is
  recognised from figure to figure; lines that lie on each other stay visible: hollow markers of different
  shapes, the lines drawn widest first.
* Values that span decades (zn-pid's J and deviations are ~1000x the others') are drawn on log axes, and a method
  whose median is more than ``OFF_SCALE`` times the lowest method's median is drawn off the scale: the axis ends a
  quarter decade above the other methods' ``TOP_PERCENTILE``-th percentile, and every point above it sits on the
  top edge as an upward triangle in its method's colour (the off-scale method's legend entry says so; the values
  are in summary.md), so the competitive controllers are not flattened into one band at the bottom.
* A (vehicle, speed) where any plant seed's crossing failed is not a point on the curve (its value, e.g. a max
  gap deviation of 1 at contact, would read as a result): the line breaks there, and a strip of its own above
  the panel, titled "did not cross", has one row per method that failed somewhere with a red x at those speeds.
* The legend sits outside the axes, right of the panels.
"""
from __future__ import annotations

import math
from pathlib import Path

from maglev_env.files import savefig_atomic

FAIL_COLOR = "red"
#: a method whose median value is more than this many times the lowest method's median is drawn off the scale
OFF_SCALE = 20.0
#: with a method off the scale, the axis' top: this percentile of the other methods' values, a quarter decade up
#: (an outlier of theirs, e.g. a learned policy's one bad cell, is pinned to the top edge too)
TOP_PERCENTILE = 98.0
#: (colour, line style, marker) of every shipped controller and learned group, the same in every figure
FIXED_STYLES = {
    "zn-pid": ("#7f7f7f", ":", "v"),
    "gap-pid": ("#ff7f0e", "--", "s"),
    "lqr": ("#2ca02c", "-.", "^"),
    "mpc": ("#8c564b", (0, (5, 1)), "D"),
    "ltv-lqg": ("#d62728", "-", "d"),
    "oracle": ("#000000", "-", "*"),
    "ppo": ("#1f77b4", "-", "o"),
    "ppo+lqr": ("#9467bd", (0, (3, 1, 1, 1)), "P"),
    "distill:ppo": ("#17becf", (0, (1, 1)), "X"),
    "distill:ppo+lqr (privileged)": ("#e377c2", (0, (5, 2, 1, 2, 1, 2)), "h"),
    "sac": ("#bcbd22", "--", "<"),
    "td3": ("#393b79", "-.", ">"),
}
#: styles for any other group, picked by a stable hash of its name (the next free one where two would share)
_EXTRA_STYLES = [("#aec7e8", "-", "p"), ("#98df8a", "--", "d"), ("#ff9896", "-.", "8"), ("#c5b0d5", ":", "H"),
                 ("#c49c94", (0, (5, 1)), "o"), ("#f7b6d2", (0, (3, 1, 1, 1)), "s"), ("#dbdb8d", (0, (1, 1)), "^"),
                 ("#9edae5", "-", "D"), ("#637939", "--", "v"), ("#843c39", "-.", "P")]


def method_name(group: str, n_runs: int = 1) -> str:
    """The legend name of a method: its group, exactly as the summary's tables name it (``n_runs``: kept for the
    callers; the run count is in the tables and the legend's title)."""
    return group


def method_style(group: str, taken: set | None = None) -> tuple:
    """(colour, line style, marker) of ``group``: its fixed style, else one of ``_EXTRA_STYLES`` chosen by a stable
    hash of the name, skipping those in ``taken``."""
    import zlib

    if group in FIXED_STYLES:
        return FIXED_STYLES[group]
    start = zlib.crc32(group.encode("utf-8")) % len(_EXTRA_STYLES)
    for k in range(len(_EXTRA_STYLES)):
        style = _EXTRA_STYLES[(start + k) % len(_EXTRA_STYLES)]
        if style not in (taken or set()):
            return style
    return _EXTRA_STYLES[start]


def method_styles(groups) -> dict[str, dict]:
    """Matplotlib keyword arguments (color, ls, marker, lw, hollow markers) per group: the group's own style
    (``method_style``), the line width by the order given (widest first)."""
    groups = list(groups)
    out = {}
    taken = {FIXED_STYLES[g] for g in groups if g in FIXED_STYLES}
    for k, group in enumerate(groups):
        color, ls, marker = method_style(group, taken)
        taken.add((color, ls, marker))
        out[group] = {"color": color, "ls": ls, "marker": marker, "mfc": "white",
                      "mew": 1.2, "ms": 5, "lw": 1.2 + 1.6 * (len(groups) - 1 - k) / max(len(groups) - 1, 1)}
    return out


def pooled_legend_title(n_runs: dict) -> str | None:
    """The legend's title where a group pools several runs (``n_runs``: group -> runs), else None."""
    return "a group's runs share its style\n(run counts: summary.md)" if any(n > 1 for n in n_runs.values()) else None


def _worst(rows, label, vehicle, speed, key):
    sel = [r for r in rows if r["controller"] == label and r["vehicle"] == vehicle and r["speed_kmh"] == speed]
    failed = not all(r["crossed"] for r in sel)
    return (math.nan if failed else max(r[key] for r in sel)), failed


def _off_scale(curves: dict, groups: list, group_of: dict) -> tuple[tuple, float | None]:
    """(the methods drawn off the scale, the axis' top) for a log panel: methods whose median is more than
    ``OFF_SCALE`` times the lowest median; the top a quarter decade above the others' ``TOP_PERCENTILE``-th percentile."""
    by_group: dict = {g: [] for g in groups}
    for (label, _), values in curves.items():
        by_group[group_of[label]] += [v for v in values if math.isfinite(v) and v > 0]
    medians = {g: sorted(v)[len(v) // 2] for g, v in by_group.items() if v}
    if len(medians) < 2:
        return (), None
    low = min(medians.values())
    off = tuple(g for g, m in medians.items() if m > OFF_SCALE * low)
    rest = [v for g, vals in by_group.items() if g not in off for v in vals]
    if not off or not rest:
        return (), None
    import numpy as np

    return off, float(np.percentile(rest, TOP_PERCENTILE)) * 10 ** 0.25


def plot_metric(path: Path, rows: list[dict], labels: list[str], group_of: dict, key: str, ylabel: str, title: str,
                log: bool = False, limit: tuple[float, str] | None = None) -> None:
    """Write ``path``: ``key`` per speed for every label, failures in the strip above (module docstring)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    vehicles = sorted({r["vehicle"] for r in rows})
    speeds = sorted({r["speed_kmh"] for r in rows})
    groups = list(dict.fromkeys(group_of[label] for label in labels))
    runs_in = {g: [label for label in labels if group_of[label] == g] for g in groups}
    styles = method_styles(groups)
    failed_at = {(g, v): set() for g in groups for v in vehicles}
    curves = {}
    for vehicle in vehicles:
        for label in labels:
            values, failed = zip(*(_worst(rows, label, vehicle, s, key) for s in speeds))
            curves[label, vehicle] = values
            failed_at[group_of[label], vehicle].update(s for s, f in zip(speeds, failed) if f)
    failing = [g for g in groups if any(failed_at[g, v] for v in vehicles)]
    off, top = _off_scale(curves, groups, group_of) if log else ((), None)
    strip_rows = max(len(failing), 1)
    fig, axes = plt.subplots(2, len(vehicles), figsize=(5.4 * len(vehicles) + 2.2, 4.4 + 0.22 * strip_rows),
                             sharex=True, sharey="row", squeeze=False,
                             gridspec_kw={"height_ratios": [0.5 + 0.28 * strip_rows, 5.0], "hspace": 0.08})
    for col, vehicle in enumerate(vehicles):
        strip, ax = axes[0, col], axes[1, col]
        for label in labels:
            group = group_of[label]
            first = label == runs_in[group][0]
            name = method_name(group, len(runs_in[group])) + (" (above the axis: \u25b2)" if group in off else "")
            values = curves[label, vehicle]
            if top is not None:   # on the scale where it is, pinned to the top edge where it is above
                above = [s for s, v in zip(speeds, values) if v > top]
                values = [v if v <= top else math.nan for v in values]
                ax.plot(above, [top] * len(above), ls="none", marker="^", ms=6, color=styles[group]["color"],
                        clip_on=False)
            ax.plot(speeds, values, **styles[group], alpha=1.0 if len(runs_in[group]) == 1 else 0.75,
                    label=name if first else "_nolegend_")
        if limit is not None:
            ax.axhline(limit[0], color="0.25", ls=(0, (2, 2)), lw=1)
            ax.annotate(limit[1], (1.0, limit[0]), xycoords=("axes fraction", "data"), ha="right", va="bottom",
                        fontsize=7, color="0.25")
        if log:
            ax.set_yscale("log")
            if top is not None:
                ax.set_ylim(top=top)
        ax.set(xlabel="speed (km/h)")
        if col == 0:
            ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        # the failure strip: one row per method that failed somewhere (the same rows in every panel)
        for row, group in enumerate(failing):
            where = sorted(failed_at[group, vehicle])
            strip.plot(where, [row] * len(where), ls="none", marker="x", ms=7, mew=2, color=FAIL_COLOR)
        strip.set_ylim(strip_rows - 0.5, -0.5)
        strip.set_yticks(range(len(failing)))
        strip.set_yticklabels([method_name(g, len(runs_in[g])) for g in failing], fontsize=7)
        strip.tick_params(axis="y", length=0)
        strip.tick_params(axis="x", bottom=False, labelbottom=False)
        strip.set_xlim(speeds[0] - 0.04 * (speeds[-1] - speeds[0] or 1), speeds[-1] + 0.04 * (speeds[-1] - speeds[0] or 1))
        strip.grid(axis="x", alpha=0.3)
        strip.set_title(f"{vehicle}", fontsize=10)
        if not failing:
            strip.text(0.5, 0.5, "every crossing reached x = 2L", transform=strip.transAxes, ha="center",
                       va="center", fontsize=7, color="0.35")
        if col == 0:
            strip.set_ylabel("did not\ncross", fontsize=7, color=FAIL_COLOR, rotation=0, ha="right", va="center")
    handles, names = axes[1, 0].get_legend_handles_labels()
    if failing:
        handles.append(Line2D([], [], ls="none", marker="x", ms=7, mew=2, color=FAIL_COLOR))
        names.append("did not cross (strip above)")
    width = fig.get_figwidth()
    fig.subplots_adjust(left=0.75 / width, right=1.0 - 2.1 / width, top=0.86, bottom=0.12, wspace=0.08)
    legend = fig.legend(handles, names, loc="upper left", bbox_to_anchor=(1.0 - 2.0 / width, 0.80), fontsize=8,
                        frameon=False, title=pooled_legend_title({g: len(runs_in[g]) for g in groups}),
                        title_fontsize=7)
    legend._legend_box.align = "left"
    fig.suptitle(title, fontsize=11)
    try:
        savefig_atomic(fig, path, dpi=120, bbox_inches="tight")  # an error names the file
    finally:
        plt.close(fig)
