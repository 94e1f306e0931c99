"""Saved SB3 policies as controllers with the harness's ``predict`` (observation statistics applied)."""
from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np

from maglev_env.params import ParameterError


def _bundle_paths(path: str | Path) -> tuple[Path, Path, Path]:
    path = Path(path)
    stem = path.with_suffix("")
    return path, Path(f"{stem}_vecnormalize.pkl"), Path(f"{stem}.json")


def policy_metadata(path: str | Path) -> dict:
    """The ``<stem>.json`` written beside a model by ``maglev train`` (algo, env kwargs)."""
    _, _, meta = _bundle_paths(path)
    if not meta.is_file():
        raise ParameterError(f"controller: {meta} (written by maglev train beside the model) is missing")
    return json.loads(meta.read_text())


def policy_env_kwargs(path: str | Path) -> dict:
    """Env arguments the policy was trained with, less the sampled ones (speed, vehicle)."""
    kwargs = dict(policy_metadata(path).get("env_kwargs", {}))
    for key in ("vehicle", "speed_kmh", "speed_schedule"):
        kwargs.pop(key, None)
    return kwargs


class LearnedPolicy:
    """An SB3 model whose observations are normalised with the statistics saved at training time."""

    def __init__(self, model, obs_rms=None, clip_obs: float = 10.0, epsilon: float = 1e-8):
        self.model = model
        self.obs_rms = obs_rms
        self.clip_obs = clip_obs
        self.epsilon = epsilon

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        if self.obs_rms is None:
            return obs
        return np.clip((obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.epsilon),
                       -self.clip_obs, self.clip_obs).astype(np.float32)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = self.normalize(np.asarray(observation, dtype=np.float32))
        return self.model.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)


def load_policy(path: str | Path) -> LearnedPolicy:
    """Load ``path`` (.zip) with its ``_vecnormalize.pkl`` and ``.json`` companions."""
    import stable_baselines3 as sb3

    model_path, stats_path, _ = _bundle_paths(path)
    if not model_path.is_file():
        raise ParameterError(f"controller: no model file {str(model_path)!r}")
    algo = policy_metadata(path)["algo"]
    cls = {"ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3}[algo]
    model = cls.load(model_path, device="cpu")
    obs_rms, clip_obs, epsilon = None, 10.0, 1e-8
    if stats_path.is_file():
        with open(stats_path, "rb") as handle:
            vecnorm = pickle.load(handle)  # VecNormalize without its venv: only the statistics are used
        if vecnorm.norm_obs:
            obs_rms, clip_obs, epsilon = vecnorm.obs_rms, vecnorm.clip_obs, vecnorm.epsilon
    return LearnedPolicy(model, obs_rms, clip_obs, epsilon)
