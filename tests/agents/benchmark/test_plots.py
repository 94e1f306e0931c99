"""The benchmark's figures: one name per method, distinct styles, failures in their own strip."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from agents.benchmark.aggregates import plot_performance_profile
from agents.benchmark.plots import FIXED_STYLES, method_name, method_style, method_styles, plot_metric
from agents.benchmark.summary import _write_summary, ranked_labels


def test_every_method_has_its_own_style_and_the_group_name():
    styles = method_styles([f"m{k}" for k in range(8)])
    assert len({(s["ls"] if isinstance(s["ls"], str) else repr(s["ls"]), s["marker"]) for s in styles.values()}) == 8
    widths = [s["lw"] for s in styles.values()]
    assert widths == sorted(widths, reverse=True)  # widest first: a line drawn over another leaves it visible
    assert method_name("ppo+lqr", 1) == "ppo+lqr" and method_name("ppo", 3) == "ppo"  # the tables' name


def test_a_method_keeps_its_colour_and_marker_in_every_figure():
    shipped = list(FIXED_STYLES)
    full = method_styles(shipped + ["my-run"])
    assert len({(s["color"], s["marker"]) for s in full.values()}) == len(full)  # distinct
    without_ceiling = method_styles([g for g in reversed(shipped) if g != "oracle"] + ["my-run"])  # other order
    for group, style in without_ceiling.items():
        assert (style["color"], style["ls"], style["marker"]) == (full[group]["color"], full[group]["ls"],
                                                                  full[group]["marker"]), group
    assert method_style("my-run") == method_style("my-run")  # an unknown group: stable by name


def test_the_summary_tables_are_ranked_by_J(tmp_path):
    rows = _rows()
    labels = ["gap-pid", "ppo_seed1", "ppo_seed0", "lqr", "ppo_residual_lqr"]
    assert ranked_labels(rows, labels) == ["lqr", "ppo_residual_lqr", "gap-pid", "ppo_seed0", "ppo_seed1"]
    group_of = {r["controller"]: r["group"] for r in rows}
    for r in rows:
        r.update(rms_gap_dev=0.01, rms_acc_carriage_g=0.01, max_acc_carriage_g=0.02, voltage_effort_V=1.0)
    agg = lambda s, n: {"iqm_score": s, "ci95": [s, s], "n_runs": n, "n_tasks": 6}
    aggregates = {"gap-pid": agg(1.0, 1), "ppo": agg(0.4, 2), "lqr": agg(2.0, 1), "ppo+lqr": agg(1.9, 1)}
    _write_summary(tmp_path / "summary.md", rows, labels, group_of, aggregates, {}, "t", [], ["gap-pid", "lqr"])
    text = (tmp_path / "summary.md").read_text()
    aggregate_table = text[text.index("## Aggregate"):text.index("## J per")]
    assert [aggregate_table.index(f"| {g} |") for g in ("lqr", "ppo+lqr", "gap-pid", "ppo")] == sorted(
        aggregate_table.index(f"| {g} |") for g in ("lqr", "ppo+lqr", "gap-pid", "ppo"))
    j_table = text[text.index("## J per"):text.index("## Worst J")]
    order = ["lqr", "ppo_residual_lqr", "gap-pid", "ppo_seed0", "ppo_seed1"]
    assert [j_table.index(f"| {c} |") for c in order] == sorted(j_table.index(f"| {c} |") for c in order)
    assert "| vehicle | km/h | " + " | ".join(order) + " |" in text


def test_figures_redraw_from_a_committed_episodes_csv(tmp_path):
    """benchmarks/replot.py: the figures from an episodes.csv alone (here the committed benchmark's rows at two
    speeds), every controller in the file, j_over_oracle.png among them."""
    import csv
    import importlib.util

    source = Path(__file__).resolve().parents[3] / "docs" / "benchmark" / "episodes.csv"
    with open(source, newline="", encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        kept = [row for row in reader if row["speed_kmh"] in ("100.0", "450.0") and row["seed"] == "0"]
        names = reader.fieldnames
    small = tmp_path / "episodes.csv"
    with open(small, "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=names)
        writer.writeheader()
        writer.writerows(kept)
    spec = importlib.util.spec_from_file_location("replot", source.parents[2] / "benchmarks" / "replot.py")
    replot = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(replot)
    assert replot.main([str(small), "--out", str(tmp_path / "figs")]) == 0
    for png in ("cost.png", "max_gap_dev.png", "max_carriage_acc.png", "j_over_oracle.png", "performance_profile.png"):
        assert (tmp_path / "figs" / png).stat().st_size > 10_000, png


def _rows():
    rows = []
    for label, group, factor in (("gap-pid", "gap-pid", 1.0), ("lqr", "lqr", 0.5), ("ppo_residual_lqr", "ppo+lqr", 0.5),
                                 ("ppo_seed0", "ppo", 2.0), ("ppo_seed1", "ppo", 3.0)):
        for vehicle in ("MG-1", "MG-2"):
            for speed in (100.0, 300.0, 450.0):
                failed = label == "ppo_seed1" and speed == 450.0
                rows.append({"controller": label, "group": group, "vehicle": vehicle, "speed_kmh": speed,
                             "crossed": not failed, "cost": math.inf if failed else 0.1 * factor,
                             "max_gap_dev": 1.0 if failed else 0.02 * factor})
    return rows


def test_plots_are_written(tmp_path):
    rows = _rows()
    labels = list(dict.fromkeys(r["controller"] for r in rows))
    group_of = {r["controller"]: r["group"] for r in rows}
    for key, log in (("cost", True), ("max_gap_dev", False)):
        plot_metric(tmp_path / f"{key}.png", rows, labels, group_of, key, key, "title", log=log,
                    limit=(0.05, "limit") if not log else None)
        with Image.open(tmp_path / f"{key}.png") as im:
            assert im.size[0] > im.size[1] > 300
    matrices = {"gap-pid": np.ones((1, 6)), "lqr": np.full((1, 6), 2.0), "ppo+lqr": np.full((1, 6), 2.0),
                "ppo": np.array([[0.5] * 6, [0.3] * 5 + [0.0]])}
    plot_performance_profile(tmp_path / "profile.png", matrices, "profile", reps=50)
    assert (tmp_path / "profile.png").stat().st_size > 0


def test_a_method_far_above_the_others_is_drawn_off_the_scale(tmp_path):
    """zn-pid's J is ~1000x the others': on a log panel the axis ends a quarter decade above the others' 98th
    percentile (so lqr 0.05 and gap-pid 0.1 are not one band at the bottom) and zn-pid is pinned to its top."""
    from agents.benchmark.plots import OFF_SCALE, _off_scale

    group_of = {"gap-pid": "gap-pid", "lqr": "lqr", "zn-pid": "zn-pid", "ppo_seed0": "ppo"}
    curves = {("gap-pid", "MG-1"): (0.1, 0.12), ("lqr", "MG-1"): (0.05, 0.06), ("ppo_seed0", "MG-1"): (0.2, math.nan),
              ("zn-pid", "MG-1"): (90.0, 150.0)}
    off, top = _off_scale(curves, ["gap-pid", "lqr", "ppo", "zn-pid"], group_of)
    assert off == ("zn-pid",)
    assert top == pytest.approx(np.percentile([0.1, 0.12, 0.05, 0.06, 0.2], 98.0) * 10 ** 0.25) and top < 90.0
    near = {**curves, ("zn-pid", "MG-1"): (0.05 * OFF_SCALE * 0.9, 0.05 * OFF_SCALE * 0.9)}   # within the factor
    assert _off_scale(near, ["gap-pid", "lqr", "ppo", "zn-pid"], group_of) == ((), None)
    rows = [{"controller": c, "group": group_of[c], "vehicle": "MG-1", "speed_kmh": s, "crossed": math.isfinite(v),
             "cost": v if math.isfinite(v) else math.inf}
            for (c, _), vals in curves.items() for s, v in zip((100.0, 450.0), vals)]
    plot_metric(tmp_path / "cost.png", rows, list(group_of), group_of, "cost", "J", "title", log=True)
    assert (tmp_path / "cost.png").stat().st_size > 10_000
