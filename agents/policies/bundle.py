"""The files of a saved model: where its metadata and statistics lie, and the metadata, read and checked.

Two layouts load:

* ``maglev train``'s: ``<stem>.zip`` with ``<stem>.json`` (algo, env id, env kwargs) and
  ``<stem>_vecnormalize.json`` (observation statistics, plain; the ``.pkl`` beside it is SB3's) beside it;
* a ``maglev train`` checkpoint, ``<run>/checkpoints/<algo>_<N>_steps.zip``: the run's JSON (final, best or
  interrupted model) and ``<algo>_vecnormalize_<N>_steps.pkl``;
* the RL Zoo's (``python -m rl_zoo3.train ...``): ``<run>/MaglevTwoSpan-v0.zip`` (or ``best_model.zip``,
  ``rl_model_<N>_steps.zip``) with a ``<run>/MaglevTwoSpan-v0/`` folder holding ``config.yml``, ``args.yml``
  and ``vecnormalize.pkl``; it is used when no ``<stem>.json`` is beside the zip.

Everything is checked at load, before any episode: the zip must be a readable SB3 archive; the metadata must
name a known algorithm that agrees with the archive's own data (a PPO zip labelled ``sac`` is refused); the
archive's observation and action spaces must equal those of MaglevTwoSpan-v0 built with the model's env kwargs;
the statistics pickle must hold a VecNormalize whose statistics fit that observation space. Any failure raises
:class:`agents.common.errors.ModelLoadError` (a ParameterError) with one line naming the file and what is wrong.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import yaml

from maglev_env import ENV_ID
from maglev_env.messages import one_line
from maglev_env.tasks import TASK_ENV_IDS
from maglev_env.yaml_safe import UniqueKeyLoader

from ..common.errors import ModelLoadError
from .algos import ALGOS
from .options import _as_option
from .residual import ResidualSpec

#: env settings of training that an evaluation does not inherit from the model: the sampled ones, and the rail bank
#: (a model trained on the training rails is evaluated on the test rails, agents.common.rails)
_SAMPLED_KWARGS = ("vehicle", "speed_kmh", "speed_sampling", "speed_schedule", "rail_bank")


def _bundle_paths(path: str | Path) -> tuple[Path, Path, Path]:
    path = Path(path)
    stem = path.with_suffix("")
    return path, Path(f"{stem}_vecnormalize.pkl"), Path(f"{stem}.json")


def _zoo_folder(model_path: Path) -> Path | None:
    """The RL Zoo's ``<run>/<env id>/`` folder (config.yml, args.yml) beside ``model_path``, if there is one."""
    folder = model_path.parent / ENV_ID
    if (folder / "config.yml").is_file():
        return folder
    others = sorted(p.parent for p in model_path.parent.glob("*/config.yml"))
    return others[0] if others else None


class _ZooLoader(UniqueKeyLoader):
    """Safe YAML loader (duplicate keys refused) that also reads the ``OrderedDict`` tag the RL Zoo writes (as a
    plain dict)."""


def _ordered_dict(loader: yaml.SafeLoader, node: yaml.Node) -> dict:
    pairs = loader.construct_sequence(node, deep=True)
    items = pairs[0] if len(pairs) == 1 and isinstance(pairs[0], list) else pairs
    return {key: value for key, value in items}


_ZooLoader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", _ordered_dict)


def _read_zoo_yaml(path: Path) -> dict:
    try:
        with open(path, encoding="utf-8") as handle:
            data = yaml.load(handle, Loader=_ZooLoader)  # noqa: S506 - a SafeLoader subclass
    except (OSError, yaml.YAMLError) as exc:
        raise ModelLoadError(f"controller: cannot read the RL Zoo file {path}: {one_line(exc)}") from exc
    if not isinstance(data, dict):
        raise ModelLoadError(f"controller: the RL Zoo file {path} does not hold a mapping")
    return data


def _zoo_metadata(model_path: Path, folder: Path) -> dict:
    """Metadata in ``maglev train``'s form from the Zoo's config.yml (hyperparameters) and args.yml (command)."""
    config = _read_zoo_yaml(folder / "config.yml")
    args = _read_zoo_yaml(folder / "args.yml") if (folder / "args.yml").is_file() else {}
    algo = args.get("algo")
    env_id = args.get("env", folder.name)
    env_kwargs = config.get("env_kwargs") or {}
    if not isinstance(env_kwargs, dict):
        raise ModelLoadError(f"controller: env_kwargs in {folder / 'config.yml'} is not a mapping")
    env_kwargs = dict(env_kwargs)
    if isinstance(args.get("env_kwargs"), dict):
        env_kwargs.update(args["env_kwargs"])  # the command line's --env-kwargs override the config, as in the Zoo
    meta = {"algo": algo, "env_id": env_id, "env_kwargs": env_kwargs, "source": "rl_zoo",
            "normalize": config.get("normalize", False)}
    if algo is None:
        raise ModelLoadError(f"controller: {folder / 'args.yml'} (RL Zoo) names no algo")
    return meta


def _checked_metadata(meta: Any, source: Path) -> dict:
    if not isinstance(meta, dict):
        raise ModelLoadError(f"controller: {source} must hold a JSON object with algo, env_id, env_kwargs")
    algo = meta.get("algo")
    if algo is None:
        raise ModelLoadError(f"controller: {source} has no 'algo' (one of {', '.join(ALGOS)})")
    if not isinstance(algo, str) or algo.lower() not in ALGOS:
        raise ModelLoadError(f"controller: {source} names algo {algo!r}; allowed: {', '.join(ALGOS)}")
    env_id = meta.get("env_id", ENV_ID)
    if env_id not in TASK_ENV_IDS.values():
        raise ModelLoadError(f"controller: {source} is for env {env_id!r}, not one of {', '.join(TASK_ENV_IDS.values())}")
    env_kwargs = meta.get("env_kwargs", {}) or {}
    if not isinstance(env_kwargs, dict):
        raise ModelLoadError(f"controller: env_kwargs in {source} must be a mapping, got {type(env_kwargs).__name__}")
    if meta.get("residual") is not None:  # a residual policy (agents/policies/residual.py): its base must be valid
        try:
            ResidualSpec.from_dict(meta["residual"])
        except (TypeError, ValueError) as exc:
            raise ModelLoadError(f"controller: {source}: {exc}") from None
    return {**meta, "algo": algo.lower(), "env_id": env_id, "env_kwargs": dict(env_kwargs)}


@_as_option("controller")
def policy_metadata(path: str | Path) -> dict:
    """Algorithm and env kwargs of the model at ``path``: its ``<stem>.json`` (written by ``maglev train``), or,
    with none, the RL Zoo's ``config.yml``/``args.yml`` beside it. Raises ModelLoadError naming the file."""
    model_path, _, meta_path = _bundle_paths(path)
    if meta_path.is_file():
        try:
            meta = json.loads(meta_path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ModelLoadError(f"controller: {meta_path} is not readable JSON: {one_line(exc)}") from exc
        return _checked_metadata(meta, meta_path)
    folder = _zoo_folder(model_path)
    if folder is not None:
        return _checked_metadata(_zoo_metadata(model_path, folder), folder / "args.yml")
    run_meta = _run_metadata_for_checkpoint(model_path)
    if run_meta is not None:
        return policy_metadata(run_meta)
    raise ModelLoadError(f"controller: neither {meta_path} (written by maglev train beside the model) nor an RL Zoo "
                         f"folder {model_path.parent / ENV_ID}/config.yml was found")


def _run_metadata_for_checkpoint(model_path: Path) -> Path | None:
    """For ``<run>/checkpoints/<algo>_<N>_steps.zip`` (maglev train): a model of the same run whose JSON
    describes it (same algorithm and env kwargs), else None."""
    if model_path.parent.name != "checkpoints" or not model_path.stem.endswith("_steps"):
        return None
    for stem in ("final_model", "best_model", "interrupted_model"):
        if (model_path.parent.parent / f"{stem}.json").is_file():
            return model_path.parent.parent / f"{stem}.zip"
    return None


@_as_option("controller")
def policy_env_kwargs(path: str | Path) -> dict:
    """Env arguments the policy was trained with, less the sampled ones (speed, how it is sampled, vehicle) and the
    rail bank (evaluation is on the test rails)."""
    kwargs = dict(policy_metadata(path).get("env_kwargs", {}))
    for key in _SAMPLED_KWARGS:
        kwargs.pop(key, None)
    return kwargs


def _prefer_json(pkl: Path) -> Path | None:
    """The plain statistics beside a ``*.pkl`` name (``*.json``) if written, else the pickle if present."""
    plain = pkl.with_suffix(".json")
    if plain.is_file():
        return plain
    return pkl if pkl.is_file() else None


def stats_path_for(path: str | Path) -> Path | None:
    """The observation statistics of the model at ``path``: ``<stem>_vecnormalize.json`` (plain; else the
    ``.pkl``), else a checkpoint's ``<prefix>_vecnormalize_<N>_steps.json``/``.pkl`` or the Zoo's
    ``<env id>/vecnormalize.json``/``.pkl``; None if none. A pickle is read only with ``MAGLEV_TRUST_PICKLE=1``."""
    model_path, stats, _ = _bundle_paths(path)
    found = _prefer_json(stats)
    if found is not None:
        return found
    name = model_path.stem
    if name.endswith("_steps") and "_" in name:
        # checkpoints: the Zoo's rl_model_<N>_steps.zip and maglev train's <algo>_<N>_steps.zip keep their
        # statistics in <prefix>_vecnormalize_<N>_steps.pkl (.json beside it from maglev train)
        prefix, _, rest = name.partition("_") if not name.startswith("rl_model_") else ("rl_model", "_",
                                                                                        name[len("rl_model_"):])
        found = _prefer_json(model_path.parent / f"{prefix}_vecnormalize_{rest}.pkl")
        if found is not None:
            return found
    folder = _zoo_folder(model_path)
    if folder is not None:
        return _prefer_json(folder / "vecnormalize.pkl")
    return None


def model_files(path: str | Path) -> list[tuple[str, Path]]:
    """(role, file) of every file that loading the model at ``path`` can read: the zip, its metadata (``<stem>.json``,
    or the RL Zoo's ``config.yml``/``args.yml``) and its observation statistics (``<stem>_vecnormalize.json`` and
    ``.pkl``, or the checkpoint's / the Zoo's), those that exist. Roles, not paths: a copied or moved model is the
    same model."""
    path = Path(path)
    stem = path.with_suffix("")
    candidates = [("model.zip", path), ("metadata.json", Path(f"{stem}.json")),
                  ("vecnormalize.json", Path(f"{stem}_vecnormalize.json")),
                  ("vecnormalize.pkl", Path(f"{stem}_vecnormalize.pkl"))]
    run_meta = _run_metadata_for_checkpoint(path)
    if run_meta is not None:  # a checkpoint, described by its run's model's JSON
        candidates.append(("run-metadata.json", run_meta.with_suffix(".json")))
    stats = stats_path_for(path)
    if stats is not None:
        candidates.append((f"stats{stats.suffix}", stats))
        other = stats.with_suffix(".pkl" if stats.suffix == ".json" else ".json")
        candidates.append((f"stats{other.suffix}", other))
    zoo = _zoo_folder(path)
    if zoo is not None:
        candidates += [("zoo/config.yml", zoo / "config.yml"), ("zoo/args.yml", zoo / "args.yml")]
    seen, files = set(), []
    for role, file in candidates:
        if file.is_file() and file.resolve() not in seen:
            seen.add(file.resolve())
            files.append((role, file))
    return files
