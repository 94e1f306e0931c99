"""The command line's one error boundary, legal values that used to crash, the env's state.

Each test states its independent reference: a closed form (mode frequencies, step counts and bytes), the
physics itself (Kp = 0 crossing), or the state before a refused call.
"""
from __future__ import annotations

import argparse
import math
import os

import numpy as np
import pytest

import maglev_env.tuning  # noqa: F401  (binds the real solver.simulate before any test patches it)
from agents import cli
from agents.cli import commands
from maglev_env import modes as M
from maglev_env.env import MaglevTwoSpanEnv
from maglev_env.params import load_guideway
from maglev_env.vector_env import MaglevTwoSpanVectorEnv


def _run(capsys, *argv):
    rc = cli.main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def _one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("maglev: error: "), err
    assert "Traceback" not in err
    return lines[0]


# ---- the error boundary ---------------------------------------------------------------------------------
def test_a_bug_exits_1_with_one_line_and_the_traceback_only_under_debug(capsys, monkeypatch):
    def broken(args):
        raise RuntimeError("boom")

    monkeypatch.setattr(commands, "cmd_modes", broken)
    rc, _, err = _run(capsys, "modes")
    assert rc == 1 and err.strip().count("\n") == 0
    assert "RuntimeError: boom" in err and "rerun with --debug" in err
    for argv in (["--debug", "modes"], ["modes", "--debug"]):
        rc, _, err = _run(capsys, *argv)
        assert rc == 1 and "Traceback (most recent call last)" in err


def test_keyboard_interrupt_exits_130(capsys, monkeypatch):
    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(commands, "cmd_modes", interrupted)
    assert _run(capsys, "modes")[0] == 130


def test_expected_failures_are_one_line_and_exit_2(capsys, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("span_length_m: 35\nflexural_rigidity_Nm2: [1\n")
    rc, _, err = _run(capsys, "modes", "--guideway", str(bad))
    line = _one_error_line(err)
    assert rc == 2 and str(bad) in line and "line 3" in line  # the scanner reports the end of the open list
    rc, _, err = _run(capsys, "modes", "--guideway", str(tmp_path))
    assert rc == 2 and str(tmp_path) in _one_error_line(err)
    rc, _, err = _run(capsys, "--debug", "modes", "--n", "0")
    assert rc == 2 and "Traceback" in err and err.strip().splitlines()[-1].startswith("maglev: error: n must be")


@pytest.mark.parametrize("kind", ["parent_is_file", "is_dir", "empty"])
def test_output_paths_are_checked_before_the_run(capsys, tmp_path, monkeypatch, kind):
    import maglev_env.solver as solver

    monkeypatch.setattr(solver, "simulate", lambda *a, **k: pytest.fail("simulated before checking --out"))
    (tmp_path / "f").write_text("x")
    out = {"parent_is_file": str(tmp_path / "f" / "run.csv"), "is_dir": str(tmp_path), "empty": ""}[kind]
    rc, _, err = _run(capsys, "simulate", "--kp", "20", "--out", out)
    assert rc == 2 and "--out" in _one_error_line(err)
    rc, _, err = _run(capsys, "evaluate", "--controller", "gap-pid", "--trace", out)
    assert rc == 2 and "--trace" in _one_error_line(err)
    if kind != "is_dir":
        for cmd in ("benchmark", "reproduce"):
            rc, _, err = _run(capsys, cmd, "--out", str(tmp_path / "f") if kind == "parent_is_file" else out)
            assert rc == 2 and "--out" in _one_error_line(err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f"]  # nothing created


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_a_folder_that_is_not_writable_is_refused(capsys, tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        rc, _, err = _run(capsys, "simulate", "--kp", "20", "--out", str(locked / "a.csv"))
        assert rc == 2 and "not writable" in _one_error_line(err)
    finally:
        locked.chmod(0o700)


def test_benchmark_writes_all_or_nothing(tmp_path, monkeypatch):
    from agents.benchmark import run as B

    monkeypatch.setattr(B, "QUICK_KMH", [150.0])
    monkeypatch.setattr(B, "VEHICLES", ("MG-2",))
    monkeypatch.setattr(B, "CLASSIC_CONTROLLERS", ("zn-pid", "gap-pid"))  # lqr left out of this test

    def failing_profile(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(B, "plot_performance_profile", failing_profile)
    out = tmp_path / "bench"
    with pytest.raises(OSError):
        B.run_benchmark(out, quick=True, with_shipped=False, progress=False, bootstrap_reps=50)
    # the episodes ran and four files were already written when the last one failed: none may be left
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == []


# ---- legal values that crashed ---------------------------------------------------------------------------
def test_modes_up_to_500_match_the_asymptotic_closed_form(capsys):
    rc, out, err = _run(capsys, "modes", "--n", "500", "--json")
    assert rc == 0, err
    g = load_guideway()
    md = M.guideway_modes(g, 500)
    c = math.sqrt(g.flexural_rigidity_Nm2 / g.mass_per_length_kg_m) * (math.pi / g.span_length_m) ** 2
    sym = md.kind == M.KIND_SYMMETRIC
    # tan(a) = tanh(a) -> a = (k + 1/4) pi once tanh(a) = 1 to double precision (k >= 12)
    k = np.floor(md.lam[sym])
    big = k >= 12
    np.testing.assert_allclose(md.lam[sym][big], k[big] + 0.25, rtol=0, atol=1e-13)
    np.testing.assert_allclose(md.omega_rad_s, md.lam ** 2 * c, rtol=1e-12)
    assert md.lam[-1] >= 226  # beyond where sinh(lambda pi) overflows (a > 710)
    # the highest modes satisfy the supports' phi = 0 and Eq. 24's int phi^2 dx = L (1 - kappa^2) by quadrature
    L = g.span_length_m
    x = np.linspace(0.0, 2 * L, 400_001)
    top = M.Modes(*(getattr(md, f)[-4:] if isinstance(getattr(md, f), np.ndarray) else getattr(md, f)
                    for f in ("kind", "lam", "kappa", "wavenumber_per_m", "omega_rad_s", "norm_m", "span_length_m",
                              "length_m", "mass_per_length_kg_m", "damping_Ns_m2")))
    phi = top.shape(x)
    assert np.isfinite(phi).all()
    np.testing.assert_allclose(top.shape(np.array([0.0, L, 2 * L])), 0.0, atol=1e-9)
    np.testing.assert_allclose(np.trapezoid(phi ** 2, x, axis=1), top.norm_m, rtol=1e-6)


@pytest.mark.parametrize("lam", [1.2498763, 2.25, 5.25, 40.25])
def test_kappa_in_exponential_form_equals_sin_over_sinh(lam):
    a = lam * math.pi
    assert M.kappa_of(a) == pytest.approx(math.sin(a) / math.sinh(a), rel=1e-13)


@pytest.mark.parametrize("vehicle,speed", [("MG-2", 600.0), ("MG-1", 960.0)])
def test_tune_above_the_scan_reports_no_critical_gain(vehicle, speed):
    from maglev_env.solver import simulate
    from maglev_env.tuning import ZERO_GAIN_CROSSES, tune

    # the reference: with Kp = 0 (no feedback) the vehicle crosses at this speed, so no K_cr > 0 exists
    free = simulate(vehicle, speed, (0.0, 0.0, 0.0))
    assert free.status == "crossed" and free.summary["min_gap"] > 0.0
    r = tune(vehicle, speed)
    assert not r.feasible and r.reason == ZERO_GAIN_CROSSES and math.isnan(r.K_cr)


def test_tune_cli_at_a_speed_with_no_critical_gain_is_a_refusal_not_a_traceback(capsys):
    """A speed at which the vehicle crosses with Kp = 0 is bad input (issue 33): exit 2 before the search, one line
    naming the speeds the vehicle can be tuned at (the library's tune still reports it as infeasible, above)."""
    for argv in (("--speed-kmh", "300,600"), ("--speed-kmh", "600", "--json")):
        rc, out, err = _run(capsys, "tune", "--vehicle", "MG-2", *argv)
        line = _one_error_line(err)
        assert rc == 2 and out == "" and "MG-2 at 600 km/h crosses with Kp = 0" in line and "tuned at: below" in line


@pytest.mark.parametrize("argv,gib", [
    (["simulate", "--kp", "20", "--dt", "1e-9", "--out", "{tmp}/a.csv"], 70.0 / (150 / 3.6 * 1e-9)),
    (["simulate", "--kp", "20", "--speed-kmh", "0.001", "--out", "{tmp}/a.csv"], 70.0 / (0.001 / 3.6 * 1e-3)),
    (["tune", "--speed-kmh", "0.001"], 70.0 / (0.001 / 3.6 * 1e-3)),
])
def test_memory_is_estimated_and_refused_before_allocating(capsys, tmp_path, argv, gib):
    rc, _, err = _run(capsys, *[a.replace("{tmp}", str(tmp_path)) for a in argv])
    line = _one_error_line(err)
    expected = (math.ceil(gib - 1e-9) + 1) * 20 * 8 / 1024 ** 3  # steps x 20 channels x 8 bytes
    assert rc == 2 and f"{expected:,.1f} GiB" in line and "4 GiB" in line
    assert not (tmp_path / "a.csv").exists()


def test_evaluate_trace_memory_is_estimated_first(capsys, tmp_path):
    rc, _, err = _run(capsys, "evaluate", "--controller", "gap-pid", "--speed-kmh", "0.001", "--trace",
                      str(tmp_path / "t.csv"))
    expected = (math.ceil(70.0 / (0.001 / 3.6 * 1e-3) - 1e-9) + 1) * 12 * 8 / 1024 ** 3  # 12 CSV columns
    assert rc == 2 and f"{expected:,.1f} GiB" in _one_error_line(err)


def test_evaluate_negative_seed_is_our_message(capsys):
    rc, _, err = _run(capsys, "evaluate", "--controller", "gap-pid", "--seed", "-1")
    assert rc == 2 and "seed must be in [0," in _one_error_line(err)


# ---- help -----------------------------------------------------------------------------------------------
def test_every_option_has_help_with_its_default():
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    missing = []
    for name, sp in sub.choices.items():
        fmt = sp._get_formatter()
        for action in sp._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            text = fmt._get_help_string(action) if action.help else ""
            if not text or not (action.required or "default" in text.lower()):
                missing.append(f"{name} {action.option_strings}")
    assert missing == []


def test_help_shows_the_defaults(capsys):
    with pytest.raises(SystemExit):
        cli.build_parser().parse_args(["modes", "--help"])
    assert "(default: 12)" in capsys.readouterr().out


# ---- the env's state ------------------------------------------------------------------------------------
def test_long_control_period_never_ends_crossed_and_lost():
    # one 1 s control period at 300 km/h covers 83 m > 2L = 70 m: the loss must be caught inside it
    env = MaglevTwoSpanEnv(control_substeps=1000, speed_kmh=300.0, vehicle="MG-1")
    env.reset(seed=0)
    _, _, terminated, _, info = env.step(np.array([-1.0], dtype=np.float32))
    assert terminated and info["lost_levitation"] and not info["crossed"]
    h0 = 0.01
    # stopped at the first 1 ms step past 3 h0: the gap grows well under 1 mm per step there
    assert 3 * h0 <= info["gap_m"] < 3 * h0 + 1e-3
    assert info["x_m"] < 70.0


def test_vector_reset_with_one_bad_value_changes_nothing():
    venv = MaglevTwoSpanVectorEnv(num_envs=3)
    venv.reset(seed=7)
    before_speed = venv.core.speed_kmh.copy()
    before_state = [r.bit_generator.state for r in venv.rngs]
    with pytest.raises(ValueError, match="speed_kmh"):
        venv.reset(seed=99, options={"speed_kmh": [200.0, 300.0, -1.0]})
    np.testing.assert_array_equal(venv.core.speed_kmh, before_speed)
    assert [r.bit_generator.state for r in venv.rngs] == before_state


@pytest.mark.parametrize("kwargs,name", [({"vehicle": {}}, "vehicle"), ({"vehicle": [["MG-1"]]}, "vehicle"),
                                         ({"guideway": 5}, "guideway"), ({"speed_schedule": "123"}, "speed_schedule")])
def test_env_arguments_are_named(kwargs, name):
    with pytest.raises(ValueError, match=name):
        MaglevTwoSpanEnv(**kwargs)


def test_reset_and_step_refuse_wrong_types():
    env = MaglevTwoSpanEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="options"):
        env.reset(options=5)
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=-1)
    for action in ("0.5", 0.5 + 0.1j, [True]):
        with pytest.raises(TypeError, match="action"):
            env.step(action)
    venv = MaglevTwoSpanVectorEnv(num_envs=2)
    with pytest.raises(ValueError, match="seed"):
        venv.reset(seed=1.5)
