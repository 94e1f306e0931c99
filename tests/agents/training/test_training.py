"""SB3 training end to end: ``agents.training.train``, its artefacts, ``--resume``, reproducibility, the RL Zoo
command on our YAML format, and ``maglev train``'s input checks.

Budgets are tiny (a few thousand steps, 4 envs, 64-step rollouts): these check the plumbing, not learning.
"""
from __future__ import annotations

import copy
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

REPO = Path(__file__).resolve().parents[3]
ENV_ID = "MaglevTwoSpan-v0"


def _small_config(path: Path) -> Path:
    """configs/ppo.yaml's structure (RL Zoo format + maglev_train), with a tiny budget."""
    with open(REPO / "configs" / "ppo.yaml", encoding="utf-8") as handle:
        data = yaml.safe_load(handle)
    data = copy.deepcopy(data)
    hp = data[ENV_ID]
    hp.update({"n_envs": 4, "n_steps": 64, "batch_size": 64, "n_epochs": 1, "n_timesteps": 3000.0})
    assert isinstance(hp["normalize"], str) and isinstance(hp["policy_kwargs"], str)  # as the zoo writes them
    assert isinstance(hp["env_kwargs"]["vehicle"], list)
    data["maglev_train"] = {"eval_speeds_kmh": [400], "eval_freq_steps": 1000, "checkpoint_freq_steps": 1000}
    with open(path, "w", encoding="utf-8") as handle:
        yaml.safe_dump(data, handle, sort_keys=False)
    return path


@pytest.fixture(scope="module")
def small_config(tmp_path_factory) -> Path:
    return _small_config(tmp_path_factory.mktemp("cfg") / "ppo_small.yaml")


@pytest.fixture(scope="module")
def trained(tmp_path_factory, small_config) -> Path:
    from agents.training import train

    out = train("ppo", config=small_config, timesteps=3000, seed=1,
                out=tmp_path_factory.mktemp("run") / "ppo", progress_bar=False)
    return Path(out)


# =============================================================================================
# 7. a short run end to end
# =============================================================================================
@pytest.mark.slow
def test_training_writes_the_documented_artefacts(trained):
    for stem in ("best_model", "final_model"):
        assert (trained / f"{stem}.zip").is_file()
        assert (trained / f"{stem}_vecnormalize.pkl").is_file()
        meta = json.loads((trained / f"{stem}.json").read_text())
        assert meta["algo"] == "ppo" and meta["env_id"] == ENV_ID
        assert meta["env_kwargs"]["vehicle"] == ["MG-1", "MG-2"]
        # the control period is recorded even when it was the env's default
        assert meta["env_kwargs"]["control_substeps"] == 1 and meta["env_kwargs"]["dt_s"] == 1e-3
    ckpts = sorted(p.name for p in (trained / "checkpoints").iterdir())
    for steps in (1000, 2000, 3000):
        assert f"ppo_{steps}_steps.zip" in ckpts and f"ppo_vecnormalize_{steps}_steps.pkl" in ckpts
    evaluations = np.load(trained / "evaluations.npz")
    assert list(evaluations["timesteps"]) == [1000, 2000, 3000]
    assert evaluations["results"].shape == (3, 2)  # 1 held-out speed x 2 vehicles
    assert (trained / "training_curve.csv").is_file() and (trained / "training_curve.png").is_file()
    info = json.loads((trained / "training_time.json").read_text())
    # 3000 requested, trained in whole rollouts of 4 envs x 64 steps: ceil(3000 / 256) * 256 = 3072
    assert info["timesteps"] == 3072 and info["timesteps_requested"] == 3000 and info["seed"] == 1
    assert [c["timesteps"] for c in info["chunks"]] == [3072]


@pytest.mark.slow
def test_trained_policy_loads_and_evaluates_deterministically(trained):
    from agents.evaluation import evaluate
    from agents.policies import LearnedPolicy, load_policy

    policy = load_policy(trained / "best_model.zip")
    assert isinstance(policy, LearnedPolicy) and policy.obs_rms is not None
    obs = np.zeros((3,) + policy.model.observation_space.shape, dtype=np.float32)
    action, _ = policy.predict(obs, deterministic=True)
    assert action.shape == (3, 1) and np.all(np.abs(action) <= 1.0)

    path = str(trained / "best_model.zip")
    first, _ = evaluate(path, ["MG-1"], [400, 450])
    again, _ = evaluate(path, ["MG-1"], [400, 450])
    assert [e["speed_kmh"] for e in first] == [400.0, 450.0]
    assert first == again


@pytest.mark.slow
def test_evaluate_uses_the_policy_training_env_kwargs(trained, tmp_path):
    from agents.evaluation import evaluate

    for name in ("best_model.zip", "best_model_vecnormalize.json"):
        shutil.copy(trained / name, tmp_path / name)
    meta = json.loads((trained / "best_model.json").read_text())
    meta["env_kwargs"]["control_substeps"] = 4  # as if trained with a 4 ms control period
    (tmp_path / "best_model.json").write_text(json.dumps(meta))
    path = str(tmp_path / "best_model.zip")
    episodes, _ = evaluate(path, ["MG-1"], [400])
    explicit, _ = evaluate(path, ["MG-1"], [400], env_kwargs={"control_substeps": 4})
    assert episodes == explicit


@pytest.mark.slow
def test_resume_continues_from_the_last_checkpoint(trained, small_config, tmp_path):
    import stable_baselines3 as sb3

    from agents.training import train

    run = tmp_path / "ppo"
    shutil.copytree(trained, run)  # the other tests keep the original run
    # a finished run ends with a checkpoint of its final model: resume continues from it
    last = max(int(p.stem.split("_")[1]) for p in (run / "checkpoints").glob("ppo_*_steps.zip"))
    train("ppo", config=small_config, timesteps=1000, seed=1, out=run, resume=True, progress_bar=False)
    model = sb3.PPO.load(run / "final_model.zip", device="cpu")
    assert last + 1000 <= model.num_timesteps < last + 1000 + 4 * 64  # + 1000, rounded up to a rollout
    assert (run / "checkpoints" / f"ppo_{model.num_timesteps}_steps.zip").is_file()
    before = sb3.PPO.load(trained / "final_model.zip", device="cpu").policy.state_dict()
    after = model.policy.state_dict()
    assert any(not np.array_equal(before[k].numpy(), after[k].numpy()) for k in before)


@pytest.mark.slow
def test_resume_keeps_the_evaluation_history(trained, small_config, tmp_path):
    from agents.training import train

    run = tmp_path / "ppo"
    shutil.copytree(trained, run)
    train("ppo", config=small_config, timesteps=1000, seed=1, out=run, resume=True, progress_bar=False)
    steps = list(np.load(run / "evaluations.npz")["timesteps"])
    assert steps[:3] == [1000, 2000, 3000] and steps[-1] >= 4000 and steps == sorted(steps)


# =============================================================================================
# 8. same seed, same run
# =============================================================================================
@pytest.mark.slow
def test_same_seed_gives_identical_parameters(small_config, tmp_path):
    import pickle

    import stable_baselines3 as sb3

    from agents.training import train

    def run(seed, name):
        out = train("ppo", config=small_config, timesteps=512, seed=seed, out=tmp_path / name, progress_bar=False)
        model = sb3.PPO.load(out / "final_model.zip", device="cpu")
        with open(out / "final_model_vecnormalize.pkl", "rb") as handle:
            stats = pickle.load(handle).obs_rms
        return {k: v.numpy().copy() for k, v in model.policy.state_dict().items()}, stats

    a, stats_a = run(7, "a")
    b, stats_b = run(7, "b")
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k]), k  # bit-identical on CPU
    assert np.array_equal(stats_a.mean, stats_b.mean) and np.array_equal(stats_a.var, stats_b.var)
    c, _ = run(8, "c")
    assert any(not np.array_equal(a[k], c[k]) for k in a)  # and the comparison can fail


# =============================================================================================
# 9. the RL Zoo trains from our YAML
# =============================================================================================
@pytest.mark.slow
def test_rl_zoo_trains_from_our_yaml(small_config, tmp_path):
    """The zoo reads only the env-id section (maglev_train is ignored), evals the `normalize` and
    `policy_kwargs` strings, and passes env_kwargs (lists included) to gym.make."""
    pytest.importorskip("rl_zoo3")
    logs = tmp_path / "logs"
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", ENV_ID, "--gym-packages", "maglev_env",
           "--conf-file", str(small_config), "-n", "512", "--log-folder", str(logs), "--eval-freq", "-1",
           "--seed", "0", "--vec-env", "dummy"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=REPO)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-4000:]
    assert "Normalization activated" in res.stdout
    assert "Using 4 environments" in res.stdout
    zips = list(logs.glob(f"ppo/{ENV_ID}_*/{ENV_ID}.zip"))
    assert len(zips) == 1
    assert (zips[0].parent / ENV_ID / "vecnormalize.pkl").is_file()


# =============================================================================================
# 10. maglev train input checks
# =============================================================================================
def _maglev(*args):
    # this checkout's command, not whichever ``maglev`` script an installed copy put on PATH
    cmd = [sys.executable, "-m", "agents.cli"]
    return subprocess.run(cmd + list(args), capture_output=True, text=True, timeout=120, cwd=REPO)


def _config_without(path: Path, key: str) -> Path:
    """configs/ppo.yaml with ``maglev_train.<key>`` removed."""
    with open(REPO / "configs" / "ppo.yaml", encoding="utf-8") as handle:
        data = yaml.safe_load(handle)
    del data["maglev_train"][key]
    with open(path, "w", encoding="utf-8") as handle:
        yaml.safe_dump(data, handle, sort_keys=False)
    return path


@pytest.mark.parametrize("args,needle", [
    (["--timesteps", "0"], "timesteps"),
    (["--config", "{tmp}/missing.yaml"], "config"),
    # no fallback that could disagree with the algorithm YAMLs: a missing key is named
    (["--config", "{tmp}/no_eval_speeds.yaml"], "maglev_train.eval_speeds_kmh"),
    (["--config", "{tmp}/no_eval_freq.yaml"], "maglev_train.eval_freq_steps"),
])
@pytest.mark.slow
def test_cli_train_bad_input(tmp_path, args, needle):
    out = tmp_path / "out"
    _config_without(tmp_path / "no_eval_speeds.yaml", "eval_speeds_kmh")
    _config_without(tmp_path / "no_eval_freq.yaml", "eval_freq_steps")
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    res = _maglev("train", "--algo", "ppo", "--out", str(out), "--no-progress", *args)
    assert res.returncode == 2, (res.stdout, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    assert needle in lines[0], lines[0]
    assert not out.exists()  # nothing written before the input is checked


@pytest.mark.slow
def test_short_training_of_the_ppo_from_scratch_recipe_lowers_J(tmp_path):
    """configs/ppo_plain_scratch.yaml (PPO on the plain voltage action: 5 ms control period, reward weights 5),
    trained 0.5 M steps instead of 6 M (~40 s): after one rollout the policy fails the held-out MG-1 262 km/h
    (J = inf: the open-loop magnet is unstable); at 0.5 M steps it crosses it at a J within 3 x gap-pid's
    (measured: 1.62 x; 17.8 x at 0.25 M steps)."""
    from agents.evaluation import evaluate
    from agents.training import train

    config = REPO / "configs" / "ppo_plain_scratch.yaml"
    start = train("ppo", config=config, timesteps=1, seed=0, out=tmp_path / "start", progress_bar=False)
    trained = train("ppo", config=config, timesteps=500_000, seed=0, out=tmp_path / "trained", progress_bar=False)
    (before,), _ = evaluate(str(Path(start) / "final_model.zip"), ["MG-1"], [262.0])
    (after,), _ = evaluate(str(Path(trained) / "final_model.zip"), ["MG-1"], [262.0])
    (ref,), _ = evaluate("gap-pid", ["MG-1"], [262.0])
    assert not before["crossed"], before["cost"]
    assert after["crossed"] and after["cost"] <= 3.0 * ref["cost"], (after["cost"], ref["cost"])
