"""The plain policy with memory (agents.policies.memory) and its DAgger from ltv-lqg (agents.training.dagger_ltv):
the history features, the teacher run alongside on the applied actions, the saved model loading unchanged."""
from __future__ import annotations

import json

import numpy as np
import pytest

from agents.common.rails import training_env_kwargs
from agents.policies.memory import HistoryFeatures, HistorySpec, history_wrapper
from agents.training import dagger_ltv as D
from agents.training.distill import task_kwargs
from maglev_env.core import make_config
from maglev_env.observation import OBS_POSITION
from maglev_env.vector_env import MaglevTwoSpanVectorEnv


def test_history_features_are_the_frames_and_traces_of_the_channels_and_restart_with_the_episode():
    spec = HistorySpec(frames=3, traces=(1.0, 4.0), channels=(0, 7))
    assert spec.dim(10) == 10 + 2 * (2 + 2)
    feats = HistoryFeatures(spec)
    obs = np.zeros((2, 10))
    seq = []
    for k in range(5):
        obs = obs.copy()
        obs[:, 0] = k + 1.0
        obs[:, 7] = -(k + 1.0)
        obs[:, OBS_POSITION] = 0.1 * k
        seq.append(feats(obs, np.array([k == 0, k == 0])))
    f = seq[4][0]
    assert np.array_equal(f[:10], obs[0])
    assert np.allclose(f[10:14], [4.0, -4.0, 3.0, -3.0])           # lags 1 and 2: the observations before
    e = 1.0
    for k in range(1, 5):
        e += (k + 1.0 - e) / 4.0
    assert np.allclose(f[14:18], [5.0, -5.0, e, -e])               # traces tau 1 (= now) and 4
    first = seq[0][0]
    assert np.allclose(first[10:], np.tile([1.0, -1.0], 4))        # started at the first values
    # a new episode restarts the history: told by episode_start, or by the position going back when none is given
    again = HistoryFeatures(spec)
    for k in range(3):
        o = obs.copy()
        o[:, OBS_POSITION] = 0.1 * k
        again(o)
    o = obs.copy()
    o[:, 0] = 9.0
    o[:, OBS_POSITION] = 0.0
    assert np.allclose(again(o)[0, 10:], np.tile([9.0, obs[0, 7]], 4))
    with pytest.raises(ValueError, match="memory.frames"):
        HistorySpec(frames=0)
    assert HistorySpec.from_dict(spec.to_dict()) == spec


def test_the_wrapper_gives_the_features():
    import gymnasium as gym

    import maglev_env  # noqa: F401

    spec = HistorySpec(frames=2, traces=(3.0,))
    env = history_wrapper(gym.make("MaglevTwoSpan-v0", speed_kmh=300.0), spec)
    ref = HistoryFeatures(spec)
    obs, _ = env.reset(seed=1)
    raw = env.unwrapped.core.task.obs32[0].copy()
    assert env.observation_space.shape == (spec.dim(10),)
    assert np.allclose(obs, ref(raw, np.array([True])).astype(np.float32))
    obs, *_ = env.step(np.array([0.1], np.float32))
    raw = env.unwrapped.core.task.obs32[0].copy()
    assert np.allclose(obs, ref(raw, np.array([False])).astype(np.float32))


def test_the_teacher_alongside_labels_on_the_applied_actions():
    """A teacher fed the actions actually applied: with the teacher driving (beta 1) its crossing is ltv-lqg's
    own (same J as the harness's ltv-lqg), and under another applied action its estimator records that one."""
    from agents.evaluation import evaluate

    cfg = D.DaggerConfig(vehicles=("MG-1",), eval_speeds_kmh=(450.0,), action_noise=0.0)
    J = D.selection_costs(None, cfg, beta=1.0)[("MG-1", 450.0)]
    eps, _ = evaluate("ltv-lqg", ["MG-1"], [450.0], env_kwargs=training_env_kwargs(task_kwargs("rough")),
                      task="rough")
    # (not bit-equal: the estimator is told the float32 action the env applied, not the float64 it computed)
    assert J == pytest.approx(eps[0]["cost"], rel=1e-5)
    kwargs = training_env_kwargs(task_kwargs("rough"))
    venv = MaglevTwoSpanVectorEnv(num_envs=1, **kwargs, vehicle="MG-1")
    teacher = D.TeacherAlongside("MG-1", 1, make_config({**task_kwargs("rough"), "vehicle": "MG-1"}))
    obs, _ = venv.reset(seed=[3], options={"speed_kmh": [450.0]})
    running = np.ones(1, dtype=bool)
    for _ in range(50):
        a = teacher.actions(obs, running)
        applied = np.clip(0.5 * a + 0.01, -1, 1)
        teacher.applied(applied, running)
        s = teacher.teachers[0].subenv[0]
        assert s["u"][-1] == pytest.approx(applied[0] * s["d"].dv)
        obs, *_ = venv.step(applied.astype(np.float32).reshape(1, 1))
    venv.close()


def test_a_student_with_memory_loads_unchanged_in_the_harness(tmp_path):
    from agents.evaluation import evaluate
    from agents.policies import load_policy

    cfg = D.DaggerConfig(vehicles=("MG-1", "MG-2"), net_arch=(8,), frames=2, traces=(4.0,))
    model = D.make_model(cfg)
    dim = cfg.memory.dim(10)
    student = D.Student(model, np.zeros(dim), np.ones(dim))
    path = tmp_path / "best_model.zip"
    D.save_student(model, student, cfg, path, {"controller": "ltv-lqg"})
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["env_id"] == "MaglevTwoSpanRough-v1" and meta["memory"]["kind"] == "history"
    assert "frame stacking" in meta["memory"]["description"] and meta["method"] == "dagger"
    assert "rail_bank" not in meta["env_kwargs"]
    policy = load_policy(path)
    assert policy.memory == cfg.memory
    obs = np.zeros((3, 10), np.float32)
    feats = D.HistoryFeatures(cfg.memory)(obs, np.ones(3, bool)).astype(np.float32)
    a, _ = policy.predict(obs, episode_start=np.ones(3, bool))
    assert a.shape == (3, 1)
    assert np.allclose(a[:, 0], student.residual(feats), atol=1e-6)
    eps, _ = evaluate(str(path), ["MG-1"], [450.0], task="rough")
    assert eps[0]["task"] == "rough" and eps[0]["steps"] > 0


def test_the_shipped_memory_policy_names_its_task_and_memory_and_beats_lqr_where_its_benchmark_says():
    """agents/pretrained/dagger_ltv_rough.zip: its JSON names MaglevTwoSpanRough-v1, its memory and its teacher; on two
    benchmark cells of the rough task (nominal plant, the test rails) it crosses with J below lqr's, as the 5-seed
    benchmark (docs/benchmark/rough/dagger_ltv) has it at 54 of 58 cells."""
    import json
    from pathlib import Path

    from agents.common.tasks import task_env_kwargs
    from agents.evaluation import evaluate

    model = Path(__file__).resolve().parents[3] / "agents" / "pretrained" / "dagger_ltv_rough.zip"
    meta = json.loads(model.with_suffix(".json").read_text())
    assert meta["env_id"] == "MaglevTwoSpanRough-v1" and meta["method"] == "dagger"
    assert meta["memory"]["kind"] == "history" and meta["teacher"]["controller"] == "ltv-lqg"
    kw = task_env_kwargs("rough")
    for name in ("lqr", str(model)):
        eps, _ = evaluate(name, ["MG-1", "MG-2"], [300.0], env_kwargs=kw, task="rough")
        assert all(e["crossed"] for e in eps), name
        if name == "lqr":
            lqr = {e["vehicle"]: e["cost"] for e in eps}
    assert all(e["cost"] < lqr[e["vehicle"]] for e in eps), (eps, lqr)


def test_randomize_puts_the_training_crossings_on_the_perturbed_plants_and_keeps_selection_nominal(monkeypatch):
    """``--randomize``: the labelled rollouts run on the perturbed plants of the training rails, the teacher designed
    for their sensor noise; the model-selection rollouts (no labels) stay on the nominal plant."""
    from maglev_env.tasks import RANDOMIZATION

    seen = []

    class Stop(Exception):
        pass

    class _Env:
        pass

    def fake_teacher(vehicle, n, config):
        seen.append({"teacher_sensor_noise": config.sensor_noise})
        raise Stop

    monkeypatch.setattr(D, "MaglevTwoSpanVectorEnv", lambda num_envs, **kw: (seen.append(kw), _Env())[1])
    monkeypatch.setattr(D, "TeacherAlongside", fake_teacher)
    with pytest.raises(ValueError, match="randomize"):
        D.DaggerConfig(randomize="yes")
    cfg = D.DaggerConfig(randomize=True)
    with pytest.raises(Stop):
        D.rollout("MG-1", [300.0], [1], None, 1.0, cfg, label=True)
    env_kw, teacher = seen[0], seen[1]
    for key, value in RANDOMIZATION.items():
        assert env_kw[key] == value, key
    assert env_kw["rail_bank"] == "train"
    assert teacher["teacher_sensor_noise"] == RANDOMIZATION["sensor_noise"] > 0.0
    seen.clear()
    with pytest.raises(Stop):
        D.rollout("MG-1", [300.0], [1], None, 1.0, cfg, label=False)
    assert all(seen[0].get(key, 0.0) in (0.0, None) for key in RANDOMIZATION)
    assert seen[1]["teacher_sensor_noise"] == 0.0
