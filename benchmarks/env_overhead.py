"""The envs' cost over the solver alone, measured side by side in one run (issue 35).

    python benchmarks/env_overhead.py [--steps 600] [--warmup 600] [--blocks 7] [--envs 64 1024] [--threads auto]

For each batch size N (64 and 1024 by default) the native vector env (MaglevTwoSpan-v0, MG-1,
100-450 km/h) is driven by gap-pid, which holds every gap (episodes run to the crossing, as a trained
policy's do; the controller's own time is not counted), timed after ``--warmup`` steps, when the first
vehicles have crossed and sub-envs reset as in the steady state. At every control step the same step is also
taken by the solver alone on the same N systems, from the same state with the same coil voltages:
the batch's state is copied (``SystemBatch.copy_state``: a solver step changes nothing else), one solver
step is timed (the env's coil voltages set by ``kernel.apply_voltages``, then one Newmark step by
``SystemBatch.call``: no observation, reward or info), the state is put back (not timed), the Newmark step
alone is timed again (the voltage left as it was: no second compiled call, the solver's floor), the state
is put back and ``venv.step`` is timed. The measurements thus alternate step by step on the same workload;
each is the median over the steps of a block, the steps are split into ``--blocks`` blocks and the median
of the blocks' ratios is printed (robust to other processes on a shared machine).

Also printed:

* the solver as ``benchmarks/solver_throughput.py`` runs it (the paper's PID at 90-126 km/h, all steps in
  one kernel call per batch: no per-step call at all), the figure the issue's 0.7x target was first set
  against (measured once after the rotation, median of 3 runs: on a busy machine a rough figure);
* the single env (``gym.make``, with Gymnasium's checking wrappers, and the bare ``MaglevTwoSpanEnv``): its
  time per step over one solver step of its own one-system batch, taken the same way (the voltage set and
  the Newmark step, and the Newmark step alone).

``--profile N`` instead profiles ``venv.step`` at N envs (cProfile, the top entries by own time; the
profile of docs/performance_env.md). ``--threads`` fixes the kernel's thread count
(``maglev_env.threads.set_policy``; ``auto``: the contention-aware default). Both sides of each ratio run
under the same policy.
"""
from __future__ import annotations

import argparse
import os
import platform
import time

import gymnasium as gym
import numpy as np

import maglev_env  # noqa: F401  (registers MaglevTwoSpan-v0)
from maglev_env import kernel as K
from maglev_env import threads
from maglev_env.params import load_vehicle
from maglev_env.solver import _NO_ACTION, _NO_NOISE, _NO_STEP, SystemBatch

_ONE_STEP = K.Inputs(1, 0, _NO_STEP, _NO_ACTION, _NO_NOISE)


class _SolverStep:
    """One solver step of ``core``'s batch under the coil voltages an env step would apply for ``actions``
    (``prepare``, not timed: V = V0 + clip(a) delta_v_max, the env's own arithmetic), then ``__call__``
    (timed): the voltages held (``kernel.apply_voltages``) and one Newmark step (``SystemBatch.call``)."""

    def __init__(self, core):
        self.core = core
        self.voltage = core.v0.copy()
        saved = core.copy_state()
        K.apply_voltages(self.voltage, core.batch.params, core.batch.state)  # compile
        core.restore_state(saved)
        self.apply = K.entry_point(K.apply_voltages, (self.voltage, core.batch.params, core.batch.state))

    def prepare(self, actions: np.ndarray) -> None:
        core = self.core
        np.clip(np.asarray(actions, dtype=np.float64).reshape(core.num), -1.0, 1.0, out=self.voltage)
        self.voltage *= core.dv_max
        self.voltage += core.v0

    def __call__(self) -> None:
        batch = self.core.batch
        self.apply(self.voltage, batch.params, batch.state)
        batch.call(_ONE_STEP)

    def newmark(self) -> None:
        """The Newmark step alone, the held voltage as it is."""
        self.core.batch.call(_ONE_STEP)

    def timed(self, actions: np.ndarray, env_step) -> tuple[float, float, float, tuple]:
        """(s of one solver step, s of the Newmark step alone, s of ``env_step(actions)``, what it returns): the
        two solver steps on a copy of the batch's state, restored after each, then the env's own step."""
        self.prepare(actions)
        batch = self.core.batch
        saved = batch.copy_state()
        t0 = time.perf_counter()
        self()
        t1 = time.perf_counter()
        batch.restore_state(saved)
        t2 = time.perf_counter()
        self.newmark()
        t3 = time.perf_counter()
        batch.restore_state(saved)
        t4 = time.perf_counter()
        result = env_step(actions)
        t5 = time.perf_counter()
        return t1 - t0, t3 - t2, t5 - t4, result


def _ratios(num: list[float], den: list[float], blocks: int) -> tuple[float, float, float]:
    """(median over ``blocks`` blocks of median(num) / median(den), median num, median den): per-step
    medians, so that a step pre-empted by another process does not count."""
    num_b = np.array_split(np.asarray(num), blocks)
    den_b = np.array_split(np.asarray(den), blocks)
    ratios = [np.median(a) / np.median(b) for a, b in zip(num_b, den_b)]
    return float(np.median(ratios)), float(np.median(num)), float(np.median(den))


def vector_vs_solver(num_envs: int, steps: int, blocks: int, warmup: int) -> dict:
    """Per-step times of ``venv.step`` and of the solver alone on the same systems (see the module doc),
    after ``warmup`` steps (from 560 on the first vehicles cross and their sub-envs reset: about one reset
    per 1000 env-steps in the steady state)."""
    from agents.controllers import GapPID, PlantScales

    venv = gym.make_vec("MaglevTwoSpan-v0", num_envs=num_envs, vehicle="MG-1")
    core = venv.core
    controller = GapPID(PlantScales.from_config("MG-1", venv.config))
    obs, _ = venv.reset(seed=0)
    solver_step = _SolverStep(core)
    starts = np.ones(num_envs, dtype=bool)
    env_t, solver_t, held_t = [], [], []
    resets = 0
    for _ in range(warmup):
        actions, _ = controller.predict(obs, episode_start=starts)
        obs, _, terminated, truncated, _ = venv.step(actions)
        starts = terminated | truncated
    for k in range(20 + steps):
        actions, _ = controller.predict(obs, episode_start=starts)
        solver_s, held_s, env_s, (obs, _, terminated, truncated, _) = solver_step.timed(actions, venv.step)
        starts = terminated | truncated
        if k >= 20:
            solver_t.append(solver_s)
            held_t.append(held_s)
            env_t.append(env_s)
            resets += int(np.count_nonzero(starts))
    failed = int(np.count_nonzero(core.flags[:, K.F_CONTACT] | core.flags[:, K.F_LOST] | core.flags[:, K.F_DIVERGED]))
    return {"solver_t": solver_t, "held_t": held_t, "env_t": env_t, "failed": failed, "resets": resets}


def solver_throughput_style(num_systems: int, steps: int) -> float:
    """System-steps per second of ``benchmarks/solver_throughput.py``'s run (all steps in one call)."""
    vehicle = load_vehicle("MG-1")
    batch = SystemBatch(num_systems)
    speeds = np.linspace(25.0, 35.0, num_systems)
    for i in range(num_systems):
        batch.configure(i, vehicle, float(speeds[i]), (7.33, 17.0, 1.32))
    batch.advance(5)
    rates = []
    for _ in range(3):
        for i in range(num_systems):
            batch.reset_state(i)
        start = time.perf_counter()
        batch.advance(steps)
        rates.append(num_systems * steps / (time.perf_counter() - start))
    return float(np.median(rates))


def single_vs_solver(steps: int, blocks: int, bare: bool) -> tuple[float, float, float]:
    """(median ratio, env s/step, solver s/step) of the single env's step over one solver step."""
    env = gym.make("MaglevTwoSpan-v0", vehicle="MG-1")
    inner = env.unwrapped
    target = inner if bare else env
    from agents.controllers import GapPID, PlantScales

    controller = GapPID(PlantScales.from_config("MG-1", inner.config))
    core = inner.core
    obs, _ = env.reset(seed=0)
    solver_step = _SolverStep(core)
    start = True
    env_t, solver_t, held_t = [], [], []
    for k in range(200 + steps):
        action, _ = controller.predict(obs, episode_start=np.array([start]))
        solver_s, held_s, env_s, (obs, _, terminated, truncated, _) = solver_step.timed(action, target.step)
        start = terminated or truncated
        if start:
            obs, _ = env.reset()
        if k >= 200:
            solver_t.append(solver_s)
            held_t.append(held_s)
            env_t.append(env_s)
    return _ratios(env_t, solver_t, blocks), _ratios(env_t, held_t, blocks)


def profile_step(num_envs: int, steps: int, warmup: int, top: int) -> None:
    """cProfile of ``venv.step`` alone at ``num_envs`` envs held by gap-pid (after ``warmup`` steps), the
    entries with the most own time, and the step's median wall time without the profiler."""
    import cProfile
    import pstats

    from agents.controllers import GapPID, PlantScales

    venv = gym.make_vec("MaglevTwoSpan-v0", num_envs=num_envs, vehicle="MG-1")
    controller = GapPID(PlantScales.from_config("MG-1", venv.config))
    obs, _ = venv.reset(seed=0)
    starts = np.ones(num_envs, dtype=bool)
    profiler = cProfile.Profile()
    wall = []
    for k in range(warmup + 2 * steps):
        actions, _ = controller.predict(obs, episode_start=starts)
        profiled = warmup <= k < warmup + steps
        start = time.perf_counter()
        if profiled:
            profiler.enable()
        obs, _, terminated, truncated, _ = venv.step(actions)
        if profiled:
            profiler.disable()
        elif k >= warmup + steps:
            wall.append(time.perf_counter() - start)
        starts = terminated | truncated
    print(f"venv.step at {num_envs} envs, gap-pid, steps {warmup}..{warmup + steps} profiled; median wall time "
          f"unprofiled (the next {steps} steps): {np.median(wall) * 1e6:.1f} us")
    pstats.Stats(profiler).sort_stats("tottime").print_stats(top)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=600, help="timed control steps per batch size")
    parser.add_argument("--blocks", type=int, default=7, help="blocks of steps whose ratios give the median")
    parser.add_argument("--warmup", type=int, default=600, help="untimed steps first (crossings and resets from 560)")
    parser.add_argument("--envs", type=int, nargs="+", default=[64, 1024])
    parser.add_argument("--single-steps", type=int, default=5000, help="timed steps of the single env")
    parser.add_argument("--threads", default="auto", help="kernel thread count (maglev_env.threads), or auto")
    parser.add_argument("--profile", type=int, metavar="N", help="only profile venv.step at N envs (cProfile)")
    args = parser.parse_args()
    threads.set_policy(args.threads)
    if args.profile:
        profile_step(args.profile, args.steps, args.warmup, top=15)
        return
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"python {platform.python_version()}, kernel threads: {args.threads}")
    for n in args.envs:
        res = vector_vs_solver(n, args.steps, args.blocks, args.warmup)
        ratio, solver_s, env_s = _ratios(res["solver_t"], res["env_t"], args.blocks)
        ratio_held, held_s, _ = _ratios(res["held_t"], res["env_t"], args.blocks)
        ref = solver_throughput_style(n, max(50, args.steps // 2))
        env_rate = n / env_s
        print(f"vector env, {n:>5} envs, gap-pid ({res['resets']} episode ends in the timed steps, "
              f"{res['failed']} failed at the last): "
              f"{env_rate / 1e6:6.3f} M env-steps/s; solver alone, same systems and voltages, one step per call: "
              f"{n / solver_s / 1e6:6.3f} M system-steps/s; env / solver = {ratio:.2f}x "
              f"(median of {args.blocks} blocks)")
        print(f"    the Newmark step alone (voltage not set): {n / held_s / 1e6:6.3f} M system-steps/s; "
              f"env / that = {ratio_held:.2f}x")
        print(f"    solver as solver_throughput.py runs it (PID, 90-126 km/h, all steps in one call): "
              f"{ref / 1e6:6.3f} M system-steps/s; vector env / that = {env_rate / ref:.2f}x")
    for bare in (False, True):
        (ratio, env_s, solver_s), (ratio_held, _, held_s) = single_vs_solver(args.single_steps, args.blocks, bare)
        label = "MaglevTwoSpanEnv (bare)" if bare else "gym.make single env    "
        print(f"{label}: {env_s * 1e6:6.2f} us/step vs one solver step {solver_s * 1e6:5.2f} us: "
              f"{ratio:.2f}x the solver step, overhead {env_s * 1e6 - solver_s * 1e6:5.2f} us/step; vs the "
              f"Newmark step alone {held_s * 1e6:5.2f} us: {ratio_held:.2f}x")


if __name__ == "__main__":
    main()
