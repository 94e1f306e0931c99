"""How much room the rough task leaves below the best causal classic at a cell: the oracle's J there, and the J of
an lqr whose weights are tuned by Optuna for that very cell (a per-cell upper bound of what re-weighting the LQG
gives; not a controller the benchmark ships).

    python benchmarks/rough_room.py [--trials 40] [--cells MG-1@100,MG-1@125,...] [--rescore EARLIER_OUTPUT]

Default cells: those of docs/benchmark/rough/episodes.csv where the oracle's J (median over the perturbed plants)
is above 0.95 x the best of gap-pid, lqr and mpc, i.e. where issue "learning that earns its place"'s result 2
(J <= 0.95 x the best causal classic) would ask a causal controller to beat the clairvoyant ceiling. Objective:
the median over the benchmark's perturbed plants (seeds 1, 2) of J, as the benchmark aggregates it. Prints per
cell: best classic, oracle, tuned lqr (and its weights), each as a ratio to the best classic.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import optuna
import pandas as pd

from agents.benchmark.scripts_common import optimize_weights, read_room_results, refuse, suggest_weights
from agents.controllers import ANCHOR_CONTROLLERS, PlantScales
from agents.controllers.lqr import LQGController, LQRWeights
from agents.evaluation import evaluate
from maglev_env.tasks import env_settings

EPISODES = Path(__file__).resolve().parent.parent / "docs" / "benchmark" / "rough" / "episodes.csv"
PLANTS = (1, 2)


def perturbed_median(frame: pd.DataFrame) -> pd.DataFrame:
    return frame[frame.seed > 0].groupby(["controller", "vehicle", "speed_kmh"]).cost.median().unstack(0)


def tight_cells(table: pd.DataFrame, share: float = 0.95) -> list[tuple[str, float]]:
    best = table[list(ANCHOR_CONTROLLERS)].min(axis=1)
    return [cell for cell, ratio in (table["oracle"] / best).items() if ratio > share]


def lqr_cost(weights: LQRWeights, vehicle: str, speed_kmh: float, plants=PLANTS, reduce=np.median) -> float:
    """``reduce`` (median by default, as the benchmark aggregates) over ``plants`` of the J of an lqr with ``weights``
    at one cell of the rough task (a crossing that failed counts as inf)."""
    out = []
    for seed in plants:
        kwargs = env_settings("rough", seed)
        make = lambda v, cfg: LQGController.from_scales(PlantScales.from_config(v, cfg), weights)  # noqa: E731
        episodes, _ = evaluate(make, [vehicle], [speed_kmh], seeds=(seed,), env_kwargs=kwargs, task="rough")
        out.append(episodes[0]["cost"] if episodes[0]["crossed"] else np.inf)
    return float(reduce(out))


def tune(vehicle: str, speed_kmh: float, trials: int, seed: int = 0, plants=PLANTS,
         reduce=np.median) -> tuple[float, dict]:
    """The weights minimising ``lqr_cost`` at one cell: (best cost, its weights)."""
    def objective(trial: optuna.Trial) -> float:
        cost = lqr_cost(suggest_weights(trial), vehicle, speed_kmh, plants, reduce)
        return cost if np.isfinite(cost) else 1e9

    return optimize_weights(objective, trials, seed)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=40)
    ap.add_argument("--cells", default="", help="VEHICLE@SPEED,... (default: the cells where the oracle is above "
                                                "0.95 x the best classic)")
    ap.add_argument("--rescore", default="", help="an earlier output of this script: its tuned lqr J, re-expressed "
                                                  "against the current episodes.csv (no tuning; the tuned lqr does "
                                                  "not depend on the benchmark's controllers)")
    args = ap.parse_args(argv)
    if args.trials < 1:
        refuse(f"--trials must be a whole number >= 1, got {args.trials}")
    try:
        earlier = read_room_results(Path(args.rescore)) if args.rescore else {}
    except (OSError, UnicodeDecodeError, ValueError, IndexError) as exc:
        refuse(f"--rescore {args.rescore}: not a readable output of this script ({exc})")
    if args.rescore and not earlier:
        refuse(f"--rescore {args.rescore}: no cell in it (not an output of this script)")
    table = perturbed_median(pd.read_csv(EPISODES))
    cells = ([(c.split("@")[0], float(c.split("@")[1])) for c in args.cells.split(",")] if args.cells
             else list(earlier) if earlier else tight_cells(table))
    print(f"{'cell':14} {'best classic':>12} {'oracle/best':>11} {'tuned lqr/best':>14} {'tuned lqr J':>11}  "
          "tuned weights")
    for vehicle, speed in cells:
        best = float(table.loc[(vehicle, speed), list(ANCHOR_CONTROLLERS)].min())
        oracle = float(table.loc[(vehicle, speed), "oracle"])
        if earlier:
            tuned, weights = earlier[(vehicle, speed)]
        else:
            tuned, params = tune(vehicle, speed, args.trials)
            weights = ", ".join(f"{k}={v:.3g}" for k, v in params.items())
        print(f"{vehicle}@{speed:<8g} {best:12.5f} {oracle / best:11.3f} {tuned / best:14.3f} {tuned:11.5f}  "
              + weights, flush=True)

if __name__ == "__main__":
    main()
