"""The benchmark's tasks, as ``agents`` has always imported them: a re-export of ``maglev_env.tasks``, where the
task records (``Task``: name, env id, settings, aliases) and their registry ``TASKS`` are defined once.

``SMOOTH_DEFAULTS``: the smooth env's default of every key a task may set (``maglev_env.tasks.smooth_defaults``).
"""
from __future__ import annotations

from maglev_env.tasks import (  # noqa: F401  (the names agents and its scripts import from here)
    TASK_ALIASES,
    TASK_CHOICES,
    TASK_ENV_IDS,
    TASK_KEYS,
    TASKS,
    Task,
    env_id_of,
    get_task,
    smooth_defaults,
    task_env_kwargs,
    task_name,
    task_of,
)


def __getattr__(name):  # the defaults are the env's: read (with the core) on first use
    if name == "SMOOTH_DEFAULTS":
        return smooth_defaults()
    raise AttributeError(name)
