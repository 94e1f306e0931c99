"""ltv-lqg's effort weight per vehicle and its noise floors' scale, selected where the benchmark never looks: the training rail bank and speeds
between the benchmark's grid points (MaglevTwoSpanRough-v1, nominal plant).

    python benchmarks/ltv_lqg_effort.py --out docs/benchmark/rough/ltv_lqg_effort.md
    python benchmarks/ltv_lqg_effort.py --noisy --out docs/benchmark/rough/ltv_lqg_noisy.md

For each vehicle and candidate effort (per unit action squared) it runs ltv-lqg on the off-grid speeds
(``SPEEDS_KMH``, midway between benchmark cells) on ``RAILS`` rails of ``rail_bank="train"`` each, and prints the
geometric mean of J over the rails per speed, the crossings lost and the geometric mean over everything. The
selection rule: among the efforts that keep every crossing, the most cautious (largest) one whose geometric mean
is within ``NEAR_TIE`` of the lowest: the cost is flat in the effort over a decade, while a low effort loses
crossings at high speed where the supply binds. The benchmark's cells (the test bank, the grid speeds) then
measure the chosen design on rails and speeds the choice never saw (``benchmarks/causal_room.py``).

``--noisy``: the third stage, on the perturbed plants (``maglev_env.tasks.RANDOMIZATION``: EI and damping spread,
sensor noise; each rail's episode draws its own plant): the noisy-sensor factor (``ltv_lqg.NOISY_SENSOR_FACTOR``,
the effort and the noise floors times it where the sensors are noisy) among ``NOISY_FACTORS``, at the module's
efforts and floors, by the same rule, with lqr's geometric mean beside it; a factor must also keep every crossing
of a stress test at the top speeds (``STRESS_SPEEDS_KMH``) on ``STRESS_RAILS`` rails, where the supply binds and a
perturbed plant is lost first.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from agents.benchmark.scripts_common import checked_report_path, geometric_mean

SPEEDS_KMH = (106.25, 143.75, 193.75, 243.75, 293.75, 343.75, 393.75, 443.75)
CANDIDATES = {"MG-1": (1e-3, 3e-3, 1e-2, 3e-2), "MG-2": (1e-4, 3e-4, 1e-3, 3e-3)}
RAILS = (0, 1, 2)      # the episodes' seeds: three training rails per speed
NEAR_TIE = 0.01
NOISE_FACTORS = (1.0, 1.0 / 3.0, 0.1)   # the measurement noise floors' scale (``ltv_lqg.NOISE_FLOOR`` times)
NOISY_FACTORS = (1.0, 1.7, 3.0)         # the noisy-sensor caution (``ltv_lqg.NOISY_SENSOR_FACTOR``) candidates
#: the noisy stage's stress test where the supply binds: top speeds (off the benchmark's grid) on more rails
STRESS_SPEEDS_KMH = (431.25, 443.75, 448.75)
STRESS_RAILS = tuple(range(8))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None, help="a Markdown file for the table (default: print only)")
    ap.add_argument("--noisy", action="store_true",
                    help="the noisy-sensor factor on the perturbed plants instead of the efforts and floors")
    args = ap.parse_args(argv)
    args.out = checked_report_path(args.out)
    if args.noisy:
        return _write(noisy_stage(), args.out)
    import agents.controllers.ltv_lqg as LL
    from agents.common.tasks import task_env_kwargs
    from agents.evaluation import evaluate

    kw = {**task_env_kwargs("rough"), "rail_bank": "train"}
    lines = _header("# ltv-lqg's effort weight and noise floors, selected on the training rails at off-grid speeds",
                    "`python benchmarks/ltv_lqg_effort.py --out docs/benchmark/rough/ltv_lqg_effort.md` "
                    f"(MaglevTwoSpanRough-v1, nominal plant, `rail_bank=\"train\"`, rails {RAILS}; per speed the "
                    "geometric mean of J over the rails, lower is better; inf: a crossing was lost)",
                    ("effort", "noise floors x"))
    chosen, runs = {}, {}
    saved_effort, saved_floor = dict(LL.ROUGH_EFFORT), LL.NOISE_FLOOR.copy()

    def run(vehicle, effort, factor):
        LL.ROUGH_EFFORT[vehicle] = effort
        LL.NOISE_FLOOR = saved_floor * factor
        LL._DESIGNS.clear()
        eps, _ = evaluate("ltv-lqg", [vehicle], list(SPEEDS_KMH), seeds=RAILS, env_kwargs=kw, task="rough")
        J = {s: [e["cost"] if e["crossed"] else math.inf for e in eps if e["speed_kmh"] == s] for s in SPEEDS_KMH}
        runs[(vehicle, effort, factor)] = every = [j for js in J.values() for j in js]
        lost = sum(not math.isfinite(j) for j in every)
        lines.append(f"| {vehicle} | {effort:g} | {factor:.3g} | " + " | ".join(f"{geometric_mean(J[s]):.4g}" for s in SPEEDS_KMH)
                     + f" | {lost} | {geometric_mean(every):.5g} |")
        print(lines[-1], flush=True)
        return geometric_mean(every)

    try:
        # stage 1: the effort per vehicle at the module's noise floors
        for vehicle, efforts in CANDIDATES.items():
            scores = {effort: run(vehicle, effort, 1.0) for effort in efforts}
            low = min(scores.values())
            chosen[vehicle] = max(e for e, g in scores.items() if g <= (1.0 + NEAR_TIE) * low)
        # stage 2: the noise floors' scale at the chosen efforts, one for both vehicles
        scores = {}
        for factor in NOISE_FACTORS:
            every = []
            for vehicle, effort in chosen.items():
                if (vehicle, effort, factor) not in runs:
                    run(vehicle, effort, factor)
                every += runs[(vehicle, effort, factor)]
            scores[factor] = geometric_mean(every)
        low = min(scores.values())
        factor = max(f for f, g in scores.items() if g <= (1.0 + NEAR_TIE) * low)
    finally:
        LL.ROUGH_EFFORT.clear()
        LL.ROUGH_EFFORT.update(saved_effort)
        LL.NOISE_FLOOR = saved_floor
    lines += ["", f"Selected (the most cautious value within {NEAR_TIE:.0%} of the lowest geometric mean, every crossing "
              "kept; efforts first at the module's noise floors, then the floors' scale at those efforts): effort "
              + ", ".join(f"{v} {e:g}" for v, e in chosen.items())
              + f"; noise floors x {factor:.3g} ({', '.join(f'{g:.5g}' for g in scores.values())} for x "
              + ", ".join(f"{f:.3g}" for f in scores) + f"). `agents/controllers/ltv_lqg.py` has effort {saved_effort}, "
              f"floors {[float(f) for f in saved_floor]}."]
    print(lines[-1])
    return _write(lines, args.out)


def _header(title: str, command: str, settings: tuple) -> list:
    """A table's title, its command line and its head: vehicle, the two settings' columns, the speeds, lost, geo-mean."""
    return [title, "", command, "",
            f"| vehicle | {settings[0]} | {settings[1]} | " + " | ".join(f"{s:g}" for s in SPEEDS_KMH)
            + " | lost | geo-mean J |", "|---|---|---|" + "---|" * len(SPEEDS_KMH) + "---|---|"]


def _write(lines, out) -> int:
    if out is not None:
        out.write_text("\n".join(lines) + "\n")
        print(f"wrote {out}")
    return 0


def noisy_stage() -> list:
    """The noisy-sensor factor on the perturbed plants of the training rails (the table's lines)."""
    import agents.controllers.ltv_lqg as LL
    from agents.common.tasks import task_env_kwargs
    from agents.evaluation import evaluate
    from maglev_env.tasks import RANDOMIZATION

    kw = {**task_env_kwargs("rough"), "rail_bank": "train", **RANDOMIZATION}
    lines = _header("# ltv-lqg with noisy sensors: the caution factor, selected on the training rails at off-grid speeds",
                    "`python benchmarks/ltv_lqg_effort.py --noisy --out docs/benchmark/rough/ltv_lqg_noisy.md` "
                    f"(MaglevTwoSpanRough-v1, perturbed plants {RANDOMIZATION}, `rail_bank=\"train\"`, rails {RAILS}; "
                    "per speed the geometric mean of J over the rails; the factor multiplies the effort and the noise "
                    "floors)", ("controller", "factor"))
    saved = LL.NOISY_SENSOR_FACTOR
    scores = {}

    def run(controller, vehicle, factor, speeds=SPEEDS_KMH, rails=RAILS):
        LL.NOISY_SENSOR_FACTOR = factor
        LL._DESIGNS.clear()
        eps, _ = evaluate(controller, [vehicle], list(speeds), seeds=rails, env_kwargs=kw, task="rough")
        J = {s: [e["cost"] if e["crossed"] else math.inf for e in eps if e["speed_kmh"] == s] for s in speeds}
        every = [j for js in J.values() for j in js]
        lost = sum(not math.isfinite(j) for j in every)
        row = f"| {vehicle} | {controller} | {factor:g} | " + " | ".join(f"{geometric_mean(J[s]):.4g}" for s in speeds)
        if speeds == SPEEDS_KMH:
            lines.append(row + f" | {lost} | {geometric_mean(every):.5g} |")
            print(lines[-1], flush=True)
        else:
            stress.append(row + f" | {lost} |")
            print(stress[-1], flush=True)
        return every

    stress = ["", f"Stress test: the top speeds on rails {STRESS_RAILS[0]}-{STRESS_RAILS[-1]} (geometric mean of J "
              "per speed; lost: crossings lost)", "",
              "| vehicle | controller | factor | " + " | ".join(f"{s:g}" for s in STRESS_SPEEDS_KMH) + " | lost |",
              "|---|---|---|" + "---|" * len(STRESS_SPEEDS_KMH) + "---|"]
    stressed = {}
    try:
        for vehicle in CANDIDATES:
            run("lqr", vehicle, saved)
            run("lqr", vehicle, saved, STRESS_SPEEDS_KMH, STRESS_RAILS)
            for factor in NOISY_FACTORS:
                scores.setdefault(factor, []).extend(run("ltv-lqg", vehicle, factor))
                stressed.setdefault(factor, []).extend(
                    run("ltv-lqg", vehicle, factor, STRESS_SPEEDS_KMH, STRESS_RAILS))
    finally:
        LL.NOISY_SENSOR_FACTOR = saved
        LL._DESIGNS.clear()
    lines += stress
    for factor, every in stressed.items():
        if not all(math.isfinite(j) for j in every):
            scores[factor] = [math.inf]
    geo = {f: geometric_mean(every) for f, every in scores.items()}
    low = min(geo.values())
    chosen = max(f for f, g in geo.items() if g <= (1.0 + NEAR_TIE) * low)
    lines += ["", f"Selected (the most cautious factor within {NEAR_TIE:.0%} of the lowest geometric mean over both "
              f"vehicles, every crossing of both tables kept): {chosen:g} ("
              + ", ".join(f"x {f:g}: {g:.5g}" for f, g in geo.items())
              + f"). `agents/controllers/ltv_lqg.py` has {saved:g}."]
    print(lines[-1])
    return lines


if __name__ == "__main__":
    sys.exit(main())
