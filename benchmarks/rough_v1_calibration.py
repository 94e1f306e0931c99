"""Calibration of the rough task against the smooth one: gap-pid and lqr per (vehicle, speed) cell.

    python benchmarks/rough_v1_calibration.py [--task rough] [--json out.json]

Runs the classic controllers as ``maglev benchmark`` does (plant seed 0 nominal, seeds 1-2 with the
benchmark's randomisation) at the benchmark's speeds (grid and off-grid) and the held-out 137, 262, 333 and
421 km/h (marked *), MG-1 and MG-2, on the smooth task and on ``--task`` (default ``rough``:
MaglevTwoSpanRough-v1). Prints per cell the median J over the seeds on both tasks and their ratio, the
largest saturation fraction (share of control steps with the voltage at its limit) and the crossings, then
per controller whether every episode crossed, the largest saturation fraction and the median J ratio over
the cells: the calibration targets of docs/model.md §1 (MaglevTwoSpanRough-v1).
"""
from __future__ import annotations

import argparse
import json

import numpy as np

from agents.benchmark.run import OFF_GRID_KMH
from agents.evaluation import evaluate
from maglev_env.constants import GRID_KMH
from maglev_env.tasks import RANDOMIZATION, task_env_kwargs

HELD_OUT_KMH = (137.0, 262.0, 333.0, 421.0)
CONTROLLERS = ("gap-pid", "lqr")


def run(task: str) -> list[dict]:
    speeds = sorted(set(GRID_KMH) | set(OFF_GRID_KMH) | set(HELD_OUT_KMH))
    rows = []
    for name in ("smooth", task):
        base = task_env_kwargs(name)
        for ctrl in CONTROLLERS:
            for seed in range(3):
                kwargs = dict(base) if seed == 0 else {**base, **RANDOMIZATION}
                episodes, _ = evaluate(ctrl, ["MG-1", "MG-2"], speeds, seeds=(seed,), env_kwargs=kwargs)
                rows += [dict(task=name, ctrl=ctrl, vehicle=e["vehicle"], speed=e["speed_kmh"], seed=seed,
                              J=e["cost"], sat=e["saturation_fraction"], crossed=e["crossed"]) for e in episodes]
    return rows


def report(rows: list[dict], task: str) -> None:
    speeds = sorted({r["speed"] for r in rows})
    for ctrl in CONTROLLERS:
        print(f"\n== {ctrl}: median J over the plant seeds, largest saturation fraction, crossings on {task}")
        print(f"{'vehicle':7s} {'km/h':>7s} {'J smooth':>9s} {'J ' + task:>10s} {'ratio':>6s} {'sat smooth':>10s} "
              f"{'sat ' + task:>10s} {'crossed':>8s}")
        ratios, sats, all_crossed = [], [], True
        for vehicle in ("MG-1", "MG-2"):
            for s in speeds:
                cells = {t: [r for r in rows if (r["task"], r["ctrl"], r["vehicle"], r["speed"]) == (t, ctrl, vehicle, s)]
                         for t in ("smooth", task)}
                med = {t: float(np.median([r["J"] if r["J"] is not None else np.inf for r in c])) for t, c in cells.items()}
                sat = {t: max(r["sat"] for r in c) for t, c in cells.items()}
                crossed = sum(r["crossed"] for r in cells[task])
                all_crossed &= crossed == len(cells[task])
                ratios.append(med[task] / med["smooth"])
                sats.append(sat[task])
                mark = "*" if s in HELD_OUT_KMH else " "
                print(f"{vehicle:7s} {s:6.2f}{mark} {med['smooth']:9.4f} {med[task]:10.4f} {ratios[-1]:6.2f} "
                      f"{sat['smooth']:10.3f} {sat[task]:10.3f} {crossed:>4d}/{len(cells[task])}")
        print(f"{ctrl}: every {task} episode crossed: {all_crossed}; largest saturation fraction {max(sats):.3f}; "
              f"median J ratio {task}/smooth over {len(ratios)} cells {np.median(ratios):.2f} "
              f"(min {min(ratios):.2f})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="rough", help="the rough task to calibrate (default rough: v1)")
    parser.add_argument("--json", default=None, help="also write every episode's row to this JSON file")
    args = parser.parse_args()
    rows = run(args.task)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as handle:
            json.dump(rows, handle)
    report(rows, args.task)


if __name__ == "__main__":
    main()
