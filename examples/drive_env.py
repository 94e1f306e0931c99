"""Drive the env through the public API: one crossing with a classic controller, one with a shipped policy.

    python examples/drive_env.py [--vehicle MG-1] [--speed-kmh 300]

Each controller is built by ``agents.evaluation.make_controller`` (a classic controller by name, or the path of a
saved policy: it loads the model with its observation statistics) and acts through SB3's ``predict``; the episode
is a plain Gymnasium loop, and J, the ride-and-gap cost the benchmark ranks by, is computed from ``info`` as
``agents/evaluation/cost.py`` defines it (RMS gap deviation over 10 % of h0, RMS carriage acceleration over
0.05 g, each squared, over the control steps).
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

import gymnasium as gym
import numpy as np

import maglev_env  # noqa: F401  (registers MaglevTwoSpan-v0)
from agents.evaluation import make_controller
from agents.policies import policy_env_kwargs
from maglev_env.params import load_vehicle

POLICY = Path(__file__).resolve().parents[1] / "agents" / "pretrained" / "distilled_plain.zip"
G = 9.80665


def crossing(controller_spec: str, vehicle: str = "MG-1", speed_kmh: float = 300.0) -> dict:
    """One crossing of ``vehicle`` at ``speed_kmh`` driven by ``controller_spec`` (a classic controller's name or a
    policy .zip); returns its J, whether it crossed, the steps and the largest gap deviation."""
    env_kwargs = policy_env_kwargs(controller_spec) if controller_spec.endswith(".zip") else {}  # its own env
    env = gym.make("MaglevTwoSpan-v0", vehicle=vehicle, speed_kmh=speed_kmh, **env_kwargs)
    params = load_vehicle(vehicle)
    controller = make_controller(controller_spec, params, env.unwrapped.config)
    obs, info = env.reset(seed=0)
    start, gap_terms, acc_terms = True, [], []
    done = False
    while not done:
        action, _ = controller.predict(obs[None], episode_start=np.array([start]), deterministic=True)
        start = False
        obs, reward, terminated, truncated, info = env.step(np.asarray(action, dtype=np.float32).reshape(1))
        gap_terms.append(((info["gap_m"] - params.nominal_gap_m) / (0.1 * params.nominal_gap_m)) ** 2)
        acc_terms.append((info["acc_carriage_m_s2"] / (0.05 * G)) ** 2)
        done = terminated or truncated
    env.close()
    crossed = bool(info["crossed"])
    cost = float(np.mean(gap_terms) + np.mean(acc_terms)) if crossed else math.inf
    return {"controller": Path(controller_spec).stem, "crossed": crossed, "J": cost, "steps": len(gap_terms),
            "max_gap_dev": float(np.sqrt(max(gap_terms)) * 0.1)}


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicle", default="MG-1")
    parser.add_argument("--speed-kmh", type=float, default=300.0)
    args = parser.parse_args(argv)
    results = [crossing(spec, args.vehicle, args.speed_kmh) for spec in ("gap-pid", "lqr", str(POLICY))]
    for r in results:
        print(f"{r['controller']:>16}: crossed {r['crossed']}, J = {r['J']:.4g} over {r['steps']} control steps, "
              f"largest gap deviation {100 * r['max_gap_dev']:.2f} % of h0")
    return results


if __name__ == "__main__":
    main()
