"""Distillation from the privileged oracle (agents/training/distill.py) and the shipped distilled policies."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
torch = pytest.importorskip("torch")

from agents.evaluation import evaluate  # noqa: E402
from agents.training.distill import DistillConfig, Student, fit, make_ppo, rollout  # noqa: E402

PRETRAINED = Path(__file__).resolve().parents[3] / "agents" / "pretrained"


@pytest.fixture(autouse=True)
def _one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _mse(student, data):
    return float(np.mean((student.residual(data["x"]) - data["y"]) ** 2))


def test_tiny_distillation_fits_the_teacher_on_held_out_states():
    """A few passes over two teacher-driven crossings lower the residual's error to the oracle's correction on a
    crossing at a speed it has not seen, and the untrained residual starts as (almost) zero, i.e. as lqr."""
    torch.manual_seed(0)
    cfg = DistillConfig(seed=0, vehicles=("MG-2",))
    model, _ = make_ppo(cfg, 0)
    train = rollout("MG-2", [390.0, 440.0], [1, 2], None, 1.0, 1.0, {})
    held = rollout("MG-2", [415.0], [3], None, 1.0, 1.0, {})
    student = Student(model, train["x"].mean(0).astype(np.float64),
                      np.maximum(train["x"].var(0).astype(np.float64), 1e-4))
    assert np.max(np.abs(student.residual(held["x"]))) < 0.1   # SB3's action layer starts near zero
    before = _mse(student, held)
    fit(student, train["x"], train["y"], epochs=30, batch_size=256, lr=1e-3, rng=np.random.default_rng(0))
    after = _mse(student, held)
    assert after < 0.5 * before, (before, after)


def test_dagger_lowers_the_students_cost():
    """Two DAgger iterations on one vehicle and a narrow speed band: J of the student at a held-out speed falls
    below its untrained start (lqr's J)."""
    torch.manual_seed(0)
    cfg = DistillConfig(seed=0, vehicles=("MG-2",))
    model, _ = make_ppo(cfg, 0)
    speeds, held = [400.0, 420.0, 440.0, 450.0], [430.0]
    start = rollout("MG-2", held, [7], None, 1.0, 0.0, {})["cost"][0]
    data = rollout("MG-2", speeds, [1, 2, 3, 4], None, 1.0, 1.0, {})
    student = Student(model, data["x"].mean(0).astype(np.float64),
                      np.maximum(data["x"].var(0).astype(np.float64), 1e-4))
    X, Y = [data["x"]], [data["y"]]
    rng = np.random.default_rng(0)
    for it in range(3):
        fit(student, np.concatenate(X), np.concatenate(Y), epochs=10, batch_size=256, lr=1e-3, rng=rng)
        if it < 2:
            d = rollout("MG-2", speeds, [11 + it, 12 + it, 13 + it, 14 + it], student, 1.0, 0.0, {})
            X.append(d["x"])
            Y.append(d["y"])
    after = rollout("MG-2", held, [7], student, 1.0, 0.0, {})["cost"][0]
    assert np.isfinite(after) and after < start, (start, after)


SHIPPED = [p for p in sorted(PRETRAINED.glob("distilled_*.zip"))]


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_shipped_distilled_policy_loads_and_crosses(path):
    """Each shipped distilled policy loads through the harness unchanged (JSON, statistics) and crosses at the
    held-out speeds; the residual one on lqr closes at least half the gap from lqr to the oracle there, the plain
    one is at most gap-pid's J."""
    speeds = [137.0, 421.0]
    eps, _ = evaluate(str(path), ["MG-1", "MG-2"], speeds)
    assert all(e["crossed"] for e in eps)
    J = {(e["vehicle"], e["speed_kmh"]): e["cost"] for e in eps}
    if "residual" in path.stem:
        lqr, _ = evaluate("lqr", ["MG-1", "MG-2"], speeds)
        oracle, _ = evaluate("oracle", ["MG-1", "MG-2"], speeds)
        for a, b in zip(lqr, oracle):
            key = (a["vehicle"], a["speed_kmh"])
            assert J[key] <= 0.5 * (a["cost"] + b["cost"]), (key, J[key], a["cost"], b["cost"])
    else:
        ref, _ = evaluate("gap-pid", ["MG-1", "MG-2"], speeds)
        for a in ref:
            key = (a["vehicle"], a["speed_kmh"])
            assert J[key] <= a["cost"], (key, J[key], a["cost"])


def test_maglev_distill_options_match_the_config_and_refuse_bad_values_before_work(tmp_path, capsys):
    """``maglev distill``'s defaults are DistillConfig's; a bad value exits 2 in one line and creates nothing."""
    import argparse

    from agents.cli import main
    from agents.cli.parser import add_distill_arguments

    args = add_distill_arguments(argparse.ArgumentParser()).parse_args(["--out", "x"])
    for option, field_name in (("iterations", "iterations"), ("speeds_per_vehicle", "speeds_per_vehicle"),
                               ("scale", "scale"), ("epochs", "epochs"), ("lr", "learning_rate"),
                               ("teacher_effort", "teacher_effort"), ("beta_decay", "beta_decay"),
                               ("action_noise", "action_noise"), ("seed", "seed"), ("select", "select")):
        assert getattr(args, option) == getattr(DistillConfig, field_name), option
    (tmp_path / "a_file").write_text("")
    for bad, needle in ((["--seed", "-1"], "seed"), (["--iterations", "0"], "iterations"),
                        (["--scale", "nan"], "scale"), (["--teacher-effort", "-1"], "teacher_effort"),
                        (["--beta-decay", "2"], "beta_decay"), (["--task", "bumpy"], "task")):
        out = tmp_path / "run"
        assert main(["distill", *bad, "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0] and "Traceback" not in err[0]
        assert not out.exists()
    assert main(["distill", "--out", str(tmp_path / "a_file")]) == 2
    assert "--out" in capsys.readouterr().err


@pytest.mark.slow
def test_short_training_of_the_from_scratch_recipe_lowers_J():
    """Result 1's recipe (a plain policy on the 10 sensor channels: no classic base, no residual; DAgger from the
    oracle with a decaying teacher share and DART noise), trained briefly on one vehicle and a narrow speed band:
    the untrained net (the voltage action ~0, i.e. V = V0 open loop, unstable) does not cross at a held-out speed,
    the trained one crosses it with J within 10 % of gap-pid's there (measured: 0.157 against gap-pid's 0.173; five
    DAgger fits, ~25 s)."""
    torch.manual_seed(0)
    cfg = DistillConfig(seed=0, vehicles=("MG-2",), base=None, privileged_obs=False, beta_decay=0.5,
                        action_noise=0.05)
    model, _ = make_ppo(cfg, 0)
    speeds, held = [400.0, 420.0, 440.0, 450.0], [430.0]
    kw = dict(base_name=None, privileged_obs=False)
    data = rollout("MG-2", speeds, [1, 2, 3, 4], None, 1.0, 1.0, {}, **kw)
    student = Student(model, data["x"].mean(0).astype(np.float64),
                      np.maximum(data["x"].var(0).astype(np.float64), 1e-4))
    start = rollout("MG-2", held, [7], student, 1.0, 0.0, {}, **kw)["cost"][0]
    X, Y = [data["x"]], [data["y"]]
    rng = np.random.default_rng(0)
    for it in range(5):
        fit(student, np.concatenate(X), np.concatenate(Y), epochs=30, batch_size=256, lr=1e-3, rng=rng)
        if it < 4:
            d = rollout("MG-2", speeds, [11 + it, 12 + it, 13 + it, 14 + it], student, 1.0, 0.5 ** (it + 1), {},
                        noise=0.05, rng=rng, **kw)
            X.append(d["x"])
            Y.append(d["y"])
    after = rollout("MG-2", held, [7], student, 1.0, 0.0, {}, **kw)["cost"][0]
    ref, _ = evaluate("gap-pid", ["MG-2"], held)
    assert not np.isfinite(start), start
    assert np.isfinite(after) and after <= 1.1 * ref[0]["cost"], (start, after, ref[0]["cost"])
