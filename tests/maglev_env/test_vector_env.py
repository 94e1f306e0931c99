"""The native vector env (``gym.make_vec("MaglevTwoSpan-v0")``) must behave as N single envs seeded
``seed + i``, with Gymnasium's NEXT_STEP autoreset (and SAME_STEP on request)."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import maglev_env  # noqa: F401  (registers the id)
from maglev_env.env import MaglevTwoSpanEnv
from maglev_env.observation import OBS_POSITION, SENSOR_OBS
from maglev_env.vector_env import MaglevTwoSpanVectorEnv

N = 4
KW = dict(speed_kmh=(300, 450), sensor_noise=0.01, payload_range=(0.9, 1.1), stiffness_spread=0.1,
          damping_spread=0.1, vehicle=["MG-1", "MG-2"])
STEPS = 520  # 0.52 s of 1 ms control periods: several episode ends and autoresets
SEED = 11


def _actions(steps=STEPS, n=N, seed=0):
    return np.random.default_rng(seed).uniform(-0.3, 0.3, (steps, n, 1)).astype(np.float32)


SKIP_INFO = {"vehicle"}


def _assert_info_matches(vinfos, i, info, where, skip=SKIP_INFO):
    for key, value in info.items():
        if key in skip:
            continue
        assert key in vinfos, f"{where}: vector infos lack {key!r}"
        assert vinfos["_" + key][i], f"{where}: mask _{key} not set"
        np.testing.assert_allclose(vinfos[key][i], value, rtol=0, atol=1e-12, err_msg=f"{where}: {key}")


def test_make_vec_uses_native_vector_env():
    venv = gym.make_vec("MaglevTwoSpan-v0", num_envs=3, speed_kmh=450)
    assert isinstance(venv, MaglevTwoSpanVectorEnv)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert venv.num_envs == 3
    assert venv.single_action_space == gym.spaces.Box(-1, 1, (1,), np.float32)
    assert venv.action_space.shape == (3, 1) and venv.observation_space.shape == (3, len(SENSOR_OBS))
    obs, infos = venv.reset(seed=0)
    assert obs.dtype == np.float32 and venv.observation_space.contains(obs)
    obs, rew, term, trunc, infos = venv.step(venv.action_space.sample())
    assert rew.shape == (3,) and term.dtype == bool and trunc.dtype == bool
    assert venv.observation_space.contains(obs)
    venv.close()


@pytest.mark.slow
def test_next_step_equals_single_envs():
    venv = gym.make_vec("MaglevTwoSpan-v0", num_envs=N, **KW)
    singles = [MaglevTwoSpanEnv(**KW) for _ in range(N)]
    vobs, vinfos = venv.reset(seed=SEED)
    for i, env in enumerate(singles):
        obs, info = env.reset(seed=SEED + i)
        np.testing.assert_allclose(vobs[i], obs, rtol=0, atol=1e-6)
        _assert_info_matches(vinfos, i, info, f"reset env {i}")
    ended = np.zeros(N, dtype=bool)
    n_ends = n_resets = 0
    for t, acts in enumerate(_actions()):
        vobs, vrew, vterm, vtrunc, vinfos = venv.step(acts)
        for i, env in enumerate(singles):
            where = f"step {t} env {i}"
            if ended[i]:  # NEXT_STEP: this step is the reset
                obs, info = env.reset()
                rew, term, trunc = 0.0, False, False
                n_resets += 1
            else:
                obs, rew, term, trunc, info = env.step(acts[i])
            np.testing.assert_allclose(vobs[i], obs, rtol=0, atol=1e-6, err_msg=where)
            assert vrew[i] == pytest.approx(rew, abs=1e-9), where
            assert bool(vterm[i]) == term and bool(vtrunc[i]) == trunc, where
            _assert_info_matches(vinfos, i, info, where)
            ended[i] = term or trunc
            n_ends += ended[i]
    assert n_ends >= 3 and n_resets >= 2, (n_ends, n_resets)


def test_native_equals_gymnasium_sync_vector_env():
    native = gym.make_vec("MaglevTwoSpan-v0", num_envs=N, **KW)
    sync = gym.make_vec("MaglevTwoSpan-v0", num_envs=N, vectorization_mode="sync", **KW)
    o1, _ = native.reset(seed=SEED)
    o2, _ = sync.reset(seed=SEED)
    np.testing.assert_allclose(o1, o2, atol=1e-6)
    n_ends = 0
    for acts in _actions(seed=1):
        r1, r2 = native.step(acts), sync.step(acts)
        np.testing.assert_allclose(r1[0], r2[0], atol=1e-6)
        np.testing.assert_allclose(r1[1], r2[1], atol=1e-9)
        np.testing.assert_array_equal(r1[2], r2[2])
        np.testing.assert_array_equal(r1[3], r2[3])
        for key in ("gap_m", "x_m", "speed_kmh", "contact", "crossed", "lost_levitation"):
            np.testing.assert_allclose(r1[4][key], r2[4][key], atol=1e-12, err_msg=key)
        n_ends += int(np.sum(r1[2] | r1[3]))
    assert n_ends >= 3
    sync.close()


def test_same_step_autoreset():
    venv = MaglevTwoSpanVectorEnv(num_envs=N, autoreset_mode="SameStep", **KW)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    singles = [MaglevTwoSpanEnv(**KW) for _ in range(N)]
    vobs, _ = venv.reset(seed=SEED)
    for i, env in enumerate(singles):
        np.testing.assert_allclose(vobs[i], env.reset(seed=SEED + i)[0], atol=1e-6)
    n_ends = 0
    for t, acts in enumerate(_actions(seed=2)):
        vobs, vrew, vterm, vtrunc, vinfos = venv.step(acts)
        done_any = False
        for i, env in enumerate(singles):
            where = f"step {t} env {i}"
            obs, rew, term, trunc, info = env.step(acts[i])
            assert vrew[i] == pytest.approx(rew, abs=1e-9), where
            assert bool(vterm[i]) == term and bool(vtrunc[i]) == trunc, where
            if term or trunc:
                done_any = True
                n_ends += 1
                assert vinfos["_final_obs"][i], where
                np.testing.assert_allclose(vinfos["final_obs"][i], obs, atol=1e-6, err_msg=where)
                final_info = vinfos["final_info"]
                assert vinfos["_final_info"][i]
                for key in ("gap_m", "x_m", "speed_kmh", "contact", "crossed", "lost_levitation", "diverged"):
                    np.testing.assert_allclose(final_info[key][i], info[key], atol=1e-12, err_msg=f"{where} {key}")
                obs, info = env.reset()  # the vector env returns the reset observation at once
            elif "_final_obs" in vinfos:
                assert not vinfos["_final_obs"][i], where
            np.testing.assert_allclose(vobs[i], obs, atol=1e-6, err_msg=where)
        assert done_any == ("final_obs" in vinfos), f"step {t}"
    assert n_ends >= 3


def test_same_step_sub_env_equals_single_env_bit_for_bit():
    """SAME_STEP: sub-env i is the single env seeded seed + i to the last bit (observation, reward, every info
    value) while other sub-envs end and reset. The reset once re-observed every sub-env, which moved the
    others' next solver step by an ulp (here sub-env 7 from step 256 on)."""
    n, seed, steps = 8, 11, 300
    venv = MaglevTwoSpanVectorEnv(num_envs=n, autoreset_mode="SameStep")
    venv.reset(seed=seed)
    acts = np.random.default_rng(seed).uniform(-0.4, 0.4, size=(steps, n, 1)).astype(np.float32)
    steps_out = [venv.step(a) for a in acts]
    assert sum(int(np.count_nonzero(out[2] | out[3])) for out in steps_out) >= 3  # resets happened
    for i in range(n):
        env = MaglevTwoSpanEnv()
        env.reset(seed=seed + i)
        for t, (vobs, vrew, vterm, vtrunc, vinfos) in enumerate(steps_out):
            obs, rew, term, trunc, info = env.step(acts[t, i])
            ended = term or trunc
            assert (vterm[i], vtrunc[i], vrew[i]) == (term, trunc, rew), f"step {t} env {i}"
            vinfo = vinfos["final_info"] if ended else vinfos
            for key, value in info.items():
                if key not in SKIP_INFO:
                    assert vinfo[key][i] == value, f"step {t} env {i}: {key}"
            np.testing.assert_array_equal(vinfos["final_obs"][i] if ended else vobs[i], obs)
            if ended:
                obs, info = env.reset()
                np.testing.assert_array_equal(vobs[i], obs)
                assert all(vinfos[key][i] == value for key, value in info.items() if key not in SKIP_INFO)


def test_running_vector_env_pickles():
    """A running vector env pickles and deep-copies (issue 33): the copies step on exactly as the original."""
    import copy
    import pickle

    for kwargs in ({}, {"autoreset_mode": "SameStep", "sensor_noise": 0.01}):
        venv = gym.make_vec("MaglevTwoSpan-v0", num_envs=3, speed_kmh=450, **kwargs)
        assert pickle.loads(pickle.dumps(venv)).num_envs == 3  # before reset too
        venv.reset(seed=SEED)
        acts = _actions(steps=400, n=3, seed=3)
        for a in acts[:150]:
            venv.step(a)
        copies = [pickle.loads(pickle.dumps(venv)), copy.deepcopy(venv)]
        for a in acts[150:]:
            outs = [env.step(a) for env in [venv, *copies]]
            for out in outs[1:]:
                for x, y in zip(outs[0][:4], out[:4]):
                    np.testing.assert_array_equal(x, y)
                for key, value in outs[0][4].items():
                    if key not in ("final_obs", "final_info"):
                        np.testing.assert_array_equal(value, out[4][key], err_msg=key)


@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
def test_max_episode_steps_truncates(mode):
    n = 15
    if mode == "NextStep":
        venv = gym.make_vec("MaglevTwoSpan-v0", num_envs=3, speed_kmh=450, max_episode_steps=n)
    else:
        venv = MaglevTwoSpanVectorEnv(num_envs=3, speed_kmh=450, max_episode_steps=n, autoreset_mode=mode)
    venv.reset(seed=0)
    zero = np.zeros((3, 1), np.float32)
    for t in range(1, n):
        _, _, term, trunc, _ = venv.step(zero)
        assert not trunc.any() and not term.any(), t
    obs, rew, term, trunc, infos = venv.step(zero)
    assert trunc.all() and not term.any()
    if mode == "NextStep":
        obs, rew, term, trunc, infos = venv.step(zero)  # the autoreset step
        np.testing.assert_array_equal(rew, 0.0)
        assert not trunc.any() and not term.any()
    np.testing.assert_array_equal(infos["x_m"] if mode == "NextStep" else obs[:, OBS_POSITION], 0.0)
    # the new episodes are truncated after n steps again
    for t in range(1, n):
        _, _, term, trunc, _ = venv.step(zero)
        assert not trunc.any(), t
    assert venv.step(zero)[3].all()


def test_parallel_driver_equals_single_envs():
    n = 16  # at/above threads.PARALLEL_MIN_SYSTEMS: systems spread over threads
    venv = MaglevTwoSpanVectorEnv(num_envs=n, speed_kmh=(300, 450))
    singles = [MaglevTwoSpanEnv(speed_kmh=(300, 450)) for _ in range(n)]
    vobs, _ = venv.reset(seed=3)
    obs = np.stack([e.reset(seed=3 + i)[0] for i, e in enumerate(singles)])
    np.testing.assert_allclose(vobs, obs, atol=1e-6)
    acts = _actions(steps=30, n=n, seed=4)
    for a in acts:
        vobs, vrew, *_ = venv.step(a)
        out = [e.step(a[i]) for i, e in enumerate(singles)]
        np.testing.assert_allclose(vobs, np.stack([o[0] for o in out]), atol=1e-6)
        np.testing.assert_allclose(vrew, [o[1] for o in out], atol=1e-9)


def test_reset_options_broadcast_and_per_env():
    venv = MaglevTwoSpanVectorEnv(num_envs=3, speed_kmh=(300, 450))
    _, infos = venv.reset(seed=0, options={"speed_kmh": 200})
    np.testing.assert_array_equal(infos["speed_kmh"], 200.0)
    _, infos = venv.reset(seed=0, options={"speed_kmh": [150, 250, 350], "vehicle": ["MG-1", "MG-2", "MG-1"]})
    np.testing.assert_array_equal(infos["speed_kmh"], [150.0, 250.0, 350.0])
    np.testing.assert_allclose(infos["gap_m"], [0.01, 0.02, 0.01])
    with pytest.raises(ValueError, match="speed_kmh"):
        venv.reset(options={"speed_kmh": [150, 250]})
    with pytest.raises(ValueError, match="bogus"):
        venv.reset(options={"bogus": 1})


def test_vector_errors():
    with pytest.raises(ValueError, match="num_envs"):
        MaglevTwoSpanVectorEnv(num_envs=0)
    with pytest.raises(ValueError, match="speed_kmh"):
        gym.make_vec("MaglevTwoSpan-v0", num_envs=2, speed_kmh=(300, 200))
    with pytest.raises(ValueError, match="foo"):
        MaglevTwoSpanVectorEnv(num_envs=2, foo=1)
    with pytest.raises(ValueError, match="autoreset_mode|AutoresetMode|Disabled"):
        MaglevTwoSpanVectorEnv(num_envs=2, autoreset_mode="Disabled")
    venv = MaglevTwoSpanVectorEnv(num_envs=2, speed_kmh=450)
    with pytest.raises(RuntimeError):
        venv.step(np.zeros((2, 1), np.float32))
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="NaN"):
        venv.step(np.array([[0.0], [np.nan]], np.float32))
    with pytest.raises(ValueError):
        venv.step(np.zeros((2, 2), np.float32))
    with pytest.raises(ValueError):
        venv.step(np.zeros((3, 1), np.float32))
    with pytest.raises(ValueError, match="seed"):
        venv.reset(seed=[1, 2, 3])


def test_vector_seed_list_and_render():
    venv = MaglevTwoSpanVectorEnv(num_envs=2, speed_kmh=(100, 450), render_mode="rgb_array")
    _, a = venv.reset(seed=[5, 9])
    single = MaglevTwoSpanEnv(speed_kmh=(100, 450))
    assert single.reset(seed=9)[1]["speed_kmh"] == a["speed_kmh"][1]
    frame = venv.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    venv.close()


@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
def test_autoreset_keeps_other_envs_solver_stats(mode):
    # an autoreset must not touch the other sub-envs' per-period solver statistics
    # env 0 at 450 km/h with a = 0 ends (contact) long before env 1 at 100 km/h; env 1 keeps stepping
    venv = MaglevTwoSpanVectorEnv(num_envs=2, speed_kmh=450, autoreset_mode=mode)
    single = MaglevTwoSpanEnv(speed_kmh=100)
    venv.reset(seed=0, options={"speed_kmh": [450, 100]})
    single.reset(seed=1, options={"speed_kmh": 100})
    zero = np.zeros((2, 1), np.float32)
    resets = 0
    for t in range(220):  # 0.22 s of 1 ms periods
        _, _, term, _, infos = venv.step(zero)
        _, _, _, _, info = single.step(zero[1])
        resets += int(term[0])
        assert infos["solver_iterations"][1] == info["solver_iterations"] > 0, f"step {t}"
        assert infos["solver_converged"][1] == info["solver_converged"]
    assert resets >= 1


def test_speed_sampling_time_gives_every_speed_the_same_share_of_steps():
    """speed_sampling="time": density ~ v on the range, so speed x (steps ~ 1/v) is flat; "uniform" stays today's
    draw (the same seed, the same speeds); a bad value is refused naming the argument."""
    from maglev_env.core import EnvArgumentError

    n, lo, hi = 4000, 100.0, 450.0
    timed = MaglevTwoSpanVectorEnv(num_envs=n, vehicle="MG-1", speed_kmh=(lo, hi), speed_sampling="time")
    timed.reset(seed=0)
    v = np.asarray(timed.core.speed_kmh)
    assert lo <= v.min() and v.max() <= hi
    # the median of a density ~ v on [lo, hi] is sqrt((lo^2 + hi^2) / 2) = 326 km/h (uniform: 275 km/h)
    assert abs(np.mean(v <= np.sqrt((lo * lo + hi * hi) / 2)) - 0.5) < 0.03
    # equal share of steps: the sum of 1/v (an episode's length) per band is proportional to the band's width
    bands = np.digitize(v, [187.5, 275.0, 362.5])
    share = np.array([np.sum(1.0 / v[bands == b]) for b in range(4)])
    share /= share.sum()
    np.testing.assert_allclose(share, 0.25, atol=0.03)
    plain = MaglevTwoSpanVectorEnv(num_envs=n, vehicle="MG-1", speed_kmh=(lo, hi))
    plain.reset(seed=0)
    default = MaglevTwoSpanVectorEnv(num_envs=n, vehicle="MG-1", speed_kmh=(lo, hi), speed_sampling="uniform")
    default.reset(seed=0)
    u = (np.asarray(plain.core.speed_kmh) - lo) / (hi - lo)
    np.testing.assert_array_equal(plain.core.speed_kmh, default.core.speed_kmh)
    # the same uniforms drive both: the timed speed is the inverse CDF of the plain draw's uniform
    np.testing.assert_allclose(v, np.sqrt(lo * lo + (hi * hi - lo * lo) * u), rtol=1e-12)
    with pytest.raises(EnvArgumentError, match="speed_sampling"):
        MaglevTwoSpanVectorEnv(num_envs=1, speed_sampling="log")


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_held_step_results_never_change(mode):
    """The step outputs are pooled (``maglev_env.step_outputs``): what a caller still holds of an earlier step
    (the observation, reward, flags, info arrays, a view of one) must never be written by a later step, and
    sets nobody holds must be reused (the pool stays small)."""
    venv = MaglevTwoSpanVectorEnv(num_envs=3, speed_kmh=(300, 450), autoreset_mode=mode)
    obs, infos = venv.reset(seed=3)
    held = []  # (array held, its copy) from every 7th step
    actions = _actions(steps=400, n=3, seed=2)
    for k in range(400):
        obs, reward, terminated, truncated, infos = venv.step(actions[k])
        if k % 7 == 0:
            for array in (obs, reward, terminated, truncated, infos["gap_m"], infos["solver_iterations"],
                          infos["crossed"], infos["_gap_m"], obs[1:]):
                held.append((array, array.copy()))
    changed = [i for i, (array, copy) in enumerate(held) if not np.array_equal(array, copy)]
    assert not changed, f"held results changed by later steps: {changed[:5]}"
    # the caller above held the results of one step in seven: the pool kept at most its cap
    from maglev_env.step_outputs import MAX_SETS
    assert len(venv._outputs._sets) <= MAX_SETS
    # holding nothing, the steps alternate between two sets (the last step's results are held while stepping)
    del obs, reward, terminated, truncated, infos, held
    fresh = MaglevTwoSpanVectorEnv(num_envs=3, speed_kmh=(300, 450), autoreset_mode=mode)
    held = fresh.reset(seed=3)   # the caller keeps the last step's results while it steps, as a loop does
    for k in range(50):
        held = fresh.step(actions[k])
    assert len(held) == 5 and len(fresh._outputs._sets) == 2


def _steps_alike(seed: int, action_seed: int, steps: int, at: int, disturb) -> MaglevTwoSpanVectorEnv:
    """Two vector envs reset alike and stepped with the same actions; ``disturb(env)`` is called on the first before
    step ``at``: every later step's observation, reward, flags and gaps must be those of the undisturbed one."""
    kwargs = dict(num_envs=3, speed_kmh=(300, 450))
    a, b = MaglevTwoSpanVectorEnv(**kwargs), MaglevTwoSpanVectorEnv(**kwargs)
    a.reset(seed=seed)
    b.reset(seed=seed)
    actions = _actions(steps=steps, n=3, seed=action_seed)
    for k in range(steps):
        if k == at:
            disturb(a, actions[k])
        ra, rb = a.step(actions[k]), b.step(actions[k])
        for x, y in zip(ra[:4], rb[:4]):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(ra[4]["gap_m"], rb[4]["gap_m"])
    return a


def test_refused_step_changes_nothing():
    """A non-finite action is refused (by the kernel, before it runs anything): the next step is the one
    an env that never saw the refused action takes."""
    def refused(env, action):
        bad = action.copy()
        bad[2, 0] = np.inf
        with pytest.raises(ValueError, match="finite"):
            env.step(bad)

    _steps_alike(seed=5, action_seed=4, steps=60, at=30, disturb=refused)


def test_a_restored_core_steps_as_before_with_pooled_outputs():
    """``MaglevCore.restore_state`` replaces the task's output arrays (obs among them): the pooled output sets must
    follow, so that the steps after a copy and restore of the state are those of an env that never did it."""
    a = _steps_alike(seed=8, action_seed=6, steps=40, at=20,
                     disturb=lambda env, action: env.core.restore_state(env.core.copy_state()))
    assert a._outputs._template.obs is a.core.task.obs


def test_the_pool_keeps_within_its_byte_cap(monkeypatch):
    """A caller holding many steps' results gets unpooled sets beyond the pool's byte cap (each then freed when
    dropped, as before the pool), and its results stay its own."""
    import maglev_env.step_outputs as SO

    venv = MaglevTwoSpanVectorEnv(num_envs=3, speed_kmh=(300, 450))
    venv.reset(seed=1)
    one_set = venv._outputs._sets[0].buffer.nbytes
    monkeypatch.setattr(SO, "MAX_POOL_BYTES", 2 * one_set)
    held = [venv.step(np.zeros((3, 1))) for _ in range(6)]
    assert len(venv._outputs._sets) == 2
    copies = [r[0].copy() for r in held]
    for _ in range(5):
        venv.step(np.zeros((3, 1)))
    assert all(np.array_equal(r[0], c) for r, c in zip(held, copies))
