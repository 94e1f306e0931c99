"""``maglev benchmark``'s closing line lists the files this run wrote in --out, no fixed list."""
from __future__ import annotations

import argparse
import os

import agents.benchmark
from agents.benchmark.run import OUTPUT_FILES
from agents.cli.commands import cmd_benchmark


def _args(out) -> argparse.Namespace:
    return argparse.Namespace(out=out, quick=True, model=[], seeds=1)


def _fake_run(names):
    def run_benchmark(out, **_):
        out.mkdir(parents=True, exist_ok=True)
        for name in names:
            (out / name).write_text("x")
        return out
    return run_benchmark


def test_the_message_lists_j_over_oracle_when_written(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(agents.benchmark, "run_benchmark", _fake_run(OUTPUT_FILES))
    assert cmd_benchmark(_args(tmp_path / "out")) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last == f"wrote {', '.join(OUTPUT_FILES)} to {tmp_path / 'out'}"
    assert "j_over_oracle.png" in last


def test_a_file_left_by_an_earlier_run_is_not_listed(tmp_path, monkeypatch, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "j_over_oracle.png").write_text("old")
    os.utime(out / "j_over_oracle.png", (1e9, 1e9))  # an earlier run's figure (2001)
    written = [n for n in OUTPUT_FILES if n != "j_over_oracle.png"]
    monkeypatch.setattr(agents.benchmark, "run_benchmark", _fake_run(written))
    assert cmd_benchmark(_args(out)) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last == f"wrote {', '.join(written)} to {out}"
