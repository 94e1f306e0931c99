"""A saved SB3 policy as a controller of the harness: observations normalised with its training statistics.

Inference (``LearnedPolicy.predict``, deterministic) does not go through SB3's float32 ``predict``: at load the
actor network is copied once in float64 (``_Float64Actor``) and run on float64 observations, on one torch thread
(``INFERENCE_THREADS``, set at load like ``maglev train`` does). Why:

* threads: the network is small (two layers of 64 for the shipped models); torch's default pool (one thread per
  core) only adds synchronisation, and beside the env kernel or another process it oversubscribes the cores
  (``benchmarks/inference_threads.py``, figures in docs/performance.md);
* batch independence: a float32 matrix product's rounding depends on the batch it is computed in (BLAS picks
  other kernels and blockings for other row counts), so one cell's J differed between a batch of 4 and of 29.
  In float64 those differences are ~1e-16 relative, far below the float32 resolution of the action the env
  receives: the float32 action of an observation is the same alone and in any batch (tests/agents/policies/
  test_batch_independence.py; a mismatch would need a float64 value within ~1e-16 of a float32 rounding
  boundary, about one action in 1e9).

An architecture the float64 copy does not know (not an MLP on a flat Box observation) falls back to SB3's
``predict`` (float32, batch-dependent in the last bit); so does ``deterministic=False``.
"""
from __future__ import annotations

import copy
from pathlib import Path

import numpy as np

from ..common.errors import ModelLoadError
from .archive import _space_shape, check_archive, env_spaces, load_model, load_stats
from .bundle import _bundle_paths, policy_metadata, stats_path_for
from .memory import HistoryFeatures, memory_of
from .options import _as_option

INFERENCE_THREADS = 1  # torch threads of learned-policy inference (load_policy sets it; None leaves torch's pool)


class _Float64Actor:
    """The deterministic actor of an SB3 MlpPolicy (PPO, SAC, TD3), copied once in float64: ``__call__(obs)``
    maps a float64 (N, obs_dim) batch to (N, act_dim) actions as SB3's ``predict`` does (mean action; tanh and
    rescaling where the policy squashes, else clipping to the action space), in float64."""

    def __init__(self, net, squash: bool, low: np.ndarray, high: np.ndarray, tanh: bool):
        self.net, self.squash, self.tanh = net, squash, tanh
        self.low, self.high = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)

    @classmethod
    def of(cls, model) -> _Float64Actor | None:
        """The float64 actor of ``model``, or None for an architecture this copy does not cover."""
        import gymnasium as gym
        import torch
        from stable_baselines3.common.policies import ActorCriticPolicy
        from stable_baselines3.common.torch_layers import FlattenExtractor

        policy = getattr(model, "policy", None)
        if policy is None or not (isinstance(getattr(policy, "observation_space", None), gym.spaces.Box)
                                  and isinstance(getattr(policy, "action_space", None), gym.spaces.Box)):
            return None
        if not (isinstance(policy.observation_space, gym.spaces.Box) and isinstance(policy.action_space, gym.spaces.Box)
                and len(policy.observation_space.shape) == 1):
            return None
        if isinstance(policy, ActorCriticPolicy):  # PPO: action_net(policy_net(obs)), the Gaussian's mean
            if policy.use_sde or not isinstance(policy.pi_features_extractor, FlattenExtractor):
                return None
            layers, tanh = [*policy.mlp_extractor.policy_net, policy.action_net], False
        elif hasattr(policy, "actor") and hasattr(policy.actor, "mu"):
            actor = policy.actor
            if getattr(actor, "use_sde", False) or not isinstance(actor.features_extractor, FlattenExtractor):
                return None
            if hasattr(actor, "latent_pi"):  # SAC: tanh(mu(latent_pi(obs))), the squashed Gaussian's mode
                layers, tanh = [*actor.latent_pi, actor.mu], True
            else:  # TD3: mu(obs), its last layer a Tanh
                layers, tanh = [*actor.mu], False
        else:
            return None
        net = torch.nn.Sequential(*copy.deepcopy(layers)).double().eval()
        for param in net.parameters():
            param.requires_grad_(False)
        return cls(net, bool(policy.squash_output), policy.action_space.low, policy.action_space.high, tanh)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        import torch

        with torch.no_grad():
            out = self.net(torch.from_numpy(np.ascontiguousarray(obs, dtype=np.float64)))
            if self.tanh:
                out = torch.tanh(out)
        actions = out.numpy()
        if self.squash:
            return self.low + 0.5 * (actions + 1.0) * (self.high - self.low)
        return np.clip(actions, self.low, self.high)


class LearnedPolicy:
    """An SB3 model whose observations are normalised with the statistics saved at training time;
    ``metadata``: the run's JSON (algorithm, env kwargs, residual base) as read at load. Deterministic actions
    come from the float64 copy of the actor (module docstring) unless ``float64=False``."""

    def __init__(self, model, obs_rms=None, clip_obs: float = 10.0, epsilon: float = 1e-8, metadata=None,
                 float64: bool = True, memory=None):
        self.model = model
        #: a policy with memory (``agents.policies.memory``): its network reads the history features of ``memory``
        self.memory = memory
        self.history = None if memory is None else HistoryFeatures(memory)
        self.metadata = dict(metadata or {})
        self.obs_rms = obs_rms
        self.clip_obs = clip_obs
        self.epsilon = epsilon
        self.actor = _Float64Actor.of(model) if float64 else None

    def normalize(self, obs: np.ndarray, dtype=np.float32) -> np.ndarray:
        if self.obs_rms is None:
            return np.asarray(obs, dtype=dtype)
        return np.clip((obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.epsilon),
                       -self.clip_obs, self.clip_obs).astype(dtype)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        # observations as the env gives them (float32), as in training; normalised and evaluated in float64
        obs = np.asarray(observation, dtype=np.float32)
        if self.history is not None:  # the history features, in float32 as the policy was fitted on them
            obs = self.history(obs, episode_start).astype(np.float32)
        if self.actor is None or not deterministic:
            return self.model.predict(self.normalize(obs), state=state, episode_start=episode_start,
                                      deterministic=deterministic)
        single = obs.ndim == 1
        batch = self.normalize(obs.reshape(1, -1) if single else obs, dtype=np.float64)
        actions = self.actor(batch).astype(np.float32).reshape((-1, *self.model.action_space.shape))
        return (actions[0] if single else actions), state


def set_inference_threads(count: int | None = INFERENCE_THREADS) -> None:
    """Torch's intra-op thread count for inference (``None``: leave it)."""
    if count is not None:
        import torch

        if torch.get_num_threads() != count:
            torch.set_num_threads(count)


@_as_option("controller")
def load_policy(path: str | Path, threads: int | None = INFERENCE_THREADS) -> LearnedPolicy:
    """Load the model at ``path`` (.zip, either layout) with its statistics, all checked before any episode.
    ``threads``: torch's thread count from here on (default 1, as training; ``None`` leaves it)."""
    set_inference_threads(threads)
    model_path, _, meta_path = _bundle_paths(path)
    if not model_path.is_file():
        raise ModelLoadError(f"controller: no model file {str(model_path)!r}")
    meta = policy_metadata(model_path)
    source = str(meta_path) if meta.get("source") != "rl_zoo" else f"the RL Zoo config beside {model_path}"
    memory = memory_of(meta, source)
    data = check_archive(model_path, meta["algo"], meta["env_kwargs"], source, memory)
    # nothing from the model's folder is unpickled: pickled fields of the archive are replaced, the weights are
    # read with torch's weights_only, the statistics from JSON (a pickle only with MAGLEV_TRUST_PICKLE=1)
    obs_space, act_space = env_spaces(meta["env_kwargs"], source)
    if memory is not None:
        obs_space = memory.observation_space(obs_space)
    model = load_model(model_path, meta["algo"], safe_spaces=(obs_space, act_space), data=data)
    obs_rms, clip_obs, epsilon = None, 10.0, 1e-8
    stats_path = stats_path_for(model_path)
    if stats_path is not None:
        vecnorm = load_stats(stats_path, _space_shape(data, "observation_space"))
        if vecnorm.norm_obs:
            obs_rms, clip_obs, epsilon = vecnorm.obs_rms, vecnorm.clip_obs, vecnorm.epsilon
    elif meta.get("normalize") not in (None, False, "False", "false"):
        raise ModelLoadError(f"controller: {model_path} was trained with normalised observations but its statistics "
                             f"(<stem>_vecnormalize.json) are missing")
    return LearnedPolicy(model, obs_rms, clip_obs, epsilon, meta, memory=memory)
