"""Learned-policy inference: torch's default thread pool vs one thread, alone and beside a busy process.

``maglev evaluate``-style episodes (``agents.evaluation.evaluate``: the vector env, the policy's ``predict`` on
every step's batch) of a shipped policy, by default ``agents/pretrained/distilled_plain.zip`` on MG-1 and MG-2
at 100..450 km/h in steps of 50 (8 episodes per batch), each setting in a fresh process after a warm-up
episode:

* ``sb3 f32, default pool``: SB3's float32 ``predict`` with torch's default thread count -- inference before
  the fix (``maglev evaluate`` and ``benchmark`` never set a thread count);
* ``sb3 f32, 1 thread``: the same on one torch thread (what ``OMP_NUM_THREADS=1`` gave);
* ``f64, default pool`` / ``f64, 1 thread``: the float64 copy of the actor (``agents.policies.learned``, the
  shipped path; ``load_policy`` sets one thread);

alone and beside a busy process (a pure-Python spin loop in a subprocess, one core). Printed: env steps/s
(sub-env steps, i.e. predicted actions, per second of wall time) and each rate's ratio to the shipped setting.

    python benchmarks/inference_threads.py [--model agents/pretrained/distilled_plain.zip] [--repeats 1]
    python benchmarks/inference_threads.py --predict-only [--batches 1,29,145,1000]

``--predict-only``: the cost of the float64 pass itself, in this process on one torch thread: microseconds per
``predict`` call of SB3's float32 path and of the float64 actor, on batches of random observations.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
WORKER = r"""
import json, sys, time
path, threads, float64 = sys.argv[1], sys.argv[2], sys.argv[3] == "f64"
from agents.evaluation import evaluate
from agents.policies import LearnedPolicy, load_policy, policy_env_kwargs
import torch
policy = load_policy(path, threads=None if threads == "default" else int(threads))
if not float64:
    policy = LearnedPolicy(policy.model, policy.obs_rms, policy.clip_obs, policy.epsilon, policy.metadata,
                           float64=False)
steps = [0]
predict = policy.predict
def counted(obs, **kw):
    steps[0] += len(obs)
    return predict(obs, **kw)
policy.predict = counted
kwargs = policy_env_kwargs(path)
evaluate(lambda v, c: policy, ["MG-1"], [450.0], env_kwargs=kwargs)  # warm-up: kernels compiled, caches read
steps[0] = 0
t0 = time.perf_counter()
evaluate(lambda v, c: policy, ["MG-1", "MG-2"], [100.0 + 50 * k for k in range(8)], env_kwargs=kwargs)
wall = time.perf_counter() - t0
print(json.dumps({"steps": steps[0], "seconds": wall, "torch_threads": torch.get_num_threads()}))
"""
BUSY = "while True: pass"
SETTINGS = [("sb3 f32, default pool", "default", "f32"), ("sb3 f32, 1 thread", "1", "f32"),
            ("f64, default pool", "default", "f64"), ("f64, 1 thread", "1", "f64")]
SHIPPED = "f64, 1 thread"


def measure(model: str, threads: str, path: str, busy: bool) -> dict:
    spinner = subprocess.Popen([sys.executable, "-c", BUSY]) if busy else None
    try:
        out = subprocess.run([sys.executable, "-c", WORKER, model, threads, path], cwd=REPO, capture_output=True,
                             text=True, check=True)
    finally:
        if spinner is not None:
            spinner.kill()
            spinner.wait()
    return json.loads(out.stdout.strip().splitlines()[-1])


def predict_costs(model: str, batches: list[int], calls: int = 300) -> None:
    import time

    import numpy as np

    from agents.policies import LearnedPolicy, load_policy

    f64 = load_policy(model, threads=1)
    f32 = LearnedPolicy(f64.model, f64.obs_rms, f64.clip_obs, f64.epsilon, f64.metadata, float64=False)
    rng = np.random.default_rng(0)
    print(f"{'batch':>6}{'sb3 f32 (us)':>14}{'f64 (us)':>10}{'f64 / f32':>11}")
    for n in batches:
        obs = rng.normal(size=(n, f64.model.observation_space.shape[0])).astype(np.float32)
        cost = {}
        for name, policy in (("f32", f32), ("f64", f64)):
            best = np.inf
            for _ in range(3):  # the fastest of 3 rounds: the load of a shared machine comes and goes
                policy.predict(obs)
                t0 = time.perf_counter()
                for _ in range(calls):
                    policy.predict(obs)
                best = min(best, (time.perf_counter() - t0) / calls * 1e6)
            cost[name] = best
        print(f"{n:>6}{cost['f32']:>14.0f}{cost['f64']:>10.0f}{cost['f64'] / cost['f32']:>11.2f}", flush=True)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default=str(REPO / "agents" / "pretrained" / "distilled_plain.zip"))
    parser.add_argument("--repeats", type=int, default=1, help="runs per setting; the fastest is reported")
    parser.add_argument("--predict-only", action="store_true", help="only the cost of one predict call per batch")
    parser.add_argument("--batches", default="1,29,145,1000", help="batch sizes of --predict-only")
    args = parser.parse_args(argv)
    if args.predict_only:
        predict_costs(args.model, [int(n) for n in args.batches.split(",")])
        return
    best: dict[tuple[str, bool], dict] = {}
    for repeat in range(args.repeats):  # the settings interleaved: a load that drifts hits each of them alike
        for busy in (False, True):
            for name, threads, path in SETTINGS:
                run = measure(args.model, threads, path, busy)
                if (name, busy) not in best or run["seconds"] < best[(name, busy)]["seconds"]:
                    best[(name, busy)] = run
                print(f"  run {repeat + 1}, {'beside a busy process' if busy else 'alone':<22} {name:<22} "
                      f"({run['torch_threads']} torch threads) {run['steps']} steps in {run['seconds']:.2f} s: "
                      f"{run['steps'] / run['seconds']:,.0f} steps/s", flush=True)
    rates = {key: run["steps"] / run["seconds"] for key, run in best.items()}
    print(f"\n{'setting':<24}{'alone steps/s':>15}{'busy steps/s':>15}{'alone / ' + SHIPPED:>22}"
          f"{'busy / ' + SHIPPED:>22}")
    for name, _, _ in SETTINGS:
        alone, busy = rates[(name, False)], rates[(name, True)]
        print(f"{name:<24}{alone:>15,.0f}{busy:>15,.0f}{alone / rates[(SHIPPED, False)]:>22.2f}"
              f"{busy / rates[(SHIPPED, True)]:>22.2f}")


if __name__ == "__main__":
    main()
