"""The oracle's on-disk plan cache (agents/controllers/plan_cache.py) and its skipping of unscored episodes
(OracleController.set_active): a plan read back is the computed plan bit for bit; the key moves with every input."""
from __future__ import annotations

import numpy as np
import pytest

from agents.controllers import plan_cache
from agents.controllers.oracle import OracleController
from maglev_env.privileged import full_state
from maglev_env.vector_env import MaglevTwoSpanVectorEnv


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv(plan_cache.CACHE_ENV, str(tmp_path / "plans"))
    return tmp_path / "plans"


def _plan(speed=450.0, vehicle="MG-1"):  # the supply binds: the constrained (OSQP) plan
    env = MaglevTwoSpanVectorEnv(num_envs=1, vehicle=vehicle)
    env.reset(seed=3, options={"speed_kmh": speed})
    return OracleController().bind_env(env).plan(0, full_state(env))


def test_a_plan_read_back_is_the_computed_plan_bit_for_bit(cache):
    cold = _plan()
    assert cold.u_max_plan == cold.dv and cold.effort == 1e-6   # the constrained optimum, riding the limit
    files = list(cache.rglob("*.npz"))
    assert len(files) == 1
    warm = _plan()
    assert warm.kff.tobytes() == cold.kff.tobytes()
    assert (warm.effort, warm.J_plan, warm.u_max_plan, warm.J_bound) == (cold.effort, cold.J_plan, cold.u_max_plan,
                                                                          cold.J_bound)
    assert np.array_equal(warm.gains.K, cold.gains.K)
    assert len(list(cache.rglob("*.npz"))) == 1   # a hit writes nothing


def test_off_and_damaged_and_unwritable(cache, monkeypatch, capsys):
    monkeypatch.setenv(plan_cache.CACHE_ENV, "0")
    assert plan_cache.cache_dir() is None
    assert not plan_cache.store("ab" * 32, x=np.zeros(2)) and plan_cache.load("ab" * 32) is None
    monkeypatch.setenv(plan_cache.CACHE_ENV, str(cache))
    key = plan_cache.digest(1.0, np.arange(3.0))
    assert plan_cache.store(key, kff=np.arange(3.0))
    assert plan_cache.load(key)["kff"].tolist() == [0.0, 1.0, 2.0]
    (cache / key[:2] / f"{key}.npz").write_bytes(b"not a zip")
    assert plan_cache.load(key) is None          # a damaged file is a miss
    blocker = cache.parent / "a_file"
    blocker.write_text("")
    monkeypatch.setenv(plan_cache.CACHE_ENV, str(blocker / "plans"))
    assert not plan_cache.store(key, kff=np.zeros(1))
    assert "cannot be written" in capsys.readouterr().err


def test_the_key_moves_with_every_input():
    x = np.zeros(4)
    base = plan_cache.digest("key", 1e-6, x, 5)
    assert plan_cache.digest("key", 1e-6, x, 5) == base
    y = x.copy()
    y[2] = 1e-300
    for other in (plan_cache.digest("kez", 1e-6, x, 5), plan_cache.digest("key", 1e-5, x, 5),
                  plan_cache.digest("key", 1e-6, y, 5), plan_cache.digest("key", 1e-6, x.astype(np.float32), 5),
                  plan_cache.digest("key", 1e-6, x, 6)):
        assert other != base


def test_set_active_skips_the_plans_of_unscored_sub_envs(cache):
    env = MaglevTwoSpanVectorEnv(num_envs=2, vehicle="MG-1")
    obs, _ = env.reset(seed=1, options={"speed_kmh": [300.0, 300.0]})
    oracle = OracleController().bind_env(env)
    oracle.set_active([True, False])
    a, _ = oracle.predict(obs)
    assert oracle.plans[0] is not None and oracle.plans[1] is None and a[1, 0] == 0.0
    oracle.set_active(None)
    b, _ = oracle.predict(obs)
    assert oracle.plans[1] is not None and b[0, 0] == a[0, 0]
