"""The causal anchor against the corrected ceiling, per benchmark cell: ltv-lqg and the oracle rerun on a
benchmark's cells and plants, every other controller taken from its episodes.csv.

    python benchmarks/causal_room.py docs/benchmark/rough/episodes.csv --task rough --out docs/benchmark/rough/causal_room

``--oracle-from`` / ``--ltv-lqg-from`` take those episodes from an earlier run's files instead of rerunning them
(the rescored benchmark's episodes.csv holds ltv-lqg's; an earlier OUT/episodes.csv the oracle's with J_bound).

Writes OUT/episodes.csv (the new ltv-lqg and oracle episodes, with the oracle's J_bound), OUT/room.md (per cell,
nominal plant: J of lqr, ltv-lqg and the oracle, the share of lqr's distance to the ceiling that ltv-lqg closes,
(J_lqr - J) / (J_lqr - J_oracle), and the issue's target J <= J_lqr - 0.5 (J_lqr - J_oracle); perturbed plants: the
median over plants of ltv-lqg against lqr; the ceiling's checks: the lowest J / J_oracle and J / J_bound of any
episode of any controller) and OUT/share_closed.png (the share per speed and vehicle). Prints the time per
crossing of ltv-lqg (its designs included) and of the oracle.
"""
from __future__ import annotations

import argparse
import csv
import math
import statistics
import sys
import time
from collections import defaultdict
from pathlib import Path

NEW = ("ltv-lqg", "oracle")


def _run(controller, cells, task):
    from agents.evaluation import evaluate
    from maglev_env.tasks import env_settings

    out, t0, n = {}, time.perf_counter(), 0
    for (vehicle, plant), speeds in sorted(cells.items()):
        eps, _ = evaluate(controller, [vehicle], sorted(speeds), seeds=(plant,),
                          env_kwargs=env_settings(task, plant), task=task)
        for e in eps:
            out[(vehicle, e["speed_kmh"], plant)] = e
            n += 1
        print(f"  {controller} {vehicle} plant {plant}: {len(eps)} crossings", file=sys.stderr, flush=True)
    return out, (time.perf_counter() - t0) / max(n, 1)


def _read(controller, path, task):
    """The episodes of ``controller`` on ``task`` in the CSV ``path`` (cell -> the columns OUT/episodes.csv keeps)."""
    out = {}
    for r in csv.DictReader(path.open()):
        if r["controller"] == controller and r["task"] == task:
            out[(r["vehicle"], float(r["speed_kmh"]), int(r["seed"]))] = {
                "cost": float(r["cost"]), "crossed": r["crossed"] == "True",
                "J_bound": float(r["J_bound"]) if r.get("J_bound") else math.nan,
                **{c: r[c] for c in ("reset_seed", "rms_gap_dev", "rms_acc_carriage_g", "saturation_fraction")}}
    if not out:
        raise SystemExit(f"causal_room: no {controller} episodes of task {task} in {path}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("episodes", type=Path)
    ap.add_argument("--task", default="rough")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--plants", default=None, help="comma-separated plant seeds (default: the file's)")
    ap.add_argument("--oracle-from", type=Path, default=None,
                    help="an earlier run's OUT/episodes.csv: its oracle episodes instead of a rerun")
    ap.add_argument("--ltv-lqg-from", type=Path, default=None,
                    help="an episodes.csv with ltv-lqg's episodes of these cells (a rescored benchmark's) instead of a rerun")
    args = ap.parse_args(argv)
    if not args.episodes.is_file():
        print(f"causal_room: {args.episodes} is not a file", file=sys.stderr)
        return 2
    if args.out.exists() and not args.out.is_dir():
        print(f"causal_room: --out {args.out} is a file, not a folder", file=sys.stderr)
        return 2
    rows = [r for r in csv.DictReader(args.episodes.open()) if r["task"] == args.task and r["controller"] not in NEW]
    try:
        plants = None if args.plants is None else {int(p) for p in args.plants.split(",")}
    except ValueError:
        print(f"causal_room: --plants must be comma-separated plant seeds (integers), got {args.plants!r}", file=sys.stderr)
        return 2
    rows = [r for r in rows if plants is None or int(r["seed"]) in plants]
    if not rows:
        print(f"causal_room: no {args.task} episodes in {args.episodes}", file=sys.stderr)
        return 2
    cells = defaultdict(set)
    for r in rows:
        cells[(r["vehicle"], int(r["seed"]))].add(float(r["speed_kmh"]))
    args.out.mkdir(parents=True, exist_ok=True)
    if args.ltv_lqg_from is not None:
        causal, t_causal = _read("ltv-lqg", args.ltv_lqg_from, args.task), math.nan
    else:
        causal, t_causal = _run("ltv-lqg", cells, args.task)
    if args.oracle_from is not None:
        ceiling, t_oracle = _read("oracle", args.oracle_from, args.task), math.nan
    else:
        ceiling, t_oracle = _run("oracle", cells, args.task)
    J = defaultdict(dict)   # cell -> controller -> J
    for r in rows:
        J[(r["vehicle"], float(r["speed_kmh"]), int(r["seed"]))][r["controller"]] = float(r["cost"])
    for name, eps in (("ltv-lqg", causal), ("oracle", ceiling)):
        for cell, e in eps.items():
            J[cell][name] = e["cost"]
    with (args.out / "episodes.csv").open("w", newline="") as f:
        cols = ["controller", "task", "vehicle", "speed_kmh", "seed", "reset_seed", "cost", "crossed", "J_bound",
                "rms_gap_dev", "rms_acc_carriage_g", "saturation_fraction"]
        w = csv.writer(f)
        w.writerow(cols)
        for name, eps in (("ltv-lqg", causal), ("oracle", ceiling)):
            for cell in sorted(eps):
                e = {**eps[cell], "controller": name, "task": args.task, "vehicle": cell[0], "speed_kmh": cell[1],
                     "seed": cell[2]}
                w.writerow([e.get(c, "") for c in cols])
    lines = [f"# ltv-lqg against lqr and the corrected oracle, task {args.task}", "",
             f"`python benchmarks/causal_room.py {args.episodes} --task {args.task} --out {args.out}"
             + (f" --oracle-from {args.oracle_from}" if args.oracle_from else "")
             + (f" --ltv-lqg-from {args.ltv_lqg_from}" if args.ltv_lqg_from else "") + "`", "",
             f"Time per crossing (this machine, shared): ltv-lqg {t_causal:.2f} s (designs included), "
             f"oracle {t_oracle:.2f} s.", "",
             "Nominal plant (plant 0): share = (J_lqr - J_ltv-lqg) / (J_lqr - J_oracle); target J <= J_lqr - 0.5 (J_lqr - J_oracle).",
             "", "| vehicle | km/h | J lqr | J ltv-lqg | J oracle | share closed | target met |", "|---|---|---|---|---|---|---|"]
    shares = defaultdict(list)
    met = total = 0
    for cell in sorted(c for c in J if c[2] == 0):
        d = J[cell]
        if "lqr" not in d or "oracle" not in d:
            continue
        room = d["lqr"] - d["oracle"]
        share = (d["lqr"] - d["ltv-lqg"]) / room if room > 0 and math.isfinite(d["ltv-lqg"]) else -math.inf
        ok = d["ltv-lqg"] <= d["lqr"] - 0.5 * room
        met += ok
        total += 1
        shares[cell[0]].append((cell[1], share))
        lines.append(f"| {cell[0]} | {cell[1]:g} | {d['lqr']:.5g} | {d['ltv-lqg']:.5g} | {d['oracle']:.5g} | "
                     f"{share:.2f} | {'yes' if ok else 'no'} |")
    lines += ["", f"Target met at {met} of {total} cells."]
    per = [c for c in J if c[2] != 0]
    if per:
        lines += ["", "Perturbed plants (median over plants per cell): ltv-lqg no worse than lqr at "]
        by_cell = defaultdict(lambda: defaultdict(list))
        for cell in per:
            for name in ("lqr", "ltv-lqg"):
                if name in J[cell]:
                    by_cell[cell[:2]][name].append(J[cell][name])
        better = [c for c, d in by_cell.items() if statistics.median(d["ltv-lqg"]) <= statistics.median(d["lqr"])]
        failed = [c for c in per if not math.isfinite(J[c].get("ltv-lqg", math.inf))]
        lines[-1] += f"{len(better)} of {len(by_cell)} cells; ltv-lqg failed crossings: {len(failed)} {sorted(failed)[:6]}"
    worst_oracle, worst_bound = (math.inf, None), (math.inf, None)
    for cell, d in J.items():
        if "oracle" not in d:
            continue
        bound = ceiling[cell].get("J_bound", math.nan)
        for name, j in d.items():
            if not math.isfinite(j):
                continue
            if name != "oracle" and j / d["oracle"] < worst_oracle[0]:
                worst_oracle = (j / d["oracle"], (name, cell))
            if j / bound < worst_bound[0]:
                worst_bound = (j / bound, (name, cell))
    failed_oracle = [c for c, e in ceiling.items() if not e["crossed"]]
    lines += ["", "The ceiling: every episode of every controller (the file's and ltv-lqg's) against the rerun oracle:",
              f"lowest J / J_oracle {worst_oracle[0]:.5f} {worst_oracle[1]}; lowest J / J_bound {worst_bound[0]:.5f} "
              f"{worst_bound[1]}; oracle failed crossings {len(failed_oracle)}"]
    text = "\n".join(lines) + "\n"
    (args.out / "room.md").write_text(text)
    print(text)
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(7, 4))
        for vehicle, pts in sorted(shares.items()):
            pts.sort()
            ax.plot([p[0] for p in pts], [max(p[1], -1.0) for p in pts], marker="o", label=vehicle)
        ax.axhline(0.5, color="grey", ls="--", lw=1, label="target 0.5")
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xlabel("speed (km/h)")
        ax.set_ylabel("share of lqr's distance to the ceiling closed")
        ax.set_title(f"ltv-lqg, {args.task} task, nominal plant")
        ax.legend()
        fig.tight_layout()
        fig.savefig(args.out / "share_closed.png", dpi=100)
    except ImportError:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
