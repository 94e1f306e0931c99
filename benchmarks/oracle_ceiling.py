"""The ceiling: J of the privileged, clairvoyant ``oracle`` (agents/controllers/oracle.py) against lqr and gap-pid, per cell.

    PYTHONPATH=. python benchmarks/oracle_ceiling.py [--task smooth|rough] [--vehicles MG-1,MG-2]
                                                     [--speeds 137,262,333,421] [--seeds 0]

Prints per cell (vehicle, speed, seed) J_oracle, J_lqr, J_gap-pid, the ratios J/J_oracle, and the oracle's
seconds per crossing: ``plan cold`` (the model, the Riccati gains and the feedforward of the crossing, nothing
cached), ``plan warm`` (the same crossing again: only the episode's feedforward; what a new profile at a cached
vehicle and speed costs) and ``crossing`` (one episode on the env, planning and stepping, from a cold cache).
"""
from __future__ import annotations

import argparse
import time

from agents.controllers import ltv_model as L
from agents.controllers.oracle import OracleController
from agents.evaluation import evaluate
from maglev_env.tasks import episode_seed, task_env_kwargs, task_of


def _clear_caches() -> None:
    L.build_model.cache_clear()
    L.cached_gains.cache_clear()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="smooth", choices=("smooth", "rough"))
    ap.add_argument("--vehicles", default="MG-1,MG-2")
    ap.add_argument("--speeds", default="137,262,333,421")
    ap.add_argument("--seeds", default="0")
    args = ap.parse_args()
    kwargs = task_env_kwargs(args.task)
    vehicles = args.vehicles.split(",")
    speeds = [float(s) for s in args.speeds.split(",")]
    seeds = [int(s) for s in args.seeds.split(",")]
    print(f"task {args.task}; J = the ride-and-gap cost (docs/model.md §7); seconds on this machine")
    print(f"{'vehicle':>7} {'km/h':>6} {'seed':>4} {'J_oracle':>10} {'J_lqr':>10} {'J_gap-pid':>10} "
          f"{'lqr/or':>7} {'gpid/or':>8} {'plan cold s':>11} {'plan warm s':>11} {'crossing s':>10}")
    for vehicle in vehicles:
        for speed in speeds:
            for seed in seeds:
                cell = ([vehicle], [speed], (seed,))
                made: list[OracleController] = []

                def factory(v, config, made=made):  # the controllers this cell made, for its planning times
                    made.append(OracleController())
                    return made[-1]

                _clear_caches()
                t0 = time.perf_counter()
                oracle, _ = evaluate(factory, *cell[:2], seeds=cell[2], env_kwargs=kwargs, privileged=True)
                crossing = time.perf_counter() - t0
                _clear_caches()
                lqr, _ = evaluate("lqr", *cell[:2], seeds=cell[2], env_kwargs=kwargs)
                gpid, _ = evaluate("gap-pid", *cell[:2], seeds=cell[2], env_kwargs=kwargs)
                cold, warm = _replan_seconds(vehicle, speed, seed, kwargs)
                jo, jl, jg = oracle[0]["cost"], lqr[0]["cost"], gpid[0]["cost"]
                print(f"{vehicle:>7} {speed:>6g} {seed:>4} {jo:>10.5g} {jl:>10.5g} {jg:>10.5g} {jl / jo:>7.3f} "
                      f"{jg / jo:>8.3f} {cold:>11.3f} {warm:>11.3f} {crossing:>10.2f}")


def _replan_seconds(vehicle: str, speed: float, seed: int, kwargs: dict) -> tuple[float, float]:
    """Seconds of the oracle's plan of one crossing (the harness's reset of that cell), cold and warm."""
    from maglev_env.privileged import full_state
    from maglev_env.vector_env import MaglevTwoSpanVectorEnv

    env = MaglevTwoSpanVectorEnv(num_envs=1, vehicle=vehicle, **kwargs)
    env.reset(seed=[episode_seed(seed, vehicle, speed, task_of(kwargs))], options={"speed_kmh": [speed]})
    oc = OracleController().bind_env(env)
    st = full_state(env)
    _clear_caches()
    t0 = time.perf_counter()
    oc.plan(0, st)
    cold = time.perf_counter() - t0
    t0 = time.perf_counter()
    oc.plan(0, st)
    warm = time.perf_counter() - t0
    return cold, warm


if __name__ == "__main__":
    main()
