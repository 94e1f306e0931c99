"""The task records (``maglev_env.tasks``): the registry registers every env id, derives the names ``--task``
accepts, and maps an episode's identity to the same settings and reset seed the callers composed by hand before."""
from __future__ import annotations

import gymnasium as gym
import pytest

import maglev_env
from maglev_env.params import ParameterError
from maglev_env.tasks import (
    RANDOMIZATION,
    TASK_CHOICES,
    TASK_KEYS,
    TASKS,
    Task,
    env_settings,
    episode_seed,
    episode_setup,
    get_task,
    plant_kwargs,
    recorded_settings,
    smooth_defaults,
    task_env_kwargs,
)


def test_the_records_register_their_env_ids_and_names():
    assert TASK_CHOICES == ["smooth", "rough", "rough-v1", "rough-v0"]
    for task in TASKS.values():
        assert dict(gym.spec(task.env_id).kwargs) == dict(task.settings)
    assert (maglev_env.ENV_ID, maglev_env.ROUGH_V1_ENV_ID, maglev_env.ROUGH_ENV_ID) == (
        "MaglevTwoSpan-v0", "MaglevTwoSpanRough-v1", "MaglevTwoSpanRough-v0")
    assert maglev_env.ROUGH_KWARGS == {"irregularity": "medium", "sensor_delay_steps": 1}
    assert get_task("rough-v1") is TASKS["rough"]
    with pytest.raises(ParameterError, match="rough-v2"):
        get_task("rough-v2")


def test_a_task_sets_every_task_key():
    defaults = smooth_defaults()
    assert set(defaults) == set(TASK_KEYS)
    for name in TASKS:
        kwargs = task_env_kwargs(name)
        assert list(kwargs) == list(TASK_KEYS)
    new = Task("calm", "MaglevTwoSpan-v0", {"sensor_delay_steps": 2})
    assert new.env_kwargs() == {**defaults, "sensor_delay_steps": 2}
    assert recorded_settings("smooth") == {} and recorded_settings("rough") == task_env_kwargs("rough")


def test_an_episodes_identity_gives_the_settings_and_seed_composed_by_hand_before():
    # the seeds of the revision before the records (a1a7821, agents.common.seeds.episode_seed)
    assert episode_seed(0, "MG-1", 150.0, "smooth") == 3989161277241053593
    assert episode_seed(2, "MG-2", 137.5, "rough") == 3974914405951198563
    assert episode_seed(1, "MG-1", 450, "rough-v0") == 3922530161214525757
    policy = {"privileged_obs": True, "sensor_delay_steps": 7}
    for task in ("smooth", "rough", "rough-v1", "rough-v0"):
        for plant in (0, 1, 5):
            setup = episode_setup(task, plant, "MG-2", 137.5, policy)
            assert setup.env_kwargs == {**policy, **task_env_kwargs(task), **plant_kwargs(plant)}
            assert setup.env_kwargs == env_settings(task, plant, policy)
            assert setup.reset_seed == episode_seed(plant, "MG-2", 137.5, get_task(task).name)
    assert plant_kwargs(0) == {} and plant_kwargs(3) == RANDOMIZATION
