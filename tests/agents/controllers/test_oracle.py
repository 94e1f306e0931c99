"""The oracle (agents/controllers/oracle.py) and its LTV model (agents/controllers/ltv_model.py): the model against the kernel, the
LQ optimum a minimum, the ceiling below every controller of the project, and the reference figures."""
from __future__ import annotations

import math

import numpy as np
import pytest

from agents.controllers import ltv_model as L
from agents.controllers.oracle import OracleController
from agents.evaluation import evaluate
from maglev_env.params import load_vehicle
from maglev_env.privileged import full_state, plant_description
from maglev_env.vector_env import MaglevTwoSpanVectorEnv

ROUGH = {"irregularity": "medium", "sensor_delay_steps": 1}
PPO = "agents/pretrained/ppo_maglev.zip"
RESIDUAL = "agents/pretrained/ppo_residual_lqr.zip"


def _crossing_errors(vehicle: str, speed: float, env_kwargs: dict, seed: int = 0):
    """One crossing under gap-pid; per step the model's prediction from the kernel's state against the
    kernel's next state: (gap errors / h0 of step_about, of the nominal step, a2 errors, gap-rate errors)."""
    from agents.evaluation import make_controller

    env = MaglevTwoSpanVectorEnv(num_envs=1, vehicle=vehicle, **env_kwargs)
    ctrl = make_controller("gap-pid", load_vehicle(vehicle), env.config)
    obs, _ = env.reset(seed=seed, options={"speed_kmh": speed})
    desc = plant_description(env, 0)
    model = L.build_model(L.plant_key(desc))
    r = model.profile(desc["rail"])
    h0 = desc["vehicle"]["h0"]
    about, nominal, acc, rate = [], [], [], []
    start = np.array([True])
    while True:
        st = full_state(env)
        x, n = L.state_vector(st, 0), int(st["step_count"][0])
        a, _ = ctrl.predict(obs, episode_start=start)
        start[:] = False
        a = float(np.clip(a[0, 0], -1.0, 1.0))
        u = a * desc["delta_v_max_V"]
        x_about = model.step_about(n, x, u, r)
        x_nominal = model.step(n, x, u, r)
        obs, _, term, trunc, info = env.step(np.array([[a]], dtype=np.float32))
        gap_dev = info["gap_m"][0] - h0
        about.append(abs(model.gap_dev(n + 1, x_about, r) - gap_dev) / h0)
        nominal.append(abs(model.gap_dev(n + 1, x_nominal, r) - gap_dev) / h0)
        x_next = L.state_vector(full_state(env), 0)
        acc.append(abs(model.carriage_acc(x_next) - info["acc_carriage_m_s2"][0]))
        rate.append(abs(model.gap_rate(n + 1, x_next, r) - info["gap_rate_m_s"][0]))
        if term[0] or trunc[0]:
            assert info["crossed"][0]
            assert n + 1 == model.n_steps  # the model's horizon ends where the kernel's crossing does
            return np.array(about), np.array(nominal), np.array(acc), np.array(rate)


@pytest.mark.parametrize("vehicle,speed,env_kwargs", [("MG-1", 421.0, {}), ("MG-2", 262.0, ROUGH)])
def test_one_step_prediction_matches_kernel(vehicle, speed, env_kwargs):
    about, nominal, acc, rate = _crossing_errors(vehicle, speed, env_kwargs)
    # the model linearised along the trajectory (at the state's own flux and gap): the discretisation, the
    # moving load through the mode shapes, the gap with the profile, all as the kernel computes them
    assert about.max() < 1e-6, about.max()
    # linearised at the nominal point (the oracle's model): the flux's ~2 % swing costs a few 1e-6 h0
    # (1.9e-5 h0 on the rough MG-1 crossing)
    assert nominal.max() < 5e-5, nominal.max()
    assert nominal[0] < 1e-9  # from the equilibrium the nominal linearisation is exact
    # outputs: the carriage acceleration (J's comfort term) and the gap rate with its convective term
    assert acc.max() < 1e-6 and rate.max() < 1e-12, (acc.max(), rate.max())


@pytest.mark.parametrize("env_kwargs,speed", [({}, 262.0), (ROUGH, 333.0), ({"control_substeps": 4}, 421.0)])
def test_lq_optimum_is_a_minimum(env_kwargs, speed):
    """Random small voltage perturbations in closed loop on the linear model never lower its cost."""
    env = MaglevTwoSpanVectorEnv(num_envs=1, vehicle="MG-1", **env_kwargs)
    env.reset(seed=3, options={"speed_kmh": speed})
    desc = plant_description(env, 0)
    key = L.plant_key(desc)
    model = L.build_model(key)
    c, g = model.affine(model.profile(desc["rail"]))
    gains = L.cached_gains(key, 1e-4 / desc["delta_v_max_V"] ** 2)
    kff = L.feedforward(model, gains, c, g)
    x0 = L.state_vector(full_state(env), 0)
    _, J0, total0 = L.rollout(model, gains, kff, c, g, x0)
    rng = np.random.default_rng(0)
    N = model.n_periods
    for scale in (1e-3, 1e-2, 1e-1):          # volts
        for _ in range(4):
            du = scale * rng.standard_normal(N)
            _, J, total = L.rollout(model, gains, kff, c, g, x0, u_perturbation=du)
            assert total - total0 > -1e-14 * total0, (scale, total, total0)   # round-off: never lower
            if scale >= 1e-2:
                assert total > total0 * (1.0 + 1e-12), (scale, total, total0)  # >> round-off
    for k in rng.integers(0, N, size=5):   # one period's kick of 1 V only
        du = np.zeros(N)
        du[k] = 1.0
        assert L.rollout(model, gains, kff, c, g, x0, u_perturbation=du)[2] > total0 * (1.0 + 1e-12), k
    # the optimum's first-order condition: the cost's change is quadratic in the perturbation
    du = 1e-2 * rng.standard_normal(N)
    d1 = L.rollout(model, gains, kff, c, g, x0, u_perturbation=du)[2] - total0
    d2 = L.rollout(model, gains, kff, c, g, x0, u_perturbation=2 * du)[2] - total0
    assert d2 == pytest.approx(4 * d1, rel=1e-3)


# the figures of the issue (an independent computation): smooth task, nominal plant
REFERENCE = {("MG-1", 137.0): 0.00655, ("MG-1", 262.0): 0.0196, ("MG-1", 333.0): 0.0434, ("MG-1", 421.0): 0.129,
             ("MG-2", 137.0): 0.00649, ("MG-2", 262.0): 0.0192, ("MG-2", 333.0): 0.0423, ("MG-2", 421.0): 0.124}


@pytest.mark.slow
def test_smooth_ceiling_matches_reference():
    episodes, _ = evaluate("oracle", ["MG-1", "MG-2"], [137.0, 262.0, 333.0, 421.0])
    for e in episodes:
        ref = REFERENCE[(e["vehicle"], e["speed_kmh"])]
        assert e["crossed"]
        assert e["cost"] == pytest.approx(ref, rel=0.02), (e["vehicle"], e["speed_kmh"], e["cost"], ref)


@pytest.mark.parametrize("task,env_kwargs,vehicles,speeds,seeds", [
    ("smooth", {}, ["MG-1", "MG-2"], [262.0, 421.0], (0,)),
    # one rail per cell: the rough oracle's plans are minutes each on the point magnet (CI's time)
    ("rough", ROUGH, ["MG-1", "MG-2"], [137.0, 333.0], (1,)),
])
@pytest.mark.slow
def test_no_controller_beats_the_oracle(task, env_kwargs, vehicles, speeds, seeds):
    oracle, _ = evaluate("oracle", vehicles, speeds, seeds=seeds, env_kwargs=env_kwargs)
    assert all(e["crossed"] for e in oracle)
    best = {(e["vehicle"], e["speed_kmh"], e["seed"]): e["cost"] for e in oracle}
    for controller in ("gap-pid", "lqr", PPO, RESIDUAL):
        episodes, _ = evaluate(controller, vehicles, speeds, seeds=seeds, env_kwargs=env_kwargs)
        for e in episodes:
            cell = (e["vehicle"], e["speed_kmh"], e["seed"])
            assert e["cost"] >= best[cell], (task, controller, cell, e["cost"], best[cell])


def test_batches_autoreset_and_voltage_limit():
    """Sub-envs of one vector env get their own plans; an autoreset episode is planned anew; the planned
    voltage respects the supply limit; the sensor delay does not reach the oracle (it reads the true state)."""
    env = MaglevTwoSpanVectorEnv(num_envs=3, vehicle="MG-2", **ROUGH)
    oracle = OracleController().bind_env(env)
    obs, _ = env.reset(seed=5, options={"speed_kmh": [421.0, 421.0, 300.0]})
    episodes = full_state(env)["episodes_started"].copy()
    a, _ = oracle.predict(obs)
    first = list(oracle.plans)
    # the two 421 km/h episodes share the cached model (and the gains where their profiles let the same
    # effort keep the supply limit) but have their own profiles
    assert first[0].model is first[1].model
    assert (first[0].gains is first[1].gains) == (first[0].effort == first[1].effort)
    assert not np.allclose(first[0].kff, first[1].kff)
    assert first[2].model.n_steps > first[0].model.n_steps
    assert all(p.u_max_plan <= p.dv for p in first)
    done = np.zeros(3, dtype=bool)
    for _ in range(1000):
        obs, _, term, trunc, info = env.step(a)
        done |= term | trunc
        assert not (info["contact"] | info["lost_levitation"] | info["diverged"]).any()
        if done.all():
            break
        a, _ = oracle.predict(obs)
    assert done.all()
    obs, *_ = env.step(a)        # the last episode's autoreset
    oracle.predict(obs)          # every sub-env is in a new episode now, with a new plan
    now = full_state(env)["episodes_started"]
    assert (now > episodes).all()
    assert [p.episode for p in oracle.plans] == list(now)
    assert all(p is not q for p, q in zip(oracle.plans, first))


def test_oracle_needs_an_env():
    with pytest.raises(RuntimeError, match="bind_env"):
        OracleController().predict(np.zeros((1, 10)))
    with pytest.raises(ValueError):
        OracleController(effort=0.0)
    assert math.isfinite(OracleController().effort)


def test_model_rail_is_the_kernels_along_a_v1_crossing_from_its_first_step():
    """Rough v1's distributed magnet pads its rail tables (x_0 = irr_x0 < 0) for its entry: the model reads the
    coil's rail and the sensors' rail (and its slope) where and as the kernel does at every step of a crossing,
    the entry (centre at x < 0, the first 1.55 m) and the exit included, and its footprint is the kernel's
    quadrature. Compared with the kernel's own read-out (info's rail, the sensors' gap) step by step."""
    from agents.common.tasks import task_env_kwargs
    from maglev_env import kernel as Kn
    from maglev_env.magnet import quadrature

    venv = MaglevTwoSpanVectorEnv(num_envs=1, vehicle="MG-1", **task_env_kwargs("rough"))
    venv.reset(seed=[7], options={"speed_kmh": [400.0]})
    b = venv.core.batch
    assert b.params.irr_x0 < 0.0
    desc = plant_description(venv, 0)
    off, w = quadrature(venv.config.magnet)
    assert desc["gap_footprint"] == {"offsets_m": tuple(off), "weights": tuple(w)}
    np.testing.assert_array_equal(b.params.mag_off, off)
    model = L.build_model(L.plant_key(desc))
    r = model.profile(desc["rail"])
    assert model.x_m[0] < 0.0 and abs(r.sensors[0]) > 0.0
    errors_coil, errors_sensor, errors_slope, errors_gap = [], [], [], []
    n = 0
    while True:
        meas = b.state.meas[0]
        errors_coil.append(abs(meas[Kn.M_GAP_COIL] - meas[Kn.M_GAP] - (r.sensors[n] - r.coil[n])))
        errors_sensor.append(abs(meas[Kn.M_IRR] - r.sensors[n]))
        errors_slope.append(abs(meas[Kn.M_IRR_SLOPE] - r.sensors_slope[n]))
        x = L.state_vector(full_state(venv), 0)
        errors_gap.append(abs(model.gap_dev(n, x, r) - (meas[Kn.M_GAP] - desc["vehicle"]["h0"])))
        _, _, term, trunc, info = venv.step(np.zeros((1, 1), dtype=np.float32))
        n += 1
        if term[0] or trunc[0] or n >= model.n_steps:
            break
    assert n > 40   # past the entry (at 400 km/h the centre reaches x = 0 after 14 steps)
    assert max(errors_sensor) < 1e-12 and max(errors_slope) < 1e-12, (max(errors_sensor), max(errors_slope))
    assert max(errors_coil) < 1e-12 and max(errors_gap) < 1e-12, (max(errors_coil), max(errors_gap))
    venv.close()


# ---- the lower bound (OracleController's J_bound, benchmarks/ceiling_bound.py) -------------------------------
def _rough_v1_plan(vehicle: str, speed: float, plant: int):
    """The oracle's plan of one rough-task (v1) episode of the benchmark (its reset seed and plant)."""
    from agents.common.seeds import episode_seed, plant_kwargs
    from agents.common.tasks import task_env_kwargs

    env = MaglevTwoSpanVectorEnv(num_envs=1, vehicle=vehicle, **task_env_kwargs("rough"), **plant_kwargs(plant))
    env.reset(seed=[episode_seed(plant, vehicle, speed, "rough")], options={"speed_kmh": [speed]})
    oracle = OracleController().bind_env(env)
    return oracle.plan(0, full_state(env)), env


def test_bound_is_below_every_input_sequence_within_the_supply_on_the_model():
    """J_bound <= J of the oracle's own (supply-respecting) plan and of random perturbations of it clipped to the
    supply, on the linear model, where the bound is exact."""
    plan, env = _rough_v1_plan("MG-1", 125.0, 1)
    desc = plant_description(env, 0)
    model = plan.model
    c, g = model.affine(model.profile(desc["rail"]))
    x0 = L.state_vector(full_state(env), 0)
    assert 0.0 < plan.J_bound <= plan.J_plan
    # with the rail read as the kernel reads it the supply binds only for a few periods: the plan is within
    # 0.1 % of the bound (the former plan, answering a false start transient, escalated its effort 10x)
    assert plan.J_plan <= plan.J_bound * 1.001, (plan.J_plan, plan.J_bound)
    rng = np.random.default_rng(1)
    for scale in (1.0, 10.0, 100.0):  # volts, clipped to the supply by rollout's u_limit
        du = scale * rng.standard_normal(model.n_periods)
        _, J, _ = L.rollout(model, plan.gains, plan.kff, c, g, x0, u_limit=plan.dv, u_perturbation=du)
        assert J >= plan.J_bound, (scale, J, plan.J_bound)


class _PerturbedOracle(OracleController):
    """The oracle's law plus a random, supply-respecting perturbation of each action (the env clips to +-1)."""

    def __init__(self, scale: float, seed: int):
        super().__init__()
        self.rng = np.random.default_rng(seed)
        self.scale = scale

    def predict(self, observation=None, state=None, episode_start=None, deterministic=True):
        a, state = super().predict(observation, state, episode_start, deterministic)
        return np.clip(a + self.scale * self.rng.standard_normal(a.shape), -1.0, 1.0).astype(np.float32), state


NONLINEARITY_MARGIN = 0.003   # how far below the linear model's bound the kernel's J may fall (the issue: < 0.3 %)


@pytest.mark.slow
def test_bound_holds_on_the_kernel_for_perturbed_supply_respecting_inputs():
    """J_bound is a bound on the kernel too, within the nonlinearity margin: gap-pid, lqr, ltv-lqg, the oracle and
    randomly perturbed oracle inputs (all within the supply) on the benchmark's MG-2 112.5 km/h rough crossings
    (plants 1, 2) never fall more than 0.3 % below it; and the perturbations do raise J (the test can fail: a
    bound 1 % too high would be crossed by the oracle itself, which sits within 1 % above it)."""
    from agents.common.seeds import plant_kwargs
    from agents.common.tasks import task_env_kwargs

    for plant in (1, 2):
        bound = _rough_v1_plan("MG-2", 112.5, plant)[0].J_bound
        kwargs = {**task_env_kwargs("rough"), **plant_kwargs(plant)}
        costs = {}
        for controller in ("gap-pid", "lqr", "ltv-lqg", "oracle"):
            (e,), _ = evaluate(controller, ["MG-2"], [112.5], seeds=(plant,), env_kwargs=kwargs, task="rough")
            assert e["crossed"], controller
            costs[controller] = e["cost"]
        for scale, seed in ((0.01, 0), (0.05, 1), (0.2, 2)):
            ctrl = lambda vehicle, config, s=scale, r=seed: _PerturbedOracle(s, r)  # noqa: E731
            (e,), _ = evaluate(ctrl, ["MG-2"], [112.5], seeds=(plant,), env_kwargs=kwargs, task="rough",
                               privileged=True)
            costs[f"perturbed {scale}"] = e["cost"]
        for name, J in costs.items():
            assert J >= (1.0 - NONLINEARITY_MARGIN) * bound, (plant, name, J, bound)
        assert costs["oracle"] <= 1.01 * bound, (costs["oracle"], bound)
        assert costs["perturbed 0.2"] > costs["oracle"]   # the high-gain law absorbs most of it
