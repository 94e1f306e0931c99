"""ltv-lqg against lqr on the perturbed plants at low speed, over the estimator's trust in its model: the plateau
behind the benchmark's perturbed cells where ltv-lqg trails lqr (MG-1 175, MG-2 100-137.5 km/h), measured where the
benchmark never looks (the training rails, off-grid speeds).

    python benchmarks/ltv_lqg_plant_noise.py --out docs/benchmark/rough/ltv_lqg_plant_noise.md

The perturbed plants (``maglev_env.tasks.RANDOMIZATION``: EI and damping spread, sensor noise) differ from the
nominal plant ltv-lqg is designed on; the knob that says how far its Kalman filter trusts the model's plant states is
the process noise ``ltv_lqg.PLANT_NOISE`` (variance per period). For each candidate it runs ltv-lqg at
``CELLS`` on ``RAILS`` training rails (each rail's episode draws its own plant) and prints J per rail, its geometric
mean, and lqr's on the same episodes.
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

from agents.benchmark.scripts_common import checked_report_path, geometric_mean, write_report

CELLS = (("MG-2", 118.75), ("MG-1", 168.75))
RAILS = (0, 1, 2, 3)
PLANT_NOISES = (1e-15, 1e-13, 1e-11, 1e-9)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None, help="a Markdown file for the table (default: print only)")
    args = ap.parse_args(argv)
    report_path = checked_report_path(args.out)
    import agents.controllers.ltv_lqg as LL
    from agents.common.tasks import task_env_kwargs
    from agents.evaluation import evaluate
    from maglev_env.tasks import RANDOMIZATION

    kw = {**task_env_kwargs("rough"), "rail_bank": "train", **RANDOMIZATION}
    lines = ["# ltv-lqg on the perturbed plants at low speed: the estimator's process noise", "",
             "`python benchmarks/ltv_lqg_plant_noise.py --out docs/benchmark/rough/ltv_lqg_plant_noise.md` "
             f"(MaglevTwoSpanRough-v1, perturbed plants {RANDOMIZATION}, `rail_bank=\"train\"`, rails {RAILS}; J per rail, "
             "and the geometric mean over the rails over lqr's on the same episodes)", "",
             "| controller | PLANT_NOISE | " + " | ".join(f"{v} {s:g} km/h" for v, s in CELLS) + " |",
             "|---|---|" + "---|" * len(CELLS)]

    def run(name: str) -> list:
        out = []
        for vehicle, speed in CELLS:
            eps, _ = evaluate(name, [vehicle], [speed], seeds=RAILS, env_kwargs=kw, task="rough")
            out.append([e["cost"] if e["crossed"] else math.inf for e in eps])
        return out

    lqr = run("lqr")
    saved = LL.PLANT_NOISE
    rows = []
    try:
        for noise in PLANT_NOISES:
            LL.PLANT_NOISE = noise
            LL._DESIGNS.clear()
            rows.append((noise, run("ltv-lqg")))
    finally:
        LL.PLANT_NOISE = saved
        LL._DESIGNS.clear()

    def cell(js, ref):
        return ", ".join(f"{j:.5g}" for j in js) + f" (x {geometric_mean(js) / geometric_mean(ref):.4f})"

    lines.append("| lqr | | " + " | ".join(", ".join(f"{j:.5g}" for j in js) for js in lqr) + " |")
    for noise, result in rows:
        mark = " (shipped)" if noise == saved else ""
        lines.append(f"| ltv-lqg | {noise:g}{mark} | " + " | ".join(cell(js, ref) for js, ref in zip(result, lqr)) + " |")
    return write_report(lines, report_path)


if __name__ == "__main__":
    raise SystemExit(main())
