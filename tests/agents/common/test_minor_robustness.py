"""Issue 33, item 10: outputs honour the umask; a corrupt journal is named with its file's line; a speed maglev tune
cannot tune at is refused (exit 2) naming the speeds it can; a YAML with a duplicate key is refused naming the key
and the file, wherever configurations are read."""
from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from agents.cli.main import main
from agents.common.errors import ConfigError
from agents.sweep import make_storage
from agents.training.config import load_hyperparams
from maglev_env.files import atomic_path, write_text_atomic
from maglev_env.params import CONFIG_DIR, ParameterError, load_guideway
from maglev_env.yaml_safe import safe_load


@pytest.fixture
def umask():
    before = os.umask(0o022)
    yield lambda mask: os.umask(mask)
    os.umask(before)


@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o002, 0o664), (0o077, 0o600)])
def test_atomic_outputs_get_the_permissions_of_the_umask(tmp_path, umask, mask, mode):
    umask(mask)
    path = write_text_atomic(tmp_path / "a.txt", "x")
    assert stat.S_IMODE(path.stat().st_mode) == mode
    with atomic_path(tmp_path / "b.csv") as tmp:
        tmp.write_text("y")
    assert stat.S_IMODE((tmp_path / "b.csv").stat().st_mode) == mode


def test_a_corrupt_journal_is_named_with_the_files_line(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    good = '{"op_code": 0, "worker_id": "w", "study_name": "s", "directions": [1]}\n'
    (out / "study.journal").write_text(good + good + '{"op_code": 1, oops\n' + good)
    with pytest.raises(ParameterError) as info:
        make_storage(None, out, 2.0)
    message = str(info.value)
    assert str(out / "study.journal") in message and "line 3, column" in message, message


def test_tune_refuses_a_speed_with_no_critical_gain_naming_the_tunable_speeds(capsys):
    assert main(["tune", "--vehicle", "MG-2", "--speed-kmh", "700", "--json"]) == 2
    captured = capsys.readouterr()
    errors = [line for line in captured.err.splitlines() if line.startswith("maglev: error: ")]  # (a compile notice)
    assert captured.out == "" and len(errors) == 1 and "Traceback" not in captured.err
    err = errors[0]
    assert err.startswith("maglev: error: speed_kmh: MG-2 at 700 km/h")
    limit = float(err.split("tuned at: below ")[1].split(" km/h")[0])
    assert 450 < limit < 700  # measured: 560 (the README: MG-2 above ~575 km/h crosses with Kp = 0)


def _duplicated(text: str, key: str, value: str) -> str:
    return text + f"{key}: {value}\n"


def test_a_yaml_with_a_duplicate_key_is_refused_naming_the_key_and_the_file(tmp_path, capsys):
    guideway = tmp_path / "G.yaml"
    guideway.write_text(_duplicated((CONFIG_DIR / "guideway.yaml").read_text(), "span_length_m", "40.0"))
    with pytest.raises(ParameterError, match=r"G\.yaml: line \d+, column 1: .*duplicate key 'span_length_m'"):
        load_guideway(guideway)
    assert main(["modes", "--guideway", str(guideway)]) == 2
    err = capsys.readouterr().err
    assert "G.yaml" in err and "duplicate key 'span_length_m' (first on line" in err
    config = tmp_path / "ppo.yaml"
    text = (CONFIG_DIR / "ppo.yaml").read_text()
    config.write_text(text.replace("MaglevTwoSpan-v0:\n", "MaglevTwoSpan-v0:\n  n_envs: 3\n", 1))
    with pytest.raises(ConfigError, match=r"ppo\.yaml.*duplicate key 'n_envs'"):  # ppo.yaml sets n_envs itself
        load_hyperparams(config)
    assert safe_load("a: &x {b: 1}\nc:\n  <<: *x\n  b: 2\n") == {"a": {"b": 1}, "c": {"b": 2}}  # a merge override


def test_the_shipped_configs_have_no_duplicate_keys():
    for path in sorted(Path(CONFIG_DIR).glob("*.yaml")):
        with open(path, encoding="utf-8") as handle:
            safe_load(handle)
