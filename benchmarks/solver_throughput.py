"""Solver throughput: system-steps per second, single and batched, and the time of the full Z-N sweep.

    python benchmarks/solver_throughput.py [--steps 2000] [--no-sweep]

A system-step is one Newmark incremental-iterative step (dt = 1 ms, 12 modes, iterations to the
paper's tolerance) of one vehicle-guideway system. Systems run the paper's PID at Z-N-like gains and
spread speeds, so that every one is still on the guideway during the timed steps.
"""
from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from maglev_env.params import load_vehicle
from maglev_env.solver import SystemBatch
from maglev_env.tuning import tune_many


def throughput(n_systems: int, n_steps: int, repeats: int = 3) -> tuple[float, float]:
    vehicle = load_vehicle("MG-1")
    batch = SystemBatch(n_systems)
    speeds = np.linspace(25.0, 35.0, n_systems)  # m/s: 70 m takes > 2000 steps at every speed
    for i in range(n_systems):
        batch.configure(i, vehicle, float(speeds[i]), (7.33, 17.0, 1.32))
    batch.advance(5)  # compile / warm caches
    best = 0.0
    for _ in range(repeats):
        for i in range(n_systems):
            batch.reset_state(i)
        start = time.perf_counter()
        batch.advance(n_steps)
        elapsed = time.perf_counter() - start
        best = max(best, n_systems * n_steps / elapsed)
    iters = batch.summary[:, 7].mean()
    return best, iters


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--no-sweep", action="store_true")
    args = parser.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, python {platform.python_version()}")
    for n in (1, 64, 1024):
        rate, iters = throughput(n, args.steps)
        print(f"batch {n:>5}: {rate / 1e6:6.3f} M system-steps/s  (max iterations per step {iters:.0f})")
    if not args.no_sweep:
        speeds = list(range(100, 451, 25))
        tune_many(["MG-1"], [150.0])  # warm-up
        start = time.perf_counter()
        results = tune_many(["MG-1"] * len(speeds) + ["MG-2"] * len(speeds), speeds + speeds)
        elapsed = time.perf_counter() - start
        feasible = sum(r.feasible for r in results)
        print(f"Z-N sweep, MG-1 and MG-2 at {len(speeds)} speeds 100..450 km/h: {elapsed:.1f} s "
              f"({feasible}/{len(results)} cases tunable)")


if __name__ == "__main__":
    main()
