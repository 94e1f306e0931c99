"""Rail hygiene (agents.common.rails, the env's ``rail_bank``): training never sees an evaluation rail.

The check is on content, not on how the banks are built: every rail window the rough benchmark's episodes see
(58 cells x 3 plants, the random part: the window minus the span-periodic camber) is searched for, at every grid
offset, in the training realization, by the normalised distance min_k ||b[k:k+n] - w||^2 / ||w||^2; none is
found. The same search finds a window that does occur (one of the test bank's, and a training episode's window in
the training bank), so the check can fail.
"""
from __future__ import annotations

import numpy as np
import pytest

import maglev_env.core as core
from agents.benchmark.run import GRID_KMH, OFF_GRID_KMH, VEHICLES
from agents.common.rails import training_env_kwargs
from agents.common.seeds import episode_seed, plant_kwargs
from agents.common.tasks import task_env_kwargs
from maglev_env.irregularity import _bank, _periodic_table, load_irregularity
from maglev_env.params import ParameterError
from maglev_env.vector_env import MaglevTwoSpanVectorEnv

MATCH = 1e-6  # a window that occurs is at distance ~0 (the same numbers); the nearest independent one at 0.036


def _windows(rail_bank: str, plants=(0, 1, 2)) -> list[np.ndarray]:
    """The random part of the rail window of every rough benchmark episode (speeds x vehicles x plants), as the env
    draws it on reset with the episode's seed (the harness's resets), on ``rail_bank``."""
    seen: list = []
    real = core.bank_window

    def spy(*args, **kwargs):
        profile = real(*args, **kwargs)
        seen.append(profile)
        return profile

    speeds = GRID_KMH + OFF_GRID_KMH
    kwargs = {**task_env_kwargs("rough"), "rail_bank": rail_bank}
    core.bank_window, out = spy, []
    try:
        for plant in plants:
            for vehicle in VEHICLES:
                venv = MaglevTwoSpanVectorEnv(num_envs=len(speeds), **{**kwargs, **plant_kwargs(plant)},
                                              vehicle=vehicle)
                seen.clear()
                venv.reset(seed=[episode_seed(plant, vehicle, s, "rough") for s in speeds],
                           options={"speed_kmh": speeds})
                assert len(seen) == len(speeds)
                for p in seen:
                    camber = _periodic_table(p.params, p.r_m.size)[0]
                    out.append(np.asarray(p.r_m - camber))
                venv.close()
    finally:
        core.bank_window = real
    return out


def _indexed(bank: np.ndarray) -> tuple:
    """(bank, the order that sorts it, its sorted values): what ``_occurrences`` searches."""
    order = np.argsort(bank, kind="stable")
    return bank, order, bank[order]


def _occurrences(indexed: tuple, window: np.ndarray, within: float = MATCH) -> np.ndarray:
    """Every offset k with ||bank[k:k+n] - w||^2 <= within ||w||^2, exactly: such an offset has |bank[k+j] - w[j]|
    <= tol = sqrt(within ||w||^2) at EVERY j, so candidates from the sorted bank at j = 0, filtered at spaced j,
    then the full distance on the few left (a brute-force scan of all 800,000 offsets, 5 s, gives the same: the
    nearest independent window is at 0.036 of ||w||^2)."""
    bank, order, values = indexed
    n = window.size
    tol = float(np.sqrt(within * (window @ window)))
    lo, hi = np.searchsorted(values, window[0] - tol), np.searchsorted(values, window[0] + tol, side="right")
    cand = order[lo:hi]
    cand = cand[cand + n <= bank.size]
    for j in range(1, n, 97):
        cand = cand[np.abs(bank[cand + j] - window[j]) <= tol]
    dist = np.array([float(np.sum((bank[k:k + n] - window) ** 2)) for k in cand])
    return cand[dist <= within * float(window @ window)]


def test_no_benchmark_rail_window_occurs_in_the_training_realization():
    params = load_irregularity(task_env_kwargs("rough")["irregularity"])
    length = float(task_env_kwargs("rough").get("irregularity_bank_m", 20_000.0))
    test_windows = _windows("test")
    assert len(test_windows) == 2 * len(GRID_KMH + OFF_GRID_KMH) * 3
    train_bank = _indexed(np.asarray(_bank(params, max(length, 4 * 70.0), "train").r_m))
    test_bank = _indexed(np.asarray(_bank(params, max(length, 4 * 70.0), "test").r_m))
    assert not np.array_equal(train_bank[0][:1000], test_bank[0][:1000])
    assert not any(_occurrences(train_bank, w).size for w in test_windows)  # no evaluation window in training's
    # the check can fail: a window that does occur is found, in the test bank (a benchmark window) and in the
    # training bank (a training episode's window: the model-selection episodes of the same cells, rail_bank="train")
    assert all(_occurrences(test_bank, w).size == 1 for w in test_windows)
    train_windows = _windows("train", plants=(0,))
    assert all(_occurrences(train_bank, w).size == 1 for w in train_windows)
    assert not any(_occurrences(test_bank, w).size for w in train_windows)

def test_the_test_bank_is_the_default_and_bad_banks_are_refused():
    kwargs = task_env_kwargs("rough")
    a = MaglevTwoSpanVectorEnv(num_envs=2, **kwargs)
    b = MaglevTwoSpanVectorEnv(num_envs=2, **kwargs, rail_bank="test")
    c = MaglevTwoSpanVectorEnv(num_envs=2, **kwargs, rail_bank="train")
    obs = [env.reset(seed=[5, 6])[1]["irregularity_m"] for env in (a, b, c)]
    assert np.array_equal(obs[0], obs[1]) and not np.allclose(obs[0], obs[2])
    for env in (a, b, c):
        env.close()
    for bad in ("Train", "", None, 1, "validation"):
        with pytest.raises(ParameterError, match=r"rail_bank must be one of 'test', 'train'"):
            MaglevTwoSpanVectorEnv(num_envs=1, **kwargs, rail_bank=bad)


def test_training_settings_take_the_training_bank_and_refuse_the_test_bank():
    assert training_env_kwargs({"irregularity": "medium"}) == {"irregularity": "medium", "rail_bank": "train"}
    assert training_env_kwargs(None) == {"rail_bank": "train"}
    with pytest.raises(ParameterError, match="rail_bank must be 'train' for training"):
        training_env_kwargs({"rail_bank": "test"}, "config x.yaml: env_kwargs")


def test_maglev_train_builds_its_training_and_model_selection_envs_on_the_training_rails(tmp_path):
    from agents.training.train import _build_envs, plan_run
    from maglev_env.core import EnvConfig

    def config_of(venv):
        while not isinstance(getattr(venv, "config", None), EnvConfig):
            venv = venv.venv
        return venv.config

    plan = plan_run("ppo", None, None, 0, tmp_path / "run", False, None)
    venv, eval_env = _build_envs(plan)
    try:
        assert config_of(venv).rail_bank == "train" and config_of(eval_env).rail_bank == "train"
        assert "rail_bank" not in plan.settings["env_kwargs"]  # the saved model's JSON: evaluated on the test rails
    finally:
        venv.close()
        eval_env.close()
