"""Task names and env ids (agents/common/tasks.py): a set of env kwargs names its task and the registered id of it,
and the id registered for a task builds exactly the env that the task's kwargs build on the base id."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import maglev_env  # noqa: F401
from agents.common.tasks import TASK_ENV_IDS, env_id_of, task_env_kwargs, task_of
from maglev_env import ENV_ID
from maglev_env.params import ParameterError


@pytest.mark.parametrize("task", list(TASK_ENV_IDS))
def test_the_registered_id_is_the_tasks_env(task):
    kwargs = task_env_kwargs(task)
    assert task_of(kwargs) == task and env_id_of(kwargs) == TASK_ENV_IDS[task]
    a = gym.make(TASK_ENV_IDS[task], vehicle="MG-1")
    b = gym.make(ENV_ID, vehicle="MG-1", **kwargs)
    oa, _ = a.reset(seed=5, options={"speed_kmh": 200.0})
    ob, _ = b.reset(seed=5, options={"speed_kmh": 200.0})
    for _ in range(50):
        oa, ra, *_ = a.step(np.array([0.01], dtype=np.float32))
        ob, rb, *_ = b.step(np.array([0.01], dtype=np.float32))
    np.testing.assert_array_equal(oa, ob)
    assert ra == rb


def test_other_settings_keep_the_base_id():
    kwargs = {**task_env_kwargs("rough"), "supply_slew_N_s": 1e6}
    assert task_of(kwargs).startswith("custom:") and env_id_of(kwargs) == ENV_ID


@pytest.mark.parametrize("command", [["evaluate", "--controller", "lqr"], ["benchmark"], ["distill", "--out", "runs/x"]])
def test_task_names_line_up_with_the_env_ids(command):
    """``--task rough-v1`` is the rough task (MaglevTwoSpanRough-v1) under its own name, as ``rough-v0`` is
    MaglevTwoSpanRough-v0's; the parsed value is the task's name, so the episodes (and their seeds) are the same."""
    from agents.cli.parser import build_parser

    parser = build_parser()
    for given, task in (("smooth", "smooth"), ("rough", "rough"), ("rough-v1", "rough"), ("rough-v0", "rough-v0")):
        assert parser.parse_args([*command, "--task", given]).task == task
        assert TASK_ENV_IDS[task] == {"smooth": ENV_ID, "rough": "MaglevTwoSpanRough-v1",
                                      "rough-v0": "MaglevTwoSpanRough-v0"}[task]
    assert task_env_kwargs("rough-v1") == task_env_kwargs("rough")
    with pytest.raises(ParameterError, match="rough-v2"):
        parser.parse_args([*command, "--task", "rough-v2"])


def test_an_unknown_task_names_every_accepted_name(capsys):
    from agents.cli.main import main

    assert main(["evaluate", "--controller", "lqr", "--task", "rough-v2"]) != 0
    err = capsys.readouterr().err
    assert "rough-v2" in err and all(name in err for name in ("smooth", "rough", "rough-v1", "rough-v0"))
