"""Fuzz test of the ``maglev`` command line and the env's arguments, reset options and actions.

Command line: every option of every command gets fixed hostile values (empty, blanks, words, nan, inf, 1e308,
1e999, -0.0, negative, huge, unicode, NUL, lists and dicts as text, comma lists, wrong vehicle names, paths whose
parent is a file, folders where a file is wanted, missing or malformed YAML files) and seeded random ones
(numbers over 640 decades with either sign, random unicode words). Each value's validity is decided here, from
the documented domain of the option (an independent predicate, not the code under test). The work each command
would do is replaced by a sentinel that raises ``Reached``: a valid value must get there, every invalid one must
be refused before it with exit status 2, exactly one line ``maglev: error: ...`` on stderr naming the option (or
the file), no traceback, and nothing created on disk.

Env: hostile constructor arguments, reset options, seeds and actions must raise ValueError or TypeError whose
message names the argument (no other exception type, no NaN in an observation).
"""
from __future__ import annotations

import math
import random
from pathlib import Path

import numpy as np
import pytest

import agents.benchmark.run
import agents.evaluation
import agents.evaluation.paper_figures
import agents.sweep
import agents.training  # noqa: F401  (the sentinels below patch attributes of these modules)
import maglev_env.solver
import maglev_env.tuning
from agents import cli
from maglev_env.env import MaglevTwoSpanEnv
from maglev_env.params import CONFIG_DIR
from maglev_env.vector_env import MaglevTwoSpanVectorEnv

sb3_utils = pytest.importorskip("stable_baselines3.common.utils")  # train's sentinel (a dev dependency)

SEED = 20261214
N_RANDOM = 6  # seeded random values per option, beside the fixed hostile ones

HOSTILE = ["", " ", "abc", "nan", "NaN", "-nan", "inf", "-inf", "Infinity", "1e308", "-1e308", "1e999", "-1e999",
           "-1", "0", "-0.0", "0.0", "1", "2.5", "1e-300", "5e-324", "None", "True", "[1, 2]", "{}", "{'a': 1}",
           "1,2", ",", ",,", "MG-1", "MG-3", "mg-1", "MG-1,MG-2", "MG-1,,MG-2", "é", "日本語", "\u202e12", "9" * 400,
           "0x10", "1_000", " 5 ", "+3", "١٢", "1e3", "450", "500", "501", "1000", "1000.0001", "2147483647",
           "2147483648", "4294957295", "4294957296"]


class Reached(BaseException):
    """Raised where a command would start its work: the arguments were accepted."""


def _reached(*args, **kwargs):
    raise Reached


# ---- independent predicates of the documented domains ---------------------------------------------------
def _float(text):
    try:
        return float(text)
    except ValueError:
        return None


def _int(text):
    try:
        return int(text)
    except ValueError:
        return None


def real_in(lo, hi, lo_closed=False):
    def ok(text):
        x = _float(text)
        return x is not None and math.isfinite(x) and (x >= lo if lo_closed else x > lo) and x <= hi
    return ok


def int_in(lo, hi):
    def ok(text):
        x = _int(text)
        return x is not None and lo <= x <= hi
    return ok


def names(allowed, exactly_one=False):
    def ok(text):
        parts = [p.strip() for p in text.split(",") if p.strip()]
        return bool(parts) and all(p in allowed for p in parts) and (len(parts) == 1 or not exactly_one)
    return ok


def speeds(exactly_one=False):
    def ok(text):
        parts = [p for p in text.split(",") if p.strip()]
        good = real_in(0.0, 1000.0)
        return bool(parts) and all(good(p) for p in parts) and (len(parts) == 1 or not exactly_one)
    return ok


VEHICLES = {"MG-1", "MG-2"}


def _random_values(rng: random.Random) -> list[str]:
    out = []
    for _ in range(N_RANDOM):
        kind = rng.randrange(4)
        if kind == 0:
            out.append(repr(rng.choice([-1, 1]) * 10 ** rng.uniform(-320, 320)))
        elif kind == 1:
            out.append(str(rng.randint(-10 ** 12, 10 ** 12)))
        elif kind == 2:
            out.append(str(rng.uniform(-5, 1100)))
        else:
            chars = [chr(rng.choice([rng.randrange(32, 127), rng.randrange(0xA0, 0xD7FF)])) for _ in range(rng.randint(1, 8))]
            out.append("".join(chars))
    return out


# ---- the commands: base argv (valid), options with their predicate (numbers) or path table -----------------
def _paths(tmp: Path) -> dict:
    """Named paths in ``tmp``; the YAML files are the shipped guideway with one fault each."""
    (tmp / "afile").write_text("x\n")
    good = (CONFIG_DIR / "guideway.yaml").read_text()
    (tmp / "good.yaml").write_text(good)
    (tmp / "syntax.yaml").write_text(good + "oops: [1\n")
    (tmp / "list.yaml").write_text("- 1\n- 2\n")
    (tmp / "unknown.yaml").write_text(good + "colour: blue\n")
    (tmp / "negative.yaml").write_text(good.replace("35", "-35", 1))
    (tmp / "latin1.yaml").write_bytes(b"span_length_m: \xe9\xff\n")
    (tmp / "model.txt").write_text("not a model\n")
    (tmp / "adir").mkdir()
    return {"file": tmp / "afile", "dir": tmp / "adir", "good_yaml": tmp / "good.yaml"}


def _path_cases(tmp: Path, kind: str) -> list[tuple[str, bool]]:
    """(value, valid) for an output path (kind 'out_file'/'out_dir') or an input YAML ('yaml')."""
    common = [("", False), ("   ", False), (str(tmp / "afile" / "x"), False), (str(tmp / "afile" / "a" / "b"), False),
              ("bad\0name", False)]
    if kind == "out_file":
        return common + [(str(tmp / "adir"), False), (str(tmp / "new.csv"), True), (str(tmp / "n1" / "n2" / "x.csv"), True),
                         (str(tmp / "日本.csv"), True)]
    if kind == "out_dir":
        return common + [(str(tmp / "afile"), False), (str(tmp / "newdir"), True), (str(tmp / "adir"), True)]
    return [("", False), (str(tmp / "missing.yaml"), False), (str(tmp / "adir"), False), (str(tmp / "syntax.yaml"), False),
            (str(tmp / "list.yaml"), False), (str(tmp / "unknown.yaml"), False), (str(tmp / "negative.yaml"), False),
            (str(tmp / "latin1.yaml"), False), (str(tmp / "afile"), False), (str(tmp / "good.yaml"), True), ("bad\0", False)]


def _commands(tmp: Path) -> dict:
    dt, modes, h0 = real_in(0.0, 0.1), int_in(1, 200), real_in(0.0, 1.0)
    gain = real_in(0.0, math.inf, lo_closed=True)
    physics = {"--dt": dt, "--modes": modes, "--h0": h0, "--guideway": "yaml"}
    seed32 = int_in(0, 2 ** 32 - 1 - 10_000)
    return {
        "modes": (["modes"], {"--n": int_in(1, 500), "--guideway": "yaml"}),
        "simulate": (["simulate", "--kp", "20", "--out", str(tmp / "s.csv")],
                     {"--vehicle": names(VEHICLES, True), "--speed-kmh": speeds(True), "--kp": gain, "--ki": gain,
                      "--kd": gain, "--out": "out_file", **physics}),
        "tune": (["tune"], {"--vehicle": names(VEHICLES), "--speed-kmh": speeds(), **physics}),
        "evaluate": (["evaluate", "--controller", "paper-pid", "--kp", "20"],
                     {"--kp": gain, "--ki": gain, "--kd": gain, "--vehicle": names(VEHICLES), "--speed-kmh": speeds(),
                      "--seed": int_in(0, 2 ** 31 - 1), "--trace": "out_file",
                      "--controller": lambda t: t == "paper-pid"}),
        "evaluate-classic": (["evaluate", "--controller", "gap-pid"],
                             {"--controller": lambda t: t in ("paper-pid", "zn-pid", "gap-pid", "lqr") and t != "paper-pid",
                              "--kp": lambda t: False}),  # gains only apply to paper-pid
        "train": (["train", "--algo", "ppo", "--out", str(tmp / "t")],
                  {"--algo": lambda t: t in ("ppo", "sac", "td3"), "--timesteps": int_in(1, 10 ** 12),
                   "--seed": seed32, "--checkpoint-freq": int_in(1, 10 ** 12), "--out": "out_dir", "--config": "config"}),
        "benchmark": (["benchmark", "--quick", "--out", str(tmp / "b")],
                      {"--seeds": int_in(1, 1000), "--bootstrap-reps": int_in(1, 10 ** 7), "--out": "out_dir",
                       "--model": "model", "--sweep": "sweepdir"}),
        "reproduce": (["reproduce", "--out", str(tmp / "r")], {"--out": "out_dir"}),
        "sweep": (["sweep", "--seeds", "0-1", "--out", str(tmp / "sw")],
                  {"--workers": int_in(1, 1024), "--heartbeat-s": lambda t: _float(t) is not None and 0 < _float(t) < math.inf,
                   "--n-eval-speeds": int_in(1, 10 ** 6), "--n-envs": int_in(1, 4096),
                   "--timesteps": int_in(1, 10 ** 12), "--out": "out_dir"}),
        "sweep-hpo": (["sweep", "--out", str(tmp / "sw")], {"--trials": int_in(1, 10 ** 6)}),
    }


def _cases(tmp: Path):
    rng = random.Random(SEED)
    for command, (base, options) in _commands(tmp).items():
        for option, rule in options.items():
            if callable(rule):
                values = [(v, bool(rule(v))) for v in HOSTILE + _random_values(rng)]
            elif rule == "config":
                values = [(v, ok) for v, ok in _path_cases(tmp, "yaml") if not ok]
            elif rule == "model":
                values = [(str(tmp / "missing.zip"), False), (str(tmp / "model.txt"), False),
                          (str(tmp / "adir"), False), ("", False)]
            elif rule == "sweepdir":
                values = [(str(tmp / "missing"), False), (str(tmp / "afile"), False), ("", False)]
            else:
                values = _path_cases(tmp, rule)
            for value, ok in values:
                yield command, base, option, value, ok


def _named(line: str, option: str, value: str) -> bool:
    """Whether the error line names the option (any spelling) or, for a path, the file."""
    low = line.lower()
    bare = option.lstrip("-")
    spellings = {bare, bare.replace("-", "_"), option}
    extra = {"--modes": {"n_modes"}, "--h0": {"nominal_gap"}, "--dt": {"time_step"}, "--guideway": {"yaml"},
             "--seeds": {"seed"}, "--checkpoint-freq": {"checkpoint_freq"}, "--model": {"model"},
             "--speed-kmh": {"speed"}, "--controller": {"controller"}}.get(option, set())
    return any(s.lower() in low for s in spellings | extra) or (value.strip() and value in line)


@pytest.mark.slow
def test_every_option_of_every_command(tmp_path, monkeypatch, capsys):
    _paths(tmp_path)  # creates the files the cases name
    monkeypatch.setattr(maglev_env.solver, "simulate", _reached)
    monkeypatch.setattr(maglev_env.tuning, "tune_many", _reached)
    monkeypatch.setattr(agents.evaluation.paper_figures, "reproduce", _reached)
    monkeypatch.setattr(agents.evaluation, "evaluate", _reached)
    monkeypatch.setattr(agents.benchmark.run, "_run_episodes", _reached)
    monkeypatch.setattr(agents.sweep.run, "run_sweep", _reached)
    monkeypatch.setattr(sb3_utils, "set_random_seed", _reached)  # train: after every check, before any build
    before = sorted(p.name for p in tmp_path.rglob("*"))
    failures, n = [], 0
    for command, base, option, value, ok in _cases(tmp_path):
        argv = base + [option, value]
        n += 1
        try:
            rc = cli.main(argv)
        except Reached:
            rc = "reached"
        out, err = capsys.readouterr()
        if command == "modes" and rc == 0:
            rc = "reached"
        lines = err.strip().splitlines()
        if ok:
            if rc != "reached":
                failures.append(f"valid {argv!r} -> {rc}: {err.strip()[:200]}")
        elif rc != 2 or len(lines) != 1 or not lines[0].startswith("maglev: error: ") or "Traceback" in err:
            failures.append(f"invalid {argv!r} -> {rc}: {err.strip()[:300]!r}")
        elif not _named(lines[0], option, value):
            failures.append(f"not named {argv!r}: {lines[0][:200]!r}")
        created = sorted(p.name for p in tmp_path.rglob("*"))
        if created != before:
            failures.append(f"{argv!r} left {sorted(set(created) - set(before))} on disk")
            for p in sorted(tmp_path.rglob("*"), reverse=True):  # back to the fixture files
                if p.name not in before:
                    p.rmdir() if p.is_dir() else p.unlink()
    assert n > 900
    assert failures == [], f"{len(failures)} of {n} cases:\n" + "\n".join(failures[:60])


@pytest.mark.parametrize("argv", [[], ["bogus"], ["modes", "--bogus"], ["modes", "--n"], ["--n", "3"],
                                  ["simulate", "--out", "x.csv"], ["train"], ["sweep"], ["modes", "--n", "3", "extra"],
                                  ["evaluate"], ["modes", "\0"]])
def test_malformed_command_lines(argv, capsys):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and err.startswith("maglev: error: ")


# ---- the env ---------------------------------------------------------------------------------------------
HOSTILE_VALUES = [None, True, False, "", "abc", "123", b"1", float("nan"), float("inf"), -float("inf"), 1e308, -1e308,
                  -0.0, -1, 0, 10 ** 400, 1 + 2j, [], [[1]], [1, 2, 3], {}, {"a": 1}, (None,), "日本", object(),
                  np.array([]), np.array(["x"]), np.float32("nan")]
ENV_ARGS = ["vehicle", "speed_kmh", "control_substeps", "dt_s", "n_modes", "delta_v_max_V", "privileged_obs",
            "payload_range", "sensor_noise", "stiffness_spread", "damping_spread", "gap_weight", "comfort_weight",
            "effort_weight", "failure_penalty", "loss_gap_factor", "reward_gap_scale", "reward_clip",
            "max_episode_steps", "speed_schedule", "guideway", "reward_form", "irregularity", "sensor_delay_steps",
            "irregularity_bank_m", "rail_bank"]


def _valid_env_value(name, value) -> bool:
    """The few hostile values that are legal for an argument (the docstring's domains)."""
    if value is None:
        return name in ("dt_s", "n_modes", "delta_v_max_V", "max_episode_steps", "speed_schedule", "guideway",
                        "irregularity")
    if name == "privileged_obs":
        return value is True or value is False
    if isinstance(value, bool):
        return False
    if name in ("sensor_noise", "stiffness_spread", "damping_spread", "gap_weight", "comfort_weight",
                "effort_weight", "failure_penalty", "sensor_delay_steps", "irregularity_bank_m") \
            and isinstance(value, (int, float)) and value == 0:
        return True
    if name == "speed_schedule" and isinstance(value, list) and value:
        return all(isinstance(v, (int, float)) and not isinstance(v, bool) and 0 < v <= 1000 for v in value)
    if name == "guideway" and isinstance(value, dict) and not value:
        return True  # every field from configs/guideway.yaml
    return False


def _raises_naming(name, func):
    try:
        func()
    except (ValueError, TypeError) as exc:
        return name in str(exc), f"{type(exc).__name__}: {exc}"
    except Exception as exc:  # noqa: BLE001 - the point of the test
        return False, f"{type(exc).__name__}: {exc}"
    return None, "accepted"


def test_env_arguments():
    failures = []
    for name in ENV_ARGS:
        for value in HOSTILE_VALUES:
            named, what = _raises_naming(name, lambda: MaglevTwoSpanEnv(**{name: value}))
            if _valid_env_value(name, value):
                if named is not None:
                    failures.append(f"{name}={value!r} is legal but: {what}")
            elif not named:
                failures.append(f"{name}={value!r}: {what}")
    assert failures == [], "\n".join(failures)


def test_env_reset_options_seeds_and_actions():
    env = MaglevTwoSpanEnv()
    venv = MaglevTwoSpanVectorEnv(num_envs=2)
    obs, _ = env.reset(seed=0)
    venv.reset(seed=0)
    failures = []
    for key in ("vehicle", "speed_kmh", "payload", "stiffness_factor", "damping_factor", "irregularity_seed"):
        for value in HOSTILE_VALUES:
            if key == "irregularity_seed" and isinstance(value, int) and not isinstance(value, bool) and 0 <= value < 2 ** 63:
                continue  # a legal profile seed
            if key == "damping_factor" and isinstance(value, (int, float)) and not isinstance(value, bool) and value == 0:
                continue  # a guideway without damping is legal
            for target, label in ((env, "env"), (venv, "vector env")):
                named, what = _raises_naming(key, lambda: target.reset(options={key: value}))
                if not named:
                    failures.append(f"{label} reset(options={{{key!r}: {value!r}}}): {what}")
    for options in (5, "x", [("speed_kmh", 100)], {1: 2}, {"speed": 100}, {None: 1}):
        for target, label in ((env, "env"), (venv, "vector env")):
            named, what = _raises_naming("option", lambda: target.reset(options=options))
            if not named:
                failures.append(f"{label} reset(options={options!r}): {what}")
    for seed in (-1, 1.5, "1", True, [1], {}, float("nan"), 1 + 1j):
        for target, label in ((env, "env"), (venv, "vector env")):
            named, what = _raises_naming("seed", lambda: target.reset(seed=seed))
            if not named and not (label == "vector env" and seed == [1] and "seed" in what):
                failures.append(f"{label} reset(seed={seed!r}): {what}")
    env.reset(seed=0)
    venv.reset(seed=0)
    for action in ("0.5", b"0", 0.5 + 0.5j, [1j], None, [None], {}, [[0.1, 0.2]], [True], ["x"], float("nan"),
                   [float("inf")], [], [[1], [1, 2]], object()):
        named, what = _raises_naming("action", lambda: env.step(action))
        if not named:
            failures.append(f"env.step({action!r}): {what}")
        named, what = _raises_naming("action", lambda: venv.step([action, action]))
        if not named:
            failures.append(f"vector env.step([{action!r}] * 2): {what}")
    # after all the refusals the envs still run, with finite observations
    obs, *_ = env.step(np.zeros(1, dtype=np.float32))
    vobs, *_ = venv.step(np.zeros((2, 1), dtype=np.float32))
    assert np.isfinite(obs).all() and np.isfinite(vobs).all()
    assert failures == [], "\n".join(failures)


@pytest.mark.slow
@pytest.mark.parametrize("argv,status", [(["modes", "--n", "abc"], 2), (["modes", "--n", "501"], 2),
                                         (["simulate", "--kp", "-1", "--out", "x.csv"], 2),
                                         (["evaluate", "--controller", "gap-pid", "--seed", "-1"], 2),
                                         (["modes", "--n", "450", "--json"], 0)])
def test_a_handful_as_real_processes(argv, status, tmp_path):
    """The installed entry point's path (``python -m agents.cli``): exit status and one stderr line, no traceback."""
    import subprocess
    import sys

    repo = Path(__file__).resolve().parents[3]
    res = subprocess.run([sys.executable, "-m", "agents.cli", *argv], capture_output=True, text=True, timeout=120,
                         cwd=tmp_path, env={**__import__("os").environ, "PYTHONPATH": str(repo)})
    assert res.returncode == status, res.stderr
    assert "Traceback" not in res.stderr
    if status == 2:
        assert len(res.stderr.strip().splitlines()) == 1 and res.stderr.startswith("maglev: error: ")
    assert list(tmp_path.iterdir()) == []
