"""zn-pid's Z-N results kept on disk across runs (agents/controllers/zn_cache.py): a hit is the result the search
gives, bit for bit; the batched and the one-at-a-time searches are kept apart; off writes nothing; a damaged file
is a miss."""
from __future__ import annotations

import pytest

from agents.controllers import pid, zn_cache
from maglev_env.params import load_vehicle
from maglev_env.tuning import tune, tune_many


@pytest.fixture
def fresh(tmp_path, monkeypatch):
    monkeypatch.setenv("MAGLEV_PLAN_CACHE", str(tmp_path))
    monkeypatch.setattr(pid, "_ZN_CACHE", {})
    return tmp_path


def test_a_stored_result_is_the_searchs_own_and_each_search_has_its_own_entry(fresh):
    v = load_vehicle("MG-1")
    first = pid.zn_result(v, 300.0)
    assert first == tune(v, 300.0)
    assert len(list(fresh.glob("zn-*.json"))) == 1
    pid._ZN_CACHE.clear()
    assert zn_cache.load("tune", v, 300.0) == first                  # from disk: every float exact
    assert zn_cache.load("tune_many", v, 300.0) is None              # the batched search is a separate entry
    pid.prime_zn_cache(v, [250.0, 300.0])
    assert pid._ZN_CACHE[(v, 300.0)] == tune_many([v], [300.0])[0]
    assert len(list(fresh.glob("zn-*.json"))) == 3
    other = load_vehicle("MG-2")
    assert zn_cache.load("tune", other, 300.0) is None               # keyed by the vehicle's values


def test_off_writes_nothing_and_a_damaged_file_is_a_miss(fresh, monkeypatch):
    v = load_vehicle("MG-2")
    pid.zn_result(v, 200.0)
    (path,) = fresh.glob("zn-*.json")
    path.write_text("{not json")
    assert zn_cache.load("tune", v, 200.0) is None
    pid._ZN_CACHE.clear()
    assert pid.zn_result(v, 200.0) == tune(v, 200.0)                # recomputed and stored again
    assert zn_cache.load("tune", v, 200.0) == tune(v, 200.0)
    monkeypatch.setenv("MAGLEV_PLAN_CACHE", "off")
    pid._ZN_CACHE.clear()
    pid.zn_result(v, 250.0)
    assert len(list(fresh.glob("zn-*.json"))) == 1
