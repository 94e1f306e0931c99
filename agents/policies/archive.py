"""An SB3 model archive: its data read without unpickling, checked against the model's metadata, then loaded;
and the observation statistics saved beside it."""
from __future__ import annotations

import json
import os
import pickle
import re
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from maglev_env import ENV_ID
from maglev_env.messages import one_line

from ..common.errors import ModelLoadError
from .algos import ALGOS, algo_class


def zip_data(path: str | Path) -> dict:
    """The ``data`` entry (JSON) of an SB3 model archive, read without unpickling anything."""
    path = Path(path)
    if not path.is_file():
        raise ModelLoadError(f"controller: no model file {str(path)!r}")
    try:
        with zipfile.ZipFile(path) as archive:
            names = archive.namelist()
            if "data" not in names or "policy.pth" not in names:
                raise ModelLoadError(f"controller: {path} is not a complete SB3 model zip (truncated or corrupt: "
                                     f"no 'data'/'policy.pth' entry)")
            data = json.loads(archive.read("data"))
    except ModelLoadError:
        raise
    except (zipfile.BadZipFile, OSError, EOFError, ValueError, KeyError) as exc:
        raise ModelLoadError(f"controller: {path} is not a readable SB3 model zip (truncated or corrupt: "
                             f"{one_line(exc)})") from exc
    if not isinstance(data, dict):
        raise ModelLoadError(f"controller: {path}: the archive's data is not a mapping")
    return data


def zip_algo(data: dict) -> str | None:
    """The algorithm an SB3 archive's data belongs to (from the attributes only that algorithm saves)."""
    module = str((data.get("policy_class") or {}).get("__module__", "")) if isinstance(data.get("policy_class"),
                                                                                       dict) else ""
    if "policy_delay" in data or module.startswith("stable_baselines3.td3"):
        return "td3"
    if "target_entropy" in data or module.startswith("stable_baselines3.sac"):
        return "sac"
    if "clip_range" in data and "n_epochs" in data:
        return "ppo"
    return None


def _space_shape(data: dict, key: str) -> tuple[int, ...] | None:
    space = data.get(key)
    if isinstance(space, dict) and isinstance(space.get("_shape"), list):
        return tuple(int(n) for n in space["_shape"])
    return None


def env_spaces(env_kwargs: dict, source: str) -> tuple[Any, Any]:
    """(observation space, action space) of MaglevTwoSpan-v0 built with ``env_kwargs``."""
    import gymnasium as gym

    import maglev_env  # noqa: F401  (registers the env id)

    try:
        env = gym.make(ENV_ID, **env_kwargs)
    except (TypeError, ValueError, KeyError) as exc:
        raise ModelLoadError(f"controller: the env kwargs in {source} do not build {ENV_ID}: {one_line(exc)}") from exc
    try:
        return env.observation_space, env.action_space
    finally:
        env.close()


def check_archive(path: str | Path, algo: str, env_kwargs: dict, source: str, memory=None) -> dict:
    """Check the archive at ``path`` against its metadata (``algo``, env kwargs from ``source``; ``memory``: the
    ``HistorySpec`` a policy with memory acts through, whose features are its observation); returns its data."""
    path = Path(path)
    data = zip_data(path)
    found = zip_algo(data)
    if found is None:
        raise ModelLoadError(f"controller: {path} holds no {'/'.join(a.upper() for a in ALGOS)} model")
    if found != algo:
        raise ModelLoadError(f"controller: {source} says algo {algo!r} but {path} holds a {found.upper()} model")
    obs_space, act_space = env_spaces(env_kwargs, source)
    if memory is not None:
        obs_space = memory.observation_space(obs_space)
    for key, space in (("observation_space", obs_space), ("action_space", act_space)):
        shape = _space_shape(data, key)
        if shape is not None and shape != tuple(space.shape):
            raise ModelLoadError(f"controller: {path} was trained on another env: its {key.replace('_', ' ')} has "
                                 f"shape {shape}, {ENV_ID} with the model's env kwargs has {tuple(space.shape)}")
    return data


TRUST_PICKLE_ENV = "MAGLEV_TRUST_PICKLE"  # =1: read a model's pickled statistics (runs code from the file)
STATS_FORMAT = "maglev-vecnormalize/1"


def pickle_trusted() -> bool:
    """Whether the user opted in (``MAGLEV_TRUST_PICKLE=1``) to unpickling a model folder's statistics."""
    return os.environ.get(TRUST_PICKLE_ENV, "").strip().lower() in ("1", "true", "yes")


def _policy_kwargs(value: Any, path: Path) -> dict:
    """The policy_kwargs of an archive's data without unpickling: SB3 pickles the dict when it holds a class
    (``activation_fn``) but writes each entry beside the pickle, JSON where it can and ``str()`` otherwise; a
    ``torch.nn`` module class is read back from its ``<class '...'>`` text, anything else not JSON is refused."""
    if not isinstance(value, dict):
        return {}
    if ":serialized:" not in value:
        return dict(value)
    import torch

    kwargs = {}
    for key, item in value.items():
        if key.startswith(":"):
            continue
        match = re.fullmatch(r"<class 'torch\.nn\.modules\.[a-z_.]+\.([A-Za-z0-9_]+)'>", item) \
            if isinstance(item, str) else None
        if match:
            cls = getattr(torch.nn, match[1], None)
            if not (isinstance(cls, type) and issubclass(cls, torch.nn.Module)):
                raise ModelLoadError(f"controller: {path}: policy_kwargs {key} {item!r} is not a torch.nn module")
            kwargs[key] = cls
        elif isinstance(item, str) and item.startswith("<"):
            raise ModelLoadError(f"controller: {path}: policy_kwargs {key} is {item!r}, which only unpickling could "
                                 f"restore; it is not loaded (a model folder is data)")
        else:
            kwargs[key] = item
    return kwargs


def safe_custom_objects(data: dict, algo: str, obs_space, act_space, path: Path) -> dict:
    """SB3 ``custom_objects`` replacing EVERY pickled (``:serialized:``) field of an archive's data, so that
    ``load`` unpickles nothing (SB3 2.9 reads the weights with ``torch.load(weights_only=True)``): the policy
    class from the algorithm, the spaces from the env, policy_kwargs from their text, and, for what prediction does
    not use (schedules, buffers' classes, last observations, action noise), neutral values."""
    import collections

    from stable_baselines3.common.type_aliases import TrainFreq, TrainFrequencyUnit

    cls = algo_class(algo)
    replace: dict[str, Any] = {"policy_class": cls.policy_aliases["MlpPolicy"], "observation_space": obs_space,
                               "action_space": act_space, "lr_schedule": lambda _: 0.0, "clip_range": 0.2,
                               # a schedule the RL Zoo pickles (lin_3e-4): a constant (prediction uses none)
                               "learning_rate": 0.0, "ent_coef": 0.0, "vf_coef": 0.5,
                               "clip_range_vf": None, "replay_buffer_class": None, "rollout_buffer_class": None,
                               "action_noise": None, "_last_obs": None, "_last_episode_starts": None,
                               "_last_original_obs": None, "ep_info_buffer": collections.deque(maxlen=100),
                               "ep_success_buffer": collections.deque(maxlen=100), "target_entropy": -1.0,
                               "train_freq": TrainFreq(1, TrainFrequencyUnit.STEP), "env": None}
    found = {}
    for key, value in data.items():
        if not (isinstance(value, dict) and ":serialized:" in value):
            continue
        if key == "policy_kwargs":
            found[key] = _policy_kwargs(value, path)
        else:
            found[key] = replace.get(key)  # an unknown pickled field: None (never unpickled)
    for key in ("policy_class", "observation_space", "action_space"):  # whatever the archive holds there
        found[key] = replace[key]
    return found


def load_model(path: str | Path, algo: str, safe_spaces: tuple | None = None, data: dict | None = None,
               **load_kwargs):
    """``<SB3 class>.load(path, **load_kwargs)`` with every failure turned into one ModelLoadError line.

    ``safe_spaces`` (observation, action space): load for prediction without unpickling anything from the
    archive (:func:`safe_custom_objects`; ``data`` is its JSON, read if not given). Without it (``--resume`` of
    one's own run) SB3's full load runs, which unpickles the archive's schedules and classes.
    ``load_kwargs`` may carry ``env`` (SB3 then checks the spaces too) and ``device``.
    """
    cls = algo_class(algo)
    load_kwargs.setdefault("device", "cpu")
    if safe_spaces is not None:
        data = zip_data(path) if data is None else data
        load_kwargs["custom_objects"] = {**safe_custom_objects(data, algo, *safe_spaces, Path(path)),
                                         **load_kwargs.get("custom_objects", {})}
    try:
        return cls.load(path, **load_kwargs)
    except ModelLoadError:
        raise
    except Exception as exc:  # noqa: BLE001 - SB3/torch/pickle raise a dozen kinds for a bad archive
        raise ModelLoadError(f"controller: {path} cannot be loaded as {algo.upper()}: {one_line(exc)}") from exc


class Stats:
    """Observation (and return) statistics of a ``VecNormalize``, as plain data (JSON beside the model)."""

    FIELDS = ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "gamma", "epsilon")

    def __init__(self, obs_rms, ret_rms, norm_obs=True, norm_reward=True, clip_obs=10.0, clip_reward=10.0,
                 gamma=0.99, epsilon=1e-8):
        self.obs_rms, self.ret_rms = obs_rms, ret_rms
        self.norm_obs, self.norm_reward = bool(norm_obs), bool(norm_reward)
        self.clip_obs, self.clip_reward = float(clip_obs), float(clip_reward)
        self.gamma, self.epsilon = float(gamma), float(epsilon)

    @classmethod
    def of(cls, vecnorm) -> Stats:
        return cls(vecnorm.obs_rms, vecnorm.ret_rms, **{k: getattr(vecnorm, k) for k in cls.FIELDS})

    def to_dict(self) -> dict:
        def rms(r):
            return {"mean": np.asarray(r.mean, dtype=np.float64).tolist(),
                    "var": np.asarray(r.var, dtype=np.float64).tolist(), "count": float(r.count)}

        return {"format": STATS_FORMAT, **{k: getattr(self, k) for k in self.FIELDS},
                "obs_rms": rms(self.obs_rms), "ret_rms": rms(self.ret_rms)}

    def vecnormalize(self, venv):
        """A ``VecNormalize`` over ``venv`` holding these statistics (training: ``--resume``)."""
        from stable_baselines3.common.vec_env import VecNormalize

        vecnorm = VecNormalize(venv, **{k: getattr(self, k) for k in self.FIELDS})
        vecnorm.obs_rms, vecnorm.ret_rms = self.obs_rms, self.ret_rms
        return vecnorm


def write_stats_json(vecnorm, path: str | Path) -> Path:
    """``vecnorm``'s statistics as strict JSON at ``path`` (atomically)."""
    from ..common.files import write_json_atomic

    stats = vecnorm if isinstance(vecnorm, Stats) else Stats.of(vecnorm)
    return write_json_atomic(path, stats.to_dict())


def _rms(value: Any, key: str, path: Path):
    from stable_baselines3.common.running_mean_std import RunningMeanStd

    if not isinstance(value, dict) or not {"mean", "var", "count"} <= set(value):
        raise ModelLoadError(f"controller: {path}: {key} must hold mean, var and count")
    try:
        mean = np.asarray(value["mean"], dtype=np.float64)
        var = np.asarray(value["var"], dtype=np.float64)
        count = float(value["count"])
    except (TypeError, ValueError) as exc:
        raise ModelLoadError(f"controller: {path}: {key} does not hold numbers: {one_line(exc)}") from None
    if mean.shape != var.shape or not (np.isfinite(mean).all() and np.isfinite(var).all() and (var >= 0).all()):
        raise ModelLoadError(f"controller: {path}: {key} must hold finite mean and var >= 0 of one shape")
    rms = RunningMeanStd(shape=mean.shape)
    rms.mean, rms.var, rms.count = mean, var, count
    return rms


#: the allowed range of each number of the statistics: (low, high, low included, high included)
STATS_RANGES = {"clip_obs": (0.0, np.inf, False, False), "clip_reward": (0.0, np.inf, False, False),
                "gamma": (0.0, 1.0, True, True), "epsilon": (0.0, 1.0, False, True)}


def _check_stats_ranges(stats: Stats, path: Path) -> None:
    """Each number of the statistics in its range (``STATS_RANGES``; a count >= 0): a clip of 0 or an epsilon of -1
    would otherwise load and fail in the network's first forward pass with an error naming no file."""
    for key, (low, high, low_in, high_in) in STATS_RANGES.items():
        value = float(getattr(stats, key))
        ok = np.isfinite(value) and (value >= low if low_in else value > low) and (
            value <= high if high_in else value < high)
        if not ok:
            interval = f"{'[' if low_in else '('}{low:g}, {high:g}{']' if high_in else ')'}"
            raise ModelLoadError(f"controller: {path}: {key} = {value!r} is outside its range {interval}")
    for key in ("obs_rms", "ret_rms"):
        count = float(getattr(getattr(stats, key), "count", 0.0))
        if not (np.isfinite(count) and count >= 0):
            raise ModelLoadError(f"controller: {path}: {key}.count = {count!r} must be a finite number >= 0")


def read_stats_json(path: str | Path) -> Stats:
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ModelLoadError(f"controller: {path} is not readable statistics JSON (truncated or corrupt: "
                             f"{one_line(exc)})") from exc
    if not isinstance(data, dict) or data.get("format") != STATS_FORMAT:
        raise ModelLoadError(f"controller: {path} is not observation statistics (no \"format\": \"{STATS_FORMAT}\")")
    kwargs = {}
    for key in Stats.FIELDS:
        value = data.get(key)
        ok = isinstance(value, bool) if key.startswith("norm_") else (
            isinstance(value, (int, float)) and not isinstance(value, bool) and np.isfinite(value))
        if not ok:
            raise ModelLoadError(f"controller: {path}: {key} is missing or not a "
                                 f"{'true/false' if key.startswith('norm_') else 'finite number'}")
        kwargs[key] = value
    return Stats(_rms(data.get("obs_rms"), "obs_rms", path), _rms(data.get("ret_rms"), "ret_rms", path), **kwargs)


def _read_stats_pickle(path: Path, trusted: bool = False) -> Stats:
    from stable_baselines3.common.vec_env import VecNormalize

    if not (trusted or pickle_trusted()):
        raise ModelLoadError(
            f"controller: {path} holds pickled statistics, and unpickling a file can run any code in it; "
            f"convert it once if you trust it (python -m agents.policies.stats {path}) or set "
            f"{TRUST_PICKLE_ENV}=1")
    try:
        with open(path, "rb") as handle:
            vecnorm = pickle.load(handle)  # noqa: S301 - the user opted in (MAGLEV_TRUST_PICKLE=1)
    except Exception as exc:  # noqa: BLE001 - UnpicklingError, EOFError, ValueError, ImportError, ...
        raise ModelLoadError(f"controller: {path} is not a readable observation-statistics pickle "
                             f"(truncated or corrupt: {one_line(exc)})") from exc
    if not isinstance(vecnorm, VecNormalize):
        raise ModelLoadError(f"controller: {path} holds a {type(vecnorm).__name__}, not SB3's VecNormalize statistics")
    return Stats.of(vecnorm)


def load_stats(path: str | Path, obs_shape: tuple[int, ...] | None = None, trusted: bool = False) -> Stats:
    """The statistics at ``path``: plain JSON (``*.json``), or a pickle (``*.pkl``) only with the opt-in
    ``MAGLEV_TRUST_PICKLE=1`` or ``trusted`` (``--resume`` of one's own run); checked to fit ``obs_shape``."""
    path = Path(path)
    stats = read_stats_json(path) if path.suffix == ".json" else _read_stats_pickle(path, trusted)
    _check_stats_ranges(stats, path)
    if stats.norm_obs and obs_shape is not None:
        mean = np.asarray(getattr(stats.obs_rms, "mean", None))
        if mean.shape != tuple(obs_shape):
            raise ModelLoadError(f"controller: the statistics in {path} have shape {mean.shape}, the model's "
                                 f"observations {tuple(obs_shape)}")
    return stats


def load_vecnormalize(path: str | Path, obs_shape: tuple[int, ...] | None = None) -> Stats:
    """Kept name: :func:`load_stats`."""
    return load_stats(path, obs_shape)
