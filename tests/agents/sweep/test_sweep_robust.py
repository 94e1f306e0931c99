"""maglev sweep, second pass: one study per --out, a re-run with other settings refused, the outcome from the
trials (a retried trial that completed is a success), bad storages refused in one line before --out is made,
strict JSON, and signals that end every process of the sweep."""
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

from agents import sweep  # noqa: E402
from agents.sweep import run as sweep_run  # noqa: E402
from maglev_env.params import ParameterError  # noqa: E402

from .test_sweep import _config, _spec  # noqa: E402

ROOT = Path(__file__).resolve().parents[3]


def _cli(*argv, timeout=120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "agents.cli", "sweep", *argv], capture_output=True, text=True,
                          cwd=ROOT, timeout=timeout, env={**os.environ, "PYTHONPATH": str(ROOT)})


def test_second_study_in_the_same_out_is_refused(tmp_path):
    spec = _spec(tmp_path, seeds=())  # no seed: nothing trains, the study and the folder are set up
    sweep.run_sweep(spec)
    out = Path(spec["out"])
    assert json.loads((out / "sweep_study.json").read_text())["study"] == "t"
    before = sorted(p.name for p in out.iterdir())
    with pytest.raises(ParameterError, match=r"--out .* holds study 't', not 'other'.*--study t"):
        sweep.run_sweep({**spec, "mode": "hpo", "trials": 2, "study": "other"})
    assert sorted(p.name for p in out.iterdir()) == before


@pytest.mark.parametrize("change,needle", [({"timesteps": 512}, "--timesteps"), ({"n_envs": 4}, "--n-envs"),
                                           ({"n_eval_speeds": 2}, "--n-eval-speeds"), ("config", "--config")])
def test_rerun_with_other_settings_is_refused(tmp_path, change, needle):
    spec = _spec(tmp_path, seeds=())
    sweep.run_sweep(spec)
    if change == "config":
        other = tmp_path / "other"
        other.mkdir()
        change = {"config": _config(other, timesteps=999)}
    with pytest.raises(ParameterError, match=rf"study 't' was run with other settings: {needle}"):
        sweep.run_sweep({**spec, **change})


def _complete(study, seed: int, value: float = 1.0):
    trial = study.ask(fixed_distributions={"seed": optuna.distributions.IntDistribution(0, 2**31 - 1)})
    trial.set_user_attr("seed", seed)
    study.tell(trial, value)


def test_killed_worker_whose_trial_was_retried_is_a_success(tmp_path, monkeypatch, capsys):
    spec = sweep.SweepSpec.of(_spec(tmp_path, seeds=(0, 1)))

    def workers(spec_, n):  # worker 1 was killed (-9) after its retry completed elsewhere
        study = optuna.load_study(study_name="t", storage=sweep.make_storage(None, Path(spec_.out), 2.0))
        study.tell(study.ask(), state=optuna.trial.TrialState.FAIL)  # seed 0: its worker was killed
        study.tell(study.ask(), 1.0)  # seed 1
        _complete(study, 0)  # seed 0's retry
        return [-9, 0]

    monkeypatch.setattr(sweep_run, "_run_workers", workers)
    monkeypatch.setattr(sweep_run, "run_worker", lambda spec_: pytest.fail("no trial is left to run"))
    summary = sweep.run_sweep(spec, workers=2)
    assert summary["problems"] == []
    assert "every trial of the sweep completed" in capsys.readouterr().err
    assert (Path(spec.out) / "sweep.json").is_file()


def test_sweep_with_a_failed_seed_exits_1_naming_it(tmp_path, monkeypatch, capsys):
    import argparse

    from agents.cli.parser import add_sweep_arguments

    def worker(spec_):
        study = optuna.load_study(study_name=spec_.study, storage=sweep.make_storage(None, Path(spec_.out), 2.0))
        study.tell(study.ask(), state=optuna.trial.TrialState.FAIL)  # seed 0 failed
        study.tell(study.ask(), 1.0)  # seed 1

    monkeypatch.setattr(sweep_run, "run_worker", worker)
    args = add_sweep_arguments(argparse.ArgumentParser()).parse_args(
        ["--seeds", "0-1", "--out", str(tmp_path / "o"), "--config", _config(tmp_path)])
    assert sweep.cli_sweep(args) == 1
    assert "seed(s) 0 have no complete trial" in capsys.readouterr().err


@pytest.mark.parametrize("storage,needle", [
    ("foo://x", "unknown database scheme"),
    ("postgresql://u:secret@127.0.0.1:1/db", "cannot open the study storage"),
    ("sqlite:///{tmp}/missing/dir/s.db", "does not exist"),
    ("journal:{tmp}/missing/s.journal", "does not exist"),
])
def test_bad_storage_exits_2_in_one_line_and_makes_no_out(tmp_path, storage, needle):
    pytest.importorskip("sqlalchemy")
    out = tmp_path / "out"
    res = _cli("--seeds", "0", "--out", str(out), "--storage", storage.format(tmp=tmp_path),
               "--config", _config(tmp_path))
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "--storage" in lines[0] and needle in lines[0], res.stderr
    assert "secret" not in res.stderr
    assert not out.exists()


def test_corrupt_journal_is_named(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "study.journal").write_text("not a journal\n")
    res = _cli("--seeds", "0", "--out", str(out), "--config", _config(tmp_path))
    assert res.returncode == 2 and str(out / "study.journal") in res.stderr, res.stderr


def test_summary_is_strict_json(tmp_path):
    spec = _spec(tmp_path, seeds=())
    storage = sweep.make_storage(None, Path(spec["out"]), 2.0)
    study = sweep._create_study(storage, "t", "seeds", "ppo")
    trial = study.ask()
    trial.set_user_attr("metrics", {"mean_cost": float("inf"), "max_cost": float("nan")})
    study.tell(trial, float("inf"))
    sweep.write_summary(study, spec)
    text = (Path(spec["out"]) / "sweep.json").read_text()
    data = json.loads(text, parse_constant=lambda c: pytest.fail(f"sweep.json holds {c}"))
    assert data["trials"][0]["value"] is None and data["trials"][0]["metrics"]["mean_cost"] is None


def _children(pid: int) -> list[int]:
    try:
        return [int(p) for p in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _sigint_default() -> None:  # runs in the child between fork and exec
    """SIGINT at its default in the command under test: a shell that runs the tests in the background (``cmd &``
    without job control) starts them with SIGINT ignored, which every child inherits and Python then keeps (no
    KeyboardInterrupt at all), as a backgrounded command should; this test sends the Ctrl-C on purpose."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.slow
@pytest.mark.parametrize("how", ["sigterm", "group-ctrl-c"])
def test_signal_ends_every_process_and_saves(tmp_path, how):
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "agents.cli", "sweep", "--seeds", "0-1", "--workers", "2",
                             "--out", str(out), "--config", _config(tmp_path, timesteps=200_000), "--n-envs", "2",
                             "--n-eval-speeds", "1", "--heartbeat-s", "2"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)},
                            start_new_session=True, preexec_fn=_sigint_default)
    try:
        deadline = time.time() + 240
        while time.time() < deadline and len(list(out.glob("trial_*/tb"))) < 2:
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.3)
        workers = _children(proc.pid)
        assert len(workers) == 2
        if how == "sigterm":
            proc.send_signal(signal.SIGTERM)
        else:
            os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C sends
        stdout, stderr = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == (143 if how == "sigterm" else 130), stderr
    assert "Traceback" not in stderr, stderr
    assert not [w for w in workers if _alive(w)]
    assert len(list(out.glob("trial_*/interrupted_model.zip"))) == 2  # what Ctrl-C saves, in both trials
    assert (out / "sweep.json").is_file()
    assert "study 't'" not in stdout or "trial" in stdout
    assert any("trial 0 (seed 0)" in line or "trial 1 (seed" in line for line in stdout.splitlines()), stdout
