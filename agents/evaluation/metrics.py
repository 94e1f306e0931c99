"""The metrics of an episode, from one extractor (``EpisodeMetrics``) fed the env's per-step ``info``. Per episode,
one key per value, carrying its unit where it has one (``_m``, ``_V``, ``_m_s2``, ``_g``; a ratio has none): the
keys of ``maglev evaluate --json`` and of the benchmark's episodes.csv (``agents.benchmark.summary.CSV_KEYS``):

* ``cost``: the ride-and-gap cost J of ``agents.evaluation.cost`` (docs/model.md §7), inf when the vehicle did not
  cross (null in JSON), and its parts ``rms_gap_dev`` = sqrt(mean ((h - h0)/h0)^2) and
  ``rms_acc_carriage_g`` = sqrt(mean (a2/g)^2), so that
  J = (rms_gap_dev / 0.1)^2 + (rms_acc_carriage_g / 0.05)^2 for a crossing;
* ``crossed``, ``end`` (crossed / contact / lost_levitation / diverged / truncated), ``steps``;
* ``min_gap_m``, ``max_gap_dev`` = max |h - h0| / h0, ``rms_gap_err_m``;
* ``max_acc_carriage_g``, ``max_acc_wheel_g``: in units of the standard gravity g = 9.80665 m/s^2
  (``maglev_env.constants.G_M_S2``: the harness, the env's reward and observation scales and the figures
  share it);
* ``voltage_effort_V`` = RMS of (V - V0), ``return`` (sum of rewards);
* ``delta_v_max_V``: the supply limit (V - V0 in [-delta_v_max_V, delta_v_max_V]) and ``saturation_fraction``:
  the share of control steps with the voltage at that limit;
* ``max_mid1_acc_m_s2``, ``max_mid2_acc_m_s2``: guideway mid-span peak accelerations of both spans, from the
  solver's every-step envelope;
* ``solver_converged``: whether every solver step of the episode met the Newmark tolerance within its iteration
  cap (the env's ``info["solver_converged"]``, every control period); an episode with a step that did not is
  still scored, and the evaluate and benchmark summaries count such episodes.

Means, RMS values and peaks are over the control steps k = 1..N (one sample at the end of each control
period, 1 ms by default; the initial state is not a sample). ``episodes_to_json`` writes every non-finite
number as null (JSON has no inf or NaN).
"""
from __future__ import annotations

import json
import math

import numpy as np

from .cost import STANDARD_GRAVITY_M_S2, ride_gap_cost


class EpisodeMetrics:
    """Running per-episode metrics for N sub-envs; ``update`` once per step, ``result`` when one ends.

    ``h0_m``: nominal gap per sub-env (m); ``v0_V``: equilibrium voltage per sub-env (V). The sums are kept
    in float64 per sub-env, so an episode's result does not depend on the others in the batch.
    """

    def __init__(self, n: int, h0_m: np.ndarray, v0_V: np.ndarray):
        self.h0 = np.asarray(h0_m, dtype=float) * np.ones(n)
        self.v0 = np.asarray(v0_V, dtype=float) * np.ones(n)
        self.min_gap = np.full(n, np.inf)
        self.max_dev = np.zeros(n)
        self.sum_err2 = np.zeros(n)       # sum (h - h0)^2, m^2
        self.max_a2 = np.zeros(n)
        self.max_a1 = np.zeros(n)
        self.sum_a2_2 = np.zeros(n)       # sum a2^2, (m/s^2)^2
        self.sum_dv2 = np.zeros(n)
        self.ret = np.zeros(n)
        self.steps = np.zeros(n, dtype=np.int64)
        self.converged = np.ones(n, dtype=bool)  # every solver step so far met the tolerance
        self.has_convergence = False             # whether the env reports it (info["solver_converged"])

    def update(self, info: dict, reward: np.ndarray, mask: np.ndarray) -> None:
        gap = np.asarray(info["gap_m"])
        err = gap - self.h0
        a2 = np.asarray(info["acc_carriage_m_s2"])
        m = mask
        self.min_gap[m] = np.minimum(self.min_gap[m], gap[m])
        self.max_dev[m] = np.maximum(self.max_dev[m], np.abs(err[m]))
        self.sum_err2[m] += err[m] ** 2
        self.max_a2[m] = np.maximum(self.max_a2[m], np.abs(a2[m]))
        self.sum_a2_2[m] += a2[m] ** 2
        self.max_a1[m] = np.maximum(self.max_a1[m], np.abs(np.asarray(info["acc_wheel_m_s2"])[m]))
        self.sum_dv2[m] += (np.asarray(info["voltage_V"])[m] - self.v0[m]) ** 2
        self.ret[m] += np.asarray(reward)[m]
        self.steps[m] += 1
        if "solver_converged" in info:
            self.has_convergence = True
            self.converged[m] &= np.asarray(info["solver_converged"], dtype=bool)[m]

    def result(self, i: int, info: dict) -> dict:
        """Metrics of sub-env ``i`` (module docstring), given the ``info`` of the step that ended it."""
        crossed = bool(info["crossed"][i])
        end = "crossed" if crossed else next(
            (k for k in ("contact", "lost_levitation", "diverged") if info[k][i]), "truncated")
        n = max(int(self.steps[i]), 1)
        g = STANDARD_GRAVITY_M_S2
        rms_gap_err_m = math.sqrt(self.sum_err2[i] / n)
        rms_gap_dev = rms_gap_err_m / self.h0[i]
        rms_acc_carriage_g = math.sqrt(self.sum_a2_2[i] / n) / g
        voltage_effort_V = math.sqrt(self.sum_dv2[i] / n)
        mid1, mid2 = float(info["episode_max_mid1_acc_m_s2"][i]), float(info["episode_max_mid2_acc_m_s2"][i])
        return {
            "crossed": crossed,
            "cost": ride_gap_cost(rms_gap_dev, rms_acc_carriage_g, crossed),
            "rms_gap_dev": float(rms_gap_dev),
            "rms_acc_carriage_g": float(rms_acc_carriage_g),
            "min_gap_m": float(self.min_gap[i]),
            "max_gap_dev": float(self.max_dev[i] / self.h0[i]),
            "rms_gap_err_m": float(rms_gap_err_m),
            "max_acc_carriage_g": float(self.max_a2[i] / g),
            "max_acc_wheel_g": float(self.max_a1[i] / g),
            "voltage_effort_V": float(voltage_effort_V),
            "return": float(self.ret[i]),
            "max_mid1_acc_m_s2": mid1,
            "max_mid2_acc_m_s2": mid2,
            "steps": int(self.steps[i]),
            # the supply limit and the share of control steps with the voltage at it (None: not in info)
            "delta_v_max_V": float(info["delta_v_max_V"][i]) if "delta_v_max_V" in info else None,
            "saturation_fraction": (float(info["episode_saturated_steps"][i]) / n
                                    if "episode_saturated_steps" in info else None),
            "end": end,
            # every solver step of the episode met the Newmark tolerance (None: the env does not report it)
            "solver_converged": bool(self.converged[i]) if self.has_convergence else None,
        }


def finite_or_none(value):
    """JSON has no inf or NaN: a non-finite float becomes None (null); anything else is returned as is."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def episodes_to_json(episodes: list[dict]) -> str:
    """``{"episodes": [...]}`` as strict JSON: every non-finite number (J of a failed crossing) is null."""
    clean = [{k: finite_or_none(v) for k, v in e.items()} for e in episodes]
    return json.dumps({"episodes": clean}, allow_nan=False)
