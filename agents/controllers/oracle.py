"""``oracle``: a PRIVILEGED, CLAIRVOYANT controller whose job is to bound what any controller can reach.

No real vehicle has what it uses: it reads the env's full physical state (every guideway mode, the flux, the
carriage) exactly, without sensor noise or delay, and knows the whole crossing in advance (the speed, the
moving weight's effect on the beam, the episode's rail profile). On that knowledge it applies the
finite-horizon LQ optimum of J (docs/model.md §7) on the linear time-varying model of vehicle, coil and
guideway modes along the crossing (``agents.controllers.ltv_model``), discretised as the kernel steps:

    u_k = -K_k x_k - kff_k,   the backward Riccati recursion with the known inputs' affine terms,

stage cost = J's quadratic form + ``effort`` (u/dV_max)^2. ``effort`` starts small (1e-6) and is raised tenfold
until the planned voltage of the episode (the linear model's closed loop from the episode's initial state)
stays within the supply limit (``voltage_margin`` dV_max); the env still saturates what is applied. With
``sensor_delay_steps`` > 0 it acts on the true, undelayed state (the bound). It is not a benchmark entrant
but the ceiling: J_oracle <= J of any controller (measured on the benchmark's tasks, ``tests/agents/controllers/test_oracle.py``),
J / J_oracle says how far a controller is from it.

A lower bound besides (``plan.J_bound``): the first, unconstrained plan minimises J + effort (u/dV_max)^2 over
all input sequences, so J >= J_bound = (its J + effort term) - effort for ANY inputs within the supply, causal
or clairvoyant, on the linear model (``benchmarks/ceiling_bound.py``). The oracle's own J sits above it where the
supply binds, by what its coarse effort escalation costs (3.3 % at most on the rough task, where the start
transient saturates the supply for a few periods; 11 % at MG-2 450 km/h on the smooth task's perturbed plants);
the kernel's J of a crossing differs from the linear model's by the linearisation, so a controller can fall
slightly below the bound on the kernel (1.6 % at most, measured on the rough task; docs/model.md §5).

API: ``OracleController(effort=1e-6, voltage_margin=1.0, gap_footprint=None, load_footprint=None)`` (footprints:
``ltv_model.Footprint`` or a dict of offsets_m/weights, overriding the env's ``plant_description``); ``bind_env(env)`` with the env it controls (a ``MaglevTwoSpanVectorEnv`` or
``MaglevTwoSpanEnv``): every ``predict`` reads ``maglev_env.privileged.full_state(env)``, and at each new episode
of a sub-env ``plant_description(env, i)`` (vehicle row, modal matrices, speed, dt, control_substeps and the rail
profile table). The observation passed to ``predict`` is ignored. What depends only on vehicle, speed, guideway
and solver settings (the model and the Riccati gains) is cached (``ltv_model.build_model``,
``ltv_model.cached_gains``); per episode only the feedforward of the known inputs is computed. A plan is stored
on disk and read back by a later run with the same inputs and code (``agents.controllers.plan_cache``, bit for
bit; ``MAGLEV_PLAN_CACHE=0`` turns it off); ``set_active`` (the harness) skips the plans of episodes nobody scores.
"""
from __future__ import annotations

import math
import time

import numpy as np

from maglev_env import kernel as K
from maglev_env.privileged import full_state, plant_description

from . import ltv_model as L
from . import plan_cache
from .ltv_qp import ConstrainedPlanError, constrained_feedforward

EFFORT_STEPS = 8   # the escalation raises the effort at most this many times tenfold
#: the constrained plan is a candidate only while it rides the supply limit on at most this share of the periods (the
#: smooth MG-2 450 km/h plan rides it on 24 % and crosses the kernel 16 % below the escalated one):
#: beyond that (rough-v0's +-100 V supply) the high-gain plan clipped for long leaves the kernel's nonlinearity no
#: feedback margin and the crossing fails, where the escalated plan crosses
QP_SATURATED_SHARE = 0.3

class _Plan:
    __slots__ = ("episode", "model", "gains", "kff", "effort", "dv", "u_zero", "substeps", "seconds", "J_plan",
                 "u_max_plan", "J_bound")


class OracleController:
    """See the module docstring. ``plans[i]`` holds sub-env i's current plan (``effort``, ``J_plan``: the
    linear model's J of the plan, ``J_bound``: a lower bound of the linear model's J for any inputs within the
    supply, ``seconds``: the time it took)."""

    def __init__(self, effort: float = 1e-6, voltage_margin: float = 1.0, gap_footprint=None, load_footprint=None):
        if not (effort > 0.0 and math.isfinite(effort)):
            raise ValueError(f"effort must be a positive number, got {effort!r}")
        self.effort = float(effort)
        self.voltage_margin = float(voltage_margin)
        self.gap_footprint = gap_footprint
        self.load_footprint = load_footprint
        self.env = None
        self.plans: list[_Plan | None] = []
        self.active = None

    def bind_env(self, env) -> OracleController:
        """Attach the env whose state the oracle reads (the evaluation harness calls this)."""
        self.env = env
        self.plans = []
        self.active = None
        return self

    def set_active(self, mask) -> None:
        """The sub-envs whose episode the caller still measures (the harness: those not yet ended); the others
        get a zero action and no plan (an autoreset episode nobody scores would cost a plan, seconds where the
        supply binds). None: every sub-env."""
        self.active = None if mask is None else np.array(mask, dtype=bool)

    def reset(self) -> None:
        self.plans = []

    # ---- planning ---------------------------------------------------------------------------------
    def plan(self, i: int, state: dict) -> _Plan:
        """The plan of sub-env i's current episode from its state now (normally the episode's start)."""
        t0 = time.perf_counter()
        desc = plant_description(self.env, i)
        key = L.plant_key(desc, self.gap_footprint, self.load_footprint)
        model = L.build_model(key)
        r = model.profile(desc["rail"])
        c, g = model.affine(r)
        dv = desc["delta_v_max_V"]
        x = L.state_vector(state, i)
        k0 = min(int(state["step_count"][i]) // key.substeps, model.n_periods - 1)
        effort = self.effort
        limit = self.voltage_margin * dv
        cache_key = plan_cache.digest(key, effort, self.voltage_margin, dv, k0, x, c, g, EFFORT_STEPS,
                                      QP_SATURATED_SHARE)
        hit = plan_cache.load(cache_key)
        if hit is not None:  # the plan of these very inputs from an earlier run (plan_cache: the same bits)
            effort = float(hit["effort"])
            gains = L.cached_gains(key, effort / dv ** 2)
            return self._finish(t0, state, i, desc, key, model, gains, hit["kff"], effort, dv, float(hit["J"]),
                                float(hit["u_max"]), float(hit["J_bound"]))
        gains = L.cached_gains(key, effort / dv ** 2)
        kff = L.feedforward(model, gains, c, g)
        us, J, total = L.rollout(model, gains, kff, c, g, x, k0)
        # the unconstrained optimum of J + effort (u/dV)^2 over every input sequence: for any sequence within
        # the supply the effort term is <= effort, so J >= total - effort on the linear model (the bound)
        J_bound = max(total - effort, 0.0)
        u_max = float(np.max(np.abs(us))) if us.size else 0.0
        if u_max > limit:
            # the supply binds: the better (on the model) of the input-constrained optimum of the same cost
            # (ltv_qp: where a few periods bind) and the effort escalation (where most do: a high-gain plan
            # clipped for long leaves the kernel's nonlinearity no feedback margin)
            candidates = [self._escalated(model, key, c, g, x, k0, dv, limit)]
            try:
                if np.mean(np.abs(us) > limit) > 2.0 * QP_SATURATED_SHARE:
                    # the unconstrained plan is over the supply most of the time: its constrained optimum rides
                    # the limit for longer still (not a candidate), and its windows span the crossing (minutes)
                    raise ConstrainedPlanError("mostly saturated")
                kff_c, _ = constrained_feedforward(model, gains, kff, c, x, k0, limit)
                us_c, J_c, _ = L.rollout(model, gains, kff_c, c, g, x, k0, u_limit=limit)
                if np.mean(np.abs(us_c) >= limit * (1.0 - 1e-6)) <= QP_SATURATED_SHARE:
                    candidates.append((J_c, effort, gains, kff_c, us_c))
            except ConstrainedPlanError:
                pass
            J, effort, gains, kff, us = min(candidates, key=lambda cand: cand[0])
            u_max = float(np.max(np.abs(us)))
        plan_cache.store(cache_key, effort=effort, kff=kff, J=J, u_max=u_max, J_bound=J_bound)
        return self._finish(t0, state, i, desc, key, model, gains, kff, effort, dv, J, u_max, J_bound)

    @staticmethod
    def _finish(t0, state, i, desc, key, model, gains, kff, effort, dv, J, u_max, J_bound) -> _Plan:
        p = _Plan()
        p.episode = int(state["episodes_started"][i])
        p.model, p.gains, p.kff, p.effort, p.dv = model, gains, kff, effort, dv
        p.u_zero = desc["action_zero_V"]
        p.substeps = key.substeps
        p.J_plan, p.u_max_plan, p.J_bound = J, u_max, J_bound
        p.seconds = time.perf_counter() - t0
        return p

    def _escalated(self, model, key, c, g, x, k0: int, dv: float, limit: float):
        """The LQ plan with the effort raised tenfold until its inputs stay within ``limit``:
        (J, effort, gains, kff, inputs)."""
        effort = self.effort
        for _ in range(EFFORT_STEPS):
            effort *= 10.0
            gains = L.cached_gains(key, effort / dv ** 2)
            kff = L.feedforward(model, gains, c, g)
            us, J, _ = L.rollout(model, gains, kff, c, g, x, k0)
            if float(np.max(np.abs(us))) <= limit:
                break
        return J, effort, gains, kff, us

    def episode_report(self, i: int) -> dict:
        """What the oracle says of sub-env i's current (just ended) episode: ``J_bound``, a lower bound of the
        linear model's J for any controller within the supply, and ``J_plan``, its own plan's J on the model."""
        p = self.plans[i] if i < len(self.plans) else None
        return {} if p is None else {"J_bound": float(p.J_bound), "J_plan": float(p.J_plan)}

    # ---- SB3's predict ----------------------------------------------------------------------------
    def predict(self, observation=None, state=None, episode_start=None, deterministic=True):
        if self.env is None:
            raise RuntimeError("the oracle reads the env's state: call bind_env(env) first")
        st = full_state(self.env)
        n = st["step_count"].shape[0]
        if len(self.plans) != n:
            self.plans = [None] * n
        actions = np.zeros(n)
        for i in range(n):
            if self.active is not None and not self.active[i]:
                continue  # its episode is not measured (an autoreset one after the caller's): no plan
            p = self.plans[i]
            if p is None or p.episode != int(st["episodes_started"][i]):
                p = self.plans[i] = self.plan(i, st)
            k = int(st["step_count"][i]) // p.substeps
            if st["status"][i] != K.RUNNING or k >= p.model.n_periods:
                continue  # the episode has ended (the env resets it; its action is not applied)
            x = L.state_vector(st, i)
            u = -(p.gains.K[k] @ x) - p.kff[k]
            actions[i] = min(1.0, max(-1.0, u / p.dv))
        action = actions.astype(np.float32)[:, None]
        single = observation is not None and np.ndim(observation) == 1
        return (action[0] if single else action), state
