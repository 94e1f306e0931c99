"""Frames per second of the env's renderer, and the wall time of a crossing's video.

    python benchmarks/render_speed.py [--frames 200] [--speed-kmh 150] [--no-video] [--old]

Prints, measured in this one run (ratios are what to compare across machines):

* ``env.render()`` frames per second at 1024 x 576 (Pillow drawing into a reused image, traces of every control
  period so far), on a crossing of gap-pid at ``--speed-kmh``, the frame drawn after each env step;
* with ``--old``: the matplotlib renderer this replaced (a figure redrawn per frame, 640 x 320), from git
  revision f141eea, in the same run (needs git and that revision in the repository);
* the wall time of ``maglev evaluate --video`` for one crossing, .mp4 (if imageio-ffmpeg is installed) and
  .gif, with its number of frames (the default 10x slow motion at 25 fps);
* with ``--record-video``: ``gymnasium.wrappers.RecordVideo`` (moviepy) over one whole crossing, a frame per
  control period, written at the env's ``metadata["render_fps"]`` (50 fps: 20x slow motion at 1 kHz control,
  ``metadata["render_slowdown"]``).
"""
from __future__ import annotations

import argparse
import importlib.util
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]

OLD_REVISION = "f141eea"


def frames_per_second(render, env, controller, n_frames: int) -> float:
    obs, _ = env.reset(seed=0)
    render()  # the first frame builds what is reused (figure, background, font)
    elapsed, frames = 0.0, 0
    while frames < n_frames:
        action, _ = controller.predict(obs[None], deterministic=True)
        obs, _, terminated, truncated, _ = env.step(np.asarray(action, np.float32).reshape(1))
        start = time.perf_counter()
        render()
        elapsed += time.perf_counter() - start
        frames += 1
        if terminated or truncated:
            obs, _ = env.reset()
    return frames / elapsed


def old_renderer():
    source = subprocess.run(["git", "-C", str(REPO), "show", f"{OLD_REVISION}:maglev_env/render.py"],
                            capture_output=True, text=True, check=True).stdout
    path = Path(tempfile.mkdtemp()) / "old_render.py"
    path.write_text(source.replace("from . import kernel as K", "from maglev_env import kernel as K"))
    spec = importlib.util.spec_from_file_location("old_render", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.render_frame


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--speed-kmh", type=float, default=150.0)
    parser.add_argument("--no-video", action="store_true", help="skip the video timings")
    parser.add_argument("--old", action="store_true", help=f"also time the matplotlib renderer of {OLD_REVISION}")
    parser.add_argument("--record-video", action="store_true", help="also time gymnasium's RecordVideo (moviepy)")
    args = parser.parse_args()

    from agents.evaluation import make_controller
    from maglev_env.env import MaglevTwoSpanEnv
    from maglev_env.params import load_vehicle

    env = MaglevTwoSpanEnv(render_mode="rgb_array", vehicle="MG-1", speed_kmh=args.speed_kmh)
    controller = make_controller("gap-pid", load_vehicle("MG-1"), env.config)
    frame = env.render() if env.reset(seed=0) else None
    new = frames_per_second(env.render, env, controller, args.frames)
    print(f"env.render() {frame.shape[1]}x{frame.shape[0]}: {new:.0f} frames/s ({1e3 / new:.1f} ms a frame)")
    if args.old:
        render_frame, cache = old_renderer(), {}
        old = frames_per_second(lambda: render_frame(env.core, 0, cache), env, controller, max(20, args.frames // 5))
        print(f"old matplotlib renderer ({OLD_REVISION}) 640x320: {old:.1f} frames/s ({1e3 / old:.0f} ms a frame); "
              f"new / old = {new / old:.0f}x")
    if args.record_video:
        import gymnasium as gym

        with tempfile.TemporaryDirectory() as tmp:
            env = gym.wrappers.RecordVideo(gym.make("MaglevTwoSpan-v0", render_mode="rgb_array", vehicle="MG-1",
                                                    speed_kmh=args.speed_kmh), str(Path(tmp) / "videos"),
                                           disable_logger=True)
            start = time.perf_counter()
            obs, _ = env.reset(seed=0)
            steps, done = 0, False
            while not done:
                action, _ = controller.predict(obs[None], deterministic=True)
                obs, _, terminated, truncated, _ = env.step(np.asarray(action, np.float32).reshape(1))
                steps, done = steps + 1, terminated or truncated
            env.close()
            print(f"RecordVideo: a {steps}-step crossing at {args.speed_kmh:g} km/h, {steps + 1} frames, in "
                  f"{time.perf_counter() - start:.1f} s")
    if not args.no_video:
        from agents.evaluation.video import record_video

        suffixes = [".gif"]
        try:
            import imageio_ffmpeg  # noqa: F401

            suffixes.insert(0, ".mp4")
        except ImportError:
            print("(imageio-ffmpeg not installed: no .mp4 timing)")
        with tempfile.TemporaryDirectory() as tmp:
            for suffix in suffixes:
                done = record_video(Path(tmp) / f"crossing{suffix}", "gap-pid", "MG-1", args.speed_kmh)
                size = Path(done["path"]).stat().st_size / 1e6
                print(f"video {suffix}: {done['frames']} frames of a {done['steps']}-step crossing at "
                      f"{args.speed_kmh:g} km/h in {done['seconds']:.1f} s ({size:.1f} MB, {done['slowdown']:.3g}x "
                      f"slow motion)")


if __name__ == "__main__":
    main()
