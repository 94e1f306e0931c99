"""Learned policies against the causal anchor on a benchmark's cells: per policy, nominal cells at or below lqr and at
the half-gap target, perturbed cells at or below ltv-lqg, and crossings lost (issue: learning on the rough task).

    python benchmarks/learned_vs_anchor.py docs/benchmark/rough/episodes.csv RUN/episodes.csv [...] \
        --policies NAME[,NAME...]

The first file gives the classic controllers (lqr, ltv-lqg, the oracle); each policy's episodes are taken from the
first file that holds them. Per cell (vehicle, speed): the nominal plant is plant seed 0, the perturbed plants' J is
the median over seeds >= 1 (a lost crossing counts as infinite).
"""
from __future__ import annotations

import argparse
import math
import statistics
from collections import defaultdict

from agents.benchmark.scripts_common import refuse


def _load(path: str) -> dict:
    import csv

    out: dict = defaultdict(dict)
    with open(path, newline="", encoding="utf-8") as handle:
        for row in csv.DictReader(handle):
            J = float(row["cost"]) if row["crossed"] == "True" else math.inf
            out[row["controller"]][(row["vehicle"], float(row["speed_kmh"]), int(row["seed"]))] = J
    return out


def _cells(episodes: dict) -> dict:
    """{cell: (nominal J, median over perturbed plants)}."""
    by_cell: dict = defaultdict(dict)
    for (vehicle, speed, seed), J in episodes.items():
        by_cell[(vehicle, speed)][seed] = J
    return {cell: (seeds.get(0, math.inf), statistics.median([j for s, j in seeds.items() if s >= 1]))
            for cell, seeds in by_cell.items() if any(s >= 1 for s in seeds)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+")
    ap.add_argument("--policies", required=True, help="comma-separated controller names, as in the files")
    args = ap.parse_args(argv)
    policies = [p for p in args.policies.split(",") if p.strip()]
    if not policies:
        refuse("--policies: give one or more controller names, comma-separated")
    data = []
    for path in args.files:
        try:
            data.append(_load(path))
        except OSError as exc:
            refuse(f"{path}: cannot be read ({exc.strerror or exc})")
        except (KeyError, ValueError) as exc:
            refuse(f"{path}: not a benchmark's episodes.csv (controller, vehicle, speed_kmh, seed, cost, crossed): {exc}")
    missing = [name for name in ("lqr", "ltv-lqg", "oracle") if name not in data[0]]
    if missing:
        refuse(f"{args.files[0]}: the first file must hold lqr, ltv-lqg and the oracle; it lacks {', '.join(missing)}")
    lqr, anchor, oracle = (_cells(data[0][name]) for name in ("lqr", "ltv-lqg", "oracle"))
    print("| policy | nominal: <= lqr | nominal: <= half-gap target | perturbed: <= ltv-lqg | perturbed: <= lqr "
          "| lost crossings |")
    print("|---|---|---|---|---|---|")
    for name in policies:
        source = next((d for d in data if name in d), None)
        if source is None:
            print(f"| {name} | not in the files | | | | |")
            continue
        cells = _cells(source[name])
        keys = sorted(set(cells) & set(lqr))
        n = len(keys)
        below_lqr = sum(cells[c][0] <= lqr[c][0] for c in keys)
        target = sum(cells[c][0] <= lqr[c][0] - 0.5 * (lqr[c][0] - oracle[c][0]) for c in keys)
        pert_anchor = sum(cells[c][1] <= anchor[c][1] for c in keys)
        pert_lqr = sum(cells[c][1] <= lqr[c][1] for c in keys)
        lost = sum(not math.isfinite(j) for j in source[name].values())
        print(f"| {name} | {below_lqr} of {n} | {target} of {n} | {pert_anchor} of {n} | {pert_lqr} of {n} "
              f"| {lost} of {len(source[name])} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
