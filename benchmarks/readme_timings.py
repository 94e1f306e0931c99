"""Every wall time the README states, measured here and printed with the conditions it was measured under.

    python benchmarks/readme_timings.py [--skip-benchmark] [--no-plan-cache-run] [--tests] [--full-tests]

Each command runs in a fresh process with its own numba cache folder (``NUMBA_CACHE_DIR``) and oracle plan cache
(``MAGLEV_PLAN_CACHE``), both temporary: your own caches are neither read nor written. "cold" is a new empty
folder (what a fresh install pays once: the kernel compiles, the oracle plans every crossing), "warm" the same
folders again (every later run).

* ``maglev benchmark --quick --no-progress`` cold and warm (and, with ``--no-plan-cache-run``, warm with the plan
  cache off: what the oracle's plans cost without it);
* the first env step (``gym.make``, ``reset``, one ``step``) cold and warm;
* ``maglev reproduce`` (the paper's Table 1 and figures), warm;
* with ``--tests``: ``python -m pytest -m "not slow" -q`` (the development loop); with ``--full-tests``:
  ``python -m pytest -q`` (the README's test command; ~30 min on 2 cores).

Printed first and last: the load average and the CPU count. Above a load of ~1 before the start the machine was
not free (other jobs beside this one): the figures are then upper bounds of a free machine's.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
ENV_SNIPPET = ("import gymnasium as gym, numpy as np, maglev_env; env = gym.make('MaglevTwoSpan-v0'); "
               "env.reset(seed=0); env.step(np.zeros(1, np.float32))")


def conditions() -> str:
    one, five, fifteen = os.getloadavg()
    state = "free" if one < 1.0 else "shared with other jobs"
    return f"load average {one:.2f} / {five:.2f} / {fifteen:.2f} (1/5/15 min) on {os.cpu_count()} CPUs: {state}"


def timed(cmd: list[str], numba_cache: Path, plan_cache: str) -> float:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(numba_cache), "MAGLEV_PLAN_CACHE": plan_cache,
           "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    start = time.perf_counter()
    res = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True)
    elapsed = time.perf_counter() - start
    if res.returncode != 0:
        sys.exit(f"failed ({res.returncode}) after {elapsed:.0f} s: {' '.join(cmd)}\n{res.stdout[-1000:]}\n"
                 f"{res.stderr[-2000:]}")
    summary = [line for line in res.stdout.splitlines() if " passed" in line or " failed" in line]
    if summary:   # pytest's closing count
        print(f"  {summary[-1].strip('= ')}", flush=True)
    return elapsed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--skip-benchmark", action="store_true", help="leave out maglev benchmark --quick (minutes)")
    ap.add_argument("--no-plan-cache-run", action="store_true",
                    help="also the warm quick benchmark with the oracle's plan cache off")
    ap.add_argument("--tests", action="store_true", help='also python -m pytest -m "not slow"')
    ap.add_argument("--full-tests", action="store_true", help="also python -m pytest (about half an hour)")
    args = ap.parse_args()
    py = sys.executable
    cli = [py, "-m", "agents.cli"]
    print(f"before: {conditions()}; python {sys.version.split()[0]}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if not args.skip_benchmark:
            bench = cli + ["benchmark", "--quick", "--no-progress", "--out", str(tmp / "bench")]
            numba, plans = tmp / "numba_bench", str(tmp / "plans_bench")
            cold = timed(bench, numba, plans)
            print(f"maglev benchmark --quick: cold {cold:.0f} s ({conditions()})", flush=True)
            warm = timed(bench, numba, plans)
            print(f"maglev benchmark --quick: warm {warm:.0f} s ({conditions()})", flush=True)
            if args.no_plan_cache_run:
                off = timed(bench, numba, "0")
                print(f"maglev benchmark --quick: warm kernel, plan cache off {off:.0f} s ({conditions()})",
                      flush=True)
        numba = tmp / "numba_env"
        env_cold = timed([py, "-c", ENV_SNIPPET], numba, "0")
        env_warm = timed([py, "-c", ENV_SNIPPET], numba, "0")
        print(f"first env step (a process: import, make, reset, step): cold {env_cold:.1f} s, warm {env_warm:.1f} s "
              f"({conditions()})", flush=True)
        timed(cli + ["reproduce", "--out", str(tmp / "rep0")], tmp / "numba_rep", "0")  # compiles the paper solver
        rep = timed(cli + ["reproduce", "--out", str(tmp / "rep")], tmp / "numba_rep", "0")
        print(f"maglev reproduce: warm {rep:.0f} s ({conditions()})", flush=True)
        for flag, cmd, name in ((args.tests, [py, "-m", "pytest", "-m", "not slow", "-q", "-p", "no:cacheprovider"],
                                 'python -m pytest -m "not slow"'),
                                (args.full_tests, [py, "-m", "pytest", "-q", "-p", "no:cacheprovider"],
                                 "python -m pytest")):
            if flag:
                t = timed(cmd, tmp / "numba_tests", str(tmp / "plans_tests"))
                print(f"{name}: {t / 60:.1f} min (kernel compiled within it) ({conditions()})", flush=True)
    print(f"after: {conditions()}")


if __name__ == "__main__":
    main()
