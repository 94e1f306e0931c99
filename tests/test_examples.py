"""examples/drive_env.py runs through the public API and its J is the harness's J of the same crossing."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "drive_env.py"


def test_the_example_drives_a_classic_controller_and_a_shipped_policy(capsys):
    from agents.evaluation import evaluate

    spec = importlib.util.spec_from_file_location("drive_env", EXAMPLE)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    results = example.main(["--vehicle", "MG-2", "--speed-kmh", "450"])  # the shortest crossing: 560 steps
    assert [r["controller"] for r in results] == ["gap-pid", "lqr", "distilled_plain"]
    assert all(r["crossed"] and r["steps"] == 560 for r in results)
    for r, spec in zip(results, ("gap-pid", "lqr", str(example.POLICY))):
        (episode,), _ = evaluate(spec, ["MG-2"], [450.0])
        assert r["J"] == pytest.approx(episode["cost"], rel=1e-9)
    assert "distilled_plain: crossed True" in capsys.readouterr().out
