"""Tests of the single env MaglevTwoSpan-v0: API conformance, determinism, pickling, episode end,
argument validation, rendering and reset options.

Episodes are kept short (a 450 km/h crossing is 560 control steps of 1 ms; a = 0 held ends in contact after
~200 (MG-1) to ~400 (MG-2)).
"""
from __future__ import annotations

import math
import pickle
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import maglev_env
from maglev_env import observation as O
from maglev_env.env import MaglevTwoSpanEnv
from maglev_env.observation import SENSOR_OBS
from maglev_env.params import load_vehicle

NS = len(SENSOR_OBS)  # sensor channels (the privileged ones follow)
CH = {name: j for j, name in enumerate(SENSOR_OBS)}

RANDOMIZED = dict(privileged_obs=True, sensor_noise=0.01, payload_range=(0.8, 1.2), stiffness_spread=0.1,
                  damping_spread=0.2, vehicle=["MG-1", "MG-2"])

# the paper's Z-N PID gains for MG-1 at 150 km/h
KP, KI, KD = 7.3324, 17.0225, 1.31602


class PaperPID:
    """The paper's PID on the flux, applied through the voltage action (one per episode).

    V = [Gamma0 (V0 + Kp e + Ki z) + Kd R0 h gamma] / (Gamma0 + Kd), e = gamma0 - gamma, z = int e dt,
    a = (V - V0) / delta_v (``delta_v_max_V`` of the env).
    """

    def __init__(self, vehicle: str, period_s: float, delta_v: float):
        v = load_vehicle(vehicle)
        self.G0, self.V0, self.R0, self.g0 = v.inductance_factor, v.nominal_voltage_V, v.coil_resistance_ohm, \
            v.nominal_flux
        self.dt = period_s
        self.dv = delta_v
        self.z = 0.0

    def __call__(self, info: dict) -> np.ndarray:
        h = info["gap_m"]
        gamma = info["current_A"] / h
        e = self.g0 - gamma
        volt = (self.G0 * (self.V0 + KP * e + KI * self.z) + KD * self.R0 * h * gamma) / (self.G0 + KD)
        self.z += e * self.dt
        return np.array([np.clip((volt - self.V0) / self.dv, -1.0, 1.0)], dtype=np.float32)


def record_warnings(fn, *args, **kwargs):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fn(*args, **kwargs)
    return [f"{w.category.__name__}: {w.message}" for w in caught]


def run_episode(env, seed=None, options=None, policy=None, max_steps=5000):
    """Run one episode; ``policy(obs, info, t)`` gives the action (default a = 0). Returns the trajectory."""
    obs, info = env.reset(seed=seed, options=options)
    traj = {"obs": [obs], "rew": [], "term": [], "trunc": [], "info": [info], "act": []}
    for t in range(max_steps):
        a = np.zeros(1, np.float32) if policy is None else policy(obs, info, t)
        obs, r, term, trunc, info = env.step(a)
        for k, v in (("obs", obs), ("rew", r), ("term", term), ("trunc", trunc), ("info", info), ("act", a)):
            traj[k].append(v)
        if term or trunc:
            break
    return traj


def assert_same_traj(t1, t2):
    assert len(t1["rew"]) == len(t2["rew"])
    for o1, o2 in zip(t1["obs"], t2["obs"]):
        np.testing.assert_array_equal(o1, o2)
    assert t1["rew"] == t2["rew"]
    assert t1["term"] == t2["term"] and t1["trunc"] == t2["trunc"]
    for i1, i2 in zip(t1["info"], t2["info"]):
        assert i1 == i2


# ---- 1-2: env checkers ---------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs", [dict(speed_kmh=450), RANDOMIZED], ids=["default", "randomized"])
def test_gymnasium_check_env_no_warnings(kwargs):
    from gymnasium.utils.env_checker import check_env

    env = gym.make("MaglevTwoSpan-v0", **kwargs)
    caught = record_warnings(check_env, env.unwrapped, skip_render_check=True)
    assert caught == []
    env.close()


@pytest.mark.parametrize("kwargs", [dict(speed_kmh=450), RANDOMIZED], ids=["default", "randomized"])
def test_sb3_check_env_no_warnings(kwargs):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = MaglevTwoSpanEnv(**kwargs)
    caught = record_warnings(sb3_checker.check_env, env, warn=True)
    assert caught == []


def test_spaces_and_types():
    env = MaglevTwoSpanEnv(speed_kmh=450)
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    assert env.observation_space.shape == (NS,) and env.observation_space.dtype == np.float32
    assert list(SENSOR_OBS[:8]) == ["gap_dev", "gap_rate", "current_dev", "acc_carriage", "acc_wheel",
                                    "position", "speed", "last_action"]
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    obs2, r, term, trunc, info = env.step(env.action_space.sample())
    assert type(r) is float and type(term) is bool and type(trunc) is bool
    assert obs2 is not obs
    priv = MaglevTwoSpanEnv(speed_kmh=450, privileged_obs=True)
    assert priv.observation_space.shape == (NS + 1 + 2 * 12,)
    assert MaglevTwoSpanEnv(speed_kmh=450, privileged_obs=True, n_modes=3).observation_space.shape == (NS + 7,)


# ---- 3: registration ---------------------------------------------------------------------------
def test_gym_make_after_import():
    assert maglev_env.ENV_ID in gym.registry
    env = gym.make("MaglevTwoSpan-v0", speed_kmh=450)
    assert isinstance(env.unwrapped, MaglevTwoSpanEnv)
    obs, _ = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    env.step(np.zeros(1, np.float32))
    env.close()


def test_gym_make_passive_checker_silent():
    # gym.make wraps the env in PassiveEnvChecker, which warns on the first reset/step if anything is off
    def run():
        env = gym.make("MaglevTwoSpan-v0", speed_kmh=450, **{k: v for k, v in RANDOMIZED.items()})
        env.reset(seed=0)
        for _ in range(5):
            env.step(env.action_space.sample())
        env.close()

    assert record_warnings(run) == []


def test_gym_make_module_prefix_in_fresh_process():
    code = ("import sys, gymnasium as gym\n"
            "assert 'maglev_env' not in sys.modules\n"
            "env = gym.make('maglev_env:MaglevTwoSpan-v0', speed_kmh=450)\n"
            "obs, info = env.reset(seed=0)\n"
            "print(type(env.unwrapped).__name__, obs.shape == env.observation_space.shape)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "MaglevTwoSpanEnv True" in out.stdout


# ---- 4: seeding --------------------------------------------------------------------------------
def _feedback(obs, info, t):
    # not meant to stabilise: a deterministic function of the (noisy) observation
    return np.clip(np.array([-2.0 * obs[O.OBS_GAP_DEV] - 1.0 * obs[O.OBS_GAP_RATE] + 0.1 * math.sin(0.1 * t)], np.float32), -1, 1)


@pytest.mark.parametrize("kwargs", [dict(speed_kmh=(300, 450)), dict(speed_kmh=(300, 450), **RANDOMIZED)],
                         ids=["plain", "noise+randomization"])
def test_same_seed_same_episode(kwargs):
    env_a, env_b = MaglevTwoSpanEnv(**kwargs), MaglevTwoSpanEnv(**kwargs)
    t1 = run_episode(env_a, seed=123, policy=_feedback)
    t2 = run_episode(env_b, seed=123, policy=_feedback)
    assert_same_traj(t1, t2)
    assert t1["term"][-1] or t1["trunc"][-1]
    # the same env re-seeded repeats itself too (nothing left over from the previous episode)
    t3 = run_episode(env_a, seed=123, policy=_feedback)
    assert_same_traj(t1, t3)
    # reset without a seed continues the generator: the next episodes agree between the two envs
    t4, t5 = run_episode(env_a, policy=_feedback), run_episode(env_b, seed=None, policy=_feedback)
    # env_a ran one more episode than env_b: re-align env_b
    env_b.reset(seed=123)
    run_episode(env_b, seed=123, policy=_feedback)
    t6 = run_episode(env_b, policy=_feedback)
    assert_same_traj(t4, t6)
    assert len(t5["rew"]) > 0


def test_noise_differs_between_seeds_but_not_dynamics_without_noise():
    env = MaglevTwoSpanEnv(speed_kmh=400, sensor_noise=0.01)
    o1, _ = env.reset(seed=1)
    o2, _ = env.reset(seed=2)
    assert not np.array_equal(o1[:5], o2[:5])
    np.testing.assert_array_equal(o1[5:], o2[5:])  # noise only on channels 0-4
    assert np.all(np.abs(o1[:5]) < 0.1)
    clean = MaglevTwoSpanEnv(speed_kmh=400)
    c1, _ = clean.reset(seed=1)
    c2, _ = clean.reset(seed=2)
    np.testing.assert_array_equal(c1, c2)


def test_different_seeds_different_draws():
    env = MaglevTwoSpanEnv(speed_kmh=(100, 450), vehicle=["MG-1", "MG-2"], payload_range=(0.8, 1.2))
    speeds, vehicles = [], set()
    for seed in range(8):
        _, info = env.reset(seed=seed)
        assert 100 <= info["speed_kmh"] <= 450
        speeds.append(info["speed_kmh"])
        vehicles.add(info["vehicle"])
    assert len(set(speeds)) == len(speeds)
    assert vehicles == {"MG-1", "MG-2"}
    # fixed speed: every draw is that speed
    env = MaglevTwoSpanEnv(speed_kmh=222)
    assert {env.reset(seed=s)[1]["speed_kmh"] for s in range(3)} == {222.0}


def test_randomization_draws_reach_the_physics():
    env = MaglevTwoSpanEnv(speed_kmh=450, payload_range=(0.5, 1.5), stiffness_spread=0.5, damping_spread=0.5)
    seen = set()
    for seed in range(3):
        env.reset(seed=seed)
        core = env.core
        seen.add((float(core.payload[0]), float(core.stiffness_factor[0]), float(core.damping_factor[0])))
        assert 0.5 <= core.payload[0] <= 1.5 and 0.5 <= core.stiffness_factor[0] <= 1.5
    assert len(seen) == 3
    # a payload changes the starting flux (loaded equilibrium) and so the held voltage
    _, info = env.reset(seed=0, options={"payload": 1.4})
    _, info_nom = env.reset(seed=0, options={"payload": 1.0})
    assert info["voltage_V"] > info_nom["voltage_V"]
    assert info["current_A"] > info_nom["current_A"]


# ---- 5: pickling -------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs", [dict(speed_kmh=(300, 450)), dict(speed_kmh=(300, 450), **RANDOMIZED)],
                         ids=["plain", "noise+randomization"])
def test_pickle_mid_episode(kwargs):
    env = MaglevTwoSpanEnv(**kwargs)
    obs, info = env.reset(seed=7)
    rng = np.random.default_rng(0)
    for _ in range(20):
        obs, *_ = env.step(rng.uniform(-0.2, 0.2, 1).astype(np.float32))
    clone = pickle.loads(pickle.dumps(env))
    assert clone.observation_space == env.observation_space
    acts = rng.uniform(-0.3, 0.3, (60, 1)).astype(np.float32)
    for a in acts:
        r1 = env.step(a)
        r2 = clone.step(a)
        np.testing.assert_array_equal(r1[0], r2[0])
        assert r1[1:] == r2[1:]
        if r1[2] or r1[3]:
            break
    # the generator travels too: the next episodes are the same
    o1, i1 = env.reset()
    o2, i2 = clone.reset()
    np.testing.assert_array_equal(o1, o2)
    assert i1 == i2


def test_deepcopy_mid_episode():
    import copy

    env = MaglevTwoSpanEnv(speed_kmh=450, sensor_noise=0.01)
    env.reset(seed=2)
    for _ in range(10):
        env.step(np.full(1, 0.02, np.float32))
    twin = copy.deepcopy(env)
    for _ in range(20):
        a = np.full(1, -0.01, np.float32)
        r1, r2 = env.step(a), twin.step(a)
        np.testing.assert_array_equal(r1[0], r2[0])
        assert r1[1:] == r2[1:]
    # the copies are independent: stepping one leaves the other as it was
    spare = copy.deepcopy(twin)
    env.step(np.ones(1, np.float32))
    r1, r2 = twin.step(np.zeros(1, np.float32)), spare.step(np.zeros(1, np.float32))
    np.testing.assert_array_equal(r1[0], r2[0])
    assert r1[1:] == r2[1:]


def test_pickle_before_reset_and_after_end():
    env = MaglevTwoSpanEnv(speed_kmh=450)
    clone = pickle.loads(pickle.dumps(env))
    with pytest.raises(RuntimeError):
        clone.step(np.zeros(1, np.float32))
    o1, _ = env.reset(seed=3)
    o2, _ = clone.reset(seed=3)
    np.testing.assert_array_equal(o1, o2)
    run_episode(env, seed=3)
    ended = pickle.loads(pickle.dumps(env))
    with pytest.raises(RuntimeError):
        ended.step(np.zeros(1, np.float32))


def test_pickle_gym_make_env():
    env = gym.make("MaglevTwoSpan-v0", speed_kmh=450, max_episode_steps=50)
    env.reset(seed=0)
    for _ in range(10):
        env.step(np.full(1, 0.05, np.float32))
    clone = pickle.loads(pickle.dumps(env))
    for t in range(60):
        a = np.full(1, 0.05 * math.cos(t), np.float32)
        r1, r2 = env.step(a), clone.step(a)
        np.testing.assert_array_equal(r1[0], r2[0])
        assert r1[1:] == r2[1:]
        if r1[2] or r1[3]:
            break
    assert r1[3] and t == 39  # the TimeLimit's step count travelled with it


# ---- 7: episode end ----------------------------------------------------------------------------
@pytest.mark.parametrize("vehicle", ["MG-1", "MG-2"])
def test_zero_action_ends_in_failure(vehicle):
    env = MaglevTwoSpanEnv(speed_kmh=450, vehicle=vehicle)
    traj = run_episode(env, seed=0)
    info = traj["info"][-1]
    assert traj["term"][-1] is True and traj["trunc"][-1] is False
    assert not any(traj["term"][:-1])
    assert info["contact"] or info["lost_levitation"]
    assert not info["crossed"]
    assert traj["rew"][-1] == -env.config.failure_penalty == -100.0
    assert info["x_m"] < 70.0
    # every earlier reward is in the documented bounds
    low = 0.0  # the rational default reward 1 / (1 + cost) with w_eff = 0 lies in (0, 1]
    assert all(low <= r <= 1.0 for r in traj["rew"][:-1])
    # after the end, step() refuses until reset()
    with pytest.raises(RuntimeError):
        env.step(np.zeros(1, np.float32))
    env.reset()
    env.step(np.zeros(1, np.float32))


def test_full_push_contact_and_full_pull_loss():
    env = MaglevTwoSpanEnv(speed_kmh=450, failure_penalty=50.0)
    up = run_episode(env, seed=0, policy=lambda o, i, t: np.ones(1, np.float32))
    assert up["term"][-1] and up["info"][-1]["contact"] and not up["info"][-1]["lost_levitation"]
    assert up["rew"][-1] == -50.0
    assert up["info"][-1]["gap_m"] <= 0.0
    down = run_episode(env, seed=0, policy=lambda o, i, t: -np.ones(1, np.float32))
    assert down["term"][-1] and down["info"][-1]["lost_levitation"] and not down["info"][-1]["contact"]
    assert down["rew"][-1] == -50.0
    assert down["info"][-1]["gap_m"] >= 3.0 * 0.01
    for traj in (up, down):
        for o in traj["obs"]:
            assert env.observation_space.contains(o), o
    # a larger loss factor lets it fall further before the episode ends
    far = run_episode(MaglevTwoSpanEnv(speed_kmh=450, loss_gap_factor=5.0), seed=0,
                      policy=lambda o, i, t: -np.ones(1, np.float32))
    assert far["info"][-1]["lost_levitation"] and far["info"][-1]["gap_m"] >= 0.05
    assert len(far["rew"]) > len(down["rew"])


@pytest.mark.parametrize("delta_v", [25.0, 100.0])
def test_paper_pid_crosses(delta_v):
    env = MaglevTwoSpanEnv(speed_kmh=150, control_substeps=1, delta_v_max_V=delta_v)
    pid = PaperPID("MG-1", 1e-3, delta_v)
    traj = run_episode(env, seed=0, policy=lambda o, info, t: pid(info))
    info = traj["info"][-1]
    assert traj["term"][-1] is True and traj["trunc"][-1] is False
    assert info["crossed"] and not info["contact"] and not info["lost_levitation"] and not info["diverged"]
    assert info["x_m"] >= 70.0
    assert len(traj["rew"]) == pytest.approx(70.0 / (150 / 3.6) / 1e-3, abs=2)
    assert 0.0 < traj["rew"][-1] <= 1.0  # a normal step reward, no penalty
    assert all(i["solver_converged"] for i in traj["info"][1:])
    # the position as a fraction of 2L, the speed / 450 km/h
    assert traj["obs"][-1][O.OBS_POSITION] == pytest.approx(1.0)
    assert traj["obs"][0][O.OBS_SPEED] == pytest.approx(150 / 450)
    # the last action channel repeats the previous (clipped) action
    np.testing.assert_allclose(traj["obs"][10][O.OBS_LAST_ACTION], traj["act"][9][0], rtol=1e-6)


def test_observation_and_info_consistent():
    env = MaglevTwoSpanEnv(speed_kmh=300, delta_v_max_V=10.0)
    obs, info = env.reset(seed=0)
    assert info["voltage_V"] == pytest.approx(25.0)
    expected = np.zeros(O.OBS_NOMINAL_GAP, np.float32)
    expected[O.OBS_SPEED] = 300 / 450
    np.testing.assert_array_equal(obs[:O.OBS_NOMINAL_GAP], expected)
    if "nominal_gap" in CH:
        assert obs[CH["nominal_gap"]] == pytest.approx(0.01 / 0.02)
    for a in (0.5, -0.5, 2.0):
        obs, r, term, trunc, info = env.step(np.array([a], np.float32))
        assert info["voltage_V"] == pytest.approx(25.0 + 10.0 * np.clip(a, -1, 1))
        assert obs[O.OBS_LAST_ACTION] == pytest.approx(np.clip(a, -1, 1))
        assert obs[O.OBS_GAP_DEV] == pytest.approx(np.float32((info["gap_m"] - 0.01) / 0.01), abs=1e-6)
        assert obs[O.OBS_CURRENT_DEV] == pytest.approx(np.float32((info["current_A"] - 25.0) / 25.0), abs=1e-6)
        assert obs[O.OBS_POSITION] == pytest.approx(info["x_m"] / 70.0, abs=1e-6)
        # the J-aligned default reward (docs/model.md §7): 1 - (J's two terms of this step) / 2
        gap_term = ((info["gap_m"] - 0.01) / 0.001) ** 2
        comf = (info["acc_carriage_m_s2"] / (0.05 * 9.80665)) ** 2
        assert r == pytest.approx(1 / (1 + 0.5 * gap_term + 0.5 * comf), abs=1e-9)
    assert set(info) >= {"gap_m", "gap_rate_m_s", "current_A", "voltage_V", "acc_carriage_m_s2",
                         "acc_wheel_m_s2", "x_m", "speed_kmh", "solver_iterations", "solver_converged", "vehicle",
                         "crossed", "contact", "lost_levitation", "diverged"}


# ---- 8: truncation -----------------------------------------------------------------------------
@pytest.mark.parametrize("how", ["kwarg", "gym.make"])
def test_max_episode_steps_truncates(how):
    n = 25
    if how == "kwarg":
        env = MaglevTwoSpanEnv(speed_kmh=450, max_episode_steps=n)
    else:
        env = gym.make("MaglevTwoSpan-v0", speed_kmh=450, max_episode_steps=n)
    for _ in range(2):
        traj = run_episode(env, seed=0)
        assert len(traj["rew"]) == n
        assert traj["trunc"] == [False] * (n - 1) + [True]
        assert traj["term"] == [False] * n


# ---- 9: validation -----------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, word", [
    (dict(foo=1), "foo"),
    (dict(vehicle="MG-9"), "vehicle"),
    (dict(vehicle=[]), "vehicle"),
    (dict(speed_kmh=-1), "speed_kmh"),
    (dict(speed_kmh=0), "speed_kmh"),
    (dict(speed_kmh=(300, 200)), "speed_kmh"),
    (dict(speed_kmh=(100, 200, 300)), "speed_kmh"),
    (dict(speed_kmh=float("nan")), "speed_kmh"),
    (dict(control_substeps=0), "control_substeps"),
    (dict(control_substeps=1.5), "control_substeps"),
    (dict(dt_s=0), "dt_s"),
    (dict(n_modes=0), "n_modes"),
    (dict(sensor_noise=-1), "sensor_noise"),
    (dict(payload_range=(1.2, 0.8)), "payload_range"),
    (dict(stiffness_spread=1.0), "stiffness_spread"),
    (dict(damping_spread=-0.1), "damping_spread"),
    (dict(delta_v_max_V=0), "delta_v_max_V"),
    (dict(loss_gap_factor=1.0), "loss_gap_factor"),
    (dict(reward_gap_scale=0), "reward_gap_scale"),
    (dict(reward_clip=-1), "reward_clip"),
    (dict(max_episode_steps=0), "max_episode_steps"),
    (dict(privileged_obs="yes"), "privileged_obs"),
    (dict(render_mode="human"), "render_mode"),
])
def test_bad_kwargs_raise_value_error(kwargs, word):
    with pytest.raises(ValueError, match=word):
        MaglevTwoSpanEnv(**kwargs)


def test_bad_kwargs_through_gym_make():
    with pytest.raises(ValueError, match="speed_kmh"):
        gym.make("MaglevTwoSpan-v0", speed_kmh=(300, 200))


def test_bad_actions():
    env = MaglevTwoSpanEnv(speed_kmh=450, delta_v_max_V=25.0)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(1, np.float32))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([np.nan], np.float32))
    with pytest.raises(ValueError):
        env.step(np.array([np.inf], np.float32))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(2, np.float32))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((1, 2), np.float32))
    # a rejected action leaves the state untouched
    ref = MaglevTwoSpanEnv(speed_kmh=450, delta_v_max_V=25.0)
    ref.reset(seed=0)
    out, out_ref = env.step(np.array([0.3], np.float32)), ref.step(np.array([0.3], np.float32))
    np.testing.assert_array_equal(out[0], out_ref[0])
    assert out[1:] == out_ref[1:]
    # out-of-range actions are saturated, not refused
    a = env.step(np.array([5.0], np.float32))
    assert a[4]["voltage_V"] == pytest.approx(50.0)


@pytest.mark.parametrize("options, word", [
    ({"bogus": 1}, "bogus"),
    ({"speed_kmh": -5}, "speed_kmh"),
    ({"vehicle": "MG-9"}, "vehicle"),
    ({"payload": 0}, "payload"),
    ({"stiffness_factor": 0}, "stiffness_factor"),
])
def test_bad_reset_options(options, word):
    env = MaglevTwoSpanEnv(speed_kmh=450)
    with pytest.raises(ValueError, match=word):
        env.reset(seed=0, options=options)


# ---- 10: rendering -----------------------------------------------------------------------------
def test_render_rgb_array():
    env = MaglevTwoSpanEnv(speed_kmh=450, render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    assert isinstance(first, np.ndarray) and first.dtype == np.uint8
    assert first.ndim == 3 and first.shape[2] == 3 and first.shape[0] > 50 and first.shape[1] > 50
    for _ in range(60):
        env.step(np.zeros(1, np.float32))
    later = env.render()
    assert later.shape == first.shape and later.dtype == np.uint8
    assert not np.array_equal(first, later)
    assert first is not later
    env.close()
    assert MaglevTwoSpanEnv(speed_kmh=450).render() is None


def test_render_through_gym_make():
    env = gym.make("MaglevTwoSpan-v0", speed_kmh=450, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.shape[2] == 3
    env.close()


# ---- 11: reset options -------------------------------------------------------------------------
def test_reset_options_fix_speed_and_vehicle():
    env = MaglevTwoSpanEnv(speed_kmh=(300, 450))
    obs, info = env.reset(seed=0, options={"speed_kmh": 200, "vehicle": "MG-2"})
    assert info["speed_kmh"] == 200 and info["vehicle"] == "MG-2"
    assert info["gap_m"] == pytest.approx(0.02)  # MG-2's nominal gap
    assert obs[O.OBS_SPEED] == pytest.approx(200 / 450)
    if "nominal_gap" in CH:
        assert obs[CH["nominal_gap"]] == pytest.approx(0.02 / 0.02)
    obs, r, *_ , info = env.step(np.zeros(1, np.float32))
    assert info["vehicle"] == "MG-2" and info["speed_kmh"] == 200
    assert info["x_m"] == pytest.approx(200 / 3.6 * 1e-3)  # one 1 ms control period
    # options hold for one episode only
    _, info = env.reset()
    assert info["vehicle"] == "MG-1" and 300 <= info["speed_kmh"] <= 450
    # options do not shift the random stream: the same seed gives the same later draws
    env.reset(seed=5, options={"speed_kmh": 200})
    _, a = env.reset()
    env.reset(seed=5)
    _, b = env.reset()
    assert a == b
    # the vehicle option also takes a VehicleParams
    _, info = env.reset(options={"vehicle": load_vehicle("MG-2")})
    assert info["vehicle"] == "MG-2"


def test_default_voltage_range_is_4_v0():
    # documented: delta_v_max_V defaults to 4 V0 = 100 V for MG-1 (V in -75..125 V)
    env = MaglevTwoSpanEnv(speed_kmh=450)
    env.reset(seed=0)
    assert env.step(np.ones(1, np.float32))[4]["voltage_V"] == pytest.approx(125.0)
    assert env.step(-np.ones(1, np.float32))[4]["voltage_V"] == pytest.approx(-75.0)
    assert env.step(np.zeros(1, np.float32))[4]["voltage_V"] == pytest.approx(25.0)


def test_diverged_step_observation_stays_in_space():
    # a NaN solver state must still give an observation inside the space (and end the episode)
    env = MaglevTwoSpanEnv(speed_kmh=450, privileged_obs=True)
    env.reset(seed=0)
    env.step(np.zeros(1, np.float32))
    env.core.batch.veh[0, 0, 0] = np.nan  # stands for a solver state that blew up (white-box)
    obs, r, term, trunc, info = env.step(np.zeros(1, np.float32))
    assert term and info["diverged"] and r == -100.0
    assert env.observation_space.contains(obs), obs


# ---- regressions of bugs found in review ---------------------------------------------------------
def test_pickle_keeps_np_random_seed():
    env = MaglevTwoSpanEnv(speed_kmh=(100, 450))
    env.reset(seed=5)
    clone = pickle.loads(pickle.dumps(env))
    assert clone.np_random_seed == 5
    assert env.reset()[1]["speed_kmh"] == clone.reset()[1]["speed_kmh"]


def test_pickle_keeps_spec():
    env = gym.make("MaglevTwoSpan-v0", speed_kmh=450)
    clone = pickle.loads(pickle.dumps(env.unwrapped))
    assert clone.spec is not None and clone.spec.id == "MaglevTwoSpan-v0"


def test_string_speed_rejected():
    with pytest.raises(ValueError, match="speed_kmh"):
        MaglevTwoSpanEnv(speed_kmh="39")


def test_yaml_defaults_reach_the_env(tmp_path, monkeypatch):
    """dt_s, n_modes and the guideway default to configs/*.yaml (params.CONFIG_DIR): edited files change
    the env (1 ms -> 0.5 ms, 12 -> 4 modes, 35 m -> 30 m spans)."""
    from maglev_env import params

    for name in ("vehicles.yaml",):
        (tmp_path / name).write_text((params.CONFIG_DIR / name).read_text())
    (tmp_path / "solver.yaml").write_text("time_step_s: 5.0e-4\nn_modes: 4\ntolerance: 2.0e-3\nmax_iterations: 7\n")
    (tmp_path / "guideway.yaml").write_text((params.CONFIG_DIR / "guideway.yaml").read_text()
                                            .replace("span_length_m: 35.0", "span_length_m: 30.0"))
    monkeypatch.setattr(params, "CONFIG_DIR", tmp_path)
    env = MaglevTwoSpanEnv(privileged_obs=True)
    assert env.config.dt_s == 5e-4 and env.config.n_modes == 4
    assert env.core.solver.tolerance == 2e-3 and env.core.solver.max_iterations == 7
    assert env.observation_space.shape == (NS + 1 + 2 * 4,)
    assert env.core.guideway.length_m == 60.0
    env.reset(seed=0, options={"speed_kmh": 360.0})
    obs, _, _, _, info = env.step(np.zeros(1))
    assert info["x_m"] == pytest.approx(100.0 * 5e-4, rel=1e-12)       # one 0.5 ms step at 100 m/s
    assert obs[CH["position"]] == pytest.approx(100.0 * 5e-4 / 60.0, rel=1e-6)  # x / 2L with L = 30 m
    # explicit arguments still win over the files
    assert MaglevTwoSpanEnv(dt_s=1e-3, n_modes=12).core.batch.modes.n == 12


def test_reward_scales_are_settings():
    """r = 1 - w_gap min(((h - h0)/(s h0))^2, c) - w_comf min((a2/(0.05 g))^2, c) - w_eff a^2 with the
    env's reward_gap_scale s and reward_clip c, recomputed from the info values."""
    for scale, clip in ((0.3, 4.0), (0.05, 0.5), (0.01, 1e6)):
        env = MaglevTwoSpanEnv(speed_kmh=300.0, reward_gap_scale=scale, reward_clip=clip, reward_form="linear")
        env.reset(seed=1)
        for k in range(60):
            action = np.array([0.3 * math.sin(0.2 * k)])
            _, reward, terminated, _, info = env.step(action)
            assert not terminated
        h0 = load_vehicle("MG-1").nominal_gap_m
        gap_term = min(((info["gap_m"] - h0) / (scale * h0)) ** 2, clip)
        comfort_term = min((info["acc_carriage_m_s2"] / (0.05 * 9.80665)) ** 2, clip)
        expected = 1.0 - 0.5 * gap_term - 0.5 * comfort_term
        assert reward == pytest.approx(expected, rel=1e-12, abs=1e-12)
        if clip == 0.5:
            assert gap_term == clip  # the clip is active in this case


def test_the_documented_signature_gives_the_configs_defaults():
    """The env docstring's ``gym.make(...)`` line (what ``help()`` shows a newcomer) states every default as
    ``EnvConfig`` has it (it once said gap_weight 0.5 / comfort 0.25 / effort 0.05, reward_gap_scale 0.3, clip 4)."""
    import ast
    import dataclasses

    from maglev_env.core import EnvConfig
    from maglev_env.env import MaglevTwoSpanEnv

    doc = MaglevTwoSpanEnv.__doc__
    start = doc.index('gym.make("MaglevTwoSpan-v0",')
    call = ast.parse("f(" + " ".join(doc[start + len("gym.make("):doc.index(")``", start)].split()) + ")")
    documented = {kw.arg: ast.literal_eval(kw.value) for kw in call.body[0].value.keywords}
    defaults = {f.name: f.default for f in dataclasses.fields(EnvConfig)}
    assert len(documented) > 25
    for name, value in documented.items():
        if name == "render_mode":
            continue
        assert name in defaults, name
        expected = defaults[name]
        same = tuple(expected) == tuple(value) if isinstance(expected, (tuple, list)) else expected == value
        assert same, (name, value, expected)
