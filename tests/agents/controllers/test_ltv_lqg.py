"""ltv-lqg (agents/controllers/ltv_lqg.py): causal by test, the oracle's law where the crossing is deterministic, and
most of lqr's distance to the ceiling closed where the rail is rough and fast."""
from __future__ import annotations

import numpy as np
import pytest

from agents.common.seeds import episode_seed
from agents.common.tasks import task_env_kwargs
from agents.controllers import CLASSIC, RESIDUAL_BASES, make_classic
from agents.controllers.ltv_lqg import rail_filter
from agents.controllers.oracle import OracleController
from agents.evaluation import evaluate
from maglev_env import kernel as K
from maglev_env.irregularity import load_irregularity
from maglev_env.vector_env import MaglevTwoSpanVectorEnv

X_CUT_M = 20.0


def _actions(controller_name: str, bump_m: float, speed: float = 300.0, steps: int = 400):
    """Actions of one rough-v1 crossing under ``controller_name`` whose rail beyond X_CUT_M is raised by bump_m
    (the kernel's tables edited after the reset: the same rail up to X_CUT_M), and the centre's positions."""
    env = MaglevTwoSpanVectorEnv(num_envs=1, vehicle="MG-1", **task_env_kwargs("rough"))
    obs, _ = env.reset(seed=[episode_seed(0, "MG-1", speed, "rough")], options={"speed_kmh": [speed]})
    b = env.core.batch
    x_rows = b.params.irr_x0 + np.arange(b.irr.shape[1]) / b.params.irr_inv_dx
    b.irr[0, x_rows >= X_CUT_M, 0] += bump_m
    b.irr[0, x_rows >= X_CUT_M, 2] += bump_m
    if controller_name == "oracle":
        ctrl = OracleController().bind_env(env)
    else:
        ctrl = make_classic(controller_name, env.config.vehicles[0], env.config)
    start = np.array([True])
    actions, positions = [], []
    for _ in range(steps):
        positions.append(env.core.batch.meas[0, K.M_X])   # the centre's position x
        a, _ = ctrl.predict(obs, episode_start=start)
        start[:] = False
        actions.append(float(np.asarray(a).reshape(-1)[0]))
        obs, _, term, trunc, _ = env.step(np.asarray(a, dtype=np.float32).reshape(1, 1))
        if term[0] or trunc[0]:
            break
    env.close()
    return np.array(actions), np.array(positions)


@pytest.mark.parametrize("name", ["ltv-lqg", "lqr"])
def test_causal_actions_agree_until_the_magnet_reaches_the_cut(name):
    a, x = _actions(name, 0.0)
    b, _ = _actions(name, 2e-3)
    n = min(a.size, b.size)
    front = x[:n] + 3.1 / 2 + 0.1     # the magnet's front and the table step the kernel interpolates over
    before = front < X_CUT_M
    assert before.sum() > 50
    np.testing.assert_array_equal(a[:n][before], b[:n][before])
    # and the test can fail: the two rails' actions do differ once the magnet has reached the cut
    assert np.any(a[:n][~before] != b[:n][~before])


def test_the_clairvoyant_oracle_fails_the_causality_test_long_before_the_cut():
    """The same test fails for the oracle (it plans on the rail ahead): its actions differ while the magnet's
    front is still metres short of the cut (its first periods ride the supply limit, equal in both)."""
    a, x = _actions("oracle", 0.0, steps=60)
    b, _ = _actions("oracle", 2e-3, steps=60)
    assert x[-1] + 3.1 / 2 + 0.1 < X_CUT_M - 10.0
    assert np.any(a != b)


def test_registry_lists_it_as_a_causal_classic_controller_and_not_a_residual_base():
    assert "ltv-lqg" in CLASSIC and "ltv-lqg" not in RESIDUAL_BASES


def test_rail_filter_matches_the_class_variances():
    """The shaping filter's stationary variance of r and dr/dx at a point equals the class's band-limited
    spectrum's (the two constants it is fitted by), and its output is a real rail level."""
    import scipy.linalg

    params = load_irregularity("medium")
    F, G, C, q = rail_filter(params)
    P = scipy.linalg.solve_continuous_lyapunov(F, -q * np.outer(G, G))
    from maglev_env.irregularity import psd
    omega = np.linspace(2 * np.pi / 100.0, 2 * np.pi / 0.5, 200001)
    s = psd(omega, params)
    assert C @ P @ C == pytest.approx(np.trapezoid(s, omega), rel=1e-3)
    assert C @ F @ P @ F.T @ C == pytest.approx(np.trapezoid(s * omega ** 2, omega), rel=1e-3)
    assert 1e-3 < np.sqrt(C @ P @ C) < 3e-3   # ~2 mm: the "medium" rail's random part


@pytest.mark.parametrize("speed_kmh", [100.0, 450.0])
@pytest.mark.parametrize("wavelength_m", [0.8, 3.0, 20.0])
def test_delay_line_reads_the_magnets_and_the_sensors_means_of_a_sinusoidal_rail(speed_kmh, wavelength_m):
    """The delay line's rows over the rail states, filled with a sinusoidal rail r = sin(k x) at the tap
    positions, give the closed forms: the magnet's mean sinc(k l/2) sin(k x_c), the eight sensors' mean of
    sin(k (x_c + o_s)) and of its slope k cos(k (x_c + o_s)) (linear interpolation between taps: to 1 % of the
    amplitude at 12.5 cm taps and a 0.8 m wavelength)."""
    from agents.controllers.ltv_lqg import rail_model
    from maglev_env.core import EnvConfig

    magnet = EnvConfig(**task_env_kwargs("rough")).magnet
    v, T = speed_kmh / 3.6, 1e-3
    rm = rail_model(load_irregularity("medium"), magnet, v, T)
    k, xc = 2 * np.pi / wavelength_m, 0.37
    a = magnet.half_length_m + v * T            # the delay line's front, ahead of the centre
    nf = rm.C.size
    rho = np.zeros(rm.S.shape[0])
    rho[:nf] = rm.C * np.sin(k * (xc + a)) / (rm.C @ rm.C)
    rho[nf:] = np.sin(k * (xc + a - v * T * np.arange(1, rm.S.shape[0] - nf + 1)))
    offs = magnet.sensor_offsets_m()
    tol = 1e-2
    assert rm.coil @ rho == pytest.approx(np.sinc(k * magnet.half_length_m / np.pi) * np.sin(k * xc), abs=tol)
    assert rm.sensors @ rho == pytest.approx(np.mean(np.sin(k * (xc + offs))), abs=tol)
    assert rm.slope @ rho == pytest.approx(np.mean(k * np.cos(k * (xc + offs))), abs=tol * k)
    # one period later the line has moved by v T: the same rows read the rail at x_c + v T
    shifted = rm.S @ rho
    shifted[:nf] = rm.C * np.sin(k * (xc + v * T + a)) / (rm.C @ rm.C)
    assert rm.sensors @ shifted == pytest.approx(np.mean(np.sin(k * (xc + v * T + offs))), abs=tol)


@pytest.mark.parametrize("vehicle,speed,rel", [("MG-1", 262.0, 1e-4), ("MG-2", 421.0, 2e-3)])
def test_smooth_task_equals_the_oracle(vehicle, speed, rel):
    """On the smooth guideway the crossing is deterministic given position and speed: the causal controller
    reaches the clairvoyant optimum (to 1e-4 relative; it reads only the sensors). Where the supply binds (MG-2
    421 km/h) the oracle solves the constrained problem and ltv-lqg escalates its effort: within 0.2 %."""
    (causal,), _ = evaluate("ltv-lqg", [vehicle], [speed])
    (oracle,), _ = evaluate("oracle", [vehicle], [speed])
    assert causal["crossed"]
    assert causal["cost"] == pytest.approx(oracle["cost"], rel=rel)
    assert causal["cost"] >= oracle["cost"] * (1.0 - 1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("vehicle,speed", [("MG-1", 400.0), ("MG-2", 162.5)])
def test_rough_closes_half_of_lqrs_distance_to_the_ceiling(vehicle, speed):
    """The issue's target on two benchmark cells of MaglevTwoSpanRough-v1 (nominal plant): J <= J_lqr - 0.5
    (J_lqr - J_oracle); the old single-rail design closed 0.75 at MG-1 400 km/h and fell behind lqr (-0.44) at
    MG-2 162.5 km/h, the delay line closes 0.91 and 0.64."""
    kw = task_env_kwargs("rough")
    J = {}
    for name in ("lqr", "ltv-lqg", "oracle"):
        (e,), _ = evaluate(name, [vehicle], [speed], env_kwargs=kw, task="rough")
        assert e["crossed"], name
        J[name] = e["cost"]
    assert J["ltv-lqg"] <= J["lqr"] - 0.5 * (J["lqr"] - J["oracle"]), J


def _slsqp_reference(w: np.ndarray, un: np.ndarray, S: np.ndarray):
    """SciPy's SLSQP on min sum w x^2 subject to |un + S x| <= 1."""
    from scipy.optimize import minimize

    return minimize(lambda x: float(w @ x ** 2), np.zeros(len(w)), jac=lambda x: 2.0 * w * x, method="SLSQP",
                    constraints=[{"type": "ineq", "fun": lambda x: 1.0 - (un + S @ x), "jac": lambda x: -S},
                                 {"type": "ineq", "fun": lambda x: 1.0 + (un + S @ x), "jac": lambda x: S}],
                    options={"ftol": 1e-14, "maxiter": 500})


def test_supply_deviations_solve_the_constrained_problem_as_an_independent_solver_does():
    """The constrained step's QP (OSQP) against SciPy's SLSQP on the same problem: min sum hw c^2 subject to
    |u + S c| <= dv, with S lower triangular and unit-diagonal as the closed loop makes it; the deviations are
    zero where the law stays inside the supply."""
    from agents.controllers.ltv_lqg import supply_deviations

    rng = np.random.default_rng(3)
    H, dv = 12, 1000.0
    for trial in range(4):
        S = np.eye(H) + np.tril(rng.normal(0.0, 0.3, (H, H)), -1)
        hw = rng.uniform(0.5, 2.0, H) * 1e-6
        u = rng.normal(0.0, 900.0, H)
        u[trial] = 1600.0                        # the law leaves the supply at least once
        c = supply_deviations({}, hw, S, u, dv)
        assert np.all(np.abs(u + S @ c) <= dv * (1.0 + 1e-5))
        ref = _slsqp_reference(hw / hw.mean(), u / dv, S)   # in units of the supply
        assert ref.success, ref.message
        assert float(hw @ c ** 2) == pytest.approx(float(hw @ (ref.x * dv) ** 2), rel=1e-4)
        np.testing.assert_allclose(c / dv, ref.x, atol=1e-3)
    inside = rng.uniform(-500.0, 500.0, H)
    np.testing.assert_allclose(supply_deviations({}, np.ones(H), np.eye(H), inside, dv), 0.0, atol=1e-6)


def test_constrained_step_is_the_law_where_the_supply_holds_and_keeps_it_where_not():
    """On a design (MG-1 at 450 km/h, rough v1), from the prior: where the law's predicted inputs stay inside the
    supply the constrained step returns the law's input bit for bit; with the supply made smaller than the law
    asks for, every input of the plan the step solves for lies inside it."""
    from dataclasses import replace

    from agents.controllers.ltv_lqg import horizon_inputs, supply_deviations

    env = MaglevTwoSpanVectorEnv(num_envs=1, vehicle="MG-1", **task_env_kwargs("rough"))
    ctrl = make_classic("ltv-lqg", env.config.vehicles[0], env.config)
    d = ctrl.design(450.0)
    z, k = d.x_init, 40
    u0 = -(d.K[k] @ z) - d.kff[k]
    u, S = horizon_inputs(d, z, k, u0, 20)
    assert u[0] == u0 and np.all(np.diag(S) == 1.0) and np.all(np.triu(S, 1) == 0.0)
    wide = replace(d, dv=2.0 * float(np.max(np.abs(u))))
    assert ctrl._constrained({}, wide, z, k, u0) == u0
    narrow = 0.5 * float(np.max(np.abs(u)))
    c = supply_deviations({}, d.hw[k:k + 20], S, u, narrow)
    assert np.all(np.abs(u + S @ c) <= narrow * (1.0 + 1e-5))
    env.close()


@pytest.mark.slow
def test_perturbed_crossing_lost_by_the_clipped_law_is_kept():
    """The benchmark's one lost perturbed crossing of the clipped law (MG-1 450 km/h, plant 1: the loop rode the
    supply on 58 % of periods into a growing oscillation and touched down at 61 m) is crossed with the
    constrained step, below lqr's J there."""
    from agents.evaluation.harness import bound_controller, run_episodes
    from maglev_env.params import load_vehicle
    from maglev_env.tasks import episode_setup

    setup = episode_setup("rough", 1, "MG-1", 450.0)
    J = {}
    for name in ("ltv-lqg", "lqr"):
        venv = MaglevTwoSpanVectorEnv(num_envs=1, **{**setup.env_kwargs, "vehicle": "MG-1"})
        ctrl = bound_controller(name, load_vehicle("MG-1"), venv)
        ((metrics, _),) = run_episodes(venv, ctrl, [setup.reset_seed], [450.0])
        venv.close()
        assert metrics["crossed"], name
        J[name] = metrics["cost"]
    assert J["ltv-lqg"] < J["lqr"], J
