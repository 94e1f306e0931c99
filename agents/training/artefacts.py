"""What a training run writes and reads back: the model bundle (zip, statistics, metadata), checkpoints, and
``training_time.json``; every file written atomically (a temporary name, then a rename)."""
from __future__ import annotations

import json
import re
import sys
from pathlib import Path

from maglev_env.core import make_config
from maglev_env.tasks import env_id_of

from ..common.errors import ModelLoadError
from ..common.files import atomic_path, write_json_atomic
from ..policies import load_model, load_stats, write_stats_json, zip_algo, zip_data

_CKPT = re.compile(r"^(?P<algo>[a-z0-9]+)_(?P<steps>\d+)_steps$")


def save_model_atomic(model, path: Path) -> None:
    """``model.save`` to a temporary name beside ``path``, then renamed onto it."""
    with atomic_path(path) as tmp:
        model.save(tmp)


def save_vecnormalize_atomic(vecnorm, path: Path) -> None:
    """The statistics as plain JSON (``<name>.json``, what model loading reads) and as SB3's pickle (``path``,
    for SB3 and the RL Zoo's tools), each atomically; the JSON first."""
    write_stats_json(vecnorm, Path(path).with_suffix(".json"))
    with atomic_path(path) as tmp:
        vecnorm.save(str(tmp))


def save_bundle(model, venv, path: Path, algo: str, env_kwargs: dict, residual=None) -> None:
    """model zip + observation statistics + metadata, as ``agents.policies.load_policy`` reads them.

    The statistics and metadata go first and the zip last, so that a zip on disk implies its companions are."""
    from stable_baselines3.common.vec_env import VecNormalize

    stem = path.with_suffix("")
    if isinstance(venv, VecNormalize):
        save_vecnormalize_atomic(venv, Path(f"{stem}_vecnormalize.pkl"))
    # the control period the policy was trained at is written out even where it was the default, so that
    # a later change of the env's default cannot silently evaluate it at another rate
    config = make_config(dict(env_kwargs))
    kwargs = {"control_substeps": config.control_substeps, "dt_s": config.dt_s, **env_kwargs}
    # env_id names the task (MaglevTwoSpanRough-v1 for a policy of the rough task); the kwargs stay complete
    meta = {"algo": algo, "env_id": env_id_of(kwargs), "env_kwargs": kwargs, "normalize": isinstance(venv, VecNormalize)}
    if residual is not None:
        meta["residual"] = residual.to_dict()
    write_json_atomic(f"{stem}.json", meta)
    save_model_atomic(model, path)


def warn(message: str) -> None:
    print(f"warning: {message}", file=sys.stderr, flush=True)


def list_checkpoints(ckpt_dir: Path, algo: str) -> list[tuple[int, Path]]:
    """(steps, zip) of ``<algo>_<N>_steps.zip`` in ``ckpt_dir``, newest first (other names are ignored)."""
    found = []
    for path in ckpt_dir.glob(f"{algo}_*_steps.zip"):
        match = _CKPT.match(path.stem)
        if match and match["algo"] == algo:
            found.append((int(match["steps"]), path))
    return sorted(found, reverse=True)


def load_checkpoint(ckpt_dir: Path, algo: str, venv, normalize: bool, tensorboard_log: str):
    """(model, venv, steps, path) from the newest checkpoint that loads; unusable ones are skipped with a warning."""
    from stable_baselines3.common.vec_env import VecNormalize

    found = list_checkpoints(ckpt_dir, algo)
    if not found:
        raise ModelLoadError(f"resume: no checkpoint {algo}_<N>_steps.zip in {ckpt_dir}")
    problems = []
    for steps, path in found:
        try:
            data = zip_data(path)
            if zip_algo(data) != algo:
                raise ModelLoadError(f"resume: {path} does not hold a {algo.upper()} model")
            use_venv = venv
            if normalize:
                stats = ckpt_dir / f"{algo}_vecnormalize_{steps}_steps.json"
                if not stats.is_file():  # a run from before the plain statistics: its own pickle
                    stats = stats.with_suffix(".pkl")
                if not stats.is_file():
                    raise ModelLoadError(f"resume: the statistics {stats.with_suffix('.json')} of checkpoint "
                                         f"{path} are missing")
                loaded = load_stats(stats, venv.observation_space.shape, trusted=True)
                use_venv = loaded.vecnormalize(venv.venv if isinstance(venv, VecNormalize) else venv)
            model = load_model(path, algo, env=use_venv, tensorboard_log=tensorboard_log)
        except ModelLoadError as exc:
            reason = str(exc).split(": ", 1)[-1]  # drop the helper's own prefix: the context is resume
            warn(f"resume: skipping checkpoint {path.name}: {reason}")
            problems.append(reason)
            continue
        return model, use_venv, steps, path
    raise ModelLoadError(f"resume: none of the {len(found)} checkpoints in {ckpt_dir} loads (newest: {problems[0]})")


def read_training_time(path: Path) -> list[dict]:
    """The chunks recorded by earlier runs in ``training_time.json`` ([] if none or unreadable)."""
    if not path.is_file():
        return []
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        warn(f"{path} is unreadable ({exc}); its earlier chunks are not counted")
        return []
    if isinstance(info, dict) and isinstance(info.get("chunks"), list):
        return list(info["chunks"])
    if isinstance(info, dict) and "timesteps" in info and "wall_s" in info:  # a file from before chunks existed
        return [{"timesteps": info["timesteps"], "wall_s": info["wall_s"], "status": "completed"}]
    return []


def write_training_time(out: Path, algo: str, seed: int, chunks: list[dict], total_timesteps: int) -> dict:
    steps = sum(int(c["timesteps"]) for c in chunks)
    wall = sum(float(c["wall_s"]) for c in chunks)
    last = chunks[-1]
    info = {"algo": algo, "seed": seed,
            "timesteps": total_timesteps,  # the model's own count (num_timesteps), over every chunk
            "timesteps_requested": last["timesteps_requested"], "chunk_timesteps": last["timesteps"],
            "wall_s": wall, "steps_per_s": steps / wall if wall > 0 else 0.0, "chunks": chunks}
    write_json_atomic(out / "training_time.json", info)
    return info


def save_checkpoint(model, ckpt_dir: Path, algo: str) -> Path:
    """``<algo>_<N>_steps.zip`` in ``ckpt_dir``, its statistics first (a zip on disk implies its pkl)."""
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    vecnorm = model.get_vec_normalize_env()
    if vecnorm is not None:
        save_vecnormalize_atomic(vecnorm, ckpt_dir / f"{algo}_vecnormalize_{model.num_timesteps}_steps.pkl")
    path = ckpt_dir / f"{algo}_{model.num_timesteps}_steps.zip"
    save_model_atomic(model, path)
    return path
