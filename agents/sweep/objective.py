"""One trial of a sweep: its configuration (the seed's, or the RL Zoo's sampled hyperparameters), training,
evaluation on the model-selection speeds, and the value the study minimises (the mean cost J).

``SweepSpec`` is the whole description of a sweep; the ``Objective`` takes it, and workers in other processes
receive it as JSON.
"""
from __future__ import annotations

import json
import math
import socket
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import yaml

from maglev_env import ENV_ID

from ..common.files import write_text_atomic
from ..evaluation import evaluate
from ..training import load_hyperparams, train
from ..training.config import default_config_path
from .storage import DEFAULT_HEARTBEAT_S, _is_journal, _JournalHeartbeat, _live_states, trial_seed


@dataclass
class SweepSpec:
    """A sweep: ``mode`` "seeds" (one trial per seed of ``seeds``) or "hpo" (``trials`` trials in all), the
    algorithm and its YAML ``config`` (None: the algorithm's default, ``agents.training.config.DEFAULT_CONFIGS``),
    ``timesteps`` per trial (None: the config's), the output folder ``out``, the Optuna ``storage`` URL (None: ``out/study.journal``) and ``study``
    name, ``n_eval_speeds`` (None: every model-selection speed), ``hpo_seed`` (the training seed of every hpo
    trial), the worker heartbeat ``heartbeat_s`` (s) and an ``n_envs`` override (None: the config's)."""

    algo: str
    mode: str
    out: str
    study: str
    seeds: list = field(default_factory=list)
    trials: int | None = None
    config: str | None = None
    timesteps: int | None = None
    storage: str | None = None
    n_eval_speeds: int | None = None
    hpo_seed: int = 0
    heartbeat_s: float = DEFAULT_HEARTBEAT_S
    n_envs: int | None = None

    @classmethod
    def of(cls, spec: SweepSpec | dict) -> SweepSpec:
        return spec if isinstance(spec, cls) else cls(**spec)

    def to_json(self) -> str:
        return json.dumps(asdict(self))

    def fingerprint(self) -> dict:
        """What makes two runs of the study the same sweep (besides mode and algo): the configuration's content,
        the steps, the env count and the evaluation; a re-run that differs is refused (``_create_study``)."""
        import hashlib

        path = Path(self.config) if self.config else default_config_path(self.algo)
        return {"config_sha256": hashlib.sha256(path.read_bytes()).hexdigest(), "timesteps": self.timesteps,
                "n_envs": self.n_envs, "n_eval_speeds": self.n_eval_speeds,
                "hpo_seed": self.hpo_seed if self.mode == "hpo" else None}

    def __getitem__(self, key: str):  # the spec is also read as a mapping (``spec["out"]``)
        return getattr(self, key)

    def get(self, key: str, default=None):
        return getattr(self, key, default)


def _zoo_params(algo: str, trial, n_envs: int) -> dict:
    """Sampled hyperparameters in the YAML's terms (policy_kwargs as the zoo's string, noise as its keys)."""
    from rl_zoo3.hyperparams_opt import HYPERPARAMS_SAMPLER

    hp = HYPERPARAMS_SAMPLER[algo](trial, 1, n_envs, {"using_her_replay_buffer": False})
    hp.pop("action_noise", None)  # TD3: written as the zoo's noise_type/noise_std keys instead
    if algo == "td3":
        hp["noise_type"] = trial.params.get("noise_type")
        hp["noise_std"] = float(trial.params.get("noise_std", 0.1))
    policy_kwargs = hp.pop("policy_kwargs", {}) or {}
    parts = []
    for key, value in policy_kwargs.items():
        if isinstance(value, type):  # activation function class -> nn.<Name>, as the zoo writes it
            parts.append(f"{key}=nn.{value.__name__}")
        else:
            parts.append(f"{key}={value!r}")
    if parts:
        hp["policy_kwargs"] = f"dict({', '.join(parts)})"
    return {k: (v.item() if hasattr(v, "item") else v) for k, v in hp.items()}


def _base_config(config: str | None, algo: str) -> tuple[dict, dict]:
    return load_hyperparams(config or default_config_path(algo))


def write_config(path: Path, hp: dict, extra: dict) -> Path:
    """An RL-Zoo-format YAML (keyed by env id) plus the maglev_train section, written atomically."""
    return write_text_atomic(path, yaml.safe_dump({ENV_ID: hp, "maglev_train": extra}, sort_keys=False))


def _summarise(episodes: list[dict]) -> tuple[dict, str, float]:
    """(metrics, objective name, value): means/maxima over episodes; cost J if present else max_gap_dev."""
    import numpy as np

    metrics: dict[str, Any] = {"episodes": len(episodes),
                               "crossed_fraction": float(np.mean([bool(e["crossed"]) for e in episodes]))}
    for key in ("cost", "max_gap_dev", "max_acc_carriage_g", "return"):
        values = [float(e[key]) for e in episodes if key in e]
        if values:
            metrics[f"mean_{key}"] = float(np.mean(values))
            metrics[f"max_{key}"] = float(np.max(values))
    objective = "cost" if "mean_cost" in metrics else "max_gap_dev"
    value = metrics[f"mean_{objective}"]
    return metrics, objective, value if math.isfinite(value) else float("inf")


class Objective:
    """The trial function of the sweep ``spec`` (picklable settings only: workers may be other processes)."""

    def __init__(self, spec: SweepSpec):
        self.spec = spec
        self.algo, self.mode, self.config, self.timesteps = spec.algo, spec.mode, spec.config, spec.timesteps
        self.out, self.n_eval_speeds, self.hpo_seed = Path(spec.out), spec.n_eval_speeds, spec.hpo_seed
        self.heartbeat_s, self.n_envs = spec.heartbeat_s, spec.n_envs

    def _canonical(self, trial, seed: int) -> int | None:
        """Number of an earlier live trial of this seed (this one is then a duplicate), else None."""
        for other in trial.study.get_trials(deepcopy=False, states=_live_states()):
            if other.number < trial.number and trial_seed(other) == seed:
                return other.number
        return None

    def __call__(self, trial) -> float:

        storage = trial.study._storage
        beat = _JournalHeartbeat(storage, trial._trial_id, self.heartbeat_s) if _is_journal(storage) else None
        if beat is not None:
            with beat:
                return self._run(trial)
        return self._run(trial)

    def _run(self, trial) -> float:
        import optuna

        hp, extra = _base_config(self.config, self.algo)
        if self.n_envs is not None:
            hp["n_envs"] = self.n_envs
        if self.mode == "seeds":
            seed = trial_seed(trial.study._storage.get_trial(trial._trial_id))
            if seed is None:
                # not enqueued (this worker lost the race for the last waiting trial): no work. An enqueued seed
                # outside this worker's --seeds is run all the same: the study's queue is the sweep
                trial.set_user_attr("skipped", "no seed enqueued")
                raise optuna.TrialPruned("no seed enqueued for this trial")
            trial.suggest_int("seed", 0, 2**31 - 1)  # a fixed range: every enqueued seed fits it
            earlier = self._canonical(trial, seed)
            if earlier is not None:
                trial.set_user_attr("duplicate_of", earlier)
                raise optuna.TrialPruned(f"seed {seed} is trial {earlier}'s")
            sampled = {}
        else:
            seed = self.hpo_seed
            sampled = _zoo_params(self.algo, trial, int(hp.get("n_envs", 8)))
            hp.update(sampled)
        trial.set_user_attr("seed", seed)
        trial.set_user_attr("hyperparams", sampled)
        trial_dir = self.out / f"trial_{trial.number}"
        config_path = write_config(trial_dir / "config.yaml", hp, extra)
        speeds = list(extra.get("eval_speeds_kmh", [112.5, 237.5, 362.5, 437.5]))
        if self.n_eval_speeds is not None:
            speeds = speeds[: self.n_eval_speeds]
            extra["eval_speeds_kmh"] = speeds
            write_config(config_path, hp, extra)
        vehicles = hp.get("env_kwargs", {}).get("vehicle", ["MG-1"])
        vehicles = vehicles if isinstance(vehicles, list) else [vehicles]

        pruned = {}
        callback = _pruning_callback(trial, pruned) if self.mode == "hpo" else None
        start = time.perf_counter()
        label = f"study {self.spec.study!r} trial {trial.number} (seed {seed})"
        run_dir = train(self.algo, config_path, self.timesteps, seed, trial_dir, progress_bar=False, label=label,
                        **({"eval_callback": callback} if callback is not None else {}))
        train_time_s = time.perf_counter() - start
        model_path = Path(run_dir) / "best_model.zip"
        trial.set_user_attr("model_path", str(model_path.resolve()))
        trial.set_user_attr("host", socket.gethostname())  # several machines: whose disk holds the model
        trial.set_user_attr("train_time_s", train_time_s)
        if pruned:
            trial.set_user_attr("pruned_at_step", pruned["step"])
            raise optuna.TrialPruned(f"pruned at {pruned['step']} steps")
        # the objective is model selection: on the training rails (agents.common.rails), never the benchmark's
        episodes, _ = evaluate(str(model_path), vehicles, speeds, seeds=(0,), env_kwargs={"rail_bank": "train"})
        metrics, objective, value = _summarise(episodes)
        trial.set_user_attr("metrics", metrics)
        trial.set_user_attr("objective", objective)
        return value


def _pruning_callback(trial, pruned: dict):
    """An SB3 callback for EvalCallback's ``callback_after_eval``: report -mean return, stop when pruned."""
    from .pruning import ReportToTrial  # SB3 (and torch) load only when a trial trains

    return ReportToTrial(trial, pruned)
