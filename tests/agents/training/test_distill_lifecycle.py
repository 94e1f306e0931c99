"""``maglev distill``'s run folder (issue 33): a folder holding a training run or an earlier distillation is
refused (item 2), and Ctrl-C/SIGTERM leaves the best student so far as ``interrupted_model.zip``, never a
``best_model.zip`` without its summary (item 9). The physics is replaced by cheap stand-ins."""
from __future__ import annotations

import json

import numpy as np
import pytest

from agents.cli import main
from agents.training import distill as D

CELLS = (118.75,)


@pytest.fixture
def cheap(monkeypatch):
    """Distillation on stand-in rollouts and costs (the fit, the save and the files are the real ones)."""
    calls = {"costs": 0, "interrupt_at": None}

    def reference_costs(speeds, vehicles, anchor="lqr", task="smooth"):
        return {anchor: {(v, float(s)): 1.0 for v in vehicles for s in speeds},
                "oracle": {(v, float(s)): 0.5 for v in vehicles for s in speeds}}

    def rollout(vehicle, speeds, seeds, student, scale, beta, cache, effort, base_name, privileged_obs, noise,
                hold, rng, env_extra):
        n = 32 * len(speeds)  # the sensors-only observation (privileged_obs=False): 10 channels
        return {"x": rng.normal(size=(n, 10)).astype(np.float32),
                "y": rng.uniform(-1, 1, size=n).astype(np.float32), "steps": n}

    def student_costs(student, scale, speeds, vehicles, **_):
        calls["costs"] += 1
        if calls["costs"] == calls["interrupt_at"]:
            raise KeyboardInterrupt
        return {(v, float(s)): 1.0 / (1 + calls["costs"]) for v in vehicles for s in speeds}

    monkeypatch.setattr(D, "reference_costs", reference_costs)
    monkeypatch.setattr(D, "rollout", rollout)
    monkeypatch.setattr(D, "student_costs", student_costs)
    return calls


def _cfg(**kw):
    return D.DistillConfig(seed=0, iterations=2, speeds_per_vehicle=1, epochs=1, vehicles=("MG-1",),
                           eval_speeds_kmh=CELLS, base=None, privileged_obs=False, anchor="gap-pid", **kw)


def test_distill_refuses_a_folder_with_a_training_run_or_an_earlier_distillation(tmp_path, cheap, capsys):
    done = tmp_path / "done"
    D.distill(_cfg(), done, progress=False)
    assert (done / "best_model.zip").is_file() and (done / "summary.json").is_file()
    assert not (done / "interrupted_model.zip").exists()
    before = (done / "best_model.zip").read_bytes()
    assert main(["distill", "--plain", "--no-privileged", "--out", str(done)]) == 2
    errors = [line for line in capsys.readouterr().err.splitlines() if line.startswith("maglev: error: ")]
    assert len(errors) == 1 and "already holds a run" in errors[0] and "best_model.zip" in errors[0]
    assert (done / "best_model.zip").read_bytes() == before
    trained = tmp_path / "trained"  # what a finished `maglev train` leaves
    trained.mkdir()
    for name in ("final_model.zip", "training_time.json", "train_config.yaml"):
        (trained / name).write_text("x")
    assert main(["distill", "--out", str(trained)]) == 2
    assert "final_model.zip" in capsys.readouterr().err
    assert (trained / "final_model.zip").read_text() == "x"
    empty = tmp_path / "empty"
    empty.mkdir()
    D.distill(_cfg(), empty, progress=False)  # an empty folder is fine


def test_an_interrupted_distillation_leaves_an_interrupted_model_not_a_best_one(tmp_path, cheap, capsys):
    cheap["interrupt_at"] = 2  # after iteration 0's student was saved as the best so far
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        D.distill(_cfg(), out, progress=False)
    assert (out / "interrupted_model.zip").is_file() and (out / "interrupted_model.json").is_file()
    assert not (out / "best_model.zip").exists() and not (out / "summary.json").exists()
    assert json.loads((out / "training_time.json").read_text())["status"] == "interrupted"
    assert "interrupted_model.zip" in capsys.readouterr().err
    assert main(["distill", "--out", str(out)]) == 2  # and the folder is not silently reused
