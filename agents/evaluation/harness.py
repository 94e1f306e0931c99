"""One evaluation harness for every controller, classic or learned, on the native vector env.

Every controller acts through the same voltage action and saturation on the same plant, and every episode's
metrics come from one extractor (``metrics.EpisodeMetrics``) fed the env's per-step ``info``; ``evaluate`` runs
the episodes of every (vehicle, speed, plant seed), batched per vehicle.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from maglev_env.params import ParameterError, VehicleParams, check_range, load_vehicle
from maglev_env.solver import CSV_COLUMNS
from maglev_env.tasks import episode_seed, task_of
from maglev_env.vector_env import MaglevTwoSpanVectorEnv

from ..controllers import CONTROLLERS, REGISTRY, make_classic
from ..policies import ResidualController, ResidualSpec, load_policy, policy_env_kwargs
from .metrics import EpisodeMetrics
from .report import _trace_row

MAX_SEED = 2 ** 31 - 1  # plant seeds 0..MAX_SEED; an episode's reset seed is episode_seed(plant seed, vehicle, speed, task)


def make_controller(spec: str, vehicle: VehicleParams, config, kp=None, ki=None, kd=None):
    """A controller with SB3's predict(): a registered controller (``agents.controllers.REGISTRY``; gains only
    for one that takes them, paper-pid: kp required, ki and kd default 0) or the path of a saved SB3 model (.zip,
    normalisation statistics beside it)."""
    if spec in CONTROLLERS:
        return make_classic(spec, vehicle, config, kp=kp, ki=ki, kd=kd)
    if str(spec).endswith(".zip"):
        policy = load_policy(spec)
        residual = ResidualSpec.from_dict(policy.metadata.get("residual"))
        return policy if residual is None else ResidualController(policy, residual, config)
    raise ParameterError(f"controller must be one of {', '.join(CONTROLLERS)} or a model .zip path, got {spec!r}")


def evaluate(controller_spec: str | Callable, vehicles: Sequence[str | VehicleParams], speeds_kmh: Sequence[float],
             seeds: Sequence[int] = (0,), env_kwargs: dict | None = None, gains: dict | None = None,
             trace: bool = False, task: str | None = None, privileged: bool = False) -> tuple[list[dict], dict | None]:
    """Episodes of every (vehicle, speed, seed), batched per vehicle on the vector env.

    ``controller_spec``: a name/path for ``make_controller``, or a callable ``(vehicle, config) ->
    controller`` (``privileged``: it reads the env's state, and is bound to the env, ``bind_env``, as a registered
    privileged controller is). ``task``: the name of the task the episodes run on, part of each episode's identity
    (default: ``task_of(env_kwargs)``). Each episode is reset with ``episode_seed(plant seed, vehicle, speed,
    task)`` (``maglev_env.tasks``), reported as ``reset_seed``. Returns the episode metrics and, with ``trace``,
    the time history of the first episode (columns of ``maglev simulate``).
    """
    seeds = [check_range("seeds", s, 0, MAX_SEED, low_open=False, integer=True) for s in seeds]
    env_kwargs = dict(env_kwargs or {})
    if not callable(controller_spec) and str(controller_spec).endswith(".zip"):
        env_kwargs = {**policy_env_kwargs(controller_spec), **env_kwargs}  # the env it was trained on
    task = task_of(env_kwargs) if task is None else task
    record = None if callable(controller_spec) else REGISTRY.get(controller_spec)
    episodes: list[dict] = []
    trace_rows = None
    for vehicle in vehicles:
        vehicle = load_vehicle(vehicle) if isinstance(vehicle, str) else vehicle
        cases = [(s, seed) for seed in seeds for s in speeds_kmh]
        venv = MaglevTwoSpanVectorEnv(num_envs=len(cases), **{**env_kwargs, "vehicle": vehicle})
        controller = bound_controller(controller_spec, vehicle, venv, gains, record, privileged, speeds_kmh)
        reset_seeds = [episode_seed(seed, vehicle, speed, task) for speed, seed in cases]
        rows = [] if trace and trace_rows is None else None
        results = run_episodes(venv, controller, reset_seeds, [c[0] for c in cases], rows)
        episodes.extend({"vehicle": vehicle.name, "speed_kmh": float(speed), "seed": int(seed), "task": task,
                         "reset_seed": reset_seed, **metrics, **report}
                        for (metrics, report), (speed, seed), reset_seed in zip(results, cases, reset_seeds))
        venv.close()
        if rows is not None:
            trace_rows = {c: np.array([r[c] for r in rows]) for c in CSV_COLUMNS}
    return episodes, trace_rows


def bound_controller(controller_spec, vehicle: VehicleParams, venv, gains: dict | None = None, record=None,
                     privileged: bool = False, speeds_kmh: Sequence[float] = ()):
    """The controller of ``controller_spec`` for ``vehicle`` on the env ``venv`` (its config), its record's
    ``prepare`` run over the sweep's speeds first (zn-pid: one batched Z-N search), and bound to the env where it
    is privileged (its record's kind, or ``privileged`` for a callable spec)."""
    if callable(controller_spec):
        controller = controller_spec(vehicle, venv.config)
    else:
        if record is not None and record.prepare is not None:
            record.prepare(vehicle, speeds_kmh)
        controller = make_controller(controller_spec, vehicle, venv.config, **(gains or {}))
    if privileged or (record is not None and record.privileged):
        controller.bind_env(venv)  # a privileged controller (the oracle) reads the env's state
    return controller


def run_episodes(venv, controller, reset_seeds: Sequence[int], speeds_kmh: Sequence[float], rows: list | None = None,
                 act: Callable | None = None) -> list[tuple[dict, dict]]:
    """One episode per sub-env of ``venv`` (reset with ``reset_seeds`` at ``speeds_kmh``) under ``controller``:
    the harness's episode loop. Per episode: its metrics (``EpisodeMetrics.result``) and what the controller
    reports of it (``episode_report``: the oracle's J_bound; {} for others). ``rows``: a list to append
    the first episode's trace rows to. ``act(obs, starts, running) -> actions``: the applied action instead of the
    controller's ``predict`` (a caller that mixes actions, e.g. distillation's teacher and student)."""
    n = len(reset_seeds)
    report = getattr(controller, "episode_report", None)
    obs, info = venv.reset(seed=list(reset_seeds), options={"speed_kmh": list(speeds_kmh)})
    metrics = EpisodeMetrics(n, venv.core.h0, venv.core.v0)
    running = np.ones(n, dtype=bool)
    results: list[tuple[dict, dict] | None] = [None] * n
    starts = np.ones(n, dtype=bool)
    if rows is not None:
        rows.append(_trace_row(info, 0, 0.0, venv))
    active = getattr(controller, "set_active", None)  # per-episode work (the oracle's plans) only where measured
    while running.any():
        if active is not None:
            active(running)
        if act is None:
            action, _ = controller.predict(obs, episode_start=starts, deterministic=True)
        else:
            action = act(obs, starts, running)
        starts[:] = False
        obs, reward, terminated, truncated, info = venv.step(np.asarray(action, dtype=np.float32).reshape(-1, 1))
        metrics.update(info, reward, running)
        if rows is not None and running[0]:
            rows.append(_trace_row(info, 0, len(rows) * venv.config.control_substeps * venv.config.dt_s, venv))
        for i in np.flatnonzero(running & (terminated | truncated)):
            # what a controller says of its own episode (the oracle: J_bound)
            results[i] = (metrics.result(i, info), report(i) if report is not None else {})
            running[i] = False
    return results
