"""One evaluation harness for every controller, classic or learned, on the native vector env.

Every controller acts through the same voltage action and saturation on the same plant, and every episode's
metrics come from one extractor (``metrics.EpisodeMetrics``) fed the env's per-step ``info``; ``evaluate`` runs
the episodes of every (vehicle, speed, plant seed), batched per vehicle.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from maglev_env.core import make_config
from maglev_env.params import ParameterError, VehicleParams, check_range, load_vehicle
from maglev_env.solver import CSV_COLUMNS
from maglev_env.vector_env import MaglevTwoSpanVectorEnv

from ..common.seeds import episode_seed
from ..common.tasks import task_of
from ..controllers import CONTROLLERS, make_classic, prime_zn_cache
from ..policies import ResidualController, ResidualSpec, load_policy, policy_env_kwargs
from .metrics import EpisodeMetrics
from .report import _trace_row

MAX_SEED = 2 ** 31 - 1  # plant seeds 0..MAX_SEED; an episode's reset seed is episode_seed(plant seed, vehicle, speed, task)


def make_controller(spec: str, vehicle: VehicleParams, config, kp=None, ki=None, kd=None):
    """A controller with SB3's predict(): "paper-pid" (needs kp; ki, kd default 0), "zn-pid", "gap-pid", "lqr",
    or the path of a saved SB3 model (.zip, normalisation statistics beside it)."""
    if spec in CONTROLLERS:
        return make_classic(spec, vehicle, config, kp=kp, ki=ki, kd=kd)
    if str(spec).endswith(".zip"):
        policy = load_policy(spec)
        residual = ResidualSpec.from_dict(policy.metadata.get("residual"))
        return policy if residual is None else ResidualController(policy, residual, config)
    raise ParameterError(f"controller must be one of {', '.join(CONTROLLERS)} or a model .zip path, got {spec!r}")


def evaluate(controller_spec: str | Callable, vehicles: Sequence[str | VehicleParams], speeds_kmh: Sequence[float],
             seeds: Sequence[int] = (0,), env_kwargs: dict | None = None, gains: dict | None = None,
             trace: bool = False, task: str | None = None) -> tuple[list[dict], dict | None]:
    """Episodes of every (vehicle, speed, seed), batched per vehicle on the vector env.

    ``controller_spec``: a name/path for ``make_controller``, or a callable ``(vehicle, config) ->
    controller``. ``task``: the name of the task the episodes run on, part of each episode's identity (default:
    ``task_of(env_kwargs)``). Each episode is reset with ``episode_seed(plant seed, vehicle, speed, task)``
    (``agents.common.seeds``), reported as ``reset_seed``. Returns the episode metrics and, with ``trace``, the
    time history of the first episode (columns of ``maglev simulate``).
    """
    seeds = [check_range("seeds", s, 0, MAX_SEED, low_open=False, integer=True) for s in seeds]
    env_kwargs = dict(env_kwargs or {})
    if not callable(controller_spec) and str(controller_spec).endswith(".zip"):
        env_kwargs = {**policy_env_kwargs(controller_spec), **env_kwargs}  # the env it was trained on
    task = task_of(env_kwargs) if task is None else task
    episodes: list[dict] = []
    trace_rows = None
    for vehicle in vehicles:
        vehicle = load_vehicle(vehicle) if isinstance(vehicle, str) else vehicle
        cases = [(s, seed) for seed in seeds for s in speeds_kmh]
        config = make_config({**env_kwargs, "vehicle": vehicle})
        if callable(controller_spec):
            controller = controller_spec(vehicle, config)
        else:
            if controller_spec == "zn-pid":
                prime_zn_cache(vehicle, speeds_kmh)  # one batched Z-N search for the whole sweep
            controller = make_controller(controller_spec, vehicle, config, **(gains or {}))
        venv = MaglevTwoSpanVectorEnv(num_envs=len(cases), **{**env_kwargs, "vehicle": vehicle})
        if hasattr(controller, "bind_env"):  # a privileged controller (oracle) reads the env's state
            controller.bind_env(venv)
        reset_seeds = [episode_seed(seed, vehicle, speed, task) for speed, seed in cases]
        report = getattr(controller, "episode_report", None)
        obs, info = venv.reset(seed=reset_seeds, options={"speed_kmh": [c[0] for c in cases]})
        metrics = EpisodeMetrics(len(cases), venv.core.h0, venv.core.v0)
        running = np.ones(len(cases), dtype=bool)
        results: list[dict | None] = [None] * len(cases)
        starts = np.ones(len(cases), dtype=bool)
        rows = [] if trace and trace_rows is None else None
        if rows is not None:
            rows.append(_trace_row(info, 0, 0.0, venv))
        active = getattr(controller, "set_active", None)  # per-episode work (the oracle's plans) only where measured
        while running.any():
            if active is not None:
                active(running)
            action, _ = controller.predict(obs, episode_start=starts, deterministic=True)
            starts[:] = False
            obs, reward, terminated, truncated, info = venv.step(np.asarray(action, dtype=np.float32).reshape(-1, 1))
            metrics.update(info, reward, running)
            if rows is not None and running[0]:
                rows.append(_trace_row(info, 0, len(rows) * venv.config.control_substeps * venv.config.dt_s, venv))
            for i in np.flatnonzero(running & (terminated | truncated)):
                speed, seed = cases[i]
                results[i] = {"vehicle": vehicle.name, "speed_kmh": float(speed), "seed": int(seed), "task": task,
                              "reset_seed": reset_seeds[i], **metrics.result(i, info)}
                if report is not None:   # what a controller says of its own episode (the oracle: J_bound)
                    results[i].update(report(i))
                running[i] = False
        episodes.extend(results)
        venv.close()
        if rows is not None:
            trace_rows = {c: np.array([r[c] for r in rows]) for c in CSV_COLUMNS}
    return episodes, trace_rows
