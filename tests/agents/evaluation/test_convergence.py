"""Solver non-convergence is visible in evaluations (issue 33, item 6): every episode says whether each of its
solver steps met the tolerance (``solver_converged``), ``maglev evaluate`` and the benchmark's summary count the
episodes where one did not."""
from __future__ import annotations

import json

import pytest

import maglev_env.core as core
from agents.benchmark import run as B
from agents.cli.main import main
from agents.evaluation import evaluate
from agents.evaluation.report import format_table


@pytest.fixture
def starved_solver(monkeypatch):
    """The env's Newmark iteration held to 1 iteration at an unreachable tolerance: no step converges."""
    original = core.load_solver
    monkeypatch.setattr(core, "load_solver", lambda *a, **kw: original(*a, **{**kw, "tolerance": 1e-300,
                                                                              "max_iterations": 1}))


def test_an_episode_says_whether_its_solver_converged(monkeypatch):
    (ok,), _ = evaluate("gap-pid", ["MG-1"], [450.0])
    assert ok["solver_converged"] is True
    assert "did not converge" not in format_table([ok])
    original = core.load_solver
    monkeypatch.setattr(core, "load_solver", lambda *a, **kw: original(*a, **{**kw, "tolerance": 1e-300,
                                                                              "max_iterations": 1}))
    (bad,), _ = evaluate("gap-pid", ["MG-1"], [450.0])
    assert bad["solver_converged"] is False
    assert {k: v for k, v in bad.items() if k != "solver_converged"}.keys() == {
        k for k in ok if k != "solver_converged"}  # the other columns are as before
    assert "solver: 1 of 1 episodes had a step that did not converge" in format_table([bad])


def test_maglev_evaluate_counts_the_unconverged_episodes(starved_solver, capsys):
    assert main(["evaluate", "--controller", "gap-pid", "--speed-kmh", "450", "--json"]) == 0
    captured = capsys.readouterr()
    (episode,) = json.loads(captured.out)["episodes"]
    assert episode["solver_converged"] is False
    assert "1 of 1 episodes had a step that did not converge" in captured.err


def test_the_benchmark_summary_counts_the_unconverged_episodes():
    rows = [{"controller": "lqr", "vehicle": "MG-1", "speed_kmh": 450.0, "solver_converged": False},
            {"controller": "lqr", "vehicle": "MG-1", "speed_kmh": 400.0, "solver_converged": True},
            {"controller": "gap-pid", "vehicle": "MG-2", "speed_kmh": 100.0, "solver_converged": None}]
    note = B._convergence_note(rows)
    assert note.startswith("solver: 1 of 2 episodes had a step that did not converge") and "lqr MG-1 450 km/h" in note
    assert "1 episodes do not say" in note
    assert B._convergence_note(rows[1:2]) == "solver: every step of the 1 episodes converged"
    assert "solver_converged" in B.CSV_KEYS
