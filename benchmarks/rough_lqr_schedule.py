"""Tune the rough task's lqr weights per speed band: the gain schedule of ``configs/lqr_rough_v1_schedule.yaml``.

    python benchmarks/rough_lqr_schedule.py --vehicles MG-1,MG-2 --out configs/lqr_rough_v1_schedule.yaml

Why: ``benchmarks/rough_room.py`` found that re-weighting the LQG for one cell puts a causal lqr 10-21 % below
the single fixed ``ROUGH_WEIGHTS`` at high speed on MaglevTwoSpanRough-v1, so the fixed set understated the
classic anchor there (and with it the bar for a learned controller).

How, kept apart from the benchmark: three speed bands per vehicle (below 175, 175-300, from 300 km/h), one weight
set each; a band's training speeds are off the benchmark's 12.5 km/h grid (the model-selection speeds and
points between them); Optuna's TPE (seed 0) searches the six weights of ``rough_room.tune``'s ranges, first trial
``ROUGH_WEIGHTS``, on the geometric mean over the band's speeds and plant seeds 0 (nominal), 3-6 (randomised
plants the benchmark does not use: its perturbed plants are 1 and 2) of J / J_fixed, rejecting any trial worse
than the fixed set by more than 2 % on any of those crossings (``WORST_RATIO_ALLOWED``). Many crossings per trial,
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

from agents.benchmark.scripts_common import optimize_weights, refuse, suggest_weights
from agents.controllers import PlantScales
from agents.controllers.lqr import ROUGH_WEIGHTS, LQGController, LQRWeights
from agents.evaluation import evaluate
from maglev_env.params import ParameterError, load_vehicle
from maglev_env.tasks import env_settings
from maglev_env.yaml_safe import safe_load

TUNING_PLANTS = (0, 3, 4, 5, 6)
#: a trial worse than the fixed set by more than this on any training crossing is rejected: a first schedule tuned
#: on the geometric mean alone (plants 0, 3, 4) was 9 % better at the benchmark's median but lost one perturbed
#: crossing badly (29.8 x the fixed set's J at MG-1 137.5 km/h, 4.1 x at MG-2 450 km/h): aggressive designs that
#: saturate on an unlucky plant
WORST_RATIO_ALLOWED = 1.02
#: a band keeps its tuned set only where that gains at least this share on its training crossings; elsewhere the
#: fixed set stays. Why: below it the gain is within what another rail draw moves (the per-cell room at low speed
#: is ~3.5 %, rough_room.py), and a tuned set buys it with a higher-gain design whose rare saturations the
#: training crossings cannot rule out: this schedule's MG-1 low band (gain 4.2 %) lost one perturbed benchmark
#: crossing (MG-1 137.5 km/h, plant 2: 4.1 x the fixed set's J, 5 % of the periods saturated). That rule was
#: set after seeing that crossing, and is reported so.
MIN_GAIN = 0.05
#: (lower edge km/h, training speeds km/h): the band holds speeds from its edge to the next band's
BANDS = ((0.0, (106.25, 118.75, 131.25, 143.75, 156.25)),
         (175.0, (181.25, 193.75, 231.25, 268.75, 293.75)),
         (300.0, (306.25, 343.75, 368.75, 406.25, 431.25, 443.75)))


def costs(weights: LQRWeights, vehicle: str, speeds) -> np.ndarray:
    """J of an lqr with ``weights`` at ``speeds`` x ``TUNING_PLANTS`` on the rough task (inf where it failed)."""
    make = lambda v, cfg: LQGController.from_scales(PlantScales.from_config(v, cfg), weights)  # noqa: E731
    out = []
    for group in ((0,), tuple(s for s in TUNING_PLANTS if s != 0)):  # the randomised plants share env settings
        kwargs = env_settings("rough", group[0])
        episodes, _ = evaluate(make, [vehicle], list(speeds), seeds=group, env_kwargs=kwargs, task="rough")
        out += [e["cost"] if e["crossed"] else np.inf for e in episodes]
    return np.array(out)


def tune_band(vehicle: str, speeds, trials: int) -> tuple[float, dict]:
    fixed = costs(ROUGH_WEIGHTS, vehicle, speeds)

    def objective(trial: optuna.Trial) -> float:
        ratio = costs(suggest_weights(trial), vehicle, speeds) / fixed
        if not np.all(np.isfinite(ratio)):
            return 1e9
        if ratio.max() > WORST_RATIO_ALLOWED:
            return 1.0 + float(ratio.max())  # rejected, but ordered (TPE learns where the bad region is)
        return float(np.exp(np.mean(np.log(ratio))))

    return optimize_weights(objective, trials)


def band_entry(lower: float, speeds, ratio: float, params: dict) -> dict:
    """The YAML entry of a band: the tuned weights if they gain MIN_GAIN, else the fixed set (``kept_fixed``)."""
    entry = {"from_kmh": lower, "training_speeds_kmh": list(speeds)}
    if ratio <= 1.0 - MIN_GAIN:
        return {**entry, **{k: float(f"{v:.4g}") for k, v in params.items()}, "J_over_fixed": float(f"{ratio:.4g}")}
    fixed = {k: getattr(ROUGH_WEIGHTS, k) for k in params}
    return {**entry, **fixed, "kept_fixed": True, "tuned_J_over_fixed": float(f"{ratio:.4g}"),
            "tuned": {k: float(f"{v:.4g}") for k, v in params.items()}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", default="MG-1,MG-2")
    ap.add_argument("--trials", type=int, default=40)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    vehicles = args.vehicles.split(",")
    if args.trials < 1:
        refuse(f"--trials must be a whole number >= 1, got {args.trials}")
    for vehicle in vehicles:
        try:
            load_vehicle(vehicle)
        except ParameterError as exc:
            refuse(f"--vehicles: {exc}")
    out = Path(args.out)
    if out.is_dir() or not out.parent.is_dir():
        refuse(f"--out must be a YAML file in an existing folder, got {args.out}")
    table = safe_load(out.read_text()) if out.is_file() else None
    table = table or {"tuned_on": {"plant_seeds": list(TUNING_PLANTS), "trials": args.trials, "min_gain": MIN_GAIN,
                                   "worst_ratio_allowed": WORST_RATIO_ALLOWED,
                                   "objective": "geometric mean of J / J_fixed over the band's speeds x plant seeds, "
                                                "no crossing above WORST_RATIO_ALLOWED x J_fixed",
                                   "command": "python benchmarks/rough_lqr_schedule.py"}, "vehicles": {}}
    for vehicle in vehicles:
        bands = []
        for lower, speeds in BANDS:
            t0 = time.perf_counter()
            ratio, params = tune_band(vehicle, speeds, args.trials)
            bands.append(band_entry(lower, speeds, ratio, params))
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
