"""``maglev benchmark --reuse``: a job is matched by what it is (the model's content hash, the env settings), not
by its label, and the reuse file is checked row by row like any input (issue 33, items 1 and 4)."""
from __future__ import annotations

import csv
import math
import shutil
from pathlib import Path

import pytest

from agents.benchmark import run as B
from agents.benchmark.models import model_sha256
from agents.benchmark.reuse import read_episodes
from maglev_env.params import ParameterError
from tests.agents.benchmark.test_benchmark import _fake_evaluate, _fake_model

REPO = Path(__file__).resolve().parents[3]


@pytest.fixture
def fake(monkeypatch):
    calls = []

    def by_grandparent(spec, vehicles, speeds, **kwargs):
        """J by model: xa -> 2 x gap-pid's, xb -> 3 x (both in a folder s0, both labelled s0 alone)."""
        if list(vehicles)[0] == "MG-1":   # one entry per job (the benchmark evaluates a job vehicle by vehicle)
            calls.append(str(spec))
        episodes, _ = _fake_evaluate(spec if spec in ("zn-pid", "gap-pid") else "runs/ppo_seed0/m.zip", vehicles,
                                     speeds, **kwargs)
        if str(spec).endswith(".zip"):
            factor = {"xa": 2.0, "xb": 3.0, "xc": 2.0}[Path(spec).parent.parent.name]
            for e in episodes:
                e["cost"] = 0.1 * factor
        return episodes, None

    monkeypatch.setattr(B, "evaluate", by_grandparent)
    monkeypatch.setattr(B, "CLASSIC_CONTROLLERS", ("zn-pid", "gap-pid"))
    return calls


def _rows(path: Path) -> list[dict]:
    with open(path, encoding="utf-8", newline="") as handle:
        return list(csv.DictReader(handle))


def _write(path: Path, rows: list[dict], fields=None) -> Path:
    fields = fields or list(rows[0])
    with open(path, "w", encoding="utf-8", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=fields, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    return path


def _bench(tmp_path, name, models, reuse=None):
    return B.run_benchmark(tmp_path / name, quick=True, models=[str(m) for m in models], progress=False,
                           bootstrap_reps=50, reuse=reuse)


def test_reuse_matches_a_model_by_its_content_hash_not_its_label(tmp_path, fake):
    xa = _fake_model(tmp_path / "xa" / "s0" / "best_model.zip", "ppo", 0)
    xb = _fake_model(tmp_path / "xb" / "s0" / "best_model.zip", "ppo", 0)
    (xb.parent / "best_model_vecnormalize.json").write_text('{"other": "statistics"}')
    first = _bench(tmp_path, "a", [xa])
    fake.clear()
    second = _bench(tmp_path, "b", [xb], reuse=first / "episodes.csv")
    assert fake == [str(xb)]  # the classic controllers taken, the other model run although its label is s0 too
    costs = {float(r["cost"]) for r in _rows(second / "episodes.csv") if r["controller"] == "s0"}
    assert sorted(costs) == [pytest.approx(0.3)]  # xb's episodes, not xa's 0.2
    rows = _rows(second / "episodes.csv")
    assert {r["model_sha256"] for r in rows if r["controller"] == "s0"} == {model_sha256(xb)}
    assert {r["model_sha256"] for r in rows if r["controller"] == "gap-pid"} == {""}
    assert all(len(r["env_sha256"]) == 64 for r in rows)
    # a copy of xa elsewhere (same bytes) is the same model: taken, under its new label
    xc = tmp_path / "xc" / "s0" / "best_model.zip"
    shutil.copytree(xa.parent, xc.parent)
    fake.clear()
    third = _bench(tmp_path, "c", [xc], reuse=first / "episodes.csv")
    assert fake == []
    assert {float(r["cost"]) for r in _rows(third / "episodes.csv") if r["controller"] == "s0"} == {0.2}
    # the statistics are part of the model: xa with other statistics is another model
    (xa.parent / "best_model_vecnormalize.json").write_text('{"changed": true}')
    fake.clear()
    _bench(tmp_path, "d", [xa], reuse=first / "episodes.csv")
    assert fake == [str(xa)]


def test_reuse_of_another_plant_setting_reruns(tmp_path, fake, monkeypatch):
    """The env settings of a job are hashed: the same controller on a changed randomisation is another job."""
    xa = _fake_model(tmp_path / "xa" / "s0" / "best_model.zip", "ppo", 0)
    first = B.run_benchmark(tmp_path / "a", quick=True, models=[str(xa)], progress=False, bootstrap_reps=50,
                            n_seeds=2)
    fake.clear()
    import maglev_env.tasks  # the plant of a seed is defined once there (env_settings reads it)

    monkeypatch.setattr(maglev_env.tasks, "plant_kwargs", lambda seed: {} if seed == 0 else {"sensor_noise": 0.5})
    B.run_benchmark(tmp_path / "b", quick=True, models=[str(xa)], progress=False, bootstrap_reps=50, n_seeds=2,
                    reuse=first / "episodes.csv")
    assert sorted(fake) == sorted(["zn-pid", "gap-pid", str(xa)])  # plant seed 1 of each reran, plant 0 taken


def test_a_file_without_hashes_reuses_the_classic_controllers_only(tmp_path, fake):
    xa = _fake_model(tmp_path / "xa" / "s0" / "best_model.zip", "ppo", 0)
    first = _bench(tmp_path, "a", [xa])
    old = [k for k in B.CSV_KEYS if k not in ("model_sha256", "env_sha256")]
    legacy = _write(tmp_path / "legacy.csv", _rows(first / "episodes.csv"), old)
    fake.clear()
    out = _bench(tmp_path, "b", [xa], reuse=legacy)
    assert fake == [str(xa)]
    summary = (out / "summary.md").read_text()
    assert "has no model hashes" in summary and "episodes taken from" in summary


@pytest.mark.parametrize("name", ["episodes.csv", "rough/episodes.csv"])
def test_the_committed_benchmark_files_still_read(name):
    """The docs' episodes.csv (rescored by benchmarks/rescore.py from files written before the hash columns) pass
    every check; their classic jobs are reusable by name and env hash, their learned models are not (no model
    hash: their env hash is the never-matching UNRECORDED_ENV_SHA256)."""
    from agents.benchmark.reuse import env_sha256
    from agents.benchmark.run import UNRECORDED_ENV_SHA256
    from agents.common.seeds import plant_kwargs
    from agents.common.tasks import task_env_kwargs

    task = "rough" if name.startswith("rough") else "smooth"
    earlier = read_episodes(REPO / "docs" / "benchmark" / name, task)
    assert earlier.hashed
    env = env_sha256({**task_env_kwargs(task), **plant_kwargs(0)})
    assert earlier.episodes("gap-pid", "", 0, env, ["MG-1"], [100.0]) is not None
    assert earlier.episodes("gap-pid", "", 0, "x", ["MG-1"], [100.0]) is None
    assert earlier.episodes("s0", "ab" * 32, 0, env, ["MG-1"], [100.0]) is None
    assert earlier.episodes("s0", "", 0, UNRECORDED_ENV_SHA256, ["MG-1"], [100.0]) is None


def _good_file(tmp_path, fake) -> tuple[Path, list[dict]]:
    xa = _fake_model(tmp_path / "xa" / "s0" / "best_model.zip", "ppo", 0)
    first = _bench(tmp_path, "good", [xa])
    return first / "episodes.csv", _rows(first / "episodes.csv")


def _mutated(rows, index, **changes):
    rows = [dict(r) for r in rows]
    rows[index].update(changes)
    return rows


@pytest.mark.parametrize("case, column, pattern", [
    ("duplicate", "controller", "also on line 2"),
    ("cost_zero", "cost", "J = 0.0"),
    ("cost_negative", "cost", "J = -0.1"),
    ("cost_nan", "cost", "J = nan"),
    ("inf_crossed", "cost", "crossed is True"),
    ("finite_failed", "cost", "crossed is False"),
    ("seed_copied", "reset_seed", "not the reset seed"),
    ("bool_yes", "crossed", "not a boolean"),
    ("empty_cell", "rms_gap_dev", "empty cell"),
    ("not_a_number", "max_gap_dev", "not a number"),
    ("ragged_long", "EXTRA", "more cells"),
    ("ragged_short", None, "fewer cells"),
    ("end_contradicts", "end", "contradicts"),
    ("bad_hash", "model_sha256", "SHA-256"),
])
def test_a_reuse_file_is_checked_row_by_row_and_refused_naming_line_and_column(tmp_path, fake, case, column,
                                                                               pattern):
    path, rows = _good_file(tmp_path, fake)
    fields = list(rows[0])
    k = 3  # line 5 of the file (header = line 1)
    if case == "duplicate":
        rows = rows[:1] + [dict(rows[0], cost="0.5")] + rows[1:]
        k = 1
    elif case in ("cost_zero", "cost_negative", "cost_nan"):
        rows = _mutated(rows, k, cost={"cost_zero": "0", "cost_negative": "-0.1", "cost_nan": "nan"}[case])
    elif case == "inf_crossed":
        rows = _mutated(rows, k, cost="inf")
    elif case == "finite_failed":
        rows = _mutated(rows, k, crossed="False", end="contact")
    elif case == "seed_copied":
        rows = _mutated(rows, k, reset_seed=rows[k + 1]["reset_seed"])
    elif case == "bool_yes":
        rows = _mutated(rows, k, crossed="yes")
    elif case == "empty_cell":
        rows = _mutated(rows, k, rms_gap_dev="")
    elif case == "not_a_number":
        rows = _mutated(rows, k, max_gap_dev="0,02")
    elif case == "end_contradicts":
        rows = _mutated(rows, k, end="contact")
    elif case == "bad_hash":
        k = next(i for i, r in enumerate(rows) if r["model_sha256"])
        rows = _mutated(rows, k, model_sha256="not-a-hash")
    bad = tmp_path / f"{case}.csv"
    _write(bad, rows, fields)
    if case.startswith("ragged"):
        lines = bad.read_text().splitlines()
        lines[k + 1] = lines[k + 1] + ",extra" if case == "ragged_long" else lines[k + 1].rsplit(",", 2)[0]
        bad.write_text("\n".join(lines) + "\n")
    with pytest.raises(ParameterError) as info:
        read_episodes(bad, "smooth")
    message = str(info.value)
    assert str(bad) in message and f"line {k + 2}" in message and pattern in message, message
    if column:
        column = f"{len(fields) + 1} and after" if column == "EXTRA" else column
        assert f"column {column}:" in message, message
    assert "\n" not in message


def test_a_spreadsheets_booleans_and_a_tiny_J_are_accepted_and_a_missing_column_is_named(tmp_path, fake):
    path, rows = _good_file(tmp_path, fake)
    fields = list(rows[0])
    upper = [dict(r, crossed=r["crossed"].upper(), on_grid="1" if r["on_grid"] == "True" else "0") for r in rows]
    upper[2]["cost"] = "1e-9"
    sheet = _write(tmp_path / "sheet.csv", upper, fields)
    sheet.write_bytes(b"\xef\xbb\xbf" + sheet.read_bytes())  # a spreadsheet's byte-order mark
    earlier = read_episodes(sheet, "smooth")
    read = [r for job in earlier.jobs.values() for r in job.values()]
    assert len(read) == len(rows) and {r["crossed"] for r in read} == {True, False}
    assert {r["on_grid"] for r in read} == {True}  # "1"
    assert any(r["cost"] == 1e-9 for r in read)
    assert any(math.isinf(float(r["cost"])) for r in rows)  # the fake has failed crossings, with crossed False
    later = _write(tmp_path / "later.csv", [dict(r, note="a later version's text column") for r in rows],
                   fields + ["note"])
    assert len([r for job in read_episodes(later, "smooth").jobs.values() for r in job.values()]) == len(rows)
    missing = _write(tmp_path / "missing.csv", rows, [f for f in fields if f != "reset_seed"])
    with pytest.raises(ParameterError, match=r"missing\.csv: not a benchmark's episodes\.csv: no column reset_seed"):
        read_episodes(missing, "smooth")
