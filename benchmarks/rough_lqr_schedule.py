"""Tune the rough task's lqr weights per speed band: the gain schedule of ``configs/lqr_rough_v1_schedule.yaml``.

    python benchmarks/rough_lqr_schedule.py --vehicles MG-1,MG-2 --out configs/lqr_rough_v1_schedule.yaml

Why: ``benchmarks/rough_room.py`` found that re-weighting the LQG for one cell puts a causal lqr 10-21 % below
the single fixed ``ROUGH_WEIGHTS`` at high speed on MaglevTwoSpanRough-v1, so the fixed set understated the
classic anchor there (and with it the bar for a learned controller).

How, kept apart from the benchmark: three speed bands per vehicle (below 175, 175-300, from 300 km/h), one weight
set each; a band's training speeds are off the benchmark's 12.5 km/h grid (the model-selection speeds and
points between them); Optuna's TPE (seed 0) searches the six weights of ``rough_room.tune``'s ranges, first trial
``ROUGH_WEIGHTS``, on the geometric mean over the band's speeds and plant seeds 0 (nominal), 3 and 4 (randomised
plants the benchmark does not use: its perturbed plants are 1 and 2) of J / J_fixed. Many crossings per trial,
not one cell: a first version tuned each model-selection speed on its 3 crossings alone and its weights did not
carry to a speed 15 km/h away (1.48 x the fixed set at MG-1 421 km/h).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import optuna
import yaml

from agents.common.seeds import plant_kwargs
from agents.common.tasks import task_env_kwargs
from agents.controllers import PlantScales
from agents.controllers.lqr import ROUGH_WEIGHTS, LQGController, LQRWeights
from agents.evaluation import evaluate

sys.path.insert(0, str(Path(__file__).resolve().parent))
from rough_room import COMFORT_RANGE, EFFORT_RANGE, GAP_RANGE  # noqa: E402

TUNING_PLANTS = (0, 3, 4)
#: (lower edge km/h, training speeds km/h): the band holds speeds from its edge to the next band's
BANDS = ((0.0, (106.25, 118.75, 131.25, 143.75, 156.25)),
         (175.0, (181.25, 193.75, 231.25, 268.75, 293.75)),
         (300.0, (306.25, 343.75, 368.75, 406.25, 431.25, 443.75)))


def costs(weights: LQRWeights, vehicle: str, speeds) -> np.ndarray:
    """J of an lqr with ``weights`` at ``speeds`` x ``TUNING_PLANTS`` on the rough task (inf where it failed)."""
    make = lambda v, cfg: LQGController.from_scales(PlantScales.from_config(v, cfg), weights)  # noqa: E731
    out = []
    for group in ((0,), tuple(s for s in TUNING_PLANTS if s != 0)):  # the randomised plants share env settings
        kwargs = {**task_env_kwargs("rough"), **plant_kwargs(group[0])}
        episodes, _ = evaluate(make, [vehicle], list(speeds), seeds=group, env_kwargs=kwargs, task="rough")
        out += [e["cost"] if e["crossed"] else np.inf for e in episodes]
    return np.array(out)


def tune_band(vehicle: str, speeds, trials: int) -> tuple[float, dict]:
    fixed = costs(ROUGH_WEIGHTS, vehicle, speeds)

    def objective(trial: optuna.Trial) -> float:
        w = LQRWeights(effort=trial.suggest_float("effort", *EFFORT_RANGE, log=True),
                       gap=trial.suggest_float("gap", *GAP_RANGE, log=True),
                       comfort=trial.suggest_float("comfort", *COMFORT_RANGE, log=True),
                       integral=trial.suggest_float("integral", 0.01, 10.0, log=True),
                       rail_psd_scale=trial.suggest_float("rail_psd_scale", 0.1, 10.0, log=True),
                       rail_acc_m_s2=trial.suggest_float("rail_acc_m_s2", 2.0, 200.0, log=True))
        ratio = costs(w, vehicle, speeds) / fixed
        return float(np.exp(np.mean(np.log(ratio)))) if np.all(np.isfinite(ratio)) else 1e9

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(sampler=optuna.samplers.TPESampler(seed=0))
    b = ROUGH_WEIGHTS
    study.enqueue_trial(dict(effort=b.effort, gap=b.gap, comfort=b.comfort, integral=b.integral,
                             rail_psd_scale=b.rail_psd_scale, rail_acc_m_s2=b.rail_acc_m_s2))
    study.optimize(objective, n_trials=trials)
    return study.best_value, study.best_params


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", default="MG-1,MG-2")
    ap.add_argument("--trials", type=int, default=40)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    out = Path(args.out)
    table = yaml.safe_load(out.read_text()) if out.is_file() else None
    table = table or {"tuned_on": {"plant_seeds": list(TUNING_PLANTS), "trials": args.trials,
                                   "objective": "geometric mean of J / J_fixed over the band's speeds x plant seeds",
                                   "command": "python benchmarks/rough_lqr_schedule.py"}, "vehicles": {}}
    for vehicle in args.vehicles.split(","):
        bands = []
        for lower, speeds in BANDS:
            t0 = time.perf_counter()
            ratio, params = tune_band(vehicle, speeds, args.trials)
            bands.append({"from_kmh": lower, "training_speeds_kmh": list(speeds),
                          **{k: float(f"{v:.4g}") for k, v in params.items()},
                          "J_over_fixed": float(f"{ratio:.4g}")})
            print(f"{vehicle} from {lower} km/h: J / J_fixed {ratio:.3f} ({time.perf_counter() - t0:.0f} s)",
                  flush=True)
        table["vehicles"][vehicle] = bands
    out.write_text("# the rough task's lqr gain schedule (agents/controllers/lqr.py, rough_weight_schedule), written by\n"
                   "# benchmarks/rough_lqr_schedule.py: per vehicle, speed bands from from_kmh up to the next band's,\n"
                   "# each with its LQRWeights fields; training speeds and J_over_fixed (the tuning's geometric mean\n"
                   "# of J / J_fixed there) for the record\n" + yaml.safe_dump(table, sort_keys=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
