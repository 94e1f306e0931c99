"""Without --config, ``maglev train --algo A`` (and ``maglev sweep``) trains each algorithm's best documented recipe."""
from __future__ import annotations

import pytest

from agents.training.config import DEFAULT_CONFIGS, default_config_path, load_hyperparams
from agents.training.train import plan_run
from maglev_env.params import CONFIG_DIR, ParameterError


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3"])
def test_train_without_config_plans_the_algorithms_default(algo, tmp_path):
    plan = plan_run(algo, None, 1000, 0, tmp_path / "run", False, None)
    assert plan.config_path == default_config_path(algo) == CONFIG_DIR / DEFAULT_CONFIGS[algo]
    assert plan.config_path.is_file()


def test_ppos_default_is_the_from_scratch_recipe_not_the_superseded_one(tmp_path):
    plan = plan_run("ppo", None, None, 0, tmp_path / "run", False, None)
    assert plan.config_path.name == "ppo_plain_scratch.yaml"
    env_kwargs = plan.settings["env_kwargs"]  # its two levers: a 5 ms period and reward weights 5, for 6 M steps
    assert env_kwargs["control_substeps"] == 5 and env_kwargs["gap_weight"] == 5 == env_kwargs["comfort_weight"]
    assert plan.requested == 6_000_000
    hp, _ = load_hyperparams(CONFIG_DIR / "ppo.yaml")  # the 1 kHz recipe stays shipped, on --config only
    assert "control_substeps" not in (hp.get("env_kwargs") or {})


def test_an_explicit_config_still_wins(tmp_path):
    plan = plan_run("ppo", str(CONFIG_DIR / "ppo.yaml"), 1000, 0, tmp_path / "run", False, None)
    assert plan.config_path == CONFIG_DIR / "ppo.yaml"
    with pytest.raises(ParameterError):
        default_config_path("dqn")


def test_the_sweeps_default_is_the_same():
    from agents.sweep.objective import SweepSpec, _base_config

    assert _base_config(None, "ppo") == load_hyperparams(default_config_path("ppo"))
    import hashlib

    spec = SweepSpec(mode="seeds", algo="ppo", seeds=[0], out="x", study="s")
    assert spec.fingerprint()["config_sha256"] == hashlib.sha256(default_config_path("ppo").read_bytes()).hexdigest()
