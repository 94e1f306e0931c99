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
import sys
from pathlib import Path

import numpy as np
import optuna
import pandas as pd

from agents.common.seeds import plant_kwargs
from agents.common.tasks import task_env_kwargs
from agents.controllers import PlantScales
from agents.controllers.lqr import ROUGH_WEIGHTS, LQGController, LQRWeights
from agents.evaluation import evaluate

EPISODES = Path(__file__).resolve().parent.parent / "docs" / "benchmark" / "rough" / "episodes.csv"
PLANTS = (1, 2)
# search ranges (log-uniform) of the six design weights tuned, in the order they are drawn; wide enough that no
# optimum found lies on a bound (a first scan with effort >= 1e-6, gap <= 30, comfort >= 0.1 put its optima on
# those three bounds)
WEIGHT_RANGES = {"effort": (1e-9, 1e-2), "gap": (0.1, 1000.0), "comfort": (0.003, 10.0), "integral": (0.01, 10.0),
                 "rail_psd_scale": (0.1, 10.0), "rail_acc_m_s2": (2.0, 200.0)}


def perturbed_median(frame: pd.DataFrame) -> pd.DataFrame:
    return frame[frame.seed > 0].groupby(["controller", "vehicle", "speed_kmh"]).cost.median().unstack(0)


def tight_cells(table: pd.DataFrame, share: float = 0.95) -> list[tuple[str, float]]:
    best = table[["gap-pid", "lqr", "mpc"]].min(axis=1)
    return [cell for cell, ratio in (table["oracle"] / best).items() if ratio > share]


def lqr_cost(weights: LQRWeights, vehicle: str, speed_kmh: float, plants=PLANTS, reduce=np.median) -> float:
    """``reduce`` (median by default, as the benchmark aggregates) over ``plants`` of the J of an lqr with ``weights``
    at one cell of the rough task (a crossing that failed counts as inf)."""
    out = []
    for seed in plants:
        kwargs = {**task_env_kwargs("rough"), **plant_kwargs(seed)}
        make = lambda v, cfg: LQGController.from_scales(PlantScales.from_config(v, cfg), weights)  # noqa: E731
        episodes, _ = evaluate(make, [vehicle], [speed_kmh], seeds=(seed,), env_kwargs=kwargs, task="rough")
        out.append(episodes[0]["cost"] if episodes[0]["crossed"] else np.inf)
    return float(reduce(out))


def suggest_weights(trial: optuna.Trial) -> LQRWeights:
    """The trial's draw of the six weights of ``WEIGHT_RANGES`` (the others as ``LQRWeights`` has them)."""
    return LQRWeights(**{name: trial.suggest_float(name, low, high, log=True)
                         for name, (low, high) in WEIGHT_RANGES.items()})


def optimize_weights(objective, trials: int, seed: int = 0) -> tuple[float, dict]:
    """Optuna TPE (seeded) minimising ``objective(trial)``, its first trial ``ROUGH_WEIGHTS`` (so the best is never
    worse than that set on the objective): (best value, its weights)."""
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(sampler=optuna.samplers.TPESampler(seed=seed))
    study.enqueue_trial({name: getattr(ROUGH_WEIGHTS, name) for name in WEIGHT_RANGES})
    study.optimize(objective, n_trials=trials)
    return study.best_value, study.best_params


def tune(vehicle: str, speed_kmh: float, trials: int, seed: int = 0, plants=PLANTS,
         reduce=np.median) -> tuple[float, dict]:
    """The weights minimising ``lqr_cost`` at one cell: (best cost, its weights)."""
    def objective(trial: optuna.Trial) -> float:
        cost = lqr_cost(suggest_weights(trial), vehicle, speed_kmh, plants, reduce)
        return cost if np.isfinite(cost) else 1e9

    return optimize_weights(objective, trials, seed)


def _earlier_results(path: Path) -> dict:
    """{(vehicle, speed): (tuned J, weights text)} from an earlier output of this script (its tuned J, or its best
    classic x tuned/best where it predates the J column)."""
    out = {}
    for line in path.read_text(encoding="utf-8").splitlines()[1:]:
        tokens = line.split()
        parts = [t for t in tokens if "=" not in t]
        weights = " ".join(t for t in tokens if "=" in t)
        vehicle, speed = parts[0].split("@")
        tuned = float(parts[4]) if len(parts) > 4 else float(parts[1]) * float(parts[3])
        out[(vehicle, float(speed))] = (tuned, weights.strip())
    return out


def _refuse(message: str) -> None:
    """Bad input: one line naming the option, exit 2, before any work."""
    print(f"{Path(sys.argv[0]).name}: {message}", file=sys.stderr)
    raise SystemExit(2)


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
        _refuse(f"--trials must be a whole number >= 1, got {args.trials}")
    try:
        earlier = _earlier_results(Path(args.rescore)) if args.rescore else {}
    except (OSError, UnicodeDecodeError, ValueError, IndexError) as exc:
        _refuse(f"--rescore {args.rescore}: not a readable output of this script ({exc})")
    if args.rescore and not earlier:
        _refuse(f"--rescore {args.rescore}: no cell in it (not an output of this script)")
    table = perturbed_median(pd.read_csv(EPISODES))
    cells = ([(c.split("@")[0], float(c.split("@")[1])) for c in args.cells.split(",")] if args.cells
             else list(earlier) if earlier else tight_cells(table))
    print(f"{'cell':14} {'best classic':>12} {'oracle/best':>11} {'tuned lqr/best':>14} {'tuned lqr J':>11}  "
          "tuned weights")
    for vehicle, speed in cells:
        best = float(table.loc[(vehicle, speed), ["gap-pid", "lqr", "mpc"]].min())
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
