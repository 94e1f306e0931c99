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


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default=str(REPO / "agents" / "pretrained" / "distilled_plain.zip"))
    parser.add_argument("--repeats", type=int, default=1, help="runs per setting; the fastest is reported")
    args = parser.parse_args(argv)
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
