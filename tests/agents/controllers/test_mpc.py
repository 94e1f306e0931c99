"""The constrained MPC ``mpc`` (agents/controllers/mpc.py) and what it shares with the robust ``lqr``.

1. the condensed, pre-stabilised QP's cost identity: the LQR cost of an input sequence u = -K z + dV c equals
   z0' P z0 + (R + B' P B) dV^2 |c|^2 (simulated on the design model here, not taken from the module);
2. where the LQR's predicted inputs stay inside the supply the MPC equals the unconstrained LQR (same weights,
   long horizon), step by step on the same observations;
3. a 5 mm rail step at 30 km/h on a practically rigid guideway saturates the input: no action leaves [-1, 1],
   every solved plan keeps the constraint to the solver's tolerance, and the constraint is active (for long
   stretches with the QP alone, the conditioned reference switched off);
4. after rail steps of 1-4 mm that saturate the input, the anti-windup lqr (its conditioned reference) and the
   MPC at its default horizon bring the gap back, on both vehicles, where the plain saturated lqr (the same design
   without the anti-windup) loses levitation (MG-1) or stays off the gap (MG-2, 3 mm);
5. the conditioned reference is exactly 0 while the law's voltage stays inside the supply (the unsaturated loop,
   hence the smooth task's J, unchanged), and the equilibrium it regulates to holds the design model still.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import maglev_env  # noqa: F401
from agents.controllers import PlantScales, make_classic
from agents.controllers.lqr import LQGController, design_lqg
from agents.controllers.mpc import DEFAULT_HORIZON, MPCController, condensed_qp
from maglev_env.irregularity import load_irregularity, step_profile
from maglev_env.params import load_vehicle


def _run_step(kind: str, height_m: float, vehicle: str = "MG-1", horizon: int = DEFAULT_HORIZON):
    env = gym.make("MaglevTwoSpan-v0", vehicle=vehicle, irregularity=step_profile(height_m), max_episode_steps=1500)
    cfg = env.unwrapped.config
    scales = PlantScales.from_config(cfg.vehicles[0], cfg)
    ctrl = {"lqr-old": lambda: LQGController.from_scales(scales, anti_windup=False),
            "lqr": lambda: LQGController.from_scales(scales),
            "mpc": lambda: MPCController.from_scales(scales, horizon=horizon),
            # the QP alone, without the conditioned reference: the constraint is then active for long stretches
            "mpc-qp": lambda: MPCController.from_scales(scales, horizon=15, anti_windup=False)}[kind]()
    obs, info = env.reset(seed=0, options={"speed_kmh": 30.0, "stiffness_factor": 1e8})
    h0 = scales.vehicle.nominal_gap_m
    devs, actions, plans, start = [], [], [], True
    while True:
        action, _ = ctrl.predict(obs, episode_start=start)
        start = False
        actions.append(float(np.ravel(action)[0]))
        if kind.startswith("mpc"):
            plans.append(ctrl.last_plan[0].copy())
        obs, _, terminated, truncated, info = env.step(action)
        devs.append((info["gap_m"] - h0) / h0)
        if terminated or truncated:
            break
    return np.array(devs), np.array(actions), np.array(plans), bool(truncated), ctrl


@pytest.mark.parametrize("name", ["MG-1", "MG-2"])
@pytest.mark.parametrize("rough", [False, True])
def test_condensed_cost_identity(name, rough):
    v = load_vehicle(name)
    dvmax = 4.0 * v.nominal_voltage_V
    d = design_lqg(v, 1e-3, dvmax, irregularity=load_irregularity("medium") if rough else None, speed_kmh=250.0,
                   delay_steps=1)
    horizon = 30
    qp = condensed_qp(d, horizon)
    rng = np.random.default_rng(3)
    z0 = rng.normal(size=d.Ad.shape[0]) * np.r_[np.full(d.nx, 1e-4), 1e-5]
    c = rng.normal(size=horizon) * 0.3
    # simulate the design model over the horizon and then the LQR for a long tail
    A, B, K, Q, R, P = d.Ad, d.Bd[:, 0], d.K[0], d.Q, d.R, d.P
    z, cost, inputs = z0.copy(), 0.0, []
    for j in range(20000):
        u = -K @ z + (dvmax * c[j] if j < horizon else 0.0)
        if j < horizon:
            inputs.append(u)
        cost += z @ Q @ z + R * u * u
        z = A @ z + B * u
    h = R + B @ P @ B
    expected = z0 @ P @ z0 + h * dvmax ** 2 * np.sum(c ** 2)
    np.testing.assert_allclose(cost, expected, rtol=1e-6)
    # and the condensed prediction of the inputs is the simulated one
    np.testing.assert_allclose(qp.F @ z0 + dvmax * (qp.S @ c), inputs, rtol=1e-8, atol=1e-9 * dvmax)


@pytest.mark.parametrize("name", ["MG-1", "MG-2"])
def test_mpc_equals_unconstrained_lqr_where_the_constraint_is_inactive(name):
    env = gym.make("MaglevTwoSpan-v0", vehicle=name, max_episode_steps=600)
    cfg = env.unwrapped.config
    vehicle = cfg.vehicles[0]
    lqr = make_classic("lqr", vehicle, cfg)
    mpc = MPCController.from_scales(PlantScales.from_config(vehicle, cfg), horizon=200)
    # a practically rigid guideway and a 2 % heavier carriage: the loop moves, the supply is never approached
    obs, _ = env.reset(seed=0, options={"speed_kmh": 20.0, "stiffness_factor": 1e8, "payload": 1.02})
    start, diffs, biggest = True, [], 0.0
    while True:
        a_lqr, _ = lqr.predict(obs, episode_start=start)
        a_mpc, _ = mpc.predict(obs, episode_start=start)
        start = False
        diffs.append(abs(float(a_lqr[0]) - float(a_mpc[0])))
        biggest = max(biggest, abs(float(a_lqr[0])))
        obs, _, terminated, truncated, _ = env.step(a_lqr)
        if terminated or truncated:
            break
    assert 1e-3 < biggest < 0.9    # the loop acts; the constraint is inactive on this stretch
    assert mpc.n_solved == 0       # c = 0 was feasible at every period: the MPC's optimum is the LQR's input
    assert max(diffs) < 1e-6
    assert np.all(lqr.memory["r"] == 0.0) and np.all(mpc.memory["r"] == 0.0)   # the reference never moved


@pytest.mark.parametrize("kind", ["mpc-qp", "mpc"])
def test_mpc_respects_the_supply_limit_exactly(kind):
    devs, actions, plans, truncated, ctrl = _run_step(kind, 5e-3)
    assert truncated                        # still levitating after 1500 periods
    assert np.abs(actions).max() <= 1.0     # no step outside the supply range
    assert ctrl.n_solved > (10 if kind == "mpc-qp" else 0)   # the constraint was active
    assert np.sum(np.abs(actions) == 1.0) > (10 if kind == "mpc-qp" else 3)
    assert np.abs(plans).max() <= 1.0 + 1e-2   # the whole plan keeps it to OSQP's tolerance (the applied input exactly)
    assert np.abs(devs[-200:]).max() < 0.05


@pytest.mark.parametrize("height_mm", [1.0, 2.0, 4.0])
def test_mpc_and_anti_windup_lqr_recover_from_a_saturating_rail_step_where_todays_lqr_does_not(height_mm):
    devs_old, actions_old, _, truncated_old, _ = _run_step("lqr-old", height_mm * 1e-3)
    assert np.sum(np.abs(actions_old) >= 1.0) > 50   # the step saturates the input
    assert not truncated_old                        # and the plain saturated lqr loses levitation
    for kind in ("lqr", "mpc"):
        devs, actions, _, truncated, _ = _run_step(kind, height_mm * 1e-3)
        assert truncated, kind                       # still levitating after 1.5 s
        assert np.sum(np.abs(actions) >= 1.0) >= 3, kind   # it saturated too
        assert np.abs(devs[-200:]).max() < 0.01, kind      # and is back within 1 % of the nominal gap


def test_mg2_plain_lqr_stays_off_the_gap_after_a_3_mm_step_the_anti_windup_lqr_and_mpc_do_not():
    devs_old, _, _, truncated_old, _ = _run_step("lqr-old", 3e-3, vehicle="MG-2")
    assert truncated_old and np.abs(devs_old[-200:]).max() > 0.1    # levitates, but bang-bang 10 % off the gap
    for kind in ("lqr", "mpc"):
        devs, _, _, truncated, _ = _run_step(kind, 3e-3, vehicle="MG-2")
        assert truncated and np.abs(devs[-200:]).max() < 0.01, kind


@pytest.mark.parametrize("name", ["MG-1", "MG-2"])
@pytest.mark.parametrize("rough", [False, True])
def test_the_conditioned_reference_is_an_equilibrium_of_the_design_model(name, rough):
    v = load_vehicle(name)
    d = design_lqg(v, 1e-3, 4.0 * v.nominal_voltage_V, irregularity=load_irregularity("medium") if rough else None,
                   speed_kmh=250.0)
    n = d.nx
    x_r, u_r = d.gap_offset_equilibrium
    A, B = d.Ad[:n, :n], d.Bd[:n, 0]
    np.testing.assert_allclose(A @ x_r + B * u_r, x_r, atol=1e-9 * np.abs(x_r).max())   # it stays there
    assert d.Cm[0] @ x_r == pytest.approx(1.0)                                          # at gap h0 + 1 m per m
    # steady voltage = R di with di the current that holds the weight at the larger gap (i ~ h): R i0 / h0 per m
    assert u_r == pytest.approx(v.coil_resistance_ohm * v.nominal_current_A / v.nominal_gap_m, rel=1e-6)
    assert d.reference_gain_V_per_m != 0.0
