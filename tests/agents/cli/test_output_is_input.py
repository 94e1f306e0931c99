"""An output may not be one of the command's inputs (issue 33, item 3): the same path, a symlink or a hard link to
it are refused with one line and exit 2 before any work, and the input is left as it was."""
from __future__ import annotations

import argparse
import os
import shutil
from pathlib import Path

import pytest

from agents.benchmark import run as B
from agents.cli.main import main
from agents.cli.parser import add_sweep_arguments
from agents.common.errors import OutputPathError
from agents.common.files import refuse_output_is_input
from agents.sweep.run import check_args
from maglev_env.params import CONFIG_DIR

PRETRAINED = Path(__file__).resolve().parents[3] / "agents" / "pretrained"


def _model(tmp_path) -> Path:
    for f in PRETRAINED.glob("ppo_maglev*"):
        shutil.copy(f, tmp_path / f.name.replace("ppo_maglev", "M"))
    return tmp_path / "M.zip"


def _refused(capsys, argv) -> str:
    assert main(argv) == 2
    stderr = capsys.readouterr().err
    errors = [line for line in stderr.splitlines() if line.startswith("maglev: error: ")]  # (a compile notice)
    assert len(errors) == 1 and "Traceback" not in stderr and "replace the input" in errors[0], stderr
    return errors[0]


@pytest.mark.parametrize("how", ["same", "symlink", "hardlink", "statistics"])
def test_evaluate_refuses_a_trace_that_is_the_model_or_its_files(tmp_path, capsys, how):
    model = _model(tmp_path)
    before = {f.name: f.read_bytes() for f in tmp_path.iterdir()}
    trace = {"same": model, "statistics": tmp_path / "M_vecnormalize.json"}.get(how, tmp_path / "link.zip")
    if how == "symlink":
        trace.symlink_to(model)
    elif how == "hardlink":
        os.link(model, trace)
    err = _refused(capsys, ["evaluate", "--controller", str(model), "--trace", str(trace)])
    assert "--trace" in err and str(trace) in err
    assert {f.name: f.read_bytes() for f in tmp_path.iterdir() if f.name != "link.zip"} == before


def test_evaluate_refuses_one_file_for_trace_and_video(tmp_path, capsys):
    err_path = tmp_path / "x.gif"
    assert main(["evaluate", "--controller", "gap-pid", "--trace", str(err_path), "--video", str(err_path)]) == 2
    err = capsys.readouterr().err
    assert "--trace and --video name the same file" in err and not err_path.exists()


@pytest.mark.parametrize("how", ["same", "hardlink", "package"])
def test_simulate_refuses_an_out_that_is_its_guideway(tmp_path, capsys, how):
    guideway = tmp_path / "G.yaml"
    shutil.copy(CONFIG_DIR / "guideway.yaml", guideway)
    text = guideway.read_bytes()
    args = ["simulate", "--kp", "100", "--guideway", str(guideway)]
    if how == "same":
        out = guideway
    elif how == "hardlink":
        out = tmp_path / "H.yaml"
        os.link(guideway, out)
    else:  # no --guideway: the package's own guideway.yaml is the input, here through a symlink
        args = ["simulate", "--kp", "100"]
        out = tmp_path / "link.yaml"
        out.symlink_to(CONFIG_DIR / "guideway.yaml")
    err = _refused(capsys, [*args, "--out", str(out)])
    assert "--out" in err and guideway.read_bytes() == text
    assert (CONFIG_DIR / "guideway.yaml").read_bytes() == text


def test_benchmark_refuses_an_output_that_is_a_models_file_but_reuses_its_own_episodes_in_place(tmp_path,
                                                                                                 monkeypatch):
    from tests.agents.benchmark.test_benchmark import _fake_evaluate, _fake_model

    monkeypatch.setattr(B, "evaluate", _fake_evaluate)
    monkeypatch.setattr(B, "CLASSIC_CONTROLLERS", ("zn-pid", "gap-pid"))
    out = tmp_path / "out"
    clash = _fake_model(out / "aggregates.zip", "ppo")  # its metadata out/aggregates.json is a benchmark output
    with pytest.raises(OutputPathError, match="aggregates.json. is an input of this command"):
        B.run_benchmark(out, quick=True, models=[str(clash)], progress=False, bootstrap_reps=20)
    model = _fake_model(tmp_path / "runs" / "ppo_seed0" / "best_model.zip", "ppo", 0)
    B.run_benchmark(out, quick=True, models=[str(model)], progress=False, bootstrap_reps=20)
    again = B.run_benchmark(out, quick=True, models=[str(model)], progress=False, bootstrap_reps=20,
                            reuse=out / "episodes.csv")  # the README's way of adding a model in place
    assert "episodes taken from" in (again / "summary.md").read_text()


def test_sweep_refuses_a_config_it_would_overwrite(tmp_path):
    out = tmp_path / "sw"
    out.mkdir()
    best = out / "best_ppo.yaml"
    shutil.copy(CONFIG_DIR / "ppo.yaml", best)
    args = add_sweep_arguments(argparse.ArgumentParser()).parse_args(
        ["--seeds", "0", "--config", str(best), "--out", str(out)])
    with pytest.raises(OutputPathError, match="best_ppo.yaml. is an input"):
        check_args(args)
    args.config = str(CONFIG_DIR / "ppo.yaml")
    check_args(args)  # another config is fine


def test_the_helper_compares_files_not_spellings(tmp_path):
    a = tmp_path / "a.txt"
    a.write_text("x")
    refuse_output_is_input([("--out", tmp_path / "b.txt")], [("--in", a)])
    with pytest.raises(OutputPathError, match="the same file"):
        refuse_output_is_input([("--out", tmp_path / "sub" / ".." / "a.txt")], [("--in", a)])


def test_train_refuses_a_config_that_is_one_of_the_runs_files(tmp_path):
    from agents.training.train import plan_run

    out = tmp_path / "run"
    out.mkdir()
    config = out / "training_curve.csv"  # a YAML under a name the run writes (the RL Zoo format parses)
    shutil.copy(CONFIG_DIR / "ppo.yaml", config)
    with pytest.raises(OutputPathError, match=r"training_curve\.csv. is an input of this command \(--config"):
        plan_run("ppo", str(config), 1000, 0, str(out), False, None)
    plan_run("ppo", str(CONFIG_DIR / "ppo.yaml"), 1000, 0, str(out), False, None)  # another config is fine
