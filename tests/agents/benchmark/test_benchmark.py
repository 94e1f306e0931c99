"""``maglev benchmark``: scores, rliable statistics, labels and the files it writes.

1. statistics on score matrices built by hand (IQM, probability of improvement, scores with a failed
   crossing and a failed reference), against values computed here by hand;
2. distinct labels for models with the same file name, grouping by algorithm, sweep folders;
3. a benchmark of fake models (episodes synthesised, the pipeline real): aggregates.json, CSV, plots;
4. one real quick benchmark with the classic controllers only.
"""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from agents.benchmark import run as B
from agents.benchmark.aggregates import aggregate_scores, improvement_probabilities, score_matrices
from agents.benchmark.models import collect_models, path_labels, sweep_models
from agents.cli import commands as cli_commands
from agents.cli.parser import add_benchmark_arguments
from agents.common.seeds import episode_seed
from maglev_env.params import ParameterError

AGG_KEYS = {"iqm_score", "ci95", "n_runs", "n_tasks"}


# =============================================================================================
# 1. statistics
# =============================================================================================
def test_iqm_of_one_run_is_the_trimmed_mean_and_its_interval_has_no_width():
    scores = np.arange(8.0).reshape(1, 8)  # IQM drops the lowest and highest quarter: mean(2, 3, 4, 5) = 3.5
    agg = aggregate_scores({"c": scores}, reps=500)["c"]
    assert agg["iqm_score"] == pytest.approx(3.5)
    assert agg["ci95"] == pytest.approx([3.5, 3.5])
    assert (agg["n_runs"], agg["n_tasks"]) == (1, 8)


def test_iqm_interval_of_several_runs_is_sane_and_reproducible():
    rng = np.random.default_rng(7)
    scores = rng.lognormal(0.0, 0.5, size=(5, 12))
    first = aggregate_scores({"ppo": scores, "other": scores[:3]}, reps=1000)
    again = aggregate_scores({"ppo": scores}, reps=1000)  # a controller's interval ignores the others
    a = first["ppo"]
    assert a == again["ppo"]
    lo, hi = a["ci95"]
    assert lo < a["iqm_score"] < hi
    # the IQM of 60 numbers, by hand: the mean of the middle 30 after sorting
    assert a["iqm_score"] == pytest.approx(np.sort(scores.ravel())[15:45].mean(), rel=1e-12)
    # and inside the range of the data
    assert scores.min() <= lo and hi <= scores.max()


def test_probability_of_improvement_by_hand():
    # task 1: runs 2.0 and 0.5 against 1.0 -> P = 1/2; task 2: 3.0 and 4.0 against 1.0 -> 1; mean 0.75
    x = np.array([[2.0, 3.0], [0.5, 4.0]])
    y = np.ones((1, 2))
    p = improvement_probabilities({"ppo": x, "gap-pid": y}, ["ppo"], ["gap-pid", "lqr"])
    assert p == {"ppo": {"gap-pid": pytest.approx(0.75)}}  # lqr absent: skipped


def _row(controller, vehicle, speed, seed, cost):
    return {"controller": controller, "vehicle": vehicle, "speed_kmh": speed, "seed": seed, "cost": cost}


def test_score_matrix_failed_crossing_scores_zero_and_failed_reference_task_is_left_out():
    rows = [_row("gap-pid", "MG-1", 100.0, 0, 0.1), _row("gap-pid", "MG-1", 100.0, 1, 0.2),
            _row("gap-pid", "MG-1", 200.0, 0, math.inf), _row("gap-pid", "MG-1", 200.0, 1, 0.3),
            _row("a", "MG-1", 100.0, 0, 0.4), _row("a", "MG-1", 100.0, 1, math.inf),
            _row("a", "MG-1", 200.0, 0, 0.1), _row("a", "MG-1", 200.0, 1, 0.1),
            _row("b", "MG-1", 100.0, 0, 0.05), _row("b", "MG-1", 100.0, 1, 0.2),
            _row("b", "MG-1", 200.0, 0, 0.1), _row("b", "MG-1", 200.0, 1, 0.1)]
    matrices, tasks, dropped = score_matrices(rows, {"gap-pid": ["gap-pid"], "ppo": ["a", "b"]})
    assert tasks == [("MG-1", 100.0)] and dropped == [("MG-1", 200.0)]
    np.testing.assert_allclose(matrices["gap-pid"], [[1.0]])
    # run a: mean(0.1/0.4, 0 for the failed seed) = 0.125; run b: mean(0.1/0.05, 0.2/0.2) = 1.5
    np.testing.assert_allclose(matrices["ppo"], [[0.125], [1.5]])


def test_score_matrix_needs_the_reference():
    with pytest.raises(ParameterError, match="gap-pid"):
        score_matrices([_row("a", "MG-1", 100.0, 0, 0.4)], {"ppo": ["a"]})


# =============================================================================================
# 2. models: labels, groups, sweeps
# =============================================================================================
def _fake_model(path: Path, algo: str, seed: int | None = None) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(f"fake {algo} model {path.parent.name}/{path.name} {seed}".encode())  # each its own content
    path.with_suffix(".json").write_text(json.dumps({"algo": algo, "env_kwargs": {}}))
    if seed is not None:
        (path.parent / "training_time.json").write_text(json.dumps({"seed": seed}))
    return path


def test_same_named_models_get_distinct_labels(tmp_path):
    a = _fake_model(tmp_path / "runs" / "ppo_seed0" / "best_model.zip", "ppo", 0)
    b = _fake_model(tmp_path / "runs" / "ppo_seed1" / "best_model.zip", "ppo", 1)
    c = _fake_model(tmp_path / "x" / "sac.zip", "sac")
    d = _fake_model(tmp_path / "y" / "sac.zip", "sac")
    runs = collect_models([a, b, c, d])
    labels = [r.label for r in runs]
    assert len(set(labels)) == 4
    assert labels[:2] == ["ppo_seed0", "ppo_seed1"]
    assert [r.group for r in runs] == ["ppo", "ppo", "sac", "sac"]
    assert [r.seed for r in runs] == [0, 1, None, None]
    assert path_labels([Path("r/a/best_model.zip"), Path("r/a/final_model.zip")]) == ["a/best_model", "a/final_model"]
    with pytest.raises(ParameterError, match="twice"):
        collect_models([a, a])


def test_sweep_folder_gives_its_complete_trials_as_runs(tmp_path):
    sweep = tmp_path / "sw"
    models = [_fake_model(sweep / f"trial_{k}" / "best_model.zip", "ppo") for k in range(3)]
    trials = [{"number": k, "state": "COMPLETE" if k != 1 else "FAIL", "seed": 10 + k, "params": {},
               "model_path": str(models[k].relative_to(sweep)), "train_time_s": 1.0, "metrics": {}, "value": 0.0}
              for k in range(3)]
    (sweep / "sweep.json").write_text(json.dumps({"study": "s", "algo": "ppo", "mode": "seeds", "trials": trials}))
    runs = sweep_models(sweep)
    assert [(r.group, r.seed) for r in runs] == [("ppo", 10), ("ppo", 12)]
    assert len({r.label for r in runs}) == 2
    with pytest.raises(ParameterError, match="sweep"):
        sweep_models(tmp_path / "nowhere")


# =============================================================================================
# 3. a benchmark of fake models: the whole pipeline on synthesised episodes
# =============================================================================================
def _fake_evaluate(spec, vehicles, speeds, seeds=(0,), env_kwargs=None, task="smooth", **_):
    """Episodes with a known J: gap-pid 0.1 everywhere; zn-pid fails at 450 km/h; models by their folder."""
    spec = str(spec)
    factor = {"gap-pid": 1.0, "zn-pid": 30.0, "lqr": 0.8}.get(spec)
    if factor is None:  # a fake model: ppo_seed<k> -> J = (2 + k) x gap-pid's, its last speed failed for k = 2
        factor = 2.0 + int(Path(spec).parent.name[-1])
    episodes = []
    for vehicle in vehicles:
        for seed in seeds:
            for speed in speeds:
                failed = (spec == "zn-pid" and speed == 450.0) or (factor == 4.0 and speed == speeds[-1])
                cost = math.inf if failed else 0.1 * factor
                episodes.append({"vehicle": vehicle, "speed_kmh": float(speed), "seed": seed, "task": task,
                                 "reset_seed": episode_seed(seed, vehicle, speed, task), "crossed": not failed,
                                 "end": "contact" if failed else "crossed", "cost": cost,
                                 "rms_gap_dev": 0.01 * factor, "rms_acc_carriage_g": 0.001, "min_gap_m": 0.009,
                                 "max_gap_dev": 1.0 if failed else 0.02 * factor, "rms_gap_err_m": 1e-4,
                                 "max_acc_carriage_g": 0.01, "max_acc_wheel_g": 0.1, "voltage_effort_V": 5.0,
                                 "return": 100.0, "max_mid1_acc_m_s2": 0.1, "max_mid2_acc_m_s2": 0.1, "steps": 10})
    return episodes, None


@pytest.mark.slow
def test_benchmark_of_fake_models_writes_aggregates_csv_summary_and_plots(tmp_path, monkeypatch):
    monkeypatch.setattr(B, "evaluate", _fake_evaluate)
    monkeypatch.setattr(B, "CLASSIC_CONTROLLERS", ("zn-pid", "gap-pid"))  # fake episodes: lqr adds nothing
    models = [_fake_model(tmp_path / "runs" / f"ppo_seed{k}" / "best_model.zip", "ppo", k) for k in range(3)]
    out = B.run_benchmark(tmp_path / "out", quick=True, models=[str(m) for m in models], progress=False,
                          bootstrap_reps=300)
    agg = json.loads((out / "aggregates.json").read_text())
    assert set(agg) == {"zn-pid", "gap-pid", "ppo"}
    for name, a in agg.items():
        assert AGG_KEYS <= set(a), name
        assert a["ci95"][0] <= a["iqm_score"] <= a["ci95"][1], name
        assert a["n_tasks"] == 2 * len(B.QUICK_KMH)
    assert agg["gap-pid"]["iqm_score"] == 1.0 and agg["ppo"]["n_runs"] == 3 and agg["zn-pid"]["n_runs"] == 1
    # ppo runs score 1/2, 1/3 and 1/4 (0 on the 2 failed tasks of run 2): IQM of the 48 numbers by hand
    s = np.sort(np.concatenate([np.full(16, 0.5), np.full(16, 1 / 3), np.r_[np.full(14, 0.25), 0.0, 0.0]]))
    assert agg["ppo"]["iqm_score"] == pytest.approx(s[12:36].mean(), rel=1e-12)
    assert agg["ppo"]["probability_of_improvement"] == {"gap-pid": 0.0}  # never better than gap-pid
    # zn-pid: 1/30 on 14 tasks, 0 on the 2 failed ones
    assert agg["zn-pid"]["iqm_score"] == pytest.approx(1 / 30)
    with open(out / "episodes.csv", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    assert list(rows[0])[:10] == B.CSV_KEYS[:10] and "cost" in rows[0] and "score" in rows[0]
    assert {r["controller"] for r in rows} == {"zn-pid", "gap-pid", "ppo_seed0", "ppo_seed1", "ppo_seed2"}
    failed = [r for r in rows if r["crossed"] == "False"]
    assert failed and all(float(r["cost"]) == math.inf and float(r["score"]) == 0.0 for r in failed)
    summary = (out / "summary.md").read_text()
    assert "failed" in summary and "IQM" in summary
    assert summary.index("median J") < summary.index("worst max gap dev")  # tables lead with J
    for png in ("cost.png", "max_gap_dev.png", "max_carriage_acc.png", "performance_profile.png"):
        assert (out / png).stat().st_size > 10_000, png
    again = B.run_benchmark(tmp_path / "out2", quick=True, models=[str(m) for m in models], progress=False,
                            bootstrap_reps=300)
    assert (again / "aggregates.json").read_text() == (out / "aggregates.json").read_text()


def test_benchmark_bad_input_is_named_before_any_work(tmp_path):
    with pytest.raises(ParameterError, match="seeds"):
        B.run_benchmark(tmp_path / "o", quick=True, n_seeds=0)
    with pytest.raises(ParameterError, match="model"):
        B.run_benchmark(tmp_path / "o", quick=True, models=[str(tmp_path / "missing.zip")])
    assert not (tmp_path / "o").exists()


# =============================================================================================
# 4. one real quick benchmark, classic controllers only
# =============================================================================================
@pytest.mark.slow
def test_quick_benchmark_of_the_classic_controllers(tmp_path):
    """zn-pid (the paper's PID) does not cross MG-1 at 450 km/h; gap-pid crosses everywhere (measured)."""
    out = B.run_benchmark(tmp_path / "out", quick=True, with_shipped=False, progress=False, bootstrap_reps=200)
    agg = json.loads((out / "aggregates.json").read_text())
    assert {"zn-pid", "gap-pid"} <= set(agg)
    assert agg["gap-pid"]["iqm_score"] == 1.0
    assert 0.0 < agg["zn-pid"]["iqm_score"] < 0.05  # zn-pid's J is 20-300x gap-pid's
    with open(out / "episodes.csv", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    zn450 = [r for r in rows if r["controller"] == "zn-pid" and r["vehicle"] == "MG-1" and r["speed_kmh"] == "450.0"]
    assert zn450[0]["crossed"] == "False" and float(zn450[0]["cost"]) == math.inf and float(zn450[0]["score"]) == 0
    assert all(r["crossed"] == "True" for r in rows if r["controller"] == "gap-pid")


def test_benchmark_arguments_and_cli_entry(tmp_path, monkeypatch, capsys):
    """The options ``add_benchmark_arguments`` installs reach ``run_benchmark`` through ``cli_benchmark``."""
    import argparse

    monkeypatch.setattr(B, "evaluate", _fake_evaluate)
    monkeypatch.setattr(B, "CLASSIC_CONTROLLERS", ("zn-pid", "gap-pid"))  # fake episodes: lqr adds nothing
    models = [_fake_model(tmp_path / "runs" / f"ppo_seed{k}" / "best_model.zip", "ppo", k) for k in range(2)]
    parser = add_benchmark_arguments(argparse.ArgumentParser())
    args = parser.parse_args(["--quick", "--out", str(tmp_path / "o"), "--model", str(models[0]), "--model",
                              str(models[1]), "--seeds", "2", "--no-progress", "--bootstrap-reps", "100"])
    assert cli_commands.cmd_benchmark(args) == 0
    assert "IQM" in capsys.readouterr().out
    agg = json.loads((tmp_path / "o" / "aggregates.json").read_text())
    assert agg["ppo"]["n_runs"] == 2 and agg["ppo"]["bootstrap_reps"] == 100
    # several zips after one --model (a shell glob or brace expansion, as the README writes it) are the same list
    globbed = parser.parse_args(["--quick", "--out", str(tmp_path / "o"), "--model", str(models[0]), str(models[1])])
    assert globbed.model == args.model == [str(models[0]), str(models[1])]
    with open(tmp_path / "o" / "episodes.csv", encoding="utf-8") as handle:
        assert {r["seed"] for r in csv.DictReader(handle)} == {"0", "1"}


def test_benchmark_task_rough_reaches_every_episode_and_bad_task_is_named(tmp_path, monkeypatch, capsys):
    """``--task rough``: every evaluate call gets MaglevTwoSpanRough-v1's settings (over the plant
    randomisation of seeds >= 1); the summary names the task; an unknown task is refused before any work."""
    import argparse

    from maglev_env import ROUGH_V1_KWARGS

    seen = []

    def recording(spec, vehicles, speeds, seeds=(0,), env_kwargs=None, **kw):
        seen.append((spec, seeds[0], dict(env_kwargs or {})))
        return _fake_evaluate(spec, vehicles, speeds, seeds=seeds, env_kwargs=env_kwargs, **kw)

    monkeypatch.setattr(B, "evaluate", recording)
    monkeypatch.setattr(B, "CLASSIC_CONTROLLERS", ("zn-pid", "gap-pid"))  # fake episodes: lqr adds nothing
    monkeypatch.setattr(B, "collect_models", lambda *a, **k: [])  # the classic controllers only
    parser = add_benchmark_arguments(argparse.ArgumentParser())
    args = parser.parse_args(["--quick", "--out", str(tmp_path / "o"), "--seeds", "2", "--no-progress",
                              "--bootstrap-reps", "50", "--task", "rough"])
    assert cli_commands.cmd_benchmark(args) == 0
    assert seen and all(kw.items() >= ROUGH_V1_KWARGS.items() for _, _, kw in seen)
    assert all(("sensor_noise" in kw) == (seed > 0) for _, seed, kw in seen)
    summary = (tmp_path / "o" / "summary.md").read_text()
    assert "# Benchmark (rough task (MaglevTwoSpanRough-v1), quick:" in summary  # a title, not a parameter dump
    assert "> note: task rough: irregularity=medium, sensor_delay_steps=1, magnet_length_m=3.1" in summary
    with pytest.raises(ParameterError, match="task must be one of smooth, rough"):
        B.run_benchmark(tmp_path / "bad", quick=True, task="bumpy")
    assert not (tmp_path / "bad").exists()
    with pytest.raises(SystemExit):
        parser.parse_args(["--task", "bumpy"])


def test_reuse_takes_the_earlier_episodes_and_runs_only_the_new_jobs(tmp_path, monkeypatch):
    """``--reuse``: a benchmark plus one more model, with the first run's episodes.csv, evaluates only the new model
    and gives the same files as a full rerun; a file that is not an episodes.csv is refused before any work."""
    calls = []

    def counting(spec, *args, **kwargs):
        calls.append(spec)
        return _fake_evaluate(spec, *args, **kwargs)

    monkeypatch.setattr(B, "evaluate", counting)
    monkeypatch.setattr(B, "CLASSIC_CONTROLLERS", ("zn-pid", "gap-pid"))
    models = [_fake_model(tmp_path / "runs" / f"ppo_seed{k}" / "best_model.zip", "ppo", k) for k in range(3)]
    first = B.run_benchmark(tmp_path / "first", quick=True, models=[str(m) for m in models[:2]], progress=False,
                            bootstrap_reps=300)
    calls.clear()
    reused = B.run_benchmark(tmp_path / "reused", quick=True, models=[str(m) for m in models], progress=False,
                             bootstrap_reps=300, reuse=first / "episodes.csv")
    assert calls == [str(models[2])] * 2  # one plant seed (quick): the new model's single job, one call per vehicle
    full = B.run_benchmark(tmp_path / "full", quick=True, models=[str(m) for m in models], progress=False,
                           bootstrap_reps=300)
    assert (reused / "episodes.csv").read_text() == (full / "episodes.csv").read_text()
    assert (reused / "aggregates.json").read_text() == (full / "aggregates.json").read_text()
    assert "episodes taken from" in (reused / "summary.md").read_text()
    # another task's rows are not taken
    calls.clear()
    B.run_benchmark(tmp_path / "rough", quick=True, models=[str(models[0])], progress=False, bootstrap_reps=300,
                    reuse=first / "episodes.csv", task="rough")
    assert len(calls) == 3 * 2   # three jobs, one call per vehicle
    (tmp_path / "bad.csv").write_text("a,b\n1,2\n")
    calls.clear()
    for bad in (tmp_path / "bad.csv", tmp_path / "missing.csv"):
        with pytest.raises(ParameterError, match="--reuse"):
            B.run_benchmark(tmp_path / "o", quick=True, models=[str(models[0])], progress=False, reuse=bad)
    assert not calls and not (tmp_path / "o").exists()


def test_a_shipped_rough_policy_runs_only_on_its_task_and_a_smooth_one_on_every_task(tmp_path, monkeypatch):
    """The benchmark's shipped set per task: a policy trained for MaglevTwoSpanRough-v1 (the memory policy) is not
    run on the smooth task, whose observations it never saw; a smooth-trained one is run on every task."""
    from agents.benchmark import models as M

    for stem, env_id in (("smooth_policy", "MaglevTwoSpan-v0"), ("rough_policy", "MaglevTwoSpanRough-v1"),
                         ("no_env_id", None)):
        (tmp_path / f"{stem}.zip").write_bytes(b"zip")
        meta = {"algo": "ppo", "env_kwargs": {}} if env_id is None else {"algo": "ppo", "env_id": env_id}
        (tmp_path / f"{stem}.json").write_text(json.dumps(meta))
    monkeypatch.setattr(M, "PRETRAINED_DIR", tmp_path)
    names = {task: [p.stem for p in M.shipped_models(task)] for task in ("smooth", "rough", "rough-v1", "rough-v0")}
    assert names["smooth"] == ["no_env_id", "smooth_policy"]
    assert names["rough"] == names["rough-v1"] == ["no_env_id", "rough_policy", "smooth_policy"]
    assert names["rough-v0"] == ["no_env_id", "smooth_policy"]
    assert len(M.shipped_models()) == 3


def test_a_controller_failing_most_crossings_is_written_as_null_not_a_crash(tmp_path, monkeypatch):
    """A controller that fails more than half its crossings has an infinite median J / J_oracle (rough-v0's quick
    benchmark: zn-pid). aggregates.json is strict JSON: such a value is written as null, not refused after the run."""
    def fake(spec, vehicles, speeds, seeds=(0,), env_kwargs=None, task="smooth", **kw):
        name = "lqr" if spec == "oracle" else spec          # the ceiling: J 0.08, below gap-pid's 0.1
        episodes, _ = _fake_evaluate(name, vehicles, speeds, seeds, env_kwargs, task)
        if spec == "zn-pid":
            for e in episodes:
                if e["speed_kmh"] >= 200.0:
                    e.update(crossed=False, end="contact", cost=math.inf)
        return episodes, None

    monkeypatch.setattr(B, "evaluate", fake)
    monkeypatch.setattr(B, "CLASSIC_CONTROLLERS", ("zn-pid", "gap-pid", "oracle"))
    out = B.run_benchmark(tmp_path / "out", quick=True, with_shipped=False, progress=False, bootstrap_reps=50)
    text = (out / "aggregates.json").read_text()
    agg = json.loads(text)
    assert "Infinity" not in text and "NaN" not in text
    assert agg["zn-pid"]["ceiling"]["median_j_over_oracle"] is None          # inf: most crossings failed
    assert agg["gap-pid"]["ceiling"]["median_j_over_oracle"] == pytest.approx(0.1 / 0.08)
