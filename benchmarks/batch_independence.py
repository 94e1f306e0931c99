"""A learned policy's J does not depend on the batch it is evaluated in (the float64 inference of
``agents.policies.learned``).

    python benchmarks/batch_independence.py [--model agents/pretrained/distilled_plain.zip]

The cell that showed it (the README before issue 34): the distilled plain policy (seed 0, shipped as
``distilled_plain``) on the rough task, plant seed 1, MG-1 at 137.5 km/h, a marginal closed loop that amplifies
any rounding difference. With float32 inference its J was 0.107 in a batch of 4 and 0.042 in the benchmark's batch
of 29. Printed: the J of that episode alone, in a batch of 4 and in the benchmark's 29 speeds (same reset seed).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    from agents.benchmark.run import GRID_KMH, OFF_GRID_KMH
    from agents.evaluation import evaluate
    from agents.policies import policy_env_kwargs
    from maglev_env.tasks import env_settings

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default=str(REPO / "agents" / "pretrained" / "distilled_plain.zip"))
    args = parser.parse_args(argv)
    kwargs = env_settings("rough", 1, policy_env_kwargs(args.model))
    costs = []
    for speeds in ([137.5], [100.0, 137.5, 300.0, 450.0], sorted(GRID_KMH + OFF_GRID_KMH)):
        episodes, _ = evaluate(args.model, ["MG-1"], speeds, seeds=(1,), env_kwargs=kwargs, task="rough")
        (episode,) = [e for e in episodes if e["speed_kmh"] == 137.5]
        costs.append(episode["cost"])
        print(f"batch of {len(speeds):>2}: J = {float(episode['cost'])!r} (reset seed {episode['reset_seed']})", flush=True)
    print("the same J in every batch, bit for bit" if len(set(costs)) == 1 else "J DIFFERS between batches")
    return 0 if len(set(costs)) == 1 else 1


if __name__ == "__main__":
    sys.exit(main())
