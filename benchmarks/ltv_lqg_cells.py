"""ltv-lqg against lqr and the oracle on chosen cells of a task (nominal plant): the report for a task the
benchmark does not run, such as MaglevTwoSpanRough-v0 (+-100 V, the point magnet).

    python benchmarks/ltv_lqg_cells.py --task rough-v0 --speeds 100,200,300,400 \
        --out docs/benchmark/rough_v0_ltv_lqg.md

Per vehicle and speed: J of each controller (inf: the crossing was lost), the share of lqr's distance to the
oracle that ltv-lqg closes, (J_lqr - J) / (J_lqr - J_oracle), and the seconds per crossing of each controller
(designs and plans included).
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from agents.benchmark.scripts_common import checked_report_path, write_report

CONTROLLERS = ("gap-pid", "lqr", "ltv-lqg", "oracle")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="rough-v0")
    ap.add_argument("--speeds", default="100,200,300,400", help="comma-separated speeds (km/h)")
    ap.add_argument("--vehicles", default="MG-1,MG-2")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    report_path = checked_report_path(args.out)
    from agents.common.tasks import TASK_CHOICES, task_env_kwargs

    if args.task not in TASK_CHOICES:
        print(f"ltv_lqg_cells: --task must be one of {', '.join(TASK_CHOICES)}, got {args.task!r}", file=sys.stderr)
        return 2
    try:
        speeds = [float(s) for s in args.speeds.split(",")]
    except ValueError:
        print(f"ltv_lqg_cells: --speeds must be comma-separated numbers (km/h), got {args.speeds!r}", file=sys.stderr)
        return 2
    from agents.evaluation import evaluate

    kw = task_env_kwargs(args.task)
    J, secs = {}, {}
    for name in CONTROLLERS:
        for vehicle in args.vehicles.split(","):
            t0 = time.perf_counter()
            eps, _ = evaluate(name, [vehicle], speeds, env_kwargs=kw, task=args.task)
            secs[(name, vehicle)] = (time.perf_counter() - t0) / len(eps)
            for e in eps:
                J[(name, vehicle, e["speed_kmh"])] = e["cost"] if e["crossed"] else math.inf
            print(f"  {name} {vehicle}: {secs[(name, vehicle)]:.1f} s per crossing", file=sys.stderr, flush=True)
    lines = [f"# ltv-lqg on {args.task} (nominal plant)", "",
             f"`python benchmarks/ltv_lqg_cells.py --task {args.task} --speeds {args.speeds} --vehicles {args.vehicles}`",
             "", "| vehicle | km/h | " + " | ".join(f"J {c}" for c in CONTROLLERS) + " | share closed |",
             "|---|---|" + "---|" * len(CONTROLLERS) + "---|"]
    for vehicle in args.vehicles.split(","):
        for s in speeds:
            row = [J[(c, vehicle, s)] for c in CONTROLLERS]
            jl, jc, jo = J[("lqr", vehicle, s)], J[("ltv-lqg", vehicle, s)], J[("oracle", vehicle, s)]
            share = (jl - jc) / (jl - jo) if math.isfinite(jl + jc + jo) and jl > jo else math.nan
            lines.append(f"| {vehicle} | {s:g} | " + " | ".join(f"{j:.5g}" for j in row) + f" | {share:.2f} |")
    lines += ["", "Seconds per crossing (this machine, shared; designs and plans included): "
              + ", ".join(f"{c} {vehicle} {secs[(c, vehicle)]:.1f}" for c in CONTROLLERS
                          for vehicle in args.vehicles.split(","))]
    return write_report(lines, report_path)


if __name__ == "__main__":
    sys.exit(main())
