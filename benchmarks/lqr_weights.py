"""The scan behind the LQR's default weights (agents/controllers/lqr.py, ``LQRWeights``): J per weight set, both vehicles.

    python benchmarks/lqr_weights.py

J (the benchmark's ride-and-gap cost, ``agents.evaluation``) on the model-selection speeds (none of the
benchmark's) and 450 km/h, on the nominal plant (seed 0) and the perturbed one (seed 1: EI +-5 %, damping
+-20 %, sensor noise); gap-pid first for reference. A failed crossing prints inf.
"""
from __future__ import annotations

import itertools

import numpy as np

from agents.controllers import PlantScales
from agents.controllers.lqr import LQGController, LQRWeights
from agents.evaluation import evaluate
from maglev_env.tasks import RANDOMIZATION

SPEEDS_KMH = [118.75, 193.75, 268.75, 343.75, 406.25, 443.75, 450.0]


def lqr_factory(weights: LQRWeights):
    def make(vehicle, config):
        s = PlantScales.from_config(vehicle, config)
        return LQGController(vehicle, s.control_period_s, s.delta_v_max_V, weights)
    return make


def costs(spec) -> np.ndarray:
    out = []
    for seed, kwargs in ((0, {}), (1, RANDOMIZATION)):
        episodes, _ = evaluate(spec, ["MG-1", "MG-2"], SPEEDS_KMH, seeds=(seed,), env_kwargs=kwargs)
        out += [e["cost"] for e in episodes]  # inf for a failed crossing
    return np.array(out)


def main() -> None:
    base = costs("gap-pid")
    print(f"{'weights':<44} {'mean J':>8} {'worst J':>8} {'worst J/J_gap-pid':>18}")
    print(f"{'gap-pid':<44} {base.mean():>8.4f} {base.max():>8.4f} {1.0:>18.3f}")
    for effort, gap, integral in itertools.product((1e-6, 1e-5, 1e-4, 1e-3), (1.0, 0.1, 0.01), (0.1, 10.0)):
        j = costs(lqr_factory(LQRWeights(effort=effort, gap=gap, integral=integral)))
        label = f"effort={effort:g} gap={gap:g} integral={integral:g}"
        print(f"{label:<44} {j.mean():>8.4f} {j.max():>8.4f} {np.max(j / base):>18.3f}")


if __name__ == "__main__":
    main()
