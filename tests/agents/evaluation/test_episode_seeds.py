"""An episode's randomness comes from what it is: (plant seed, vehicle, speed, task), never from its place in a
list. A cell's J is the same evaluated alone, in a list, in another order, inside ``maglev benchmark`` and in a
training run's model-selection environment; and the task a controller runs on is the one the command names."""
from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from agents.common.seeds import episode_seed, plant_kwargs, schedule_seeds
from agents.common.tasks import task_env_kwargs, task_of
from agents.evaluation import evaluate
from maglev_env.core import make_config
from maglev_env.vector_env import MaglevTwoSpanVectorEnv

REPO = Path(__file__).resolve().parents[3]


def test_episode_seed_is_the_documented_hash_of_the_identity():
    text = "rough|MG-2|229.000000|1"
    expected = int.from_bytes(hashlib.blake2b(text.encode(), digest_size=8).digest(), "big") >> 1
    assert episode_seed(1, "MG-2", 229, "rough") == expected
    base = episode_seed(0, "MG-1", 150.0, "smooth")
    others = [episode_seed(1, "MG-1", 150.0, "smooth"), episode_seed(0, "MG-2", 150.0, "smooth"),
              episode_seed(0, "MG-1", 150.5, "smooth"), episode_seed(0, "MG-1", 150.0, "rough")]
    assert len(set(others + [base])) == 5 and all(0 <= s < 2 ** 63 for s in others)


def test_task_of_names_the_task_of_the_settings():
    assert task_of({}) == "smooth" and task_of(task_env_kwargs("rough")) == "rough"
    assert task_of({"irregularity": "high"}).startswith("custom:")


def _cell(results, speed):
    (row,) = [r for r in results if r["speed_kmh"] == speed]
    return row


@pytest.mark.parametrize("task,plant", [("smooth", 1), ("rough", 0), ("rough", 2)])
def test_a_cell_is_the_same_alone_in_a_list_and_in_another_order(task, plant):
    kwargs = {**task_env_kwargs(task), **plant_kwargs(plant)}
    run = lambda speeds: evaluate("gap-pid", ["MG-1"], speeds, seeds=(plant,), env_kwargs=kwargs, task=task)[0]
    alone = run([229.0])[0]
    listed = _cell(run([143.0, 229.0, 317.0]), 229.0)
    reordered = _cell(run([317.0, 229.0]), 229.0)
    assert alone["reset_seed"] == listed["reset_seed"] == reordered["reset_seed"] == episode_seed(plant, "MG-1", 229.0, task)
    assert alone["cost"] == listed["cost"] == reordered["cost"]
    assert alone["crossed"]
    # and the cell's identity matters: another plant seed is another episode (a rough profile, spread or noise)
    other = evaluate("gap-pid", ["MG-1"], [229.0], seeds=(plant + 5,), env_kwargs=kwargs, task=task)[0][0]
    assert other["reset_seed"] != alone["reset_seed"] and other["cost"] != alone["cost"]


def test_a_cell_of_the_benchmark_is_the_cell_evaluated_alone(tmp_path, monkeypatch):
    import csv

    from agents.benchmark import run as B

    monkeypatch.setattr(B, "QUICK_KMH", [150.0, 262.0])
    monkeypatch.setattr(B, "VEHICLES", ("MG-2",))
    monkeypatch.setattr(B, "CLASSIC_CONTROLLERS", ("gap-pid",))
    out = B.run_benchmark(tmp_path / "b", quick=True, n_seeds=2, with_shipped=False, progress=False,
                          bootstrap_reps=50, task="rough")
    with open(out / "episodes.csv", encoding="utf-8") as handle:
        rows = {(r["vehicle"], float(r["speed_kmh"]), int(r["seed"])): r for r in csv.DictReader(handle)}
    row = rows[("MG-2", 262.0, 1)]
    assert row["task"] == "rough"
    alone = evaluate("gap-pid", ["MG-2"], [262.0], seeds=(1,), env_kwargs={**task_env_kwargs("rough"),
                                                                              **plant_kwargs(1)}, task="rough")[0][0]
    assert int(row["reset_seed"]) == alone["reset_seed"]
    assert float(row["cost"]) == pytest.approx(alone["cost"], rel=1e-15)


def _episode(env) -> tuple:
    """What sub-env 0's current episode is made of: its vehicle row (speed, loaded masses), modal matrices
    (the plant's spreads) and rail profile."""
    plant = env.plant_description(0)
    return plant["vp"], plant["modal"], plant["rail"].coil


def _run_to_end(env) -> None:
    """Steps sub-env 0 at the nominal voltage until its episode ends, then once more (NEXT_STEP autoreset)."""
    action = np.zeros((1, 1), dtype=np.float32)
    while True:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated[0] or truncated[0]:
            break
    env.step(action)


def test_the_model_selection_episodes_are_the_evaluation_episodes():
    """A training run's evaluation env (speed_schedule + schedule_seeds) runs the harness's episode of each
    cell, at its first evaluation and at every later one (perturbed plant, rough task)."""
    task, speeds = "rough", [229.0, 317.0]
    kwargs = {**task_env_kwargs(task), **plant_kwargs(1), "vehicle": "MG-1"}
    vehicles = make_config(kwargs).vehicles
    scheduled = MaglevTwoSpanVectorEnv(num_envs=1, speed_schedule=speeds,
                                       schedule_seeds=schedule_seeds(speeds, vehicles, task, plant_seed=1), **kwargs)
    harness = MaglevTwoSpanVectorEnv(num_envs=1, **kwargs)
    scheduled.reset(seed=123)  # the env's own seed does not matter to a scheduled episode
    for episode in range(4):  # two evaluations of two episodes each
        speed = speeds[episode % 2]
        if episode:
            _run_to_end(scheduled)
        harness.reset(seed=[episode_seed(1, "MG-1", speed, task)], options={"speed_kmh": [speed]})
        for a, b in zip(_episode(scheduled), _episode(harness)):
            np.testing.assert_array_equal(a, b)
    # without schedule_seeds the same schedule draws from the env's own generator: another profile
    plain = MaglevTwoSpanVectorEnv(num_envs=1, speed_schedule=speeds, **kwargs)
    plain.reset(seed=123)
    harness.reset(seed=[episode_seed(1, "MG-1", speeds[0], task)], options={"speed_kmh": [speeds[0]]})
    assert not np.array_equal(_episode(plain)[2], _episode(harness)[2])


def test_the_task_the_command_names_is_the_task_a_policy_runs_on(tmp_path, capsys):
    """A policy whose metadata says it was trained on the rough task runs on the smooth guideway under
    ``--task smooth`` (the same J as the same policy labelled smooth), and on the rough one under ``--task rough``."""
    from agents.cli import main

    src = REPO / "agents" / "pretrained"
    for suffix in (".zip", "_vecnormalize.json"):
        shutil.copy(src / f"ppo_residual_lqr{suffix}", tmp_path / f"rough_model{suffix}")
    meta = json.loads((src / "ppo_residual_lqr.json").read_text())
    meta["env_kwargs"].update(task_env_kwargs("rough"))
    (tmp_path / "rough_model.json").write_text(json.dumps(meta))

    def j(model, task):
        assert main(["evaluate", "--controller", str(model), "--vehicle", "MG-1", "--speed-kmh", "300",
                     "--task", task, "--json"]) == 0
        (episode,) = json.loads(capsys.readouterr().out)["episodes"]
        assert episode["task"] == task and episode["reset_seed"] == episode_seed(0, "MG-1", 300.0, task)
        return episode["cost"]

    smooth_labelled = j(src / "ppo_residual_lqr.zip", "smooth")
    assert j(tmp_path / "rough_model.zip", "smooth") == smooth_labelled
    assert j(tmp_path / "rough_model.zip", "rough") != smooth_labelled
