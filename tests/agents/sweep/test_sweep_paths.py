"""A sweep folder can be moved or copied (issue 33, item 5): ``sweep.json`` records model paths relative to the
folder, and an older index with absolute paths is still read from the folder's new place."""
from __future__ import annotations

import json
import shutil
from types import SimpleNamespace

from agents.benchmark.models import sweep_models
from agents.sweep import complete_models, write_summary
from tests.agents.benchmark.test_benchmark import _fake_model


def _study(trials):
    return SimpleNamespace(study_name="s", get_trials=lambda deepcopy=False: trials)


def _trial(number, model_path):
    return SimpleNamespace(number=number, state=SimpleNamespace(name="COMPLETE"), params={}, system_attrs={},
                           value=0.5, user_attrs={"seed": number, "model_path": model_path, "metrics": {}})


def test_sweep_json_records_model_paths_relative_to_its_folder_and_a_moved_folder_works(tmp_path):
    out = tmp_path / "old" / "sw"
    models = [_fake_model(out / f"trial_{k}" / "best_model.zip", "ppo") for k in range(2)]
    outside = _fake_model(tmp_path / "elsewhere" / "m.zip", "ppo")
    trials = [_trial(0, str(models[0].resolve())), _trial(1, str(models[1].resolve())), _trial(2, str(outside))]
    write_summary(_study(trials), {"out": str(out), "algo": "ppo", "mode": "seeds"})
    saved = json.loads((out / "sweep.json").read_text())
    assert [t["model_path"] for t in saved["trials"]] == ["trial_0/best_model.zip", "trial_1/best_model.zip",
                                                          str(outside)]
    moved = tmp_path / "new" / "sw_copy"
    shutil.copytree(out, moved)
    shutil.rmtree(tmp_path / "old")
    runs = sweep_models(moved)
    assert [r.path for r in runs[:2]] == [moved / "trial_0" / "best_model.zip", moved / "trial_1" / "best_model.zip"]
    assert runs[2].path == outside
    assert [t["model_path"] for t in complete_models(moved / "sweep.json")][:2] == [
        str(moved / "trial_0" / "best_model.zip"), str(moved / "trial_1" / "best_model.zip")]


def test_an_older_index_with_absolute_paths_is_read_from_the_moved_folder(tmp_path):
    out = tmp_path / "old" / "sw"
    model = _fake_model(out / "trial_3" / "best_model.zip", "ppo")
    index = {"study": "s", "algo": "ppo", "mode": "seeds", "trials": [
        {"number": 3, "state": "COMPLETE", "seed": 3, "model_path": str(model.resolve())}]}
    (out / "sweep.json").write_text(json.dumps(index))
    moved = tmp_path / "moved"
    shutil.move(str(out), str(moved))
    (run,) = sweep_models(moved)
    assert run.path == moved / "trial_3" / "best_model.zip" and run.path.is_file()
