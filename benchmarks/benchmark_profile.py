"""Where ``maglev benchmark`` spends its wall time, per controller job, measured on a subset of its cells and
extrapolated to the whole benchmark; and a byte-identity check of the oracle's plan cache.

    python benchmarks/benchmark_profile.py [--task smooth|rough] [--every 7] [--seeds 3] [--quick]
                                           [--controllers oracle,ltv-lqg] [--no-models] [--plan-cache cold|warm|off]
    python benchmarks/benchmark_profile.py --check [--task rough] [--every 14] [--seeds 2]

Profile: each controller job (``agents.benchmark.run._run_episodes``, exactly as the benchmark runs it: the same
env, plant seeds, batching per vehicle) on every ``--every``-th speed of the full benchmark's 29 (default 7:
100, 187.5, 275, 362.5, 450 km/h) and ``--seeds`` plant seeds (default 3, the full benchmark's), both vehicles.
Printed per job: its wall time on the subset, split into the env's steps (``MaglevTwoSpanVectorEnv.step``), the
metrics, the oracle's plans (``OracleController.plan``), OSQP's solves (the oracle's constrained plans and mpc),
ltv-lqg's designs and the rest (the controller's own per-period Python: ``predict``); and the job extrapolated
to the full benchmark's 29 speeds x 3 plants, linearly in episodes (an upper bound for the batched controllers,
whose per-step cost hardly grows with the batch; the oracle's plans and ltv-lqg's per-episode work are per
episode). ``--quick``: the quick benchmark's own cells (8 speeds, plant 0), nothing extrapolated. The oracle's plan
cache (``agents.controllers.plan_cache``) is a fresh empty folder by default (``--plan-cache cold``: what a first
run pays); ``warm`` runs the subset twice and reports the second; ``off`` disables it.

``--check``: the classic controllers' benchmark (``run_benchmark`` on the subset's speeds, no learned models) three
times into three folders: (1) the code as before this change: plan cache off and every autoreset episode planned;
(2) the cache cold (empty folder), (3) warm (the same folder); then ``cmp`` of the three episodes.csv, and the
oracle's eval time of each. Exit 1 if they differ.

The machine's load is printed with every figure; compare figures of one run only.
"""
from __future__ import annotations

import argparse
import filecmp
import functools
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MAGLEV_COMPILE_NOTICE", "1")


def load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.2f} (5 min {five:.2f}) on {os.cpu_count()} CPUs"


class Timers:
    """Accumulated seconds of a few functions, wrapped in place (class attributes and module globals)."""

    def __init__(self):
        self.s: dict[str, float] = {}
        self.depth: dict[str, int] = {}

    def wrap(self, owner, name: str, label: str) -> None:
        fn = getattr(owner, name)

        @functools.wraps(fn)
        def timed(*a, **k):
            if self.depth.get(label):
                return fn(*a, **k)  # a nested call (a recursive plan): counted by the outer one
            self.depth[label] = 1
            t = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                self.s[label] = self.s.get(label, 0.0) + time.perf_counter() - t
                self.depth[label] = 0
        setattr(owner, name, timed)

    def take(self) -> dict[str, float]:
        out, self.s = self.s, {}
        return out


def install_timers() -> Timers:
    import osqp

    from agents.controllers import ltv_lqg, oracle
    from agents.evaluation import metrics
    from maglev_env.vector_env import MaglevTwoSpanVectorEnv

    t = Timers()
    t.wrap(MaglevTwoSpanVectorEnv, "step", "env step")
    t.wrap(metrics.EpisodeMetrics, "update", "metrics")
    t.wrap(oracle.OracleController, "plan", "oracle plans")
    t.wrap(osqp.OSQP, "solve", "OSQP")
    t.wrap(ltv_lqg, "build_design", "ltv-lqg designs")
    return t


def controllers_of(names, with_models: bool):
    from agents.benchmark.models import collect_models
    from agents.benchmark.run import CLASSIC_CONTROLLERS

    classic = [c for c in CLASSIC_CONTROLLERS if names is None or c in names]
    jobs = [(c, c, c, None, "") for c in classic]
    if with_models:
        jobs += [(r.label, str(r.path), r.group, r.seed, r.sha256) for r in collect_models([], [], True)
                 if names is None or r.label in names]
    return jobs


def profile(args) -> None:
    from agents.benchmark import run as B

    full = sorted(B.GRID_KMH + B.OFF_GRID_KMH)
    if args.quick:
        speeds, seeds, scale = list(B.QUICK_KMH), 1, 1.0
    else:
        speeds, seeds = full[::args.every], args.seeds
        scale = (len(full) * 3) / (len(speeds) * seeds)
    names = None if args.controllers is None else args.controllers.split(",")
    jobs = controllers_of(names, not args.no_models)
    timers = install_timers()
    cols = ["env step", "metrics", "oracle plans", "OSQP", "ltv-lqg designs"]
    print(f"task {args.task}; speeds {', '.join(f'{s:g}' for s in speeds)} km/h; plants 0..{seeds - 1}; "
          f"MG-1, MG-2; plan cache {args.plan_cache}; " + load(), flush=True)
    if not args.quick:
        print(f"extrapolated: x {scale:.2f} (the full benchmark: {len(full)} speeds x 3 plants)")
    head = ["job", "subset s"] + cols + ["rest (controller)"] + ([] if args.quick else ["full, extrapolated s"])
    print("| " + " | ".join(head) + " |\n|" + "---|" * len(head), flush=True)
    total = total_full = 0.0
    for job in jobs:
        if args.plan_cache == "warm":  # the same cells once before: the plans are on disk
            B._run_episodes([job], speeds, seeds, False, args.task, None)
        timers.take()
        start = time.perf_counter()
        B._run_episodes([job], speeds, seeds, False, args.task, None)
        wall = time.perf_counter() - start
        parts = timers.take()
        rest = wall - sum(parts.get(c, 0.0) for c in cols if c != "OSQP")  # OSQP is inside the plans or mpc
        cells = [f"{parts.get(c, 0.0):.1f}" for c in cols] + [f"{rest:.1f}"]
        total += wall
        total_full += wall * scale
        print(f"| {job[0]} | {wall:.1f} | " + " | ".join(cells) + ("" if args.quick else f" | {wall * scale:.0f}")
              + " |", flush=True)
    print(f"\nall jobs: {total:.0f} s on the subset" + ("" if args.quick else f", {total_full:.0f} s "
          f"({total_full / 60:.1f} min) extrapolated to the full benchmark") + "; " + load())


def check(args) -> int:
    from agents.benchmark import run as B
    from agents.controllers import oracle

    full = sorted(B.GRID_KMH + B.OFF_GRID_KMH)
    speeds = full[::args.every]
    B.QUICK_KMH[:] = speeds  # run_benchmark(quick=True) runs these speeds
    print(f"task {args.task}; speeds {', '.join(f'{s:g}' for s in speeds)} km/h; plants 0..{args.seeds - 1}; "
          f"classic controllers; " + load(), flush=True)
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cache = tmp / "plans"
        setter = oracle.OracleController.set_active
        cases = [("before: cache off, every autoreset episode planned", "0", None),
                 ("cache cold, measured episodes only", str(cache), setter),
                 ("cache warm", str(cache), setter)]
        for n, (name, env, active) in enumerate(cases):
            os.environ["MAGLEV_PLAN_CACHE"] = env
            oracle.OracleController.set_active = active  # None: the harness does not call it (the former code)
            out = tmp / f"run{n}"
            t = time.perf_counter()
            B.run_benchmark(out, quick=True, n_seeds=args.seeds, with_shipped=False, progress=False, task=args.task,
                            bootstrap_reps=100)
            wall = time.perf_counter() - t
            summary = (out / "summary.md").read_text()
            oracle_s = next((line.split("|")[-2].strip() for line in summary.splitlines()
                             if line.startswith("| oracle | oracle |")), "?")
            results.append(out / "episodes.csv")
            print(f"{name}: {wall:.0f} s in all, oracle eval time {oracle_s} s; " + load(), flush=True)
        oracle.OracleController.set_active = setter
        same = all(filecmp.cmp(results[0], r, shallow=False) for r in results[1:])
        rc = os.system(f"cmp {results[0]} {results[1]} && cmp {results[0]} {results[2]}")
        print(f"episodes.csv byte-identical across the three: {same and rc == 0} "
              f"({sum(1 for _ in open(results[0])) - 1} episodes, cmp exit {rc >> 8})")
    return 0 if same and rc == 0 else 1


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--task", default="smooth")
    ap.add_argument("--every", type=int, default=7, help="every k-th speed of the full benchmark's 29 (default 7)")
    ap.add_argument("--seeds", type=int, default=3, help="plant seeds 0..n-1 (default 3, the full benchmark's)")
    ap.add_argument("--quick", action="store_true", help="the quick benchmark's cells (8 speeds, plant 0)")
    ap.add_argument("--controllers", default=None, help="comma-separated job labels (default: all)")
    ap.add_argument("--no-models", action="store_true", help="leave the shipped learned policies out")
    ap.add_argument("--plan-cache", choices=("cold", "warm", "off"), default="cold")
    ap.add_argument("--check", action="store_true", help="byte-identity of episodes.csv: before / cache cold / warm")
    args = ap.parse_args()
    if not 1 <= args.every <= 29 or not 1 <= args.seeds <= 3:
        ap.error("--every must be in 1..29 and --seeds in 1..3")
    if args.check:
        return check(args)
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["MAGLEV_PLAN_CACHE"] = "0" if args.plan_cache == "off" else str(Path(tmp) / "plans")
        profile(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
