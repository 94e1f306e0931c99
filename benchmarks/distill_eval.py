"""J of distilled students on the benchmark's speeds (grid, midpoints, held-out 137/262/333/421 km/h), both
vehicles, nominal plant, against lqr and the oracle; the per-cell target J <= (J_lqr + J_oracle)/2 (issue:
"Learning that earns its place", result 3) and the gap closed c = (J_lqr - J)/(J_lqr - J_oracle).

    python benchmarks/distill_eval.py --models runs/distill_s*/best_model.zip --out docs/benchmark/distill
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

GRID = [100.0 + 25 * k for k in range(15)]
OFF = [s + 12.5 for s in GRID[:-1]]
HELD = [137.0, 262.0, 333.0, 421.0]
SPEEDS = GRID + OFF + HELD
VEHICLES = ("MG-1", "MG-2")


PLANT_SEED = 0


def costs(spec) -> dict:
    from agents.evaluation import evaluate
    from maglev_env.tasks import plant_kwargs

    eps, _ = evaluate(spec, list(VEHICLES), SPEEDS, seeds=(PLANT_SEED,), env_kwargs=plant_kwargs(PLANT_SEED))
    return {f"{e['vehicle']}@{e['speed_kmh']:g}": float(e["cost"]) for e in eps}


def main(argv=None) -> int:
    import torch

    torch.set_num_threads(1)
    p = argparse.ArgumentParser()
    p.add_argument("--models", nargs="+", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--reference", default=None, help="a JSON of earlier reference costs (lqr, oracle, gap-pid)")
    p.add_argument("--median-model", default=None, help="the model reported as the median seed (default: by worst c)")
    p.add_argument("--from-results", action="store_true", help="rewrite cells.md from OUT/results.json only")
    p.add_argument("--plant-seed", type=int, default=0, help="the benchmark's plant seed (0 nominal, >= 1 perturbed)")
    a = p.parse_args(argv)
    global PLANT_SEED
    PLANT_SEED = a.plant_seed
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    ref_path = Path(a.reference) if a.reference else out / "reference.json"
    if ref_path.is_file():
        ref = json.loads(ref_path.read_text())
    else:
        ref = {c: costs(c) for c in ("gap-pid", "lqr", "oracle")}
        (out / "reference.json").write_text(json.dumps(ref, indent=1) + "\n")
    if a.from_results:
        res = json.loads((out / "results.json").read_text())["costs"]
        write_cells(out / "cells.md", res, ref, a.median_model)
        return 0
    res = {m: costs(m) for m in a.models}
    cells = list(ref["lqr"])
    rows = []
    for m, J in res.items():
        c = {k: (ref["lqr"][k] - J[k]) / (ref["lqr"][k] - ref["oracle"][k]) for k in cells}
        met = sum(c[k] >= 0.5 for k in cells)
        rows.append({"model": m, "min_c": min(c.values()), "worst_cell": min(c, key=c.get),
                     "median_c": float(np.median(list(c.values()))), "cells_met": met, "cells": len(cells),
                     "mean_J_over_lqr": float(np.mean([J[k] / ref["lqr"][k] for k in cells])),
                     "mean_J_over_oracle": float(np.mean([J[k] / ref["oracle"][k] for k in cells])),
                     "cells_le_gap_pid": sum(J[k] <= ref["gap-pid"][k] for k in cells),
                     "max_J_over_gap_pid": max(J[k] / ref["gap-pid"][k] for k in cells),
                     "max_J_over_lqr": max(J[k] / ref["lqr"][k] for k in cells)})
        print(f"{m}: min c {rows[-1]['min_c']:.3f} at {rows[-1]['worst_cell']}, median c {rows[-1]['median_c']:.3f},"
              f" cells met {met}/{len(cells)}, mean J/J_lqr {rows[-1]['mean_J_over_lqr']:.4f}, max J/J_lqr "
              f"{rows[-1]['max_J_over_lqr']:.4f}, J <= J_gap-pid in {rows[-1]['cells_le_gap_pid']}/{len(cells)} "
              f"(max ratio {rows[-1]['max_J_over_gap_pid']:.3f})", flush=True)
    (out / "results.json").write_text(json.dumps({"costs": res, "summary": rows}, indent=1) + "\n")
    write_cells(out / "cells.md", res, ref, a.median_model)
    return 0


def write_cells(path: Path, res: dict, ref: dict, median_model: str | None = None) -> None:
    """Per (vehicle, speed): J of the median-seed model (``median_model``, default: the model whose worst-cell
    gap closed is the median), the per-cell median over the models, J_gap-pid, J_lqr, J_oracle, the target
    (J_lqr + J_oracle)/2 and whether each meets it; gap closed c of the median-seed model."""
    cells = list(ref["lqr"])
    models = list(res)
    if median_model is None:
        worst = {m: min((ref["lqr"][k] - res[m][k]) / (ref["lqr"][k] - ref["oracle"][k]) for k in cells) for m in models}
        median_model = sorted(models, key=worst.get)[len(models) // 2]
    lines = [f"median-seed model: `{median_model}`; per-cell median over {len(models)} models", "",
             "| vehicle | speed km/h | J (median seed) | J median over seeds | J gap-pid | J lqr | J oracle | target "
             "(J_lqr+J_oracle)/2 | c (median seed) | met (median seed) | met (median over seeds) | J <= J_gap-pid (median seed) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for k in sorted(cells, key=lambda c: (c.split("@")[0], float(c.split("@")[1]))):
        v, s = k.split("@")
        j = res[median_model][k]
        jm = float(np.median([res[m][k] for m in models]))
        jl, jo, jg = ref["lqr"][k], ref["oracle"][k], ref["gap-pid"][k]
        t = 0.5 * (jl + jo)
        c = (jl - j) / (jl - jo)
        lines.append(f"| {v} | {s} | {j:.5g} | {jm:.5g} | {jg:.5g} | {jl:.5g} | {jo:.5g} | {t:.5g} | {c:.3f} | "
                     f"{'yes' if j <= t else 'NO'} | {'yes' if jm <= t else 'NO'} | {'yes' if j <= jg else 'NO'} |")
    path.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    sys.exit(main())
