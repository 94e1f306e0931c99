"""The observation statistics' numbers are checked against their ranges at load (issue 33, item 7): a clip_obs
<= 0 or an epsilon of -1 is refused naming the file and the allowed range, not a torch error naming none."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from agents.cli.main import main
from agents.common.errors import ModelLoadError
from agents.policies import load_stats

PRETRAINED = Path(__file__).resolve().parents[3] / "agents" / "pretrained"


def _model(tmp_path, **changes) -> Path:
    for f in PRETRAINED.glob("ppo_maglev*"):
        shutil.copy(f, tmp_path / f.name.replace("ppo_maglev", "M"))
    stats = tmp_path / "M_vecnormalize.json"
    data = json.loads(stats.read_text())
    for key, value in changes.items():
        if "." in key:
            outer, inner = key.split(".")
            data[outer][inner] = value
        else:
            data[key] = value
    stats.write_text(json.dumps(data))
    return tmp_path / "M.zip"


def test_the_shipped_statistics_are_in_range(tmp_path):
    for path in PRETRAINED.glob("*_vecnormalize.json"):
        load_stats(path)


@pytest.mark.parametrize("key, value, interval", [
    ("clip_obs", 0.0, "(0, inf)"), ("clip_obs", -5.0, "(0, inf)"), ("clip_reward", 0, "(0, inf)"),
    ("epsilon", -1.0, "(0, 1]"), ("epsilon", 0.0, "(0, 1]"), ("epsilon", 2.0, "(0, 1]"),
    ("gamma", 1.5, "[0, 1]"), ("gamma", -0.1, "[0, 1]"),
])
def test_a_number_out_of_its_range_is_refused_naming_the_file_and_the_range(tmp_path, key, value, interval):
    model = _model(tmp_path, **{key: value})
    with pytest.raises(ModelLoadError) as info:
        load_stats(model.with_name("M_vecnormalize.json"))
    message = str(info.value)
    assert "M_vecnormalize.json" in message and key in message and interval in message, message


def test_a_negative_count_is_refused(tmp_path):
    model = _model(tmp_path, **{"obs_rms.count": -3.0})
    with pytest.raises(ModelLoadError, match=r"obs_rms\.count"):
        load_stats(model.with_name("M_vecnormalize.json"))


def test_maglev_evaluate_refuses_an_epsilon_of_minus_one_in_one_line(tmp_path, capsys):
    model = _model(tmp_path, epsilon=-1.0)
    assert main(["evaluate", "--controller", str(model), "--speed-kmh", "450"]) == 2
    stderr = capsys.readouterr().err
    errors = [line for line in stderr.splitlines() if line.startswith("maglev: error: ")]  # (a compile notice)
    assert len(errors) == 1 and "Traceback" not in stderr
    err = errors[0]
    assert "M_vecnormalize.json" in err and "epsilon = -1.0 is outside its range (0, 1]" in err
