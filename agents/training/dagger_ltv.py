"""A plain policy with memory for MaglevTwoSpanRough-v1, imitating the causal teacher ``ltv-lqg`` by DAgger.

The teacher (agents/controllers/ltv_lqg.py) is causal: its action is a function of the observation history (a
Kalman filter on the delayed sensor channels, fed its own past actions, and time-varying LQ gains), so its labels
are learnable by a student that has that history. The student is a plain policy (no classic base, no privileged
observation): an SB3 PPO ``MlpPolicy``'s actor on the history features of ``agents.policies.memory`` (the current
observation, the last frames of the sensor and action channels, exponential traces of them), the voltage action
itself. DAgger (Ross et al. 2011), every env on the training rails (``rail_bank="train"``, agents.common.rails):

* each iteration rolls the current student out on fresh uniform speeds per vehicle with beta-mixing: applied
  a = beta a_teacher + (1 - beta) a_student (+ DART noise, Laskey et al. 2017, held ``noise_hold_steps``);
  iteration 0: the teacher drives (beta = 1), then beta_i = beta_decay^i;
* a teacher instance runs alongside every crossing, fed the same observations and the action actually applied
  (its estimator's input is overwritten with it after each of its steps), so its label at every visited step is
  what ltv-lqg would do given that very history;
* every visited step is added to the data set, the net refitted by least squares on all of it (warm start);
* model selection after each iteration: J of the student alone on the model-selection speeds (118.75 ... 443.75
  km/h, both vehicles; none of the benchmark's) on the training rails, scored by the number of failed crossings,
  then the geometric mean of J/J_teacher over the crossed cells; the best iteration is ``best_model.zip``.

Saved as ``maglev distill`` saves a student (``save_bundle``: ``best_model.zip``, ``.json``,
``_vecnormalize.pkl``/``.json``), with ``memory`` (``HistorySpec.to_dict``), ``method: "dagger"`` and ``teacher``
in the JSON, env id MaglevTwoSpanRough-v1, so ``maglev evaluate --controller`` and ``maglev benchmark --model``
load it unchanged (the benchmark groups it as ``dagger:ppo``).

    python -m agents.training.dagger_ltv --seed 0 --out runs/dagger_ltv/s0

Writes ``best_model.*``, ``curve.csv`` (iteration, wall_s, env_steps, samples, loss, the selection score, J per
cell), ``summary.json``, ``training_time.json``. One torch thread, CPU. docs/learning.md.
"""
from __future__ import annotations

import csv
import hashlib
import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from maglev_env.core import make_config
from maglev_env.params import ParameterError, check_range
from maglev_env.vector_env import MaglevTwoSpanVectorEnv

from ..common.files import atomic_path, check_output_path, write_json_atomic, write_text_atomic
from ..common.rails import training_env_kwargs
from ..common.seeds import episode_seed
from ..policies.memory import HistoryFeatures, HistorySpec, history_wrapper
from .distill import MODEL_SELECTION_KMH, VEHICLES, Student, fit, refuse_finished_run, task_kwargs


@dataclass
class DaggerConfig:
    seed: int = 0
    iterations: int = 12
    speeds_per_vehicle: int = 8
    speed_range_kmh: tuple = (100.0, 450.0)
    vehicles: tuple = VEHICLES
    beta_decay: float = 0.5
    action_noise: float = 0.02
    noise_hold_steps: int = 10
    net_arch: tuple = (256, 256)
    epochs: int = 10
    batch_size: int = 512
    learning_rate: float = 1e-3
    max_samples: int = 1_500_000
    frames: int = 16
    traces: tuple = (2.0, 8.0, 32.0, 128.0, 512.0)
    eval_speeds_kmh: tuple = MODEL_SELECTION_KMH
    task: str = "rough"
    log_std: float = -5.0
    #: the training crossings on the perturbed plants (``maglev_env.tasks.RANDOMIZATION``: EI and damping spread,
    #: sensor noise; each episode draws its own), the teacher designed for that sensor noise as on the benchmark's
    #: perturbed plants; model selection stays on the nominal plant
    randomize: bool = False

    def __post_init__(self) -> None:
        check_range("seed", self.seed, 0, 2 ** 32 - 1, low_open=False, integer=True)
        for name in ("iterations", "speeds_per_vehicle", "epochs", "batch_size", "noise_hold_steps", "frames"):
            check_range(name, getattr(self, name), 1, 10 ** 7, low_open=False, integer=True)
        check_range("beta_decay", self.beta_decay, 0.0, 1.0, low_open=False)
        check_range("action_noise", self.action_noise, 0.0, 1.0, low_open=False)
        check_range("learning_rate", self.learning_rate, 0.0, 1.0)
        if not isinstance(self.randomize, (bool, np.bool_)):
            raise ParameterError(f"randomize must be True or False, got {self.randomize!r:.60}")
        if self.task != "rough":
            raise ParameterError(f"task must be 'rough' (the teacher's memory is what the rough task needs), "
                                 f"got {self.task!r}")

    @property
    def memory(self) -> HistorySpec:
        return HistorySpec(frames=int(self.frames), traces=tuple(self.traces))


# ---- the teacher ----------------------------------------------------------------------------------------------
def ltv_lqg_teacher(vehicle, config):
    """A fresh ltv-lqg for one crossing (its designs are shared through the module's cache)."""
    from ..controllers.base import PlantScales
    from ..controllers.ltv_lqg import LTVLQGController

    return LTVLQGController(PlantScales.from_config(vehicle, config), config)


#: builds the teacher of one crossing, ``(vehicle, config) -> controller``: ltv-lqg (a hook for experiments)
TEACHER = ltv_lqg_teacher


def teacher_source() -> dict:
    """What the teacher was: its module and the SHA-256 of its source file (the JSON's ``teacher``)."""
    import inspect

    obj = TEACHER(*_probe())
    module = inspect.getmodule(type(obj))
    text = Path(module.__file__).read_bytes()
    return {"controller": "ltv-lqg", "module": module.__name__, "source_sha256": hashlib.sha256(text).hexdigest()}


def _probe():
    cfg = make_config({**task_kwargs("rough"), "vehicle": "MG-1"})
    return cfg.vehicles[0], cfg


class TeacherAlongside:
    """One teacher per sub-env, stepped on that sub-env's observations only while its crossing runs; after each
    step the action its estimator records as sent is replaced by the one actually applied."""

    def __init__(self, vehicle: str, n: int, config):
        self.config = config
        self.vehicle = config.vehicles[0]
        self.teachers = [TEACHER(self.vehicle, config) for _ in range(n)]
        self.started = np.zeros(n, dtype=bool)

    def actions(self, obs: np.ndarray, running: np.ndarray) -> np.ndarray:
        out = np.zeros(obs.shape[0])
        for i in np.flatnonzero(running):
            a, _ = self.teachers[i].predict(obs[i:i + 1], episode_start=np.array([not self.started[i]]))
            self.started[i] = True
            out[i] = float(np.asarray(a).reshape(-1)[0])
        return out

    def applied(self, actions: np.ndarray, running: np.ndarray) -> None:
        """Tell each running teacher the action that was applied at the step it just labelled."""
        for i in np.flatnonzero(running):
            state = getattr(self.teachers[i], "subenv", None)
            if not isinstance(state, list) or len(state) != 1 or not isinstance(state[0], dict) \
                    or not isinstance(state[0].get("u"), list):
                raise RuntimeError("the teacher's estimator input cannot be set to the applied action: "
                                   "ltv-lqg's per-crossing state (subenv[0]['u']) is not as this module expects")
            s = state[0]
            if len(s["u"]) == s["k"]:  # an entry was recorded this step (none past the design's end)
                s["u"][-1] = float(np.clip(actions[i], -1.0, 1.0)) * s["d"].dv


# ---- rollouts -------------------------------------------------------------------------------------------------
def rollout(vehicle: str, speeds, reset_seeds, student: Student | None, beta: float, cfg: DaggerConfig,
            rng: np.random.Generator | None = None, label: bool = True, env_kwargs: dict | None = None) -> dict:
    """One batch of crossings of ``vehicle``: applied a = beta a_teacher + (1 - beta) a_student (+ noise);
    returns the visited features, the teacher's labels there, J per crossing and the env steps."""
    from maglev_env.tasks import RANDOMIZATION

    from ..evaluation.metrics import EpisodeMetrics

    speeds = [float(s) for s in speeds]
    perturbed = RANDOMIZATION if cfg.randomize and label and env_kwargs is None else {}
    env_kwargs = training_env_kwargs({**task_kwargs(cfg.task), **perturbed}) if env_kwargs is None else env_kwargs
    venv = MaglevTwoSpanVectorEnv(num_envs=len(speeds), **env_kwargs, vehicle=vehicle)
    # the teacher's design: the task's nominal plant (the rail bank is no part of it: designs shared with evaluation),
    # for the sensor noise of the perturbed plants where the crossings run on them
    teacher_cfg = make_config({**task_kwargs(cfg.task), **perturbed, "vehicle": vehicle})
    teacher = TeacherAlongside(vehicle, len(speeds), teacher_cfg) if label or beta > 0 else None
    memory = HistoryFeatures(cfg.memory)
    obs, info = venv.reset(seed=list(reset_seeds), options={"speed_kmh": speeds})
    metrics = EpisodeMetrics(len(speeds), venv.core.h0, venv.core.v0)
    running = np.ones(len(speeds), dtype=bool)
    starts = np.ones(len(speeds), dtype=bool)
    xs, ys, costs, steps, k = [], [], [None] * len(speeds), 0, 0
    perturbation = np.zeros(len(speeds))
    while running.any():
        feats = memory(obs, starts).astype(np.float32)
        starts[:] = False
        a_t = teacher.actions(obs, running) if teacher is not None else np.zeros(len(speeds))
        a_s = student.residual(feats) if student is not None else np.zeros(len(speeds))
        applied = beta * a_t + (1.0 - beta) * a_s
        if cfg.action_noise > 0.0 and rng is not None and label:
            if k % max(1, cfg.noise_hold_steps) == 0:
                perturbation = rng.normal(0.0, cfg.action_noise, size=len(speeds))
            applied = applied + perturbation
        applied = np.clip(applied, -1.0, 1.0)
        if teacher is not None:
            teacher.applied(applied, running)
        if label:
            xs.append(feats[running])
            ys.append(a_t[running].astype(np.float32))
        steps += int(running.sum())
        k += 1
        obs, reward, terminated, truncated, info = venv.step(applied.astype(np.float32).reshape(-1, 1))
        metrics.update(info, reward, running)
        for i in np.flatnonzero(running & (terminated | truncated)):
            costs[i] = metrics.result(i, info)["cost"]
            running[i] = False
    venv.close()
    out = {"cost": costs, "steps": steps}
    if label:
        out["x"], out["y"] = np.concatenate(xs), np.concatenate(ys)
    return out


def selection_costs(student: Student | None, cfg: DaggerConfig, beta: float = 0.0) -> dict:
    """J on the model-selection cells (nominal plant, the cells' episode seeds, the training rails): the student's
    (beta 0) or the teacher's (beta 1)."""
    out = {}
    for v in cfg.vehicles:
        seeds = [episode_seed(0, v, s, cfg.task) for s in cfg.eval_speeds_kmh]
        r = rollout(v, cfg.eval_speeds_kmh, seeds, student, beta, cfg, label=False)
        out.update({(v, float(s)): c for s, c in zip(cfg.eval_speeds_kmh, r["cost"])})
    return out


def lqr_costs(cfg: DaggerConfig) -> dict:
    from ..evaluation import evaluate

    eps, _ = evaluate("lqr", list(cfg.vehicles), list(cfg.eval_speeds_kmh),
                      env_kwargs=training_env_kwargs(task_kwargs(cfg.task)), task=cfg.task)
    return {(e["vehicle"], float(e["speed_kmh"])): e["cost"] for e in eps}


# ---- the student ----------------------------------------------------------------------------------------------
def make_model(cfg: DaggerConfig):
    """An SB3 PPO MlpPolicy on the rough task's history features (its actor is the student's net)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from maglev_env.env import MaglevTwoSpanEnv

    spec = cfg.memory
    env = DummyVecEnv([lambda: history_wrapper(MaglevTwoSpanEnv(vehicle=list(cfg.vehicles),
                                                                speed_kmh=list(cfg.speed_range_kmh),
                                                                **training_env_kwargs(task_kwargs(cfg.task))),
                                               spec)])
    model = PPO("MlpPolicy", env, seed=cfg.seed, device="cpu", verbose=0, n_steps=64, batch_size=64,
                policy_kwargs=dict(net_arch=dict(pi=list(cfg.net_arch), vf=[64, 64]), log_std_init=cfg.log_std,
                                   activation_fn=torch.nn.Tanh))
    return model


def save_student(model, student: Student, cfg: DaggerConfig, path: Path, teacher: dict) -> None:
    """As ``maglev train`` saves a PPO model (zip, JSON, statistics), plus ``memory``, ``method``, ``teacher``."""
    from stable_baselines3.common.vec_env import VecNormalize

    from .artefacts import save_bundle

    vn = VecNormalize(model.get_env(), norm_obs=True, norm_reward=False, clip_obs=student.clip_obs,
                      epsilon=student.epsilon)
    vn.obs_rms.mean = student.mean.astype(np.float64)
    vn.obs_rms.var = student.var.astype(np.float64)
    vn.training = False
    # the task's settings as the task has them (a tuple of sensor positions; JSON writes it as a list): the JSON's
    # env_id is then the task's, MaglevTwoSpanRough-v1
    env_kwargs = {"vehicle": list(cfg.vehicles), "speed_kmh": list(cfg.speed_range_kmh), **task_kwargs(cfg.task)}
    path.parent.mkdir(parents=True, exist_ok=True)
    save_bundle(model, vn, path, "ppo", env_kwargs)
    meta_path = path.with_suffix(".json")
    meta = json.loads(meta_path.read_text(encoding="utf-8"))
    meta["memory"] = cfg.memory.to_dict()
    meta["method"] = "dagger"
    meta["teacher"] = teacher
    meta["trained_on_rails"] = "train"
    meta["trained_on_plants"] = "perturbed (RANDOMIZATION)" if cfg.randomize else "nominal"
    write_json_atomic(meta_path, meta)
    # the zip last again (save_bundle wrote it before this JSON): a zip on disk implies its complete JSON
    model_path = Path(path)
    with atomic_path(model_path) as tmp:
        model.save(tmp)


def _score(J: dict, ref: dict) -> float:
    """Geometric mean of J / J_ref over the cells that crossed (infinite if none did)."""
    logs = [math.log(j / ref[k]) for k, j in J.items() if j is not None and math.isfinite(j)]
    return math.exp(sum(logs) / len(logs)) if logs else math.inf


def _failures(J: dict) -> int:
    return sum(1 for j in J.values() if j is None or not math.isfinite(j))


def dagger(cfg: DaggerConfig, out: str | Path, progress: bool = True) -> dict:
    """The recipe of the module docstring; returns the summary (also ``out/summary.json``)."""
    import os

    import torch

    out = check_output_path(out, "--out", "dir")
    refuse_finished_run(out)
    torch.set_num_threads(1)
    torch.manual_seed(cfg.seed)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(cfg.seed)
    t0 = time.perf_counter()
    teacher = teacher_source()
    J_teacher = selection_costs(None, cfg, beta=1.0)
    J_lqr = lqr_costs(cfg)
    t_ref = time.perf_counter() - t0
    if progress:
        print(f"reference ({t_ref:.0f} s): teacher {_fmt(J_teacher)}\n  lqr {_fmt(J_lqr)}", flush=True)
    model = make_model(cfg)
    student: Student | None = None
    X_all, Y_all, rows, best, env_steps, loss, label_var = [], [], [], None, 0, float("nan"), float("nan")
    for it in range(cfg.iterations):
        beta = 1.0 if it == 0 else cfg.beta_decay ** it
        for v in cfg.vehicles:
            speeds = rng.uniform(*cfg.speed_range_kmh, size=cfg.speeds_per_vehicle)
            seeds = rng.integers(0, 2 ** 31 - 1, size=len(speeds)).tolist()
            r = rollout(v, speeds, seeds, student, beta, cfg, rng)
            X_all.append(r["x"])
            Y_all.append(r["y"])
            env_steps += r["steps"]
        X, Y = np.concatenate(X_all), np.concatenate(Y_all)
        if X.shape[0] > cfg.max_samples:
            keep = rng.choice(X.shape[0], cfg.max_samples, replace=False)
            X, Y = X[keep], Y[keep]
        if student is None:  # the feature statistics of the first data set, frozen
            student = Student(model, X.mean(axis=0).astype(np.float64),
                              np.maximum(X.var(axis=0).astype(np.float64), 1e-6))
        loss = fit(student, X, Y, cfg.epochs, cfg.batch_size, cfg.learning_rate, rng)
        label_var = float(np.var(Y))
        J = selection_costs(student, cfg)
        score = _score(J, J_teacher)
        row = {"iteration": it, "wall_s": time.perf_counter() - t0, "env_steps": env_steps, "failed": _failures(J),
               "samples": int(sum(x.shape[0] for x in X_all)), "loss": loss, "label_var": label_var,
               "gmean_J_over_teacher": score,
               "gmean_J_over_lqr": _score(J, J_lqr), **{f"J_{v}_{s}": J[(v, s)] for (v, s) in J}}
        rows.append(row)
        if progress:
            print(f"it {it}: wall {row['wall_s']:.0f}s steps {env_steps} samples {row['samples']} loss {loss:.2e} (label var {label_var:.2e}) "
                  f"failed {row['failed']} J/J_teacher {score:.4f} J/J_lqr {row['gmean_J_over_lqr']:.4f}  {_fmt(J)}",
                  flush=True)
        # the fewest failed crossings first, then the geometric mean of J / J_teacher over the crossed cells
        if best is None or (row["failed"], score) < (best["failed"], best["gmean_J_over_teacher"]):
            best = row
            save_student(model, student, cfg, out / "interrupted_model.zip", teacher)
    wall = time.perf_counter() - t0
    with atomic_path(out / "curve.csv") as tmp, open(tmp, "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    summary = {"best_failed": best["failed"], "config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(cfg).items()},
               "memory": cfg.memory.to_dict(), "teacher": teacher, "best_iteration": best["iteration"],
               "best_gmean_J_over_teacher": best["gmean_J_over_teacher"],
               "best_gmean_J_over_lqr": best["gmean_J_over_lqr"], "wall_s": wall, "reference_wall_s": t_ref,
               "env_steps": env_steps,
               "ref": {"teacher": {f"{v}@{s}": j for (v, s), j in J_teacher.items()},
                       "lqr": {f"{v}@{s}": j for (v, s), j in J_lqr.items()}}}
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=1) + "\n")
    write_text_atomic(out / "training_time.json", json.dumps({"algo": "dagger-ltv-lqg", "seed": cfg.seed,
                                                               "wall_s": wall, "timesteps": env_steps}, indent=1) + "\n")
    for stem_src, stem_dst in (("interrupted_model", "best_model"),):
        for suffix in ("_vecnormalize.pkl", "_vecnormalize.json", ".json", ".zip"):
            src = out / f"{stem_src}{suffix}"
            if src.exists():
                os.replace(src, out / f"{stem_dst}{suffix}")
    return summary


def _fmt(J: dict) -> str:
    return " ".join(f"{v[-1]}@{s:g}={j:.4g}" if j is not None else f"{v[-1]}@{s:g}=-" for (v, s), j in J.items())


def main(argv=None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m agents.training.dagger_ltv", description=__doc__.splitlines()[0])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True)
    p.add_argument("--iterations", type=int, default=DaggerConfig.iterations)
    p.add_argument("--speeds-per-vehicle", type=int, default=DaggerConfig.speeds_per_vehicle)
    p.add_argument("--beta-decay", type=float, default=DaggerConfig.beta_decay)
    p.add_argument("--action-noise", type=float, default=DaggerConfig.action_noise)
    p.add_argument("--epochs", type=int, default=DaggerConfig.epochs)
    p.add_argument("--frames", type=int, default=DaggerConfig.frames)
    p.add_argument("--traces", type=str, default=",".join(f"{t:g}" for t in DaggerConfig.traces),
                   help="exponential traces' time constants, control periods, comma-separated ('' for none)")
    p.add_argument("--net-arch", type=str, default=",".join(str(n) for n in DaggerConfig.net_arch))
    p.add_argument("--randomize", action="store_true",
                   help="train on the perturbed plants (EI, damping spread, sensor noise); selection stays nominal")
    args = p.parse_args(argv)
    cfg = DaggerConfig(seed=args.seed, iterations=args.iterations, speeds_per_vehicle=args.speeds_per_vehicle,
                       beta_decay=args.beta_decay, action_noise=args.action_noise, epochs=args.epochs,
                       frames=args.frames, traces=tuple(float(t) for t in args.traces.split(",") if t.strip()),
                       net_arch=tuple(int(n) for n in args.net_arch.split(",")), randomize=args.randomize)
    summary = dagger(cfg, args.out)
    print(f"best iteration {summary['best_iteration']}: J/J_teacher {summary['best_gmean_J_over_teacher']:.4f}, "
          f"J/J_lqr {summary['best_gmean_J_over_lqr']:.4f}; {Path(args.out) / 'best_model.zip'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
