"""The targets the benchmark is held to, read from a benchmark's ``episodes.csv`` (``maglev benchmark``).

    python benchmarks/benchmark_targets.py docs/benchmark/episodes.csv [docs/benchmark/rough/episodes.csv]

(with both: also J_rough / J_smooth per cell for the causal classics, and each controller's largest share of
control steps with the voltage at the supply limit where the CSV has it)

Per (vehicle, speed) cell: J on the nominal plant (seed 0) and the median over the perturbed plants (seeds >= 1);
for a group of training runs, the median over its runs of each. Printed per cell set (grid, off-grid, all):

* every classic anchor (lqr, mpc) crosses every episode; mpc's J / lqr's J (smooth: within 5 %); J / gap-pid's;
* the ceiling: J / J_oracle of every controller, worst and median;
* each learned group: J / J_gap-pid, J / J_lqr, the share of the lqr-to-oracle gap closed
  (J_lqr - J) / (J_lqr - J_oracle) (>= 0.5 is "halfway to the ceiling"), and J / best causal classic
  (min of gap-pid, lqr, mpc), worst over the cells, and how many cells meet each target.
"""
from __future__ import annotations

import csv
import sys
from collections import defaultdict

import numpy as np

CLASSIC = ("zn-pid", "gap-pid", "lqr", "mpc", "ltv-lqg", "oracle")
ANCHOR = "ltv-lqg"   # the causal anchor: its share of the lqr-oracle gap is printed, learned groups compared to it
CAUSAL = ("gap-pid", "lqr", "mpc")


def load(path: str):
    """{group: {(vehicle, speed): {"nominal": J (median over runs), "perturbed": J (median over runs of the
    median over seeds >= 1)}}} and the crossings {group: (crossed, episodes)}."""
    per_run = defaultdict(lambda: defaultdict(lambda: defaultdict(list)))
    crossed = defaultdict(lambda: [0, 0])
    with open(path, encoding="utf-8") as handle:
        for r in csv.DictReader(handle):
            cell = (r["vehicle"], float(r["speed_kmh"]))
            kind = "nominal" if int(r["seed"]) == 0 else "perturbed"
            per_run[r["group"]][(r["controller"], cell)][kind].append(float(r["cost"]))
            crossed[r["group"]][0] += r["crossed"] == "True"
            crossed[r["group"]][1] += 1
    out = defaultdict(dict)
    for group, runs in per_run.items():
        cells = defaultdict(lambda: defaultdict(list))
        for (_, cell), kinds in runs.items():
            for kind, costs in kinds.items():
                cells[cell][kind].append(float(np.median(costs)))
        for cell, kinds in cells.items():
            out[group][cell] = {kind: float(np.median(v)) for kind, v in kinds.items()}
    return out, crossed


def ratio_line(name, values):
    values = np.array(values, dtype=float)
    finite = values[np.isfinite(values)]
    worst = "inf" if len(finite) < len(values) else f"{finite.max():.3f}"
    return f"{name}: worst {worst}, median {np.median(values):.3f}"


def saturation(path: str) -> dict:
    """{group: largest saturation_fraction over its episodes} (None where the CSV has no such column)."""
    out: dict = {}
    with open(path, encoding="utf-8") as handle:
        for r in csv.DictReader(handle):
            if r.get("saturation_fraction") not in (None, "", "None"):
                out[r["group"]] = max(out.get(r["group"], 0.0), float(r["saturation_fraction"]))
    return out


def compare(smooth: str, rough: str) -> None:
    """The rough task against the smooth one: J_rough / J_smooth per cell of the causal classics."""
    a, _ = load(smooth)
    b, _ = load(rough)
    print(f"# {rough} against {smooth}: J_rough / J_smooth, nominal plant, per cell")
    for g in CAUSAL:
        if g in a and g in b:
            cells = sorted(set(a[g]) & set(b[g]))
            r = np.array([b[g][c]["nominal"] / a[g][c]["nominal"] for c in cells])
            print(f"  {g}: median {np.median(r):.2f}, min {r.min():.2f}, max {r.max():.2f} over {len(cells)} cells")


def report(path: str) -> None:
    data, crossed = load(path)
    for group, worst in sorted(saturation(path).items()):
        print(f"  largest saturation fraction {group}: {worst:.3f}")
    cells = sorted(data["gap-pid"])
    print(f"# {path}: {len(cells)} cells")
    for group, (ok, n) in sorted(crossed.items()):
        print(f"  crossed {group}: {ok}/{n}")
    for kind in ("nominal", "perturbed"):
        if not all(kind in data["gap-pid"][c] for c in cells):
            continue
        j = {g: np.array([data[g][c][kind] for c in cells]) for g in data}
        best = np.min([j[g] for g in CAUSAL if g in j], axis=0)
        print(f"## {kind} plant{'' if kind == 'nominal' else ' (median over plant seeds >= 1)'}")
        if "mpc" in j:
            r = j["mpc"] / j["lqr"]
            print(f"  {ratio_line('mpc / lqr', r)}; cells within 5 %: {int(np.sum(r <= 1.05))}/{len(cells)}")
        for g in sorted(j):
            if g == "oracle":
                continue
            line = [ratio_line(f"{g}: J / J_oracle", j[g] / j["oracle"])] if "oracle" in j else []
            line.append(f"<= gap-pid at {int(np.sum(j[g] <= j['gap-pid']))}/{len(cells)}")
            if g not in CLASSIC or g == ANCHOR:
                closed = (j["lqr"] - j[g]) / (j["lqr"] - j["oracle"]) if "oracle" in j else None
                line.append(f"<= 0.95 best causal classic at {int(np.sum(j[g] <= 0.95 * best))}/{len(cells)} "
                            f"(worst {np.max(j[g] / best):.3f})")
                if closed is not None:
                    line.append(f"half the lqr-oracle gap closed at {int(np.sum(closed >= 0.5))}/{len(cells)} "
                                f"(worst c {np.min(closed):.3f})")
                if ANCHOR in j and g != ANCHOR:
                    r = j[g] / j[ANCHOR]
                    line.append(f"<= {ANCHOR} at {int(np.sum(r <= 1.0))}/{len(cells)} "
                                f"(J / J_{ANCHOR} median {np.median(r):.3f}, worst {np.max(r):.3f})")
            print("  " + "; ".join(line))


if __name__ == "__main__":
    paths = sys.argv[1:] or ["docs/benchmark/episodes.csv"]
    for p in paths:
        report(p)
        print()
    if len(paths) == 2:
        compare(*paths)
