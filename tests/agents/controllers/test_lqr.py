"""The LQG anchor ``lqr`` (agents/controllers/lqr.py): stable by design, crosses every speed, holds the gap, beats gap-pid on J.

1. the design model equals a finite-difference Jacobian of the nonlinear rigid-rail equations written here from
   docs/model.md §1 (Eqs. 4-8), not from the code under test;
2. the discrete closed loop (plant + Kalman filter + integrator) has every eigenvalue inside the unit circle, and a
   simulation of that loop on the linear model (written here) decays from an initial offset;
3. on a (practically) rigid guideway with a 3 % heavier carriage it brings the gap back to h0 (integral action);
4. it crosses 100-450 km/h on both vehicles with the carriage under 0.05 g.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import scipy.signal

import maglev_env  # noqa: F401
from agents.controllers.lqr import LQGController, design_lqg, rigid_vehicle_coil_plant
from agents.evaluation import evaluate, make_controller
from maglev_env.params import load_vehicle

VEHICLES = ["MG-1", "MG-2"]


def _nonlinear_rigid_rates(vehicle, x, dv):
    """d/dt of (y1, y2, y1', y2', gamma) on a rigid rail (Eqs. 4, 5, 8), y positive downward, h = h0 + y1."""
    v = vehicle
    y1, y2, y1d, y2d, flux = x
    h = v.nominal_gap_m + y1
    force = v.coupling_factor * flux ** 2
    susp = v.suspension_damping_Ns_m * (y1d - y2d) + v.suspension_stiffness_N_m * (y1 - y2)
    voltage = v.nominal_voltage_V + dv
    return np.array([y1d, y2d, (-susp - force + v.weight_N) / v.wheelset_mass_kg, susp / v.carriage_mass_kg,
                     (voltage - v.coil_resistance_ohm * h * flux) / v.inductance_factor])


@pytest.mark.parametrize("name", VEHICLES)
def test_design_model_is_the_jacobian_of_the_nonlinear_equations(name):
    v = load_vehicle(name)
    A, B, C, _ = rigid_vehicle_coil_plant(v)
    x0 = np.array([0.0, 0.0, 0.0, 0.0, v.nominal_flux])
    assert np.allclose(_nonlinear_rigid_rates(v, x0, 0.0), 0.0, atol=1e-9)  # the nominal point is an equilibrium
    J = np.zeros((5, 5))
    for k in range(5):
        step = np.zeros(5)
        step[k] = 1e-7 * max(1.0, abs(x0[k]))
        J[:, k] = (_nonlinear_rigid_rates(v, x0 + step, 0.0) - _nonlinear_rigid_rates(v, x0 - step, 0.0)) / (2 * step[k])
    Bfd = (_nonlinear_rigid_rates(v, x0, 1e-3) - _nonlinear_rigid_rates(v, x0, -1e-3)) / 2e-3
    np.testing.assert_allclose(A, J, rtol=1e-5, atol=1e-6 * np.abs(J).max())
    np.testing.assert_allclose(B[:, 0], Bfd, rtol=1e-6, atol=1e-12)
    # outputs: the current i = gamma h, the accelerations are the rows of A
    np.testing.assert_allclose(C[2], [v.nominal_flux, 0, 0, 0, v.nominal_gap_m])
    # open loop unstable (the attractive magnet): one real positive eigenvalue
    assert np.max(np.linalg.eigvals(A).real) > 1.0


@pytest.mark.parametrize("name", VEHICLES)
@pytest.mark.parametrize("period_s", [1e-3, 2e-3])
def test_closed_loop_eigenvalues_inside_unit_circle(name, period_s):
    v = load_vehicle(name)
    d = design_lqg(v, period_s, 4.0 * v.nominal_voltage_V)
    eig = d.closed_loop_eigenvalues()
    assert eig.size == 11
    assert np.abs(eig).max() < 1.0 - 1e-4 * period_s / 1e-3  # every mode decays faster than 0.1 /s
    assert np.abs(eig).max() < 1.0 - 1e-4 * period_s / 1e-3
    # the LQR part alone and the estimator alone are stable too (separation principle)
    assert np.abs(np.linalg.eigvals(d.Ad - d.Bd @ d.K)).max() < 1.0
    n = 5
    Ad = d.Ad[:n, :n]
    assert np.abs(np.linalg.eigvals(Ad - d.L @ d.Cm @ Ad)).max() < 1.0
    # an independent closed-loop simulation on the ZOH-discretised linear plant (scipy), with the controller class
    A, B, C, D = rigid_vehicle_coil_plant(v)
    Ad2, Bd2, *_ = scipy.signal.cont2discrete((A, B, C, D), period_s, method="zoh")
    ctrl = LQGController(v, period_s, 4.0 * v.nominal_voltage_V)
    x = np.array([1e-6, 0.0, 0.0, 0.0, 0.0])  # 1 um offset of the magnet: small enough to stay unsaturated
    peak = 0.0
    for k in range(int(20.0 / period_s)):
        y = C @ x
        obs = _obs_from_si(v, y)
        a, _ = ctrl.predict(obs[None, :], episode_start=np.array([k == 0]))
        x = Ad2 @ x + Bd2[:, 0] * float(a[0, 0]) * 4.0 * v.nominal_voltage_V
        peak = max(peak, abs(x[0]))
    assert abs(x[0]) < 1e-3 * peak


def _obs_from_si(v, y):
    """The env's observation channels 0-4 from SI deviations (docs/model.md §7 scales), the rest 0."""
    from maglev_env import observation as O

    obs = np.zeros(len(O.SENSOR_OBS))
    obs[O.OBS_GAP_DEV] = y[0] / v.nominal_gap_m
    obs[O.OBS_GAP_RATE] = y[1] * O.GAP_RATE_SCALE_S / v.nominal_gap_m
    obs[O.OBS_CURRENT_DEV] = y[2] / v.nominal_current_A
    obs[O.OBS_ACC_CARRIAGE] = y[3] / O.COMFORT_ACC_SCALE_M_S2
    obs[O.OBS_ACC_WHEEL] = y[4] / O.WHEEL_ACC_SCALE_M_S2
    return obs


@pytest.mark.parametrize("name", VEHICLES)
def test_lqr_holds_the_gap_on_a_rigid_guideway_with_a_payload(name):
    """A 3 % heavier carriage on a practically rigid guideway (EI x 1e8) for 30 s: the integral action brings the
    gap back to h0 (the design is for the nominal load; its slowest poles are near -0.3 /s)."""
    env = gym.make("MaglevTwoSpan-v0", vehicle=name)
    config = env.unwrapped.config
    vehicle = config.vehicles[0]
    ctrl = make_controller("lqr", vehicle, config)
    obs, info = env.reset(seed=0, options={"speed_kmh": 8.4, "stiffness_factor": 1e8, "payload": 1.03})
    h0 = vehicle.nominal_gap_m
    devs, start = [], True
    while True:
        action, _ = ctrl.predict(obs, episode_start=start)
        start = False
        obs, _, terminated, truncated, info = env.step(action)
        devs.append(abs(info["gap_m"] - h0) / h0)
        if terminated or truncated:
            break
    devs = np.array(devs)
    assert info["crossed"]
    assert devs.max() < 0.05
    assert devs[-1000:].max() < 1e-2 * devs.max()


@pytest.mark.parametrize("name", VEHICLES)
def test_lqr_crosses_every_speed(name):
    speeds = [float(s) for s in range(100, 451, 25)]
    episodes, _ = evaluate("lqr", [name], speeds)
    assert all(e["crossed"] for e in episodes)
    assert max(e["max_acc_carriage_g"] for e in episodes) < 0.05
    assert max(e["max_gap_dev"] for e in episodes) < 0.1


# ------------------------------------------------------------------------------------------------
# the task-aware design: the sensor delay in the model, the rough task's rail model, the anti-windup
# ------------------------------------------------------------------------------------------------
from agents.controllers.lqr import MAX_DESIGN_DELAY_S, delayed_model  # noqa: E402
from maglev_env.irregularity import load_irregularity  # noqa: E402


@pytest.mark.parametrize("name", VEHICLES)
@pytest.mark.parametrize("rough", [False, True])
@pytest.mark.parametrize("period_s", [1e-3, 2e-3])
def test_delay_augmented_closed_loop_is_stable_at_every_delay_up_to_the_stated_limit(name, rough, period_s):
    """The full loop (plant, delay line of the k past read-outs, filter, input buffer, integral) on the
    delay-augmented design model: every eigenvalue inside the unit circle for every k with k T <= 50 ms (every
    5th k beyond 20 periods), and the delay-augmented model's measurement is the k-th past output."""
    v = load_vehicle(name)
    irr = load_irregularity("medium") if rough else None
    kmax = int(round(min(MAX_DESIGN_DELAY_S, 0.05) / period_s))
    for k in [*range(0, 21), *range(25, kmax + 1, 5)]:
        d = design_lqg(v, period_s, 4.0 * v.nominal_voltage_V, delay_steps=k, irregularity=irr, speed_kmh=250.0)
        eig = d.closed_loop_eigenvalues()
        assert eig.size == 2 * d.nx + 6 * k + 1
        assert np.abs(eig).max() < 1.0 - 1e-5, (k, np.abs(eig).max())
        if k in (1, 3):
            A, B, C = delayed_model(d)
            x = np.random.default_rng(k).normal(size=d.nx)
            s = np.concatenate([x, np.zeros(5 * k)])
            for _ in range(k):
                s = A @ s
            np.testing.assert_allclose(C @ s, d.Cm @ np.linalg.matrix_power(d.Ad[:d.nx, :d.nx], 0) @ x, rtol=1e-12)


def test_smooth_undelayed_design_is_todays():
    """No delay and no irregularity: the design is the one before the task-aware lqr (same gains)."""
    v = load_vehicle("MG-1")
    d = design_lqg(v, 1e-3, 100.0)
    assert d.nx == 5 and d.delay_steps == 0
    # the LQR gain of today's design, recomputed here from its documented weights
    import scipy.linalg
    A, B, C, D = rigid_vehicle_coil_plant(v)
    Ad, Bd, *_ = scipy.signal.cont2discrete((A, B, C, D), 1e-3, method="zoh")
    Aa = np.block([[Ad, np.zeros((5, 1))], [1e-3 * C[:1], np.ones((1, 1))]])
    Ba = np.vstack([Bd, [[0.0]]])
    g, a = 0.1 * v.nominal_gap_m, 0.05 * 9.80665
    Q = np.zeros((6, 6))
    Q[:5, :5] = 0.1 * np.outer(C[0], C[0]) / g ** 2 + np.outer(C[3], C[3]) / a ** 2
    Q[5, 5] = 0.1 / g ** 2
    R = np.array([[1e-5 / 100.0 ** 2]])
    P = scipy.linalg.solve_discrete_are(Aa, Ba, Q, R)
    K = np.linalg.solve(R + Ba.T @ P @ Ba, Ba.T @ P @ Aa)
    np.testing.assert_allclose(d.K, K, rtol=1e-6)


@pytest.mark.parametrize("name", VEHICLES)
def test_lqr_crosses_the_rough_task_and_beats_gap_pid(name):
    """MaglevTwoSpanRough-v1 (the rough task): the rough design (rail model, delay, v1's weights) crosses and
    holds J at or below gap-pid's, low to high speed."""
    from agents.common.tasks import task_env_kwargs

    kwargs = task_env_kwargs("rough")
    episodes, _ = evaluate("lqr", [name], [100.0, 250.0, 450.0], env_kwargs=kwargs, task="rough")
    reference, _ = evaluate("gap-pid", [name], [100.0, 250.0, 450.0], env_kwargs=kwargs, task="rough")
    assert all(e["crossed"] for e in episodes)
    assert all(e["cost"] <= r["cost"] for e, r in zip(episodes, reference)), (
        [(e["speed_kmh"], e["cost"], r["cost"]) for e, r in zip(episodes, reference)])


# ---- the rough task's gain schedule (configs/lqr_rough_v1_schedule.yaml, benchmarks/rough_lqr_schedule.py) ----
def _fixed_weights_lqr(vehicle, config):
    from agents.controllers import PlantScales
    from agents.controllers.lqr import ROUGH_WEIGHTS

    return LQGController.from_scales(PlantScales.from_config(vehicle, config), ROUGH_WEIGHTS)


@pytest.mark.slow
@pytest.mark.parametrize("name", VEHICLES)
def test_the_rough_schedule_beats_the_fixed_weights_at_held_out_speeds(name):
    """At 137, 262, 333 and 421 km/h (no training speed of the schedule, no benchmark speed) on the rough task's
    nominal plant: where the schedule's band holds tuned weights, the scheduled lqr's J is at least 5 % below the
    fixed ROUGH_WEIGHTS design's from 175 km/h on and not above it below; where the band kept the fixed set, the J is
    the fixed design's."""
    from agents.common.tasks import task_env_kwargs
    from agents.controllers.lqr import ROUGH_WEIGHTS, rough_weight_schedule, scheduled_weights

    kwargs = task_env_kwargs("rough")
    speeds = [137.0, 262.0, 333.0, 421.0]
    scheduled, _ = evaluate("lqr", [name], speeds, env_kwargs=kwargs, task="rough")
    fixed, _ = evaluate(_fixed_weights_lqr, [name], speeds, env_kwargs=kwargs, task="rough")
    assert all(e["crossed"] for e in scheduled)
    schedule = rough_weight_schedule(name)
    tuned_bands = 0
    for e, f in zip(scheduled, fixed):
        ratio = e["cost"] / f["cost"]
        if scheduled_weights(schedule, e["speed_kmh"]) == ROUGH_WEIGHTS:
            assert ratio == pytest.approx(1.0, abs=1e-9), (e["speed_kmh"], ratio)
        else:
            tuned_bands += 1
            assert ratio <= (0.95 if e["speed_kmh"] >= 175.0 else 1.0), (e["speed_kmh"], ratio)
    assert tuned_bands >= 1


def test_the_schedule_applies_only_where_it_was_tuned(monkeypatch, tmp_path):
    """v1's class, the catalogue vehicles and no explicit weights: the band's weights; the "high" class, an
    altered vehicle or explicit weights: the fixed ones; a bad value in the file is refused naming it."""
    import dataclasses

    import agents.controllers.lqr as lqr
    from maglev_env.irregularity import load_irregularity

    medium, high = load_irregularity("medium"), load_irregularity("high")
    v = load_vehicle("MG-1")
    big_supply = 1000.0
    ctl = LQGController(v, 1e-3, big_supply, irregularity=medium, delay_steps=1)
    schedule = lqr.rough_weight_schedule("MG-1")
    assert len(schedule) >= 2 and ctl.schedule == schedule
    (s0, w0), (s1, w1) = schedule[0], schedule[-1]
    assert ctl.weights_for(max(s0, 100.0)) is w0 and ctl.weights_for(s1) is w1 and ctl.weights_for(450.0) is w1
    assert ctl.weights_for(np.nextafter(s1, 0.0)) is schedule[-2][1]
    assert LQGController(v, 1e-3, big_supply, irregularity=high).weights_for(s1) is lqr.ROUGH_WEIGHTS
    heavier = dataclasses.replace(v, carriage_mass_kg=1.1 * v.carriage_mass_kg)
    assert LQGController(heavier, 1e-3, big_supply, irregularity=medium).weights_for(s1) is lqr.ROUGH_WEIGHTS
    explicit = lqr.LQRWeights(effort=1e-3)
    assert LQGController(v, 1e-3, big_supply, explicit, irregularity=medium).weights_for(s1) is explicit
    (tmp_path / lqr.ROUGH_SCHEDULE_FILE).write_text(
        "vehicles:\n  MG-1:\n  - {from_kmh: 0, effort: -1.0, gap: 1, comfort: 1, integral: 1, "
        "rail_psd_scale: 1, rail_acc_m_s2: 10}\n")
    monkeypatch.setattr(lqr, "CONFIG_DIR", tmp_path)
    lqr.rough_weight_schedule.cache_clear()
    try:
        with pytest.raises(lqr.ParameterError, match="effort"):
            lqr.rough_weight_schedule("MG-1")
    finally:
        lqr.rough_weight_schedule.cache_clear()
