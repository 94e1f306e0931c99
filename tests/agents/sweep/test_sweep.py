"""maglev sweep (agents/sweep/): one Optuna study shared by several worker processes.

Trainings are tiny (a few hundred steps, 2 envs, one evaluation speed): these tests check the bookkeeping
(each seed trained exactly once, a killed worker's trial finished by another, a re-run adds nothing, the
RL-Zoo YAML of the best trial), not learning. PostgreSQL: the URL in MAGLEV_TEST_PG_URL (``.ci/run`` starts
a server and sets it); the test skips, with the connection error, only when the server cannot be reached.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

optuna = pytest.importorskip("optuna")
pytest.importorskip("stable_baselines3")

from agents import sweep  # noqa: E402
from agents.training import load_hyperparams, safe_literal  # noqa: E402
from maglev_env.params import ParameterError  # noqa: E402

ROOT = Path(__file__).resolve().parents[3]
PG_URL = os.environ.get("MAGLEV_TEST_PG_URL", "postgresql://maglev:maglev@localhost:5432/maglev_test")

TINY = """\
MaglevTwoSpan-v0:
  n_envs: 2
  n_timesteps: {timesteps}
  policy: 'MlpPolicy'
  normalize: "dict(norm_obs=True, norm_reward=True, gamma=0.995)"
  n_steps: 64
  batch_size: 64
  n_epochs: 1
  gamma: 0.995
  learning_rate: !!float 3e-4
  policy_kwargs: "dict(net_arch=dict(pi=[8], vf=[8]))"
  env_kwargs:
    vehicle: ["MG-1"]
maglev_train:
  eval_speeds_kmh: [400.0, 300.0]
  eval_freq_steps: 128
  checkpoint_freq_steps: 100000
"""


def _config(tmp_path: Path, timesteps: int = 256) -> str:
    path = tmp_path / "tiny_ppo.yaml"
    path.write_text(TINY.format(timesteps=timesteps))
    return str(path)


def _spec(tmp_path, mode="seeds", seeds=(0, 1, 2), trials=None, storage=None, study="t", heartbeat_s=2.0,
          timesteps=256):
    return {"algo": "ppo", "mode": mode, "seeds": list(seeds), "trials": trials, "config": _config(tmp_path),
            "timesteps": timesteps, "out": str(tmp_path / "out"), "storage": storage, "study": study,
            "n_eval_speeds": 1, "hpo_seed": 0, "heartbeat_s": heartbeat_s, "n_envs": 2}


def _trainings(out: Path) -> list[dict]:
    """Every training that ran, from the training_time.json each one writes at its end."""
    return [json.loads(p.read_text()) for p in sorted(Path(out).glob("trial_*/training_time.json"))]


def _pg_url_or_skip() -> str:
    sqlalchemy = pytest.importorskip("sqlalchemy")
    try:
        engine = sqlalchemy.create_engine(sweep._with_driver(PG_URL))
        with engine.connect() as conn:
            conn.execute(sqlalchemy.text("select 1"))
        engine.dispose()
    except Exception as exc:  # noqa: BLE001 - the reason is reported
        pytest.skip(f"no PostgreSQL server at MAGLEV_TEST_PG_URL={PG_URL!r}: {type(exc).__name__}: {exc}")
    return PG_URL


def _fresh_pg_study(url: str, name: str) -> None:
    try:
        optuna.delete_study(study_name=name, storage=sweep._with_driver(url))
    except KeyError:
        pass


def test_parse_seeds():
    assert sweep.parse_seeds("0-4") == [0, 1, 2, 3, 4]
    assert sweep.parse_seeds("0,2,5") == [0, 2, 5]
    assert sweep.parse_seeds("0-1,7") == [0, 1, 7]
    for bad in ("", "a", "3-1", "1,1", "-2"):
        with pytest.raises(ParameterError, match="seeds"):
            sweep.parse_seeds(bad)


def test_bad_arguments_rejected_before_work(tmp_path):
    import argparse

    from agents.cli.parser import add_sweep_arguments

    parser = add_sweep_arguments(argparse.ArgumentParser())
    for argv, word in ((["--seeds", "0", "--workers", "0"], "workers"), (["--trials", "0"], "trials"),
                       (["--seeds", "0", "--timesteps", "-5"], "timesteps"),
                       (["--seeds", "0", "--config", str(tmp_path / "none.yaml")], "config")):
        with pytest.raises(ParameterError, match=word):
            sweep.cli_sweep(parser.parse_args(argv + ["--out", str(tmp_path / "o")]))
    assert not (tmp_path / "o").exists()


def _check_seed_sweep(summary: dict, out: Path, seeds=(0, 1, 2)) -> None:
    complete = [t for t in summary["trials"] if t["state"] == "COMPLETE"]
    assert sorted(t["seed"] for t in complete) == list(seeds)
    # each seed trained exactly once: one training record per seed, whatever trial ran it
    assert sorted(r["seed"] for r in _trainings(out)) == list(seeds)
    for t in complete:
        assert (out / t["model_path"]).is_file() and t["train_time_s"] > 0  # relative to the folder
        assert t["metrics"]["episodes"] == 1 and t["value"] == pytest.approx(t["metrics"]["mean_" + t["objective"]])
    assert [t["seed"] for t in sweep.complete_models(out / "sweep.json")] == [t["seed"] for t in complete]
    saved = json.loads((out / "sweep.json").read_text())
    assert set(saved) == {"study", "algo", "mode", "trials"} and saved["mode"] == "seeds"
    assert set(saved["trials"][0]) >= {"number", "state", "seed", "params", "model_path", "train_time_s", "metrics",
                                       "value"}


def _seed_sweep_twice(spec: dict) -> None:
    out = Path(spec["out"])
    summary = sweep.run_sweep(spec, workers=2)
    _check_seed_sweep(summary, out)
    stamps = {p: p.stat().st_mtime for p in out.glob("trial_*/final_model.zip")}
    again = sweep.run_sweep(spec, workers=2)  # re-running a finished sweep: no new trial, no training
    assert len(again["trials"]) == len(summary["trials"])
    assert {p: p.stat().st_mtime for p in out.glob("trial_*/final_model.zip")} == stamps


@pytest.mark.slow
def test_two_workers_journal_each_seed_once(tmp_path):
    spec = _spec(tmp_path)
    _seed_sweep_twice(spec)
    assert (tmp_path / "out" / "study.journal").is_file()


@pytest.mark.slow
def test_two_workers_postgresql_each_seed_once(tmp_path):
    url = _pg_url_or_skip()
    _fresh_pg_study(url, "maglev-test-seeds")
    _seed_sweep_twice(_spec(tmp_path, storage=url, study="maglev-test-seeds"))


def test_duplicate_enqueue_trains_once(tmp_path):
    """Two launchers enqueueing the same seed at once (a race): the later trial sees the earlier, trains nothing."""
    spec = _spec(tmp_path, seeds=(4,))
    storage = sweep.make_storage(None, Path(spec["out"]), spec["heartbeat_s"])
    study = sweep._create_study(storage, spec["study"], "seeds", "ppo")
    for _ in range(2):
        study.enqueue_trial({"seed": 4}, user_attrs={"seed": 4})
    sweep.run_worker(spec)
    states = [(t.number, t.state.name, t.user_attrs.get("duplicate_of")) for t in study.get_trials()]
    assert states == [(0, "COMPLETE", None), (1, "PRUNED", 0)]
    assert [r["seed"] for r in _trainings(spec["out"])] == [4]


def _kill_worker_mid_trial(spec: dict) -> None:
    storage = sweep.make_storage(spec["storage"], Path(spec["out"]), spec["heartbeat_s"])
    study = sweep._create_study(storage, spec["study"], "seeds", "ppo")
    sweep.enqueue_seeds(study, spec["seeds"])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    victim = subprocess.Popen([sys.executable, "-m", "agents.sweep", "--worker", json.dumps(spec)], cwd=ROOT, env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 240
        while time.time() < deadline:  # until the victim is inside training (its trial directory exists)
            running = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,))
            if running and (Path(spec["out"]) / f"trial_{running[0].number}" / "tb").exists():
                break
            assert victim.poll() is None, "the worker ended before it could be killed"
            time.sleep(0.2)
        else:
            pytest.fail("the worker never started its trial")
        victim.send_signal(signal.SIGKILL)
        victim.wait()
    finally:
        if victim.poll() is None:
            victim.kill()
    assert not _trainings(spec["out"]), "the victim finished its training before the kill"
    # the survivor (a short retry, for the test's time: the study's recorded settings are made its own)
    study.set_user_attr("fingerprint", sweep.SweepSpec.of({**spec, "timesteps": 256}).fingerprint())
    sweep.run_worker({**spec, "timesteps": 256})  # fails the stale trial, reruns it
    trials = study.get_trials()
    assert [t.state.name for t in trials] == ["FAIL", "COMPLETE"]
    assert trials[1].system_attrs["failed_trial"] == 0  # Optuna's retry callback's record
    assert sweep.trial_seed(trials[1]) == spec["seeds"][0]
    assert [r["seed"] for r in _trainings(spec["out"])] == spec["seeds"]


@pytest.mark.slow
def test_killed_worker_trial_retried_journal(tmp_path):
    _kill_worker_mid_trial(_spec(tmp_path, seeds=(3,), heartbeat_s=1.0, timesteps=20_000))


@pytest.mark.slow
def test_killed_worker_trial_retried_postgresql(tmp_path):
    url = _pg_url_or_skip()
    _fresh_pg_study(url, "maglev-test-kill")
    _kill_worker_mid_trial(_spec(tmp_path, seeds=(3,), heartbeat_s=1.0, timesteps=20_000, storage=url,
                                 study="maglev-test-kill"))


SMALL_PPO = {"batch_size_pow": 6, "n_steps_pow": 6, "one_minus_gamma": 0.005, "one_minus_gae_lambda": 0.05,
             "learning_rate": 3e-4, "ent_coef": 1e-8, "clip_range": 0.2, "n_epochs": 1, "max_grad_norm": 0.5,
             "net_arch": "tiny", "activation_fn": "relu"}


@pytest.mark.slow
def test_hpo_zoo_sampler_pruner_reports_best_yaml(tmp_path):
    """HPO: the zoo's PPO sampler (its parameter names), intermediate reports for the pruner, --trials counts
    the study's trials, the best trial as a YAML that maglev train reads."""
    spec = _spec(tmp_path, mode="hpo", trials=2, study="h")
    storage = sweep.make_storage(None, Path(spec["out"]), spec["heartbeat_s"])
    study = sweep._create_study(storage, "h", "hpo", "ppo")
    # fixed small draws (a free TPE draw may ask for 4096-step rollouts and 4-sample minibatches)
    study.enqueue_trial(SMALL_PPO)
    study.enqueue_trial({**SMALL_PPO, "learning_rate": 1e-3, "activation_fn": "tanh"})
    summary = sweep.run_sweep(spec)
    assert [t["state"] for t in summary["trials"]] == ["COMPLETE", "COMPLETE"]
    trials = study.get_trials()
    assert all(len(t.intermediate_values) >= 1 for t in trials)  # the median pruner's input
    assert trials[0].user_attrs["hyperparams"]["batch_size"] == 64 and trials[0].user_attrs["hyperparams"][
        "gamma"] == pytest.approx(0.995)
    best = tmp_path / "out" / "best_ppo.yaml"
    hp, extra = load_hyperparams(best)
    import torch

    winner = min(trials, key=lambda t: t.value)
    assert hp["learning_rate"] == pytest.approx(winner.params["learning_rate"])
    assert safe_literal(hp["policy_kwargs"], "policy_kwargs", best)["activation_fn"] is (
        torch.nn.ReLU if winner.params["activation_fn"] == "relu" else torch.nn.Tanh)
    assert hp["n_envs"] == 2 and extra["eval_speeds_kmh"] == [400.0]
    again = sweep.run_sweep(spec)  # the study has its 2 trials: nothing added
    assert len(again["trials"]) == 2
    study.enqueue_trial({**SMALL_PPO, "n_epochs": 5})
    spec["trials"] = 3  # one more trial wanted: exactly one added
    assert len(sweep.run_sweep(spec)["trials"]) == 3
