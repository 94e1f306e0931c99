"""The frames (maglev_env.render): size, content that follows the state, the traces, render_fps; the cold-start
notice (maglev_env.compile_notice) on a tiny cached function. Render speed is measured by
benchmarks/render_speed.py, not here."""
from __future__ import annotations

import importlib.util
import sys

import gymnasium as gym
import numpy as np
import pytest

from maglev_env import compile_notice
from maglev_env import kernel as K
from maglev_env.env import MaglevTwoSpanEnv
from maglev_env.render import HEIGHT, WIDTH, FrameRenderer


def _episode(n_steps, speed=300.0, action=0.0):
    env = MaglevTwoSpanEnv(speed_kmh=speed, render_mode="rgb_array")
    env.reset(seed=0)
    frames = [env.render()]
    for _ in range(n_steps):
        _, _, term, trunc, _ = env.step(np.array([action], np.float32))
        frames.append(env.render())
        if term or trunc:
            break
    return env, frames


def test_frame_size_dtype_and_it_follows_the_state():
    env, frames = _episode(40)
    assert all(f.shape == (HEIGHT, WIDTH, 3) and f.dtype == np.uint8 for f in frames)
    assert HEIGHT % 16 == 0 and WIDTH % 16 == 0  # video encoders take it as is
    assert frames[-1].flags.writeable and frames[-1] is not frames[-2]
    # the vehicle moved: the column band where it is drawn changed between the first and the last frame
    changed = np.any(frames[0] != frames[-1], axis=2)
    assert changed[40:200].any()  # the guideway panel (deflection, vehicle)
    assert changed[230:].any()    # the strips (traces)
    env.close()


def test_traces_keep_every_observed_period_and_restart_with_an_episode():
    env, _ = _episode(25)
    renderer = env._renderer["renderer"]
    assert len(renderer._samples["t"]) == 26  # the reset state and 25 periods
    np.testing.assert_allclose(np.diff(renderer._samples["t"]), 1e-3, rtol=1e-9)
    env.reset(seed=1)
    env.render()
    assert len(renderer._samples["t"]) == 1


def test_failure_is_drawn_in_red():
    # a = -1 drops the magnet away from the rail: loss of levitation within ~0.1 s
    env, frames = _episode(500, speed=450.0, action=-1.0)
    core = env.core
    assert core.flags[0, K.F_TERMINATED] and not core.flags[0, K.F_CROSSED]
    last = frames[-1].astype(int)
    red = (last[..., 0] > 180) & (last[..., 1] < 60) & (last[..., 2] < 60)
    first = frames[0].astype(int)
    red0 = (first[..., 0] > 180) & (first[..., 1] < 60) & (first[..., 2] < 60)
    assert red.sum() > red0.sum() + 100  # the state text, the magnet, the trace
    env.close()


def test_renderer_on_a_vector_env_sub_env():
    from maglev_env.vector_env import MaglevTwoSpanVectorEnv

    venv = MaglevTwoSpanVectorEnv(num_envs=2, speed_kmh=(100, 450), render_mode="rgb_array")
    venv.reset(seed=[1, 2])
    r1 = FrameRenderer(venv.core, 1)
    r1.observe()
    assert r1.draw().shape == (HEIGHT, WIDTH, 3)
    venv.close()


@pytest.mark.parametrize("kwargs,rate,fps", [({}, 1000.0, 50.0), ({"control_substeps": 4}, 250.0, 50.0),
                                             ({"dt_s": 5e-4, "control_substeps": 2}, 1000.0, 50.0),
                                             ({"dt_s": 5e-3, "control_substeps": 5}, 40.0, 40.0)])
def test_a_recording_plays_at_a_watchable_rate_its_slow_motion_stated(kwargs, rate, fps):
    """One frame per control period, played at render_fps = min(50, control rate): render_slowdown times slower
    than real time, as each frame's caption says; the vector env keeps the control rate (no slowdown key)."""
    env = gym.make("MaglevTwoSpan-v0", render_mode="rgb_array", **kwargs)
    for metadata in (env.metadata, env.unwrapped.metadata):
        assert metadata["render_fps"] == pytest.approx(fps)
        assert metadata["render_slowdown"] == pytest.approx(rate / fps)
    assert MaglevTwoSpanEnv.metadata["render_fps"] == 50 and MaglevTwoSpanEnv.metadata["render_slowdown"] == 20
    env.reset(seed=0)
    env.render()
    caption = env.unwrapped._renderer["renderer"].caption
    assert f"{fps:g} fps" in caption and f"{rate / fps:.3g}x slower than real time" in caption
    env.close()
    venv = gym.make_vec("MaglevTwoSpan-v0", num_envs=2, **kwargs)
    assert venv.metadata["render_fps"] == pytest.approx(rate) and "render_slowdown" not in venv.metadata
    venv.close()


@pytest.mark.skipif(importlib.util.find_spec("moviepy") is None, reason="RecordVideo needs moviepy (the video extra)")
def test_record_video_writes_a_clip_players_show(tmp_path):
    """gymnasium's RecordVideo over the env: 80 control periods are 81 frames at 50 fps, a 1.6 s clip (20x slow
    motion), not 0.08 s at 1000 fps."""
    import imageio.v2 as imageio

    env = gym.wrappers.RecordVideo(gym.make("MaglevTwoSpan-v0", render_mode="rgb_array", speed_kmh=300.0),
                                   str(tmp_path), disable_logger=True)
    env.reset(seed=0)
    for _ in range(80):
        env.step(np.zeros(1, np.float32))
    env.close()
    (clip,) = tmp_path.glob("*.mp4")
    reader = imageio.get_reader(str(clip))
    meta = reader.get_meta_data()
    n_frames = sum(1 for _ in reader)
    reader.close()
    assert meta["fps"] == pytest.approx(50.0) and n_frames == 81
    assert meta["duration"] == pytest.approx(81 / 50, abs=0.05)


# ---- the cold-start notice ----------------------------------------------------------------------------
_TINY = "import numba\n\n@numba.njit(cache=True)\ndef f(x):\n    return x + 1.0\n"


def _load(path, name):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def test_compile_notice_only_when_the_cache_is_cold(tmp_path, capsys, monkeypatch):
    source = tmp_path / "tiny_kernel.py"
    source.write_text(_TINY)
    monkeypatch.delenv("MAGLEV_COMPILE_NOTICE", raising=False)
    first = _load(source, "tiny_kernel_a")
    assert not compile_notice.is_compiled_or_cached(first.f, (1.0,))
    assert compile_notice.announce(first.f, (1.0,), "tiny a")
    assert "compiling the simulation kernel (tiny a), once per install" in capsys.readouterr().err
    assert not compile_notice.announce(first.f, (1.0,), "tiny a")  # once per signature and process
    assert first.f(1.0) == 2.0
    assert compile_notice.is_compiled_or_cached(first.f, (1.0,))      # compiled in this process
    assert not compile_notice.is_compiled_or_cached(first.f, (1,))    # another signature is not
    second = _load(source, "tiny_kernel_b")  # a new dispatcher: only numba's cache on disk can answer
    assert not second.f.overloads
    assert compile_notice.is_compiled_or_cached(second.f, (1.0,))
    assert not compile_notice.announce(second.f, (1.0,), "tiny b")
    assert capsys.readouterr().err == ""
    source.write_text(_TINY + "\n# edited\n")  # an edited source invalidates the cache (numba's stamp)
    third = _load(source, "tiny_kernel_c")
    assert not compile_notice.is_compiled_or_cached(third.f, (1.0,))
    monkeypatch.setenv("MAGLEV_COMPILE_NOTICE", "0")
    assert not compile_notice.announce(third.f, (1.0,), "tiny c")


def test_the_kernel_is_looked_up_before_each_first_call(monkeypatch):
    from maglev_env import solver

    calls = []
    monkeypatch.setattr(compile_notice, "announce", lambda d, args, what: calls.append((d, what)))
    solver.simulate_batch(["MG-1"], [450.0], [(0.0, 0.0, 0.0)])  # a new batch: its first call is looked up
    env = MaglevTwoSpanEnv()
    env.reset(seed=0)
    env.step(np.zeros(1, np.float32))
    assert [what for _, what in calls] == ["paper solver", "env step"]  # once each, before the first call
    assert all(d is K.run_serial for d, _ in calls)


def test_the_env_docstring_table_names_every_info_key():
    import re

    doc = MaglevTwoSpanEnv.__doc__
    table = doc.split("``info`` (one value per key")[1].split("## Arguments")[0]
    env = MaglevTwoSpanEnv()
    _, info = env.reset(seed=0)
    _, _, _, _, info_step = env.step(np.zeros(1, np.float32))
    named = set(re.findall(r"``(\w+)``", table))
    assert named == set(info) == set(info_step)
    assert env.spec is None and gym.spec("MaglevTwoSpan-v0").max_episode_steps is None  # documented: no TimeLimit
