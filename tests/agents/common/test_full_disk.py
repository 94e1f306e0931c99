"""A full disk (issue 33, item 8): every write error names the file the user asked for (not "[Errno 28]" alone,
not a staging name), and ``maglev reproduce`` stages its outputs and moves them in only when all are written, as
the benchmark does. The disk is filled by monkeypatching the writers."""
from __future__ import annotations

import errno
import os
import pathlib
from types import SimpleNamespace

import numpy as np
import pytest

import agents.evaluation.paper_figures as PF
from agents.benchmark import run as B
from agents.cli.main import main
from tests.agents.benchmark.test_benchmark import _fake_evaluate, _fake_model


def _enospc(*_, **__):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))  # what write() raises: no file name


def _one_line(capsys) -> str:
    """The one error line on stderr (a cold numba cache adds its own one-line compile notice)."""
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith("maglev: error: ")]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_simulate_on_a_full_disk_names_its_csv(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(np, "savetxt", _enospc)
    out = tmp_path / "run.csv"
    assert main(["simulate", "--kp", "100", "--speed-kmh", "450", "--out", str(out)]) == 2
    err = _one_line(capsys)
    assert str(out) in err and "No space left on device" in err
    assert list(tmp_path.iterdir()) == []  # no partial file left


@pytest.mark.parametrize("writer", ["write_text", "savefig"])
def test_benchmark_on_a_full_disk_names_the_file_in_out_and_leaves_nothing(tmp_path, monkeypatch, capsys, writer):
    monkeypatch.setattr(B, "evaluate", _fake_evaluate)
    monkeypatch.setattr(B, "CLASSIC_CONTROLLERS", ("zn-pid", "gap-pid"))
    model = _fake_model(tmp_path / "runs" / "ppo_seed0" / "best_model.zip", "ppo", 0)
    if writer == "write_text":
        monkeypatch.setattr(pathlib.Path, "write_text", _enospc)
        expected = "aggregates.json"
    else:
        import matplotlib.figure

        monkeypatch.setattr(matplotlib.figure.Figure, "savefig", _enospc)
        expected = ".png"
    out = tmp_path / "bench"
    assert main(["benchmark", "--quick", "--no-progress", "--bootstrap-reps", "20", "--model", str(model),
                 "--out", str(out)]) == 2
    err = _one_line(capsys)
    assert f"cannot write {out}{os.sep}" in err and expected in err and "No space left on device" in err, err
    assert ".partial" not in err
    assert not out.exists() and not [p for p in tmp_path.iterdir() if ".partial" in p.name]


@pytest.fixture
def cheap_reproduce(monkeypatch):
    """reproduce() on stand-in physics: each figure writes its PNG and CSV through the real writers."""
    monkeypatch.setattr(PF, "paper_case", lambda: SimpleNamespace(modes=SimpleNamespace(
        omega_rad_s=np.arange(1.0, 5.0), period_s=1.0 / np.arange(1.0, 5.0))))
    monkeypatch.setattr(PF, "zn_sweep", lambda case: None)
    monkeypatch.setattr(PF, "example_runs", lambda case, sweep: None)
    state = {"fail": None}

    def figure(name):
        def draw(out, *args):
            if name == state["fail"]:
                _enospc()
            PF.write_text_atomic(out / f"{name}.csv", "t,x\n0,1\n")
            PF.write_text_atomic(out / f"{name}.png", "png")
            return []
        return draw

    for name in ("table1_periods", *PF.FIGURES):
        monkeypatch.setattr(PF, name, figure(name))
    return state


def test_reproduce_moves_its_outputs_in_only_when_all_are_written(tmp_path, cheap_reproduce):
    out = tmp_path / "repro"
    cheap_reproduce["fail"] = "fig10_guideway_acc_envelope"  # the last figure meets a full disk
    with pytest.raises(OSError) as info:
        PF.reproduce(out)
    assert "No space left on device" in str(info.value)
    assert not out.exists() and list(tmp_path.iterdir()) == []  # not the nine figures before it, no staging
    cheap_reproduce["fail"] = None
    PF.reproduce(out)
    names = {p.name for p in out.iterdir()}
    assert {"report.md", "findings.json", "fig3_error_at_kcr.png", "fig10_guideway_acc_envelope.csv"} <= names
    assert f"maglev reproduce --out {out}`" in (out / "report.md").read_text()
    assert [p for p in tmp_path.iterdir()] == [out]


def test_reproduce_on_a_full_disk_names_the_file_in_out(tmp_path, cheap_reproduce, monkeypatch):
    out = tmp_path / "repro"
    monkeypatch.setattr(pathlib.Path, "write_text", _enospc)
    with pytest.raises(OSError) as info:
        PF.reproduce(out)
    message = str(info.value)
    assert f"cannot write {out}{os.sep}" in message and ".partial" not in message, message
