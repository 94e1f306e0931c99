"""A learned policy's action does not depend on the batch it is evaluated in, and inference runs on one torch thread."""
from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from agents.policies import load_policy
from agents.policies.learned import _Float64Actor

PRETRAINED = Path(__file__).resolve().parents[3] / "agents" / "pretrained"


@pytest.fixture(scope="module")
def policy():
    return load_policy(PRETRAINED / "distilled_plain.zip")


def _random_obs(policy, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    mean = np.asarray(policy.obs_rms.mean)
    std = np.sqrt(np.asarray(policy.obs_rms.var))
    return (mean + std * rng.normal(size=(n, mean.size))).astype(np.float32)


def test_one_observation_alone_and_in_a_batch_of_29_act_bit_identically(policy):
    batch = _random_obs(policy, 29, seed=0)
    assert policy.actor is not None  # the float64 path, not SB3's float32 predict
    together, _ = policy.predict(batch)
    assert together.dtype == np.float32 and together.shape == (29, 1)
    for i in range(29):
        alone, _ = policy.predict(batch[i])
        assert alone.shape == (1,)
        assert alone.tobytes() == together[i].tobytes(), i
        assert policy.predict(batch[i:i + 1])[0].tobytes() == together[i].tobytes()
    for n in (2, 4, 7):  # any other batch, the same rows
        part, _ = policy.predict(batch[:n])
        assert part.tobytes() == together[:n].tobytes()


def test_the_float64_actor_matches_sb3s_float32_predict(policy):
    batch = _random_obs(policy, 64, seed=1)
    ours, _ = policy.predict(batch)
    sb3, _ = policy.model.predict(policy.normalize(batch), deterministic=True)
    np.testing.assert_allclose(ours, sb3, atol=1e-5)
    stochastic, _ = policy.predict(batch, deterministic=False)  # SB3's sampling path stays
    assert stochastic.shape == (64, 1)


def test_inference_uses_one_torch_thread():
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        load_policy(PRETRAINED / "distilled_plain.zip")
        assert torch.get_num_threads() == 1
        torch.set_num_threads(2)
        load_policy(PRETRAINED / "distilled_plain.zip", threads=None)
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_the_float64_actor_of_sac_and_td3(algo):
    from stable_baselines3 import SAC, TD3

    env = gym.make("Pendulum-v1")  # action space [-2, 2]: the rescaling of a squashed actor is exercised
    model = (SAC if algo == "sac" else TD3)("MlpPolicy", env, policy_kwargs={"net_arch": [16, 16]}, seed=0,
                                            device="cpu")
    actor = _Float64Actor.of(model)
    assert actor is not None
    obs = np.random.default_rng(2).normal(size=(32, 3)).astype(np.float32)
    sb3, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(actor(obs.astype(np.float64)), sb3, atol=1e-5)
    env.close()
