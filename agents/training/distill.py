"""Learning from a privileged teacher: a residual policy on lqr distilled from the clairvoyant oracle (DAgger).

"Learning by cheating" (Chen et al. 2019) with DAgger's data aggregation (Ross et al. 2011): the teacher is the
``oracle`` (agents/controllers/oracle.py: finite-horizon LQ on the linear time-varying model, reading the env's
full state and knowing the crossing in advance); the student is a residual policy on the ``lqr`` anchor

    a = clip(a_lqr(obs history) + scale * clip(net(obs), -1, 1), -1, 1),

whose ``net`` sees only the observation of ``privileged_obs=True`` (the sensors plus the flux error and the
guideway's modal coordinates and velocities; no rail profile, no future). Each iteration rolls the current
student out (iteration 0: the teacher drives, ``beta`` = 1), labels every visited state with the teacher's
action minus lqr's action at that state, ``(a_oracle - a_lqr) / scale`` clipped to [-1, 1], adds the states to
the data set and refits ``net`` by least squares on all of it. lqr's action comes from its own Kalman filter
running on the same trajectory, exactly as ``ResidualController`` runs it at evaluation.

The net IS the actor of an SB3 ``PPO`` ``MlpPolicy`` (``mlp_extractor.policy_net`` + ``action_net``, tanh,
``log_std`` = -5): the model is saved as ``maglev train`` saves one (``save_bundle``: ``<stem>.zip``,
``<stem>.json`` with ``residual: {base: lqr, scale}`` and ``privileged_obs: true``, ``<stem>_vecnormalize.pkl``
with the observation statistics of the first data set, frozen), so ``load_policy``, ``maglev evaluate
--controller`` and ``maglev benchmark --model`` load it unchanged; PPO fine-tuning could start from it.

Model selection: after each iteration J on the configs' model-selection speeds (118.75 ... 443.75 km/h, both
vehicles; none of the benchmark's), scored by the smallest fraction of the lqr-to-oracle gap closed over these
cells, ``c = (J_lqr - J) / (J_lqr - J_oracle)``; the best iteration is ``best_model.zip``. Training speeds are
drawn uniformly in [100, 450] km/h per iteration from the seed.
Every env of a distillation (training crossings, the model selection and its reference J) runs on the training
rails (``rail_bank="train"``, agents.common.rails); the saved model is evaluated on the test rails.

    maglev distill --seed 1 --out runs/distill_residual/s1      # agents/pretrained/distilled_residual_lqr.zip
    maglev distill --plain --no-privileged --beta-decay 0.5 --action-noise 0.05 --iterations 8 \
        --seed 0 --out runs/distill_plain/s0                                          # agents/pretrained/distilled_plain.zip

(1-3 min each on one core.) ``--plain``: a plain policy (the net IS the voltage action, no base; model selection
against gap-pid, the anchor of c); ``--no-privileged``: the student sees the 10 sensor channels only (the teacher
still reads the full state); ``--action-noise``: DART's noise on the applied action while collecting (Laskey et
al. 2017), which a plain student needs to see recovery states; ``--beta-decay``: the teacher's share beta_i =
beta_decay^i of the applied action; ``--task rough``: every env (training, teacher, lqr's design, model
selection) on MaglevTwoSpanRough-v1's settings, recorded in the model's env_kwargs (docs/benchmark/distill/rough.md:
on v1 the oracle is not below lqr at low speed, so use ``--select max_ratio``, the worst cell's J / J_anchor, and a
teacher effort ~1: v1's delta_v_max is 10-20x the smooth task's). Deterministic for a seed on CPU (one thread).

Writes ``best_model.{zip,json}``, ``best_model_vecnormalize.pkl``, ``curve.csv`` (iteration, wall_s (including the
reference evaluation), env_steps, samples, loss, min_c, mean_J_over_anchor, J per model-selection cell),
``curve.png``, ``summary.json`` and ``training_time.json``, each atomically. While the run goes on, the best student
so far is ``interrupted_model.zip`` (+ ``.json``, statistics); it becomes ``best_model`` only once ``summary.json``
is written, so Ctrl-C or SIGTERM (or a kill) leaves a model named as interrupted, as ``maglev train`` names one, and
``training_time.json`` says ``"status": "interrupted"``. An ``--out`` that holds a run of ``maglev train`` or an
earlier distillation is refused before any work (one line naming the files). API (for a ``maglev`` subcommand): ``distill(
DistillConfig(...), out)``; ``maglev distill`` (``agents/cli``) with the options above.
"""
from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from maglev_env import kernel as K
from maglev_env.params import ParameterError, check_range
from maglev_env.privileged import full_state, plant_description
from maglev_env.vector_env import MaglevTwoSpanVectorEnv

from ..common.files import atomic_path, check_output_path, savefig_atomic, write_text_atomic
from ..common.signals import Terminated, signals_deferred, sigterm_as_interrupt
from ..controllers import ltv_model as L

MODEL_SELECTION_KMH = (118.75, 193.75, 268.75, 343.75, 406.25, 443.75)
VEHICLES = ("MG-1", "MG-2")


@dataclass
class DistillConfig:
    seed: int = 0
    iterations: int = 10
    speeds_per_vehicle: int = 12      # training crossings per vehicle and iteration (fresh uniform draws)
    speed_range_kmh: tuple = (100.0, 450.0)
    scale: float = 1.0                # residual scale (units of the normalised action)
    teacher_effort: float = 0.1       # the oracle's voltage weight (its default 1e-6: high-gain, bang-bang off
                                      # its own trajectory; 0.1: J within 0.6 % of it, labels on lqr-driven
                                      # states 0.06 at the median instead of a saturated 0.99)
    net_arch: tuple = (64, 64)
    epochs: int = 10                  # passes over the aggregated data per iteration
    batch_size: int = 512
    learning_rate: float = 1e-3
    beta0: float = 1.0                # iteration 0: the teacher drives (DAgger's beta_0); then the student
    beta_decay: float = 0.0           # beta_i = beta0 * beta_decay**i (0: the student alone from iteration 1)
    action_noise: float = 0.0         # DART (Laskey et al. 2017): N(0, sd) added to the applied action while
    noise_hold_steps: int = 10        # collecting, held for this many control periods (labels stay noise-free)
    max_samples: int = 2_000_000
    eval_speeds_kmh: tuple = MODEL_SELECTION_KMH
    vehicles: tuple = VEHICLES
    log_std: float = -5.0
    base: str | None = "lqr"          # the residual's base; None: a plain policy (the env's voltage action)
    privileged_obs: bool = True       # the student's observation (the teacher reads the full state regardless)
    anchor: str = "lqr"               # model selection: c = (J_anchor - J) / (J_anchor - J_oracle), worst cell
    randomize: bool = False           # training crossings on the benchmark's perturbed plants (maglev_env.tasks
                                      # RANDOMIZATION: EI +-5 %, damping +-20 %, sensor noise); selection: nominal
    task: str = "smooth"              # maglev_env.tasks: the env settings of every env (training, teacher,
                                      # lqr's design, model selection), recorded in the model's JSON env_kwargs
    select: str = "min_c"             # model selection: "min_c" (the worst cell's gap closed) or "max_ratio" (the
                                      # worst cell's J / J_anchor, smallest best: on the rough task the oracle is
                                      # not far below lqr at low speeds, so c's denominator is ~0 or negative there)
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        """Every setting checked before any work (ParameterError naming it): ``maglev distill``'s options."""
        from maglev_env.tasks import TASKS

        check_range("seed", self.seed, 0, 2 ** 32 - 1, low_open=False, integer=True)
        for name in ("iterations", "speeds_per_vehicle", "epochs", "batch_size", "noise_hold_steps"):
            check_range(name, getattr(self, name), 1, 10 ** 7, low_open=False, integer=True)
        check_range("scale", self.scale, 0.0, 2.0)
        check_range("teacher_effort", self.teacher_effort, 0.0, 1e6)
        check_range("learning_rate", self.learning_rate, 0.0, 1.0)
        check_range("beta_decay", self.beta_decay, 0.0, 1.0, low_open=False)
        check_range("action_noise", self.action_noise, 0.0, 1.0, low_open=False)
        if self.select not in ("min_c", "max_ratio"):
            raise ParameterError(f"select must be min_c or max_ratio, got {self.select!r}")
        if self.task not in TASKS:
            raise ParameterError(f"task must be one of {', '.join(TASKS)}, got {self.task!r}")


def task_kwargs(task: str) -> dict:
    """The env settings of ``task`` as the model's JSON records them (``maglev_env.tasks.recorded_settings``: none
    for the smooth task, its envs built exactly as before)."""
    from maglev_env.tasks import recorded_settings

    return recorded_settings(task)


def train_kwargs(task: str) -> dict:
    """The env settings of ``task`` on the training rails (``rail_bank="train"``, agents.common.rails): every env
    of a distillation (rollouts, labels, model selection, its reference J); the saved model's JSON has
    ``task_kwargs`` (its evaluation runs on the test rails)."""
    from ..common.rails import training_env_kwargs

    return training_env_kwargs(task_kwargs(task))


# ---- the teacher --------------------------------------------------------------------------------------------
class Teacher:
    """The oracle's action for the running sub-envs of a vector env (its plans cached per (vehicle, speed):
    the LQ gains and feedforward of a crossing depend only on vehicle, speed and the start state, which is the
    equilibrium on the nominal plant)."""

    def __init__(self, venv, cache: dict | None = None, effort: float = 0.1):
        from ..controllers.oracle import OracleController

        self.oracle = OracleController(effort=effort).bind_env(venv)
        self.venv = venv
        self.cache = {} if cache is None else cache
        self.episode: dict[int, tuple] = {}

    def _plan(self, i: int, st: dict):
        plant = plant_description(self.venv, i)  # the episode's plant by name (maglev_env.privileged)
        vehicle = plant["vehicle"]
        key = (round(vehicle["h0"], 9), round(vehicle["speed_m_s"], 9), round(vehicle["m1"], 9),
               plant["modal"].tobytes())  # the guideway's factors too (a randomised plant)
        if plant["rail"] is not None:  # a rough rail: the feedforward is the episode's own
            key = key + (int(st["episodes_started"][i]), id(self.venv), i)
        if key not in self.cache:
            p = self.oracle.plan(i, st)
            self.cache[key] = (np.array(p.gains.K), np.array(p.kff), p.substeps, p.dv, p.model.n_periods)
        return self.cache[key]

    def actions(self, running: np.ndarray) -> np.ndarray:
        st = full_state(self.venv)
        out = np.zeros(running.shape[0])
        for i in np.flatnonzero(running):
            ep = int(st["episodes_started"][i])
            if i not in self.episode or self.episode[i][0] != ep:
                self.episode[i] = (ep, self._plan(i, st))
            Kk, kff, substeps, dv, n_periods = self.episode[i][1]
            k = int(st["step_count"][i]) // substeps
            if st["status"][i] != K.RUNNING or k >= n_periods:
                continue
            x = L.state_vector(st, i)
            out[i] = min(1.0, max(-1.0, (-(Kk[k] @ x) - kff[k]) / dv))
        return out


# ---- the student ----------------------------------------------------------------------------------------
def make_ppo(cfg: DistillConfig, seed: int):
    """An SB3 PPO MlpPolicy on MaglevTwoSpan-v0 with privileged_obs (its actor is the student's net)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from maglev_env.env import MaglevTwoSpanEnv

    env = DummyVecEnv([lambda: MaglevTwoSpanEnv(vehicle=list(cfg.vehicles), speed_kmh=list(cfg.speed_range_kmh),
                                                privileged_obs=cfg.privileged_obs, **task_kwargs(cfg.task))])
    model = PPO("MlpPolicy", env, seed=seed, device="cpu", verbose=0, n_steps=64, batch_size=64,
                policy_kwargs=dict(net_arch=dict(pi=list(cfg.net_arch), vf=list(cfg.net_arch)),
                                   log_std_init=cfg.log_std, activation_fn=torch.nn.Tanh))
    return model, env


class Student:
    """The residual's net (the PPO actor) on frozen observation statistics."""

    def __init__(self, model, mean: np.ndarray, var: np.ndarray, clip_obs: float = 10.0, epsilon: float = 1e-8):
        self.model = model
        self.mean, self.var, self.clip_obs, self.epsilon = mean, var, clip_obs, epsilon

    def normalize(self, obs):
        return np.clip((obs - self.mean) / np.sqrt(self.var + self.epsilon), -self.clip_obs, self.clip_obs
                       ).astype(np.float32)

    def forward_t(self, x):
        pol = self.model.policy
        return pol.action_net(pol.mlp_extractor.policy_net(x))[:, 0]

    def residual(self, obs: np.ndarray) -> np.ndarray:
        import torch

        with torch.no_grad():
            out = self.forward_t(torch.as_tensor(self.normalize(np.asarray(obs, dtype=np.float32))))
        return np.clip(out.numpy().astype(np.float64), -1.0, 1.0)

    def parameters(self):
        pol = self.model.policy
        return list(pol.mlp_extractor.policy_net.parameters()) + list(pol.action_net.parameters())


# ---- DAgger ---------------------------------------------------------------------------------------------
def rollout(vehicle: str, speeds, reset_seeds, student: Student | None, scale: float, beta: float,
            cache: dict, teacher_effort: float = 0.1, base_name: str | None = "lqr",
            privileged_obs: bool = True, noise: float = 0.0, noise_hold: int = 10,
            rng: np.random.Generator | None = None, env_extra: dict | None = None) -> dict:
    """One batch of crossings of ``vehicle``: applied a = beta a_oracle + (1 - beta) a_student; returns the
    visited observations, the labels (a_oracle - a_lqr)/scale clipped, the student's J per crossing (with
    beta = 0) and the number of env steps."""
    from ..evaluation.harness import run_episodes
    from ..policies.residual import ClassicBase, combine

    speeds = list(speeds)
    venv = MaglevTwoSpanVectorEnv(num_envs=len(speeds), vehicle=vehicle, privileged_obs=privileged_obs,
                                  **(env_extra or {}))
    base = ClassicBase(base_name, venv.config) if base_name is not None else None
    teacher = Teacher(venv, cache, teacher_effort)
    xs, ys = [], []
    held = {"steps": 0, "perturbation": np.zeros(len(speeds))}

    def act(obs, starts, running):  # the applied action of a period; the visited states and their labels kept
        a_base = base.predict(obs, starts) if base is not None else np.zeros((len(speeds), 1))
        a_or = teacher.actions(running)
        res = student.residual(obs) if student is not None else np.zeros(len(speeds))
        a_student = combine(a_base, res, scale)[:, 0].astype(np.float64)
        xs.append(obs[running].copy())
        ys.append(np.clip((a_or[running] - a_base[running, 0]) / scale, -1.0, 1.0))
        applied = beta * a_or + (1.0 - beta) * a_student
        if noise > 0.0:
            if held["steps"] == 0 or (len(xs) - 1) % max(1, noise_hold) == 0:
                held["perturbation"] = rng.normal(0.0, noise, size=len(speeds))
            applied = applied + held["perturbation"]
        held["steps"] += int(running.sum())
        return applied

    results = run_episodes(venv, None, list(reset_seeds), speeds, act=act)  # the harness's episode loop
    venv.close()
    return {"x": np.concatenate(xs).astype(np.float32), "y": np.concatenate(ys).astype(np.float32),
            "cost": [metrics["cost"] for metrics, _ in results], "steps": held["steps"]}


def fit(student: Student, X: np.ndarray, Y: np.ndarray, epochs: int, batch_size: int, lr: float,
        rng: np.random.Generator) -> float:
    """Least squares of the net's output on the labels over the aggregated data; the last epoch's mean loss."""
    import torch

    params = student.parameters()
    opt = torch.optim.Adam(params, lr=lr)
    Xt = torch.as_tensor(student.normalize(X))
    Yt = torch.as_tensor(Y)
    n = Xt.shape[0]
    loss_mean = float("nan")
    for _ in range(epochs):
        perm = torch.as_tensor(rng.permutation(n))
        total = 0.0
        for s in range(0, n, batch_size):
            idx = perm[s:s + batch_size]
            pred = student.forward_t(Xt[idx])
            loss = torch.mean((pred - Yt[idx]) ** 2)
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(params, 1.0)
            opt.step()
            total += loss.item() * len(idx)
        loss_mean = total / n
    return loss_mean


def student_costs(student: Student, scale: float, speeds, vehicles, task_seed: int = 0, base_name="lqr",
                  privileged_obs: bool = True, task: str = "smooth", teacher_effort: float = 0.1) -> dict:
    """J of the student on ``speeds`` x ``vehicles`` (nominal plant, the benchmark's episode seeds, the training
    rails)."""
    from maglev_env.tasks import episode_seed

    out = {}
    for v in vehicles:
        seeds = [episode_seed(task_seed, v, s, task) for s in speeds]
        r = rollout(v, speeds, seeds, student, scale, 0.0, {}, teacher_effort, base_name=base_name,
                    privileged_obs=privileged_obs, env_extra=train_kwargs(task))
        out.update({(v, float(s)): c for s, c in zip(speeds, r["cost"])})
    return out


def reference_costs(speeds, vehicles, anchor: str = "lqr", task: str = "smooth") -> dict:
    """J of the anchor (lqr) and the oracle on ``speeds`` x ``vehicles`` (nominal plant, the training rails) through
    the harness."""
    from ..evaluation import evaluate

    ref = {}
    for name in (anchor, "oracle"):
        eps, _ = evaluate(name, list(vehicles), list(speeds), env_kwargs=train_kwargs(task), task=task)
        ref[name] = {(e["vehicle"], float(e["speed_kmh"])): e["cost"] for e in eps}
    return ref


def gap_closed(J: dict, ref: dict, anchor: str = "lqr") -> dict:
    """c = (J_anchor - J) / (J_anchor - J_oracle) per cell (1 = the oracle, 0 = the anchor; with lqr >= 0.5 is
    result 3's target, with gap-pid >= 0 result 1's)."""
    out = {}
    for k, j in J.items():
        jl, jo = ref[anchor][k], ref["oracle"][k]
        out[k] = (jl - j) / (jl - jo) if j is not None and math.isfinite(j) else -math.inf
    return out


def save_student(model, student: Student, cfg: DistillConfig, path: Path) -> None:
    """The student as ``maglev train`` saves a residual PPO: zip, JSON (residual lqr, privileged_obs) and the
    observation statistics as a VecNormalize."""
    from stable_baselines3.common.vec_env import VecNormalize

    from ..policies import ResidualSpec
    from .artefacts import save_bundle

    vn = VecNormalize(model.get_env(), norm_obs=True, norm_reward=False, clip_obs=student.clip_obs,
                      epsilon=student.epsilon)
    vn.obs_rms.mean = student.mean.astype(np.float64)
    vn.obs_rms.var = student.var.astype(np.float64)
    vn.training = False
    env_kwargs = {"vehicle": list(cfg.vehicles), "speed_kmh": list(cfg.speed_range_kmh), **task_kwargs(cfg.task)}
    if "gap_sensor_positions" in env_kwargs:  # JSON
        env_kwargs["gap_sensor_positions"] = list(env_kwargs["gap_sensor_positions"])
    if cfg.privileged_obs:
        env_kwargs["privileged_obs"] = True
    path.parent.mkdir(parents=True, exist_ok=True)
    residual = ResidualSpec(cfg.base, cfg.scale) if cfg.base is not None else None
    save_bundle(model, vn, path, "ppo", env_kwargs, residual)
    mark_distilled(path, cfg)


def mark_distilled(path: Path, cfg: DistillConfig) -> None:
    """Add to the model's JSON how it was trained (``method``: the benchmark groups it apart from PPO-trained
    policies; ``teacher``: the privileged oracle and its effort)."""
    from ..common.files import write_json_atomic

    meta_path = Path(path).with_suffix(".json")
    meta = json.loads(meta_path.read_text(encoding="utf-8"))
    meta["method"] = "distill"
    meta["teacher"] = {"controller": "oracle", "effort": float(cfg.teacher_effort)}
    write_json_atomic(meta_path, meta)


def distill(cfg: DistillConfig, out: str | Path, progress: bool = True) -> dict:
    """The recipe of the module docstring; returns the summary (also ``out/summary.json``)."""
    import torch

    out = check_output_path(out, "--out", "dir")  # before any work: nothing is created for a bad path
    refuse_finished_run(out)
    torch.set_num_threads(1)
    torch.manual_seed(cfg.seed)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(cfg.seed)
    t_start = time.perf_counter()
    ref = reference_costs(cfg.eval_speeds_kmh, cfg.vehicles, cfg.anchor, cfg.task)
    t_ref = time.perf_counter() - t_start
    try:
        with sigterm_as_interrupt():  # SIGTERM saves what Ctrl-C saves
            return _distill_loop(cfg, out, progress, rng, t_start, ref, t_ref)
    except KeyboardInterrupt as exc:
        with signals_deferred():
            _mark_interrupted(out, cfg, time.perf_counter() - t_start, isinstance(exc, Terminated))
        raise


#: the files of a finished distillation (and of an interrupted one); a folder holding any is refused
DISTILL_FILES = ("best_model.zip", "interrupted_model.zip", "curve.csv", "summary.json", "training_time.json")
#: the name the best student so far has while the run goes on: a run that is cut short leaves a model that says so
RUNNING_STEM = "interrupted_model"


def refuse_finished_run(out: Path) -> None:
    """``--out`` holding a training run of ``maglev train`` or an earlier distillation is refused (OutputPathError,
    one line naming the files), as ``maglev train`` refuses it: a new run would mix its files with the old."""
    from ..common.errors import OutputPathError
    from .train import run_artefacts

    found = list(dict.fromkeys([*run_artefacts(out), *(n for n in DISTILL_FILES if (out / n).exists())]))
    if found:
        raise OutputPathError(f"--out {str(out)!r} already holds a run ({', '.join(found[:3])}"
                              f"{', ...' if len(found) > 3 else ''}): give another --out (a distillation would "
                              f"overwrite its models and mix its curve with the old)")


def _bundle_files(out: Path, stem: str) -> list[Path]:
    """The files of the model bundle ``stem`` in ``out``: statistics and metadata first, the zip last."""
    return [out / f"{stem}_vecnormalize.pkl", out / f"{stem}_vecnormalize.json", out / f"{stem}.json",
            out / f"{stem}.zip"]


def _mark_interrupted(out: Path, cfg: DistillConfig, wall_s: float, terminated: bool) -> None:
    """After Ctrl-C/SIGTERM: the best student so far stays ``interrupted_model.zip`` (as ``maglev train`` names an
    interrupted model), ``training_time.json`` says the run was interrupted, stderr says where."""
    import sys

    from ..common.files import write_json_atomic

    what = "terminated" if terminated else "interrupted"
    if (out / f"{RUNNING_STEM}.zip").is_file():
        write_json_atomic(out / "training_time.json", {"algo": "distill-dagger", "seed": cfg.seed, "wall_s": wall_s,
                                                        "status": what})
        where = f"the best student so far is {out / f'{RUNNING_STEM}.zip'} (no summary.json: not a finished run)"
    else:
        where = "no student was saved"
    print(f"distill {what}: {where}", file=sys.stderr, flush=True)


def _distill_loop(cfg: DistillConfig, out: Path, progress: bool, rng, t_start: float, ref: dict, t_ref: float) -> dict:
    """The DAgger iterations, model selection and the run's files (``distill``)."""
    import os

    from maglev_env.tasks import RANDOMIZATION

    model, _ = make_ppo(cfg, cfg.seed)
    student: Student | None = None
    cache: dict = {}
    X_all, Y_all = [], []
    env_steps, rows, best = 0, [], None
    t0 = time.perf_counter()
    for it in range(cfg.iterations + 1):
        beta = cfg.beta0 * cfg.beta_decay ** it if it > 0 else cfg.beta0
        if it < cfg.iterations:
            for v in cfg.vehicles:
                speeds = rng.uniform(*cfg.speed_range_kmh, size=cfg.speeds_per_vehicle)
                seeds = rng.integers(0, 2 ** 31 - 1, size=len(speeds)).tolist()
                r = rollout(v, speeds, seeds, student, cfg.scale, beta, cache, cfg.teacher_effort, cfg.base,
                            cfg.privileged_obs, cfg.action_noise, cfg.noise_hold_steps, rng,
                            {**train_kwargs(cfg.task), **(dict(RANDOMIZATION) if cfg.randomize else {})})
                X_all.append(r["x"])
                Y_all.append(r["y"])
                env_steps += r["steps"]
            cache.clear()  # fresh speeds every iteration: the plans are not reused
            X, Y = np.concatenate(X_all), np.concatenate(Y_all)
            if X.shape[0] > cfg.max_samples:
                keep = rng.choice(X.shape[0], cfg.max_samples, replace=False)
                X, Y = X[keep], Y[keep]
            if student is None:  # the observation statistics of the first data set, frozen
                mean = X.mean(axis=0).astype(np.float64)
                var = np.maximum(X.var(axis=0).astype(np.float64), 1e-4)
                student = Student(model, mean, var)
            loss = fit(student, X, Y, cfg.epochs, cfg.batch_size, cfg.learning_rate, rng)
        J = student_costs(student, cfg.scale, cfg.eval_speeds_kmh, cfg.vehicles, base_name=cfg.base,
                          privileged_obs=cfg.privileged_obs, task=cfg.task, teacher_effort=cfg.teacher_effort)
        c = gap_closed(J, ref, cfg.anchor)
        row = {"iteration": it, "wall_s": time.perf_counter() - t0 + t_ref, "env_steps": env_steps,
               "samples": int(sum(x.shape[0] for x in X_all)), "loss": loss, "min_c": min(c.values()),
               "mean_J_over_anchor": float(np.mean([J[k] / ref[cfg.anchor][k] for k in J])),
               "max_J_over_anchor": float(np.max([J[k] / ref[cfg.anchor][k] if J[k] is not None else math.inf
                                                  for k in J])),
               **{f"J_{v}_{s}": J[(v, s)] for (v, s) in J}}
        rows.append(row)
        if progress:
            print(f"it {it}: wall {row['wall_s']:.0f}s steps {env_steps} samples {row['samples']} loss {loss:.4f} "
                  f"min c {row['min_c']:.3f} at {min(c, key=c.get)} max J/J_{cfg.anchor} {row['max_J_over_anchor']:.4f} mean J/J_{cfg.anchor} {row['mean_J_over_anchor']:.4f}", flush=True)
        better = (best is None or (row["max_J_over_anchor"] < best["max_J_over_anchor"] if cfg.select == "max_ratio"
                                   else row["min_c"] > best["min_c"]))
        if better:
            best = row
            save_student(model, student, cfg, out / f"{RUNNING_STEM}.zip")  # best_model.zip once the run ends
        if it == cfg.iterations:
            break
    wall = time.perf_counter() - t_start
    with atomic_path(out / "curve.csv") as tmp, open(tmp, "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    plot_curve(out / "curve.csv", out / "curve.png")
    summary = {"config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(cfg).items()},
               "best_iteration": best["iteration"], "best_min_c": best["min_c"],
               "best_max_J_over_anchor": best["max_J_over_anchor"], "wall_s": wall,
               "reference_wall_s": t_ref, "env_steps": env_steps,
               "ref": {n: {f"{v}@{s}": j for (v, s), j in d.items()} for n, d in ref.items()}}
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=1) + "\n")
    write_text_atomic(out / "training_time.json", json.dumps({"algo": "distill-dagger", "seed": cfg.seed,
                                                               "wall_s": wall, "timesteps": env_steps}, indent=1) + "\n")
    # the summary is written: the best student becomes best_model (statistics and metadata first, the zip last)
    for src, dst in zip(_bundle_files(out, RUNNING_STEM), _bundle_files(out, "best_model")):
        if src.exists():
            os.replace(src, dst)
    return summary


def plot_curve(curve_csv: str | Path, png: str | Path, title: str = "") -> None:
    """The training curve of a distillation run: J per model-selection cell against environment steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open(curve_csv, encoding="utf-8") as f:
        rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]
    cells = [k for k in rows[0] if k.startswith("J_")]
    fig, ax = plt.subplots(figsize=(7, 4))
    for c in cells:
        ys = [r[c] if math.isfinite(r[c]) else np.nan for r in rows]
        ax.plot([r["env_steps"] for r in rows], ys, "o-", ms=3, label=c[2:].replace("_", " @ ") + " km/h")
    ax.set_yscale("log")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("J on the model-selection speeds (failed: not drawn)")
    ax.set_title(title or "distillation (DAgger from the oracle)")
    ax.legend(fontsize=6, ncol=2)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    savefig_atomic(fig, png, dpi=110)
    plt.close(fig)
