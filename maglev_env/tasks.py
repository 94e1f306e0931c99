"""The tasks as records, and an episode's identity -> its env settings and reset seed (one definition each).

A ``Task`` is a name, the Gymnasium env id it registers, the env settings that make it (over the smooth env's
defaults) and the other names the command line accepts for it. ``TASKS`` is the registry: ``import maglev_env``
registers each task's env id from it (``register_envs``), and ``maglev evaluate/benchmark/distill --task``,
the benchmark, the video, distillation and the benchmark scripts all read their settings from it.

* ``smooth``: MaglevTwoSpan-v0 as the paper has it (smooth guideway, instantaneous sensors);
* ``rough`` (also ``rough-v1``, the env id's version): MaglevTwoSpanRough-v1, configs/rough_v1.yaml (the "medium"
  rail under a 3.1 m distributed magnet with averaging gap sensors, the supply sized by a force slew rate, a
  one-period sensor delay; docs/model.md §1); the task, and so each episode's identity and seed, is ``rough``
  whichever name was given (``task_name``);
* ``rough-v0``: MaglevTwoSpanRough-v0 (a seeded "medium" rail per episode under the point magnet, +-4 V0, a
  one-period sensor delay), kept for reproducibility.

A task sets every key that any task sets (``TASK_KEYS``), to its own value or the smooth env's default
(``Task.env_kwargs``), so the task a controller runs on is the one the command names: a policy trained on the
rough task and evaluated with ``--task smooth`` runs on the smooth guideway, whatever its own settings say.
``task_of`` names the task of a set of env kwargs.

An episode is identified by (task, plant seed, vehicle, speed); ``episode_setup`` gives its env settings (the
task's over a policy's own, the plant's randomisation over both) and its reset seed, a BLAKE2b hash of that
identity (``episode_seed``): the same episode whether it runs alone, in a list, in another order, by ``maglev
evaluate``, ``maglev benchmark``, a training run's model selection or a sweep's objective (docs/model.md §7). A
hash, not a formula such as 1000 s + k: nearby identities give unrelated seeds, and adding a speed to a list
changes no other episode. Adding a task is one ``Task`` in ``TASKS`` (and, for new keys, nothing else: the key
set, the defaults and ``--task``'s choices are derived).
"""
from __future__ import annotations

import hashlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from types import MappingProxyType

from .params import CONFIG_DIR, ParameterError, VehicleParams


@dataclass(frozen=True)
class Task:
    """One task: its ``name`` (part of every episode's identity), the ``env_id`` it registers, the env
    ``settings`` that make it (over the smooth env's defaults), other names (``aliases``) and a one-line
    ``summary`` (the command line's help)."""

    name: str
    env_id: str
    settings: Mapping = field(default_factory=dict)
    aliases: tuple[str, ...] = ()
    summary: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "settings", MappingProxyType(dict(self.settings)))

    def env_kwargs(self) -> dict:
        """Every task-defining env setting (``TASK_KEYS``): the task's own, the smooth env's default for the rest
        (a fresh dict)."""
        defaults = smooth_defaults()
        return {**{k: defaults.get(k) for k in TASK_KEYS}, **self.settings}


def _rough_v1_settings() -> dict:
    """The settings of MaglevTwoSpanRough-v1 from configs/rough_v1.yaml (the distributed magnet, the supply
    as a force slew rate, the rail and the sensor delay; docs/model.md §1)."""
    from .yaml_safe import safe_load

    with open(CONFIG_DIR / "rough_v1.yaml", encoding="utf-8") as handle:
        data = safe_load(handle)
    data["gap_sensor_positions"] = tuple(float(p) for p in data["gap_sensor_positions"])
    return data


#: the task registry, in the order the command line lists them. rough-v0's settings: a seeded "medium" profile
#: per episode (2.3 mm rms railway spectrum plus a span-periodic camber) and one control period (1 ms at the
#: default 1 kHz) of sensor delay, the order of an EMS gap sensor's filter plus the controller's computation
TASKS: dict[str, Task] = {t.name: t for t in (
    Task("smooth", "MaglevTwoSpan-v0", {}, summary="the paper's guideway"),
    Task("rough", "MaglevTwoSpanRough-v1", _rough_v1_settings(), aliases=("rough-v1",),
         summary="MaglevTwoSpanRough-v1 (seeded rail irregularity, distributed magnet, slew-rate supply, "
                 "sensor delay)"),
    Task("rough-v0", "MaglevTwoSpanRough-v0", {"irregularity": "medium", "sensor_delay_steps": 1},
         summary="MaglevTwoSpanRough-v0 (point magnet, +-4 V0)"),
)}
#: other names of a task, as the command line accepts them
TASK_ALIASES: dict[str, str] = {alias: t.name for t in TASKS.values() for alias in t.aliases}
#: every name ``--task`` accepts: each task followed by its aliases
TASK_CHOICES: list[str] = [n for t in TASKS.values() for n in (t.name, *t.aliases)]
#: every env setting some task sets
TASK_KEYS: tuple[str, ...] = tuple(dict.fromkeys(k for t in TASKS.values() for k in t.settings))
#: the registered env id of each task (a model's JSON names it as ``env_id``)
TASK_ENV_IDS: dict[str, str] = {t.name: t.env_id for t in TASKS.values()}


@lru_cache(maxsize=1)
def _smooth_defaults() -> MappingProxyType:
    from dataclasses import fields

    from .core import EnvConfig  # the env's own defaults (the core loads the kernel: only when asked)

    return MappingProxyType({f.name: f.default for f in fields(EnvConfig) if f.name in TASK_KEYS})


def smooth_defaults() -> dict:
    """What the smooth env (MaglevTwoSpan-v0) has for every key a task may set: the env's own defaults."""
    return dict(_smooth_defaults())


def task_name(name: str) -> str:
    """The task ``name`` stands for: an alias as its task, any other name unchanged (the ``type`` of ``--task``:
    argparse then checks the result against ``TASK_CHOICES``)."""
    return TASK_ALIASES.get(name, name)


def get_task(name: str) -> Task:
    """The task ``name`` (or an alias of it) names; ParameterError naming the allowed tasks."""
    task = TASKS.get(task_name(name))
    if task is None:
        raise ParameterError(f"task must be one of {', '.join(TASK_CHOICES)}, got {name!r}")
    return task


def task_env_kwargs(task: str) -> dict:
    """Every task-defining env setting of ``task`` (``Task.env_kwargs``; an alias is its task)."""
    return get_task(task).env_kwargs()


def recorded_settings(task: str) -> dict:
    """A task's settings as a distilled model's JSON ``env_kwargs`` records them: none for the smooth task (its
    envs are the env's defaults), every task-defining setting otherwise (``task_of`` reads either back)."""
    return {} if get_task(task).name == "smooth" else task_env_kwargs(task)


def task_of(env_kwargs: dict | None) -> str:
    """The name of the task whose settings ``env_kwargs`` has (missing keys count as the smooth defaults);
    ``custom:<settings>`` for any other combination, so that it still names the episodes' set-up."""
    kwargs = dict(env_kwargs or {})
    defaults = smooth_defaults()
    own = {k: kwargs.get(k, defaults.get(k)) for k in TASK_KEYS}
    for task in TASKS.values():
        if own == task.env_kwargs():
            return task.name
    return "custom:" + ",".join(f"{k}={own[k]!r}" for k in TASK_KEYS)


def env_id_of(env_kwargs: dict | None) -> str:
    """The registered env id of the task ``env_kwargs`` sets; the smooth task's id for any other combination
    (every id is that env with some settings, and the kwargs say which)."""
    return TASK_ENV_IDS.get(task_of(env_kwargs), TASKS["smooth"].env_id)


def register_envs() -> None:
    """Register every task's env id with Gymnasium (the env and its native vector env), once."""
    from gymnasium.envs.registration import register, registry

    for task in TASKS.values():
        if task.env_id not in registry:
            register(id=task.env_id, entry_point="maglev_env.env:MaglevTwoSpanEnv",
                     vector_entry_point="maglev_env.vector_env:MaglevTwoSpanVectorEnv",
                     kwargs=dict(task.settings))


# ---- an episode's identity -> its plant, settings and reset seed --------------------------------------------
SEED_BITS = 63  # numpy's SeedSequence takes any non-negative int; 63 bits keep it an int64 in every table
#: the randomised plants of plant seeds 1, 2, ...: guideway EI +-5 %, its damping +-20 %, sensor noise 0.001 of
#: the observation scales, each episode drawing its own from its reset seed; plant seed 0 is the nominal plant
RANDOMIZATION = {"stiffness_spread": 0.05, "damping_spread": 0.2, "sensor_noise": 0.001}


def plant_kwargs(plant_seed: int) -> dict:
    """The env settings of plant seed ``plant_seed``: none for the nominal plant 0, ``RANDOMIZATION`` otherwise."""
    return {} if int(plant_seed) == 0 else dict(RANDOMIZATION)


def episode_identity(plant_seed: int, vehicle: str | VehicleParams, speed_kmh: float, task: str) -> str:
    """The canonical text the seed is the hash of, e.g. ``"smooth|MG-1|150.000000|0"``."""
    name = vehicle.name if isinstance(vehicle, VehicleParams) else str(vehicle)
    return f"{task}|{name}|{float(speed_kmh):.6f}|{int(plant_seed)}"


def episode_seed(plant_seed: int, vehicle: str | VehicleParams, speed_kmh: float, task: str) -> int:
    """The reset seed of the episode (plant seed, vehicle, speed in km/h, task name): a stable 63-bit hash."""
    digest = hashlib.blake2b(episode_identity(plant_seed, vehicle, speed_kmh, task).encode("utf-8"),
                             digest_size=8).digest()
    return int.from_bytes(digest, "big") >> (64 - SEED_BITS)


def schedule_seeds(speeds_kmh, vehicles, task: str, plant_seed: int = 0) -> list[int]:
    """The reset seeds of an env's ``speed_schedule`` entries (speeds x vehicles, in the env's order: entry m is
    speed m mod S of vehicle m // S), each its episode's ``episode_seed``: the env's ``schedule_seeds``."""
    return [episode_seed(plant_seed, vehicle, speed, task) for vehicle in vehicles for speed in speeds_kmh]


def env_settings(task: str, plant_seed: int = 0, base: dict | None = None) -> dict:
    """The env settings of the episodes of ``task`` on plant ``plant_seed``: ``base`` (e.g. a policy's own env
    kwargs), the task's settings over it (``Task.env_kwargs``), the plant's randomisation over both."""
    return {**(base or {}), **task_env_kwargs(task), **plant_kwargs(plant_seed)}


@dataclass(frozen=True)
class EpisodeSetup:
    """What an episode is run with: its env settings (without the vehicle) and its reset seed."""

    env_kwargs: dict
    reset_seed: int


def episode_setup(task: str, plant_seed: int, vehicle: str | VehicleParams, speed_kmh: float,
                  base: dict | None = None) -> EpisodeSetup:
    """THE function from an episode's identity (task, plant seed, vehicle, speed) to its env settings
    (``env_settings``) and reset seed (``episode_seed``, of the task's own name: an alias is its task)."""
    name = get_task(task).name
    return EpisodeSetup(env_settings(name, plant_seed, base), episode_seed(plant_seed, vehicle, speed_kmh, name))
