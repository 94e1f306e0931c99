"""Recovery from a saturating rail step: the plain saturated lqr, the anti-windup lqr (at several return time
constants of its conditioned reference) and the MPC (default and long horizon, with the conditioned reference and
with the QP alone).

A rail step of height H (0.5-4 mm, over 5 cm, 5 m into the run) at 30 km/h on a practically rigid guideway
(stiffness x 1e8), the smooth task's +-4 V0 supply, 1.5 s. Prints per case whether the magnet still levitates
at the end, the number of saturated control periods, the largest gap deviation and the last 0.2 s's largest
deviation (both / h0). Chooses ``agents.controllers.lqr.REFERENCE_TIME_CONSTANT_S``:

    python benchmarks/lqr_recovery.py > docs/benchmark/lqr_recovery.txt      # ~5 min on one core
"""
from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import maglev_env  # noqa: F401
from agents.controllers import PlantScales
from agents.controllers.lqr import LQGController
from agents.controllers.mpc import DEFAULT_HORIZON, MPCController
from maglev_env.irregularity import step_profile


def run_step(make, height_m: float, vehicle: str, speed_kmh: float = 30.0, steps: int = 1500):
    """(levitating at the end, gap deviations / h0, normalised actions) of one rail-step episode."""
    env = gym.make("MaglevTwoSpan-v0", vehicle=vehicle, irregularity=step_profile(height_m), max_episode_steps=steps)
    cfg = env.unwrapped.config
    scales = PlantScales.from_config(cfg.vehicles[0], cfg)
    ctrl = make(scales)
    obs, info = env.reset(seed=0, options={"speed_kmh": speed_kmh, "stiffness_factor": 1e8})
    h0 = scales.vehicle.nominal_gap_m
    devs, actions, start = [], [], True
    while True:
        action, _ = ctrl.predict(obs, episode_start=start)
        start = False
        actions.append(float(np.ravel(action)[0]))
        obs, _, terminated, truncated, info = env.step(action)
        devs.append((info["gap_m"] - h0) / h0)
        if terminated or truncated:
            break
    return bool(truncated), np.array(devs), np.array(actions)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--heights-mm", default="0.5,1,2,3,4")
    ap.add_argument("--time-constants-s", default="0.02,0.1,0.2")
    args = ap.parse_args(argv)
    cases = {"lqr, no anti-windup": lambda s: LQGController.from_scales(s, anti_windup=False)}
    for tau in (float(t) for t in args.time_constants_s.split(",")):
        cases[f"lqr, tau {tau:g} s"] = lambda s, tau=tau: LQGController.from_scales(s, reference_time_constant_s=tau)
    for horizon in (DEFAULT_HORIZON, 15):
        cases[f"mpc, horizon {horizon}"] = lambda s, n=horizon: MPCController.from_scales(s, horizon=n)
        cases[f"mpc {horizon}, QP alone"] = lambda s, n=horizon: MPCController.from_scales(s, horizon=n,
                                                                                         anti_windup=False)
    print(f"{'vehicle':8} {'H mm':>5} {'controller':22} {'levitates':>9} {'saturated':>9} {'max |dev|':>9} {'end |dev|':>9}")
    for vehicle in ("MG-1", "MG-2"):
        for h_mm in (float(h) for h in args.heights_mm.split(",")):
            for name, make in cases.items():
                ok, devs, acts = run_step(make, h_mm * 1e-3, vehicle)
                print(f"{vehicle:8} {h_mm:5.1f} {name:22} {'yes' if ok else 'NO':>9} {int(np.sum(np.abs(acts) >= 1.0)):9d} "
                      f"{np.abs(devs).max():9.3f} {np.abs(devs[-200:]).max():9.4f}", flush=True)


if __name__ == "__main__":
    main()
