"""rescore_benchmark: the rerun controller's episodes are new, every other episode is the file's, and every ratio to
the ceiling is recomputed against the rerun ceiling."""
from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest

from agents.benchmark.run import rescore_benchmark

SOURCE = Path("docs/benchmark/rough/episodes.csv")


@pytest.mark.slow
def test_rescore_reruns_only_the_named_controller_and_rescores_against_it(tmp_path):
    rows = [r for r in csv.DictReader(SOURCE.open()) if r["speed_kmh"] in ("300.0", "425.0")]
    small = tmp_path / "episodes.csv"
    with small.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({**r, **({"cost": "0.5"} if r["controller"] == "oracle" else {})})   # a wrong ceiling
    out = rescore_benchmark(tmp_path / "out", small, ("oracle",), "rough", progress=False, bootstrap_reps=200)
    new = {(r["controller"], r["vehicle"], r["speed_kmh"], r["seed"]): r for r in csv.DictReader((out / "episodes.csv").open())}
    old = {(r["controller"], r["vehicle"], r["speed_kmh"], r["seed"]): r for r in rows}
    assert set(new) == set(old)
    for key, r in new.items():
        if key[0] == "oracle":
            assert float(r["cost"]) != 0.5 and math.isfinite(float(r["cost"]))   # rerun, not the file's
        else:
            assert r["cost"] == old[key]["cost"]                                  # taken as it is
            j_or = float(new[("oracle", key[1], key[2], key[3])]["cost"])
            if math.isfinite(float(r["cost"])):
                assert float(r["j_over_oracle"]) == pytest.approx(float(r["cost"]) / j_or, rel=1e-12)
    assert (out / "summary.md").is_file() and (out / "aggregates.json").is_file()
