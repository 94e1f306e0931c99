"""ltv-lqg's supply-constrained step: its horizon, selected where the benchmark never looks (the training rail bank,
speeds between the benchmark's grid points, where the supply binds).

    python benchmarks/ltv_lqg_horizon.py --out docs/benchmark/rough/ltv_lqg_horizon.md

For each candidate horizon (``HORIZONS``, control periods; 0: the law's input clipped to the supply, as before the
constrained step) it runs ltv-lqg on MaglevTwoSpanRough-v1 at the off-grid speeds ``SPEEDS_KMH`` on ``RAILS``
training rails (``rail_bank="train"``), on the nominal plant and on the perturbed plants
(``maglev_env.tasks.RANDOMIZATION``: each rail's episode draws its own EI, damping and sensor noise), and prints per
speed the geometric mean of J over the rails, the crossings lost, and the geometric mean over everything. The rule:
among the horizons that keep every crossing, the lowest geometric mean over both plant kinds, the shorter horizon
on a near tie (``NEAR_TIE``: less prediction per period). The benchmark's cells then measure the choice on rails
and speeds it never saw.
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

from agents.benchmark.scripts_common import checked_report_path, geometric_mean, write_report

HORIZONS = (0, 10, 20, 40)
SPEEDS_KMH = (343.75, 393.75, 431.25, 443.75, 448.75)
RAILS = tuple(range(6))
NEAR_TIE = 1e-5


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None, help="a Markdown file for the table (default: print only)")
    args = ap.parse_args(argv)
    report_path = checked_report_path(args.out)
    import agents.controllers.ltv_lqg as LL
    from agents.common.tasks import task_env_kwargs
    from agents.evaluation import evaluate
    from maglev_env.tasks import RANDOMIZATION

    plants = {"nominal": {**task_env_kwargs("rough"), "rail_bank": "train"},
              "perturbed": {**task_env_kwargs("rough"), "rail_bank": "train", **RANDOMIZATION}}
    lines = ["# ltv-lqg's constrained step: the horizon, selected on the training rails at off-grid speeds", "",
             "`python benchmarks/ltv_lqg_horizon.py --out docs/benchmark/rough/ltv_lqg_horizon.md` (MaglevTwoSpanRough-v1, "
             f"`rail_bank=\"train\"`, rails {RAILS}; perturbed: {RANDOMIZATION}; per speed the geometric mean of J over "
             "the rails; horizon 0: the law's input clipped to the supply)", "",
             "| plant | vehicle | horizon | " + " | ".join(f"{s:g}" for s in SPEEDS_KMH) + " | lost | geo-mean J |",
             "|---|---|---|" + "---|" * len(SPEEDS_KMH) + "---|---|"]
    saved = LL.HORIZON
    scores: dict[int, list] = {h: [] for h in HORIZONS}
    lost: dict[int, int] = {h: 0 for h in HORIZONS}
    try:
        for plant, kw in plants.items():
            for vehicle in ("MG-1", "MG-2"):
                for horizon in HORIZONS:
                    LL.HORIZON = horizon   # the designs do not depend on it: they stay cached across horizons
                    eps, _ = evaluate("ltv-lqg", [vehicle], list(SPEEDS_KMH), seeds=RAILS, env_kwargs=kw, task="rough")
                    J = {s: [e["cost"] if e["crossed"] else math.inf for e in eps if e["speed_kmh"] == s]
                         for s in SPEEDS_KMH}
                    every = [j for js in J.values() for j in js]
                    n_lost = sum(not math.isfinite(j) for j in every)
                    lost[horizon] += n_lost
                    scores[horizon] += [j for j in every if math.isfinite(j)]
                    row = (f"| {plant} | {vehicle} | {horizon} | " + " | ".join(f"{geometric_mean(J[s]):.4g}" for s in SPEEDS_KMH)
                           + f" | {n_lost} | {geometric_mean(every):.5g} |")
                    lines.append(row)
                    print(row, flush=True)
    finally:
        LL.HORIZON = saved
    # the geometric mean over the episodes each horizon crossed (the rule compares horizons that crossed them all)
    kept = [h for h in HORIZONS if lost[h] == 0]
    geo = {h: geometric_mean(scores[h]) for h in HORIZONS}
    lines.append("")
    if kept:
        low = min(geo[h] for h in kept)
        chosen = min(h for h in kept if geo[h] <= (1.0 + NEAR_TIE) * low)
        lines.append(f"Crossings lost per horizon: {lost}. Geometric mean of J over the crossed episodes: "
                     + ", ".join(f"{h}: {geo[h]:.5g}" for h in HORIZONS)
                     + f". Selected (every crossing kept, the lowest geometric mean, the shorter where equal within "
                     f"{NEAR_TIE:g}): horizon {chosen}. `agents/controllers/ltv_lqg.py` has HORIZON = {saved}.")
    else:
        lines.append(f"Every horizon lost crossings: {lost}.")
    return write_report(lines, report_path)


if __name__ == "__main__":
    raise SystemExit(main())
