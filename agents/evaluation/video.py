"""A video of one crossing (``maglev evaluate --video F.mp4`` or ``F.gif``): the env's frames
(``maglev_env.render``), decimated to a playable rate and slowed down by a stated factor.

A crossing lasts 0.5-2.5 s of simulated time at 1 kHz control: played in real time it is over before one can
look, and one frame per control period would be a 1000 fps file. The video shows one frame every k control
periods at ``fps`` frames per second, k chosen so that playback is ``slowdown`` times slower than real time
(10 by default: 4 ms of simulated time a frame at 25 fps); the factor actually used is written in the frame.
The traces in the frame still hold every control period (the renderer observes each one).

The episode is the first one ``maglev evaluate`` runs: the first vehicle and speed with plant seed S, reset
with the harness's reset seed ``episode_seed(S, vehicle, speed, task)`` (``maglev_env.tasks``) on the same vector env, with the same
controller (built and bound as the harness builds it, ``harness.bound_controller``); the last frame is the end of the episode (crossing or failure).

``.gif`` is written with Pillow (a dependency of matplotlib, always there); ``.mp4`` with imageio and its
ffmpeg binary (``pip install "maglev_env[video]"``: imageio, imageio-ffmpeg). A crossing at 150 km/h (420 frames
at the default settings) takes a few seconds either way.
"""
from __future__ import annotations

import os
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from maglev_env.params import ParameterError, VehicleParams, load_vehicle
from maglev_env.tasks import episode_seed, task_of

from ..common.files import atomic_path, check_output_path
from ..controllers import REGISTRY
from .harness import bound_controller

VIDEO_SUFFIXES = (".mp4", ".gif")
DEFAULT_FPS = 25.0
DEFAULT_SLOWDOWN = 10.0


def check_video_path(path: str | Path) -> Path:
    """``path`` if its suffix is one this module writes (and, for .mp4, imageio-ffmpeg is installed)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise ParameterError(f"video: the file must end in .mp4 or .gif, got {str(path)!r}")
    if suffix == ".mp4":
        try:
            import imageio.v2  # noqa: F401
            import imageio_ffmpeg  # noqa: F401
        except ImportError as exc:
            raise ParameterError(f"video: writing .mp4 needs imageio and imageio-ffmpeg (pip install "
                                 f"\"maglev_env[video]\"), missing {exc.name}; a .gif needs only Pillow") from exc
    return path


def check_video_options(path: str | Path, slowdown: float = DEFAULT_SLOWDOWN, fps: float = DEFAULT_FPS) -> Path:
    """Everything ``record_video`` would refuse, checked before any work: the file (its folder, not a folder
    itself, its suffix and writer), the slow-motion factor and the frame rate (positive, finite)."""
    for name, value in (("video_slowdown", slowdown), ("video fps", fps)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0 < value < float("inf")):
            raise ParameterError(f"{name} must be a positive number, got {value!r}")
    return check_video_path(check_output_path(path, "--video", "file"))


def _label(spec) -> str:
    return Path(spec).stem if str(spec).endswith(".zip") else str(spec)


def crossing_frames(controller_spec: str, vehicle: str | VehicleParams, speed_kmh: float, seed: int = 0,
                    env_kwargs: dict | None = None, gains: dict | None = None, fps: float = DEFAULT_FPS,
                    slowdown: float = DEFAULT_SLOWDOWN, summary: dict | None = None,
                    task: str | None = None) -> Iterator[np.ndarray]:
    """The frames of one crossing (module docstring), as they are drawn. ``summary`` (a dict), when given, is
    filled with ``steps``, ``end``, ``frames``, ``frame_every`` (control periods) and ``slowdown`` (the factor
    used). ``task``: the task's name in the episode's identity (default: ``task_of(env_kwargs)``)."""
    from maglev_env.render import FrameRenderer
    from maglev_env.vector_env import MaglevTwoSpanVectorEnv

    vehicle = load_vehicle(vehicle) if isinstance(vehicle, str) else vehicle
    env_kwargs = {**(env_kwargs or {}), "vehicle": vehicle}
    task = task_of(env_kwargs) if task is None else task
    venv = MaglevTwoSpanVectorEnv(num_envs=1, **env_kwargs)
    period_s = venv.config.dt_s * venv.config.control_substeps
    every = max(1, int(round(1.0 / (fps * slowdown * period_s))))
    used = 1.0 / (fps * every * period_s)
    summary = summary if summary is not None else {}
    summary.update(frame_every=every, slowdown=used, frames=0, steps=0, end="running")
    try:
        controller = bound_controller(controller_spec, vehicle, venv, gains, REGISTRY.get(controller_spec))
        reset_seed = episode_seed(seed, vehicle, float(speed_kmh), task)  # the harness's episode
        obs, _ = venv.reset(seed=[reset_seed], options={"speed_kmh": [float(speed_kmh)]})
        renderer = FrameRenderer(venv.core, 0)
        renderer.caption = (f"controller {_label(controller_spec)}, plant seed {seed}; video {used:.3g}x slower "
                            f"than real time (a frame every {every * period_s * 1e3:.3g} ms)")
        renderer.observe()
        summary["frames"] += 1
        yield renderer.draw()
        starts = np.ones(1, dtype=bool)
        steps = 0
        while True:
            action, _ = controller.predict(obs, episode_start=starts, deterministic=True)
            starts[:] = False
            obs, _, terminated, truncated, info = venv.step(np.asarray(action, dtype=np.float32).reshape(-1, 1))
            steps += 1
            renderer.observe()
            done = bool(terminated[0] or truncated[0])
            if done or steps % every == 0:
                summary["frames"] += 1
                yield renderer.draw()
            if done:
                summary["end"] = "crossed" if info["crossed"][0] else next(
                    (k for k in ("contact", "lost_levitation", "diverged") if info[k][0]), "truncated")
                break
        summary["steps"] = steps
    finally:
        venv.close()


def record_video(path: str | Path, controller_spec: str, vehicle: str | VehicleParams, speed_kmh: float,
                 seed: int = 0, env_kwargs: dict | None = None, gains: dict | None = None, fps: float = DEFAULT_FPS,
                 slowdown: float = DEFAULT_SLOWDOWN, task: str | None = None) -> dict:
    """Write the video of one crossing to ``path`` (.mp4 or .gif; written atomically). Returns ``path``, ``frames``,
    ``steps``, ``end``, ``frame_every``, ``slowdown`` and ``seconds`` (wall time of the whole recording)."""
    path = check_video_options(path, slowdown, fps)
    started = time.perf_counter()
    summary: dict = {}
    frames = crossing_frames(controller_spec, vehicle, speed_kmh, seed, env_kwargs, gains, fps, slowdown, summary, task)
    with atomic_path(path) as tmp:
        if path.suffix.lower() == ".gif":
            _write_gif(tmp, frames, fps)
        else:
            _write_mp4(tmp, frames, fps)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # a temporary file is private: the video gets the usual permissions
    return {"path": str(path), **summary, "seconds": time.perf_counter() - started}


def _write_mp4(path: Path, frames: Iterator[np.ndarray], fps: float) -> None:
    import imageio.v2 as imageio

    # yuv420p (any player), quality 7 of 10; the frame size is a multiple of 16 already
    with imageio.get_writer(path, format="FFMPEG", mode="I", fps=fps, codec="libx264", quality=7,
                            pixelformat="yuv420p", macro_block_size=16, ffmpeg_log_level="error") as writer:
        for frame in frames:
            writer.append_data(frame)


def _write_gif(path: Path, frames: Iterator[np.ndarray], fps: float) -> None:
    from PIL import Image

    # one fixed palette from the first frame (the colours never change): no per-frame palette search
    first = Image.fromarray(next(frames))
    palette = first.quantize(colors=64, method=Image.Quantize.MEDIANCUT)

    def rest():
        for frame in frames:
            yield Image.fromarray(frame).quantize(palette=palette, dither=Image.Dither.NONE)

    palette_first = first.quantize(palette=palette, dither=Image.Dither.NONE)
    palette_first.save(path, format="GIF", save_all=True, append_images=rest(), duration=int(round(1000.0 / fps)),
                       loop=0, optimize=False)
