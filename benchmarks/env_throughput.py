"""Env throughput beside Gymnasium's Pendulum-v1, measured in the same run, and SB3 PPO collection speed.

    python benchmarks/env_throughput.py [--steps 20000] [--ppo-envs 32 128]

Prints steps per second of: Pendulum-v1 (gym.make, one env), MaglevTwoSpan-v0 (gym.make, one env), the
native vector env at 64 and 1024 envs (env-steps per second) with a = 0 (the magnet drifts to contact in
~0.2 s: frequent autoresets) and at 1024 envs with gap-pid holding every gap (episodes run to the
crossing; the controller's own time is not counted), and SB3 PPO's rollout collection on the
SB3 adapter versus a DummyVecEnv of the same number of single envs. Ratios are against the peers.
One env-step is one control period (one 1 ms solver step by default).

The rough task (MaglevTwoSpanRough-v0: a rail irregularity table lookup per solver step, a sensor-delay
ring buffer, one profile drawn per reset) is measured in the same run beside the smooth one, single env
and vector env (a = 0 and gap-pid), each measurement repeated alternately and the best kept, with the
ratio rough / smooth printed (the target is >= 0.8x). MaglevTwoSpanRough-v1 (the distributed magnet: its
mode shapes at two Gauss points per solver step, a second rail lookup for the sensors per control period)
is measured in the same rotation. ``--skip-ppo`` leaves out the PPO collection.

The envs' cost over the solver alone, measured side by side on the same systems (issue 35):
``benchmarks/env_overhead.py`` (docs/performance_env.md).
"""
from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import maglev_env  # noqa: F401  (registers MaglevTwoSpan-v0)


def single_env_rate(env_id: str, n_steps: int, **kwargs) -> float:
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    for _ in range(200):  # warm-up (JIT caches)
        _, _, term, trunc, _ = env.step(action)
        if term or trunc:
            env.reset()
    start = time.perf_counter()
    for _ in range(n_steps):
        _, _, term, trunc, _ = env.step(action)
        if term or trunc:
            env.reset()
    return n_steps / (time.perf_counter() - start)


def vector_env_rate(num_envs: int, n_steps: int, env_id: str = "MaglevTwoSpan-v0") -> float:
    venv = gym.make_vec(env_id, num_envs=num_envs)
    venv.reset(seed=0)
    actions = np.zeros((num_envs, 1), dtype=np.float32)
    for _ in range(20):
        venv.step(actions)
    start = time.perf_counter()
    for _ in range(n_steps):
        venv.step(actions)
    return num_envs * n_steps / (time.perf_counter() - start)


def levitated_vector_env_rate(num_envs: int, n_steps: int, env_id: str = "MaglevTwoSpan-v0") -> float:
    """Env-steps per second of the native vector env while gap-pid keeps every vehicle levitated (MG-1,
    100-450 km/h): episodes run to the crossing, as a trained policy's do. Only ``step`` is timed."""
    from agents.controllers import GapPID, PlantScales

    venv = gym.make_vec(env_id, num_envs=num_envs, vehicle="MG-1")
    controller = GapPID(PlantScales.from_config("MG-1", venv.config))
    obs, _ = venv.reset(seed=0)
    starts = np.ones(num_envs, dtype=bool)
    stepping = 0.0
    for k in range(20 + n_steps):
        actions, _ = controller.predict(obs, episode_start=starts)
        start = time.perf_counter()
        obs, _, terminated, truncated, _ = venv.step(actions)
        if k >= 20:
            stepping += time.perf_counter() - start
        starts = terminated | truncated
    return num_envs * n_steps / stepping


def ppo_collect_rate(venv, n_rollout_steps: int = 128, repeats: int = 2) -> float:
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", venv, n_steps=n_rollout_steps, batch_size=64, seed=0, device="cpu", verbose=0)
    _, callback = model._setup_learn(10 * n_rollout_steps * venv.num_envs, callback=None)
    callback.on_training_start(locals(), globals())
    best = 0.0
    for _ in range(repeats):
        start = time.perf_counter()
        model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps)
        best = max(best, n_rollout_steps * venv.num_envs / (time.perf_counter() - start))
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--ppo-envs", type=int, nargs="+", default=[32, 128])
    parser.add_argument("--skip-ppo", action="store_true", help="leave out the PPO rollout collection")
    parser.add_argument("--repeats", type=int, default=3, help="alternate smooth/rough measurements, best kept")
    args = parser.parse_args()
    pendulum = single_env_rate("Pendulum-v1", args.steps)
    single = single_env_rate("MaglevTwoSpan-v0", args.steps)
    print(f"Pendulum-v1 single env:        {pendulum:12,.0f} steps/s")
    print(f"MaglevTwoSpan-v0 single env:   {single:12,.0f} steps/s  ({single / pendulum:.2f}x Pendulum-v1)")
    for n in (64, 1024):
        rate = vector_env_rate(n, max(20, args.steps // n * 4))
        print(f"native vector env, {n:>5} envs: {rate:12,.0f} env-steps/s  ({rate / pendulum:.1f}x Pendulum-v1 single)")
    rate = levitated_vector_env_rate(1024, max(20, args.steps // 1024 * 4))
    print(f"  same, 1024 envs held by gap-pid: {rate:10,.0f} env-steps/s  ({rate / pendulum:.1f}x Pendulum-v1 single)")
    rough_vs_smooth(args.steps, args.repeats)
    if args.skip_ppo:
        return
    import torch
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    from agents.training.sb3_vec_env import MaglevSB3VecEnv

    torch.set_num_threads(1)
    for n in args.ppo_envs:
        adapter = VecMonitor(MaglevSB3VecEnv(n))
        dummy = VecMonitor(DummyVecEnv([lambda: gym.make("MaglevTwoSpan-v0") for _ in range(n)]))
        rate_adapter = ppo_collect_rate(adapter)
        rate_dummy = ppo_collect_rate(dummy)
        print(f"PPO rollout collection, {n:>4} envs: adapter {rate_adapter:,.0f} steps/s, DummyVecEnv "
              f"{rate_dummy:,.0f} steps/s  ({rate_adapter / rate_dummy:.1f}x)")


def rough_vs_smooth(n_steps: int, repeats: int) -> None:
    """The rough task's rates against the smooth task's, measured alternately in this run (best of ``repeats``)."""
    cases = [("single env", lambda env_id: single_env_rate(env_id, n_steps)),
             ("vector env, 64 envs, a = 0", lambda env_id: vector_env_rate(64, max(20, n_steps // 64 * 4), env_id)),
             ("vector env, 1024 envs, gap-pid",
              lambda env_id: levitated_vector_env_rate(1024, max(20, n_steps // 1024 * 4), env_id))]
    for label, measure in cases:
        best = {"MaglevTwoSpan-v0": 0.0, "MaglevTwoSpanRough-v0": 0.0, "MaglevTwoSpanRough-v1": 0.0}
        for _ in range(repeats):
            for env_id in best:
                best[env_id] = max(best[env_id], measure(env_id))
        smooth, rough, rough_v1 = best.values()
        print(f"rough task v0, {label:31s}: {rough:12,.0f} env-steps/s vs smooth {smooth:12,.0f}  "
              f"({rough / smooth:.2f}x smooth)")
        print(f"rough task v1, {label:31s}: {rough_v1:12,.0f} env-steps/s vs smooth {smooth:12,.0f}  "
              f"({rough_v1 / smooth:.2f}x smooth)")


if __name__ == "__main__":
    main()
