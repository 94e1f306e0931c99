"""How low J can go at all: per benchmark cell, a lower bound of J for ANY controller — causal or clairvoyant,
whatever it measures — within the supply, against the best causal classic controller and the oracle.

    python benchmarks/ceiling_bound.py [--task rough|smooth] [--plants 1,2] [--share 0.95] [--room FILE] [--out FILE]

The bound of a crossing is ``OracleController``'s ``J_bound`` (agents/controllers/oracle.py): the unconstrained
finite-horizon LQ optimum of J + effort (u/dV_max)^2 (effort 1e-6) on the linear time-varying model of the very
episode the benchmark runs (same reset seed, plant and rail), minus the effort term's largest possible value, so
J >= J_bound for every input sequence that respects the supply. It holds on the linear model; on the kernel (the
nonlinear magnet) a controller may fall below it by the linearisation's error, which this script measures on
the episodes at hand: the lowest J / J_bound of any controller in episodes.csv (learned ones included) over all
crossings; 1 minus that is the "shortfall" (0 if none falls below). ``--room`` adds the per-cell-tuned lqr of an
output of ``benchmarks/rough_room.py`` (its J is a median over the same plants, so it is compared per cell).

Per cell (the median over ``--plants``, as the benchmark aggregates): the best of gap-pid, lqr and mpc, and
bound/best and oracle/best. A cell where bound/best > ``--share`` asks, for J <= share x the best classic, a J
that no controller can reach on the linear model; with bound/best > share / (1 - shortfall) it is out of reach
on the kernel too, as far as the linearisation's error measured here goes. Reads the benchmark's episodes.csv of the task (run `maglev benchmark`
first); ~1-2 min for the rough task's 116 perturbed crossings.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

from agents.benchmark.scripts_common import read_room_results, refuse
from agents.common.files import OutputPathError, check_output_path
from agents.controllers import ANCHOR_CONTROLLERS
from agents.controllers.oracle import OracleController
from maglev_env import MaglevTwoSpanVectorEnv
from maglev_env.privileged import full_state
from maglev_env.tasks import env_settings, episode_seed

ROOT = Path(__file__).resolve().parent.parent
EPISODES = {"rough": ROOT / "docs" / "benchmark" / "rough" / "episodes.csv",
            "smooth": ROOT / "docs" / "benchmark" / "episodes.csv"}
CLASSIC = ANCHOR_CONTROLLERS  # the best causal classic: gap-pid, lqr, mpc (the registry's anchor records)


def crossing_bounds(task: str, vehicle: str, speeds_kmh, plants) -> list[dict]:
    """J_bound of each (speed, plant) crossing of the benchmark's episodes."""
    out = []
    for group in ({p for p in plants if p == 0}, {p for p in plants if p != 0}):
        if not group:
            continue
        cases = [(s, p) for p in sorted(group) for s in speeds_kmh]
        kwargs = env_settings(task, next(iter(group)))  # plants 1.. share one setting
        venv = MaglevTwoSpanVectorEnv(num_envs=len(cases), vehicle=vehicle, **kwargs)
        venv.reset(seed=[episode_seed(p, vehicle, s, task) for s, p in cases],
                   options={"speed_kmh": [s for s, _ in cases]})
        oracle = OracleController().bind_env(venv)
        state = full_state(venv)
        for i, (speed, plant) in enumerate(cases):
            out.append({"vehicle": vehicle, "speed_kmh": float(speed), "seed": int(plant),
                        "J_bound": oracle.plan(i, state).J_bound})
        venv.close()
    return out


def _name(index) -> str:
    vehicle, speed, seed = index
    return f"{vehicle}@{speed:g} plant {seed}"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="rough", help="rough or smooth")
    ap.add_argument("--plants", default="1,2", help="plant seeds, comma-separated (the benchmark's: 0, 1, 2)")
    ap.add_argument("--share", default="0.95", help="the target share of the best classic's J, in (0, 1]")
    ap.add_argument("--room", default="", help="an output of benchmarks/rough_room.py: its per-cell-tuned lqr counts "
                                               "in the shortfall too")
    ap.add_argument("--out", default="", help="also write the table to this file")
    args = ap.parse_args(argv)
    tuned = {}
    if args.room:
        try:
            tuned = {cell: j for cell, (j, _) in read_room_results(Path(args.room)).items()}
        except (OSError, UnicodeDecodeError, ValueError, IndexError) as exc:
            refuse(f"--room {args.room}: not a readable output of benchmarks/rough_room.py ({exc})")
        if not tuned:
            refuse(f"--room {args.room}: no cell in it (not an output of benchmarks/rough_room.py)")
    if args.task not in EPISODES:
        refuse(f"--task must be one of {', '.join(EPISODES)}, got {args.task!r}")
    try:
        plants = sorted({int(p) for p in args.plants.split(",")})
    except ValueError:
        refuse(f"--plants must be plant seeds 0, 1, 2 separated by commas, got {args.plants!r}")
    if not plants or any(p not in (0, 1, 2) for p in plants):
        refuse(f"--plants must be among the benchmark's plant seeds 0, 1, 2, got {args.plants!r}")
    try:
        share = float(args.share)
    except ValueError:
        share = float("nan")
    if not 0.0 < share <= 1.0:
        refuse(f"--share must be a number in (0, 1], got {args.share!r}")
    if args.out:
        try:
            out = check_output_path(args.out, "--out", "file")
        except OutputPathError as exc:
            refuse(str(exc))
    path = EPISODES[args.task]
    if not path.is_file():
        refuse(f"--task {args.task}: {path} is missing (run `maglev benchmark` for that task first)")
    frame = pd.read_csv(path)
    frame = frame[frame.seed.isin(plants)]
    missing = [c for c in (*CLASSIC, "oracle") if c not in set(frame.controller)]
    if missing:
        refuse(f"--task {args.task}: {path} has no {', '.join(missing)} episodes of plants {args.plants}")

    rows = []
    for vehicle in sorted(frame.vehicle.unique()):
        speeds = sorted(frame[frame.vehicle == vehicle].speed_kmh.unique())
        rows += crossing_bounds(args.task, vehicle, speeds, plants)
    bounds = pd.DataFrame(rows)
    kernel = frame.pivot_table(index=["vehicle", "speed_kmh", "seed"], columns="controller", values="cost")
    crossings = bounds.set_index(["vehicle", "speed_kmh", "seed"]).join(kernel)
    # the linearisation's error as the episodes show it: the lowest J / J_bound of any controller (a failed crossing
    # is inf) per crossing, and which one
    controllers = list(kernel.columns)
    ratio = crossings[controllers].div(crossings["J_bound"], axis=0)
    lowest = ratio.min(axis=1)
    worst = lowest.idxmin()
    shortfall = max(0.0, 1.0 - float(lowest.min()))
    cells = crossings.groupby(level=["vehicle", "speed_kmh"]).median()
    tuned_lines = []
    for cell, j in sorted(tuned.items()):
        if cell in cells.index:
            ratio_tuned = j / cells.loc[cell, "J_bound"]
            tuned_lines.append(f"{cell[0]}@{cell[1]:g} {ratio_tuned:.4f}")
            shortfall = max(shortfall, 1.0 - ratio_tuned)
    best = cells[list(CLASSIC)].min(axis=1)
    cells["bound/best"] = cells["J_bound"] / best
    cells["oracle/best"] = cells["oracle"] / best
    reach = share / (1.0 - shortfall)
    lines = [f"task {args.task}, plants {','.join(map(str, plants))} (median per cell); J_bound: the unconstrained "
             "clairvoyant LQ optimum on the linear model (benchmarks/ceiling_bound.py)",
             f"lowest J / J_bound of any of the {len(controllers)} controllers over {len(crossings)} crossings: "
             f"{lowest.min():.4f} ({ratio.loc[worst].idxmin()}, {_name(worst)})"
             + (f"; per-cell-tuned lqr J / J_bound ({args.room}): " + ", ".join(tuned_lines) if tuned_lines else "")
             + f": shortfall {shortfall:.4f}",
             f"{'cell':14} {'best classic':>12} {'J_bound':>9} {'bound/best':>10} {'oracle/best':>11}  verdict for "
             f"J <= {share:g} x best classic"]
    out_of_reach = 0
    for (vehicle, speed), r in cells.iterrows():
        if r["bound/best"] > reach:
            verdict = "out of reach (below the bound and its margin)"
            out_of_reach += 1
        elif r["bound/best"] > share:
            verdict = "below the linear bound (not the margin)"
        else:
            verdict = f"room: the bound is {r['bound/best'] / share:.3f} x the target"
        lines.append(f"{vehicle}@{speed:<8g} {best[(vehicle, speed)]:12.5f} {r['J_bound']:9.5f} "
                     f"{r['bound/best']:10.3f} {r['oracle/best']:11.3f}  {verdict}")
    lines.append(f"{out_of_reach} of {len(cells)} cells: J <= {share:g} x the best classic is below what any "
                 f"controller can reach (bound/best > {reach:.3f} = {share:g} / (1 - {shortfall:.4f}))")
    text = "\n".join(lines)
    print(text)
    if args.out:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
