"""The benchmark's tasks: the env settings that ``maglev evaluate --task`` and ``maglev benchmark --task`` set.

* ``smooth``: MaglevTwoSpan-v0 as the paper has it (smooth guideway, instantaneous sensors);
* ``rough``: the settings of MaglevTwoSpanRough-v1 (``maglev_env.ROUGH_V1_KWARGS``: the "medium" rail under
  a 3.1 m distributed magnet with averaging gap sensors, the supply sized by a force slew rate, a one-period
  sensor delay; configs/rough_v1.yaml, docs/model.md §1);
  ``rough-v1`` is accepted as another name for it (the env id's version), and stands for ``rough`` everywhere
  (``task_name``): the task, and so each episode's identity and seed, is ``rough`` whichever name was given;
* ``rough-v0``: the settings of MaglevTwoSpanRough-v0 (``maglev_env.ROUGH_KWARGS``: a seeded "medium" rail
  irregularity per episode under the point magnet, +-4 V0, a one-period sensor delay), kept for reproducibility.

A task sets every key that any task sets (``TASK_KEYS``), to its own value or the smooth env's default, so the
task a controller runs on is the one the command names: a policy trained on the rough task and evaluated with
``--task smooth`` runs on the smooth guideway, whatever its own env settings say. ``task_of`` names the task of a
set of env kwargs (the name is part of each episode's identity, ``agents.common.seeds``).
"""
from __future__ import annotations

from dataclasses import fields

from maglev_env import ENV_ID, ROUGH_ENV_ID, ROUGH_KWARGS, ROUGH_V1_ENV_ID, ROUGH_V1_KWARGS
from maglev_env.core import EnvConfig
from maglev_env.params import ParameterError

TASKS: dict[str, dict] = {"smooth": {}, "rough": dict(ROUGH_V1_KWARGS), "rough-v0": dict(ROUGH_KWARGS)}
#: the registered env id of each task (a model's JSON names it as ``env_id``)
TASK_ENV_IDS: dict[str, str] = {"smooth": ENV_ID, "rough": ROUGH_V1_ENV_ID, "rough-v0": ROUGH_ENV_ID}
#: other names of a task, as the command line accepts them: ``rough-v1`` (the env id MaglevTwoSpanRough-v1's version)
TASK_ALIASES: dict[str, str] = {"rough-v1": "rough"}
#: every name ``--task`` accepts
TASK_CHOICES: list[str] = ["smooth", "rough", "rough-v1", "rough-v0"]
TASK_KEYS = tuple(dict.fromkeys(k for kwargs in TASKS.values() for k in kwargs))
#: what the smooth env (MaglevTwoSpan-v0) has for every key a task may set: the env's own defaults
SMOOTH_DEFAULTS: dict = {f.name: f.default for f in fields(EnvConfig) if f.name in TASK_KEYS}


def task_name(name: str) -> str:
    """The task ``name`` stands for: an alias (``TASK_ALIASES``) as its task, any other name unchanged (the
    ``type`` of ``--task``: argparse then checks the result against ``TASK_CHOICES``)."""
    return TASK_ALIASES.get(name, name)


def task_env_kwargs(task: str) -> dict:
    """Every task-defining env setting of ``task`` (a fresh dict; an alias is its task); ParameterError naming the
    allowed tasks."""
    task = task_name(task)
    if task not in TASKS:
        raise ParameterError(f"task must be one of {', '.join(TASK_CHOICES)}, got {task!r}")
    return {**{k: SMOOTH_DEFAULTS.get(k) for k in TASK_KEYS}, **TASKS[task]}


def task_of(env_kwargs: dict | None) -> str:
    """The name of the task whose settings ``env_kwargs`` has (missing keys count as the smooth defaults);
    ``custom:<settings>`` for any other combination, so that it still names the episodes' set-up."""
    kwargs = dict(env_kwargs or {})
    own = {k: kwargs.get(k, SMOOTH_DEFAULTS.get(k)) for k in TASK_KEYS}
    for name in TASKS:
        if own == task_env_kwargs(name):
            return name
    return "custom:" + ",".join(f"{k}={own[k]!r}" for k in TASK_KEYS)


def env_id_of(env_kwargs: dict | None) -> str:
    """The registered env id of the task ``env_kwargs`` sets (``TASK_ENV_IDS``); the base id MaglevTwoSpan-v0 for
    any other combination (every id is that env with some settings, and the kwargs say which)."""
    return TASK_ENV_IDS.get(task_of(env_kwargs), ENV_ID)
