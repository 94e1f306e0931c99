"""The scan behind the MPC's horizon and weights (agents/controllers/mpc.py) and the rough task's LQR weights
(agents/controllers/lqr.py, ``ROUGH_WEIGHTS``): J per setting, both vehicles, gap-pid first for reference.

    python benchmarks/mpc_scan.py [--quick] [--lqr] [--task smooth|rough]

J (the benchmark's ride-and-gap cost) on model-selection speeds (none of the benchmark's grid, and 450 km/h),
nominal plant (seed 0) and, without --quick, the perturbed one (seed 1); a failed crossing prints inf. The MPC
rows also print the solve time per control period (all sub-envs of the batch together) and the wall time.
"""
from __future__ import annotations

import argparse
import itertools
import time

import numpy as np

from agents.controllers import PlantScales
from agents.controllers.lqr import LQGController, LQRWeights
from agents.controllers.mpc import MPCController
from agents.evaluation import evaluate
from maglev_env.tasks import RANDOMIZATION, task_env_kwargs

SPEEDS_KMH = [118.75, 268.75, 406.25, 450.0]
QUICK_SPEEDS_KMH = [193.75, 450.0]


def costs(spec, speeds, env_kwargs, seeds) -> np.ndarray:
    out = []
    for seed in seeds:
        kwargs = env_kwargs if seed == 0 else {**env_kwargs, **RANDOMIZATION}
        episodes, _ = evaluate(spec, ["MG-1", "MG-2"], speeds, seeds=(seed,), env_kwargs=kwargs)
        out += [e["cost"] for e in episodes]
    return np.array(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="two speeds, nominal plant only")
    parser.add_argument("--lqr", action="store_true", help="scan the LQR's weights instead of the MPC's horizon")
    parser.add_argument("--task", default="rough", choices=("smooth", "rough"))
    args = parser.parse_args()
    speeds = QUICK_SPEEDS_KMH if args.quick else SPEEDS_KMH
    seeds = (0,) if args.quick else (0, 1)
    env_kwargs = task_env_kwargs(args.task)
    base = costs("gap-pid", speeds, env_kwargs, seeds)
    lqr = costs("lqr", speeds, env_kwargs, seeds)
    print("lqr (the default design)".ljust(37) + " ".join(f"{x:8.3g}" for x in lqr))
    print(f"task {args.task}, speeds {speeds}, seeds {seeds}; columns MG-1 speeds then MG-2 (per seed)")
    print(f"{'gap-pid':<36} " + " ".join(f"{j:8.3g}" for j in base))
    if args.lqr:
        grid = [(None, e, g) for e, g in itertools.product((1e-6, 1e-5, 1e-4, 1e-3, 1e-2), (0.1, 1.0, 3.0))]
    else:
        # the horizon is also the constraint horizon: the rigid design model, fed an estimate that holds the
        # beam's deflection, predicts saturations far ahead that the loop never meets (a long horizon then
        # corrects when it should not); the scan shows where that starts
        efforts = (1e-5,) if args.task == "rough" else (1e-5, 1e-3)
        grid = [(n, e, 1.0 if args.task == "rough" else 0.1) for n, e in itertools.product((1, 3, 5, 10, 20, 40), efforts)]
    for horizon, effort, gap in grid:
        weights = LQRWeights(effort=effort, gap=gap)
        made = []

        def make(vehicle, config, weights=weights, horizon=horizon, made=made):
            scales = PlantScales.from_config(vehicle, config)
            c = (LQGController.from_scales(scales, weights) if horizon is None
                 else MPCController.from_scales(scales, weights, horizon=horizon))
            made.append(c)
            return c

        start = time.perf_counter()
        j = costs(make, speeds, env_kwargs, seeds)
        wall = time.perf_counter() - start
        label = f"{'lqr' if horizon is None else f'mpc N={horizon}'} effort={effort:g} gap={gap:g}"
        extra = ""
        if horizon is not None:
            t = np.concatenate([c.solve_times_s for c in made])
            extra = f"  solve/period {1e3 * t.mean():.2f} ms, wall {wall:.0f} s"
        finite = np.isfinite(j)
        wins = int(np.sum(j <= base))
        worst = float(np.max(j / lqr)) if np.all(np.isfinite(lqr)) else float("nan")
        print(f"{label:<36} " + " ".join(f"{x:8.3g}" for x in j) + f"  crossed {finite.sum()}/{j.size}, "
              f"<= gap-pid {wins}/{j.size}, worst J/J_lqr {worst:.3f}{extra}", flush=True)


if __name__ == "__main__":
    main()
