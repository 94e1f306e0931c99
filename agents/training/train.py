"""``maglev train``: SB3 training on the native vector env, hyperparameters from RL-Zoo-format YAML.

The YAML (``--config``; default each algorithm's best recipe, ``config.DEFAULT_CONFIGS``: PPO
``configs/ppo_plain_scratch.yaml``, SAC/TD3 ``configs/sac.yaml``/``td3.yaml``) is keyed by env id exactly as the RL Zoo reads it (``n_envs``,
``n_timesteps``, ``policy``, ``normalize``, ``policy_kwargs`` as a string, ``env_kwargs``, algorithm
arguments); the ``maglev_train`` section adds what the zoo has no key for (held-out evaluation speeds,
evaluation and checkpoint periods). Everything is validated before anything is built or written: unknown keys
(checked against the SB3 class's ``__init__``), wrong types (``n_envs: 2.7`` is refused, not truncated),
``policy_kwargs``/``normalize`` strings (parsed with ``ast``, never ``eval``: literals, ``dict(...)`` and
``nn.<Module>`` names only), YAML syntax errors (file, line, problem); each raises
:class:`agents.common.errors.ConfigError` with one line naming the file and key (``config``).

Output directory (default ``runs/<algo>_seed<S>``, checked before any work and created only once the run is set
up; one run per folder: a folder that already holds a run is refused unless ``--resume``):
``final_model.zip``, ``best_model.zip`` (best mean return on the held-out speeds, ``EvalCallback``; always an
evaluated model: a run too short for any periodic evaluation evaluates its final model once at the end, which
then is the best), each with ``<stem>_vecnormalize.json`` (observation statistics, plain; what loading reads),
``<stem>_vecnormalize.pkl`` (the same, SB3's pickle) and ``<stem>.json`` (algorithm, env kwargs);
``train_config.yaml`` (the configuration, as given); ``checkpoints/`` (for ``--resume``; the last one is written
at the end of every run); ``tb/`` (TensorBoard
event files: SB3's scalars and, at each evaluation, ``eval/mean_cost_J``, ``eval/crossed_fraction``,
``eval/max_cost_J``, ``eval/mean_reward``, for every algorithm); ``evaluations.npz`` and
``training_curve.png``/``.csv``; ``training_time.json``. Every file is written atomically (temporary name, then
rename): a failed or interrupted run never leaves a file that looks finished.

Steps: SB3 trains in whole rollouts (PPO: ``n_steps x n_envs``; SAC/TD3: ``train_freq x n_envs``), so the
requested ``timesteps`` are rounded up to that and the rounding is printed before training; the progress bar,
the final line and ``training_time.json`` give the steps actually trained.

Resume (``resume=True``, ``--resume``): continues from the newest checkpoint in ``<out>/checkpoints`` with its
statistics; ``timesteps`` then counts ADDITIONAL steps. Without ``--config`` the run's own ``train_config.yaml``
is used; a ``--config`` that differs from it in anything but ``n_timesteps``/the checkpoint period (residual base,
``control_substeps``, ``normalize``, learning rate, ...) is refused, naming the keys. A checkpoint that does not load (truncated, corrupt,
statistics missing) is skipped with a warning on stderr naming it, and the previous one is used; if none loads,
ModelLoadError names the folder. ``training_time.json`` keeps one entry per chunk (``chunks``) and the totals.

Ctrl-C (KeyboardInterrupt) or SIGTERM during training saves ``interrupted_model.zip`` (+ statistics, ``.json``)
and a checkpoint that ``--resume`` continues from (further signals are ignored while it saves), says where on
stderr, and re-raises (``agents.common.signals.Terminated``, a KeyboardInterrupt, for SIGTERM: the command line
maps them to exit status 130 and 143).

At the end, a model that crossed in none of its evaluation episodes gets a warning on stderr.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from maglev_env.core import make_config
from maglev_env.params import ParameterError
from maglev_env.tasks import schedule_seeds, task_of

from ..common.errors import ConfigError, ModelLoadError, OutputPathError
from ..common.files import check_output_path, refuse_output_is_input, write_text_atomic
from ..common.rails import training_env_kwargs
from ..common.signals import Terminated, signals_deferred, sigterm_as_interrupt
from ..policies import ALGOS, algo_class
from .artefacts import (
    list_checkpoints,
    load_checkpoint,
    read_training_time,
    save_bundle,
    save_checkpoint,
    warn,
    write_training_time,
)
from .config import (
    MAX_TIMESTEPS,
    _check_seed,
    _is_int,
    default_config_path,
    load_hyperparams,
    rollout_steps,
    validate_config,
)
from .envs import build_env
from .plots import plot_training_curve


@dataclass
class RunPlan:
    """A checked training run: what ``train`` builds and where it writes."""

    algo: str
    seed: int
    out: Path
    config_path: Path
    settings: dict
    resume: bool
    requested: int       # steps asked for (this chunk)
    planned: int         # rounded up to whole rollouts
    chunk: int           # steps per rollout
    exact: bool          # whether the rollout length is exact (episode-based train_freq is not)

    @property
    def ckpt_dir(self) -> Path:
        return self.out / "checkpoints"


def plan_run(algo, config, timesteps, seed, out, resume, checkpoint_freq_steps) -> RunPlan:
    """Every input checked before anything is built or written; ParameterError & co. name the bad one."""
    if algo not in ALGOS:
        raise ParameterError(f"algo must be one of {ALGOS}, got {algo!r}")
    seed = _check_seed(seed)
    if timesteps is not None and (not _is_int(timesteps) or isinstance(timesteps, float)
                                  or not 0 < timesteps <= MAX_TIMESTEPS):
        raise ParameterError(f"timesteps must be a whole number in 1..{MAX_TIMESTEPS:.0e}, got {timesteps!r:.40}")
    if checkpoint_freq_steps is not None and (not _is_int(checkpoint_freq_steps)
                                              or not 0 < checkpoint_freq_steps <= MAX_TIMESTEPS):
        raise ParameterError(f"checkpoint_freq_steps must be a whole number in 1..{MAX_TIMESTEPS:.0e}, "
                             f"got {checkpoint_freq_steps!r:.40}")
    out = check_output_path(f"runs/{algo}_seed{seed}" if out is None else out, "--out", kind="dir")
    if not resume:
        found = run_artefacts(out)
        if found:
            raise OutputPathError(f"--out {str(out)!r} already holds a training run ({', '.join(found[:3])}"
                                  f"{', ...' if len(found) > 3 else ''}): continue it with --resume, or give another "
                                  f"--out (a new run would mix its models, curve and checkpoints with the old)")
    saved_config = out / RUN_CONFIG
    if config is not None:
        config_path = Path(config)
    elif resume and saved_config.is_file():  # resume: the run's own configuration by default
        config_path = saved_config
    else:
        config_path = default_config_path(algo)
    # the run's files may not replace its configuration (train_config.yaml is its own copy: never rewritten onto itself)
    written = [out / f"{stem}{ext}" for stem in ("final_model", "best_model", "interrupted_model")
               for ext in (".zip", ".json", "_vecnormalize.pkl", "_vecnormalize.json")]
    written += [out / name for name in ("evaluations.npz", "training_time.json", "training_curve.png",
                                        "training_curve.csv")]
    refuse_output_is_input([("--out", f) for f in written], [("--config", config_path)])
    hp, extra = load_hyperparams(config_path)
    settings = validate_config(algo, hp, extra, config_path, timesteps)
    if checkpoint_freq_steps is not None:
        settings["checkpoint_freq_steps"] = int(checkpoint_freq_steps)
    if resume:
        _check_same_run(algo, settings, config_path, saved_config, out)
    if resume and not list_checkpoints(out / "checkpoints", algo):
        raise ModelLoadError(f"resume: no checkpoint {algo}_<N>_steps.zip in {out / 'checkpoints'}")
    chunk, exact = rollout_steps(algo, settings)
    requested = int(settings["timesteps"])
    planned = -(-requested // chunk) * chunk
    return RunPlan(algo, seed, out, config_path, settings, bool(resume), requested, planned, chunk, exact)


RUN_CONFIG = "train_config.yaml"  # the configuration a run was started with (copied into its --out)
_RUN_FILES = ("final_model.zip", "best_model.zip", "interrupted_model.zip", "evaluations.npz",
              "training_time.json", RUN_CONFIG)
# settings a resumed run may change: how long it trains and how often it checkpoints
_RESUMABLE = ("timesteps", "checkpoint_freq_steps")


def run_artefacts(out: Path) -> list[str]:
    """The files of a training run in ``out`` (models, curve, checkpoints, its configuration), by name."""
    if not out.is_dir():
        return []
    found = [name for name in _RUN_FILES if (out / name).exists()]
    if (out / "checkpoints").is_dir() and any((out / "checkpoints").glob("*_steps.zip")):
        found.append("checkpoints/")
    return found


def _comparable(settings: dict) -> dict:
    """The settings as plain data (classes by name, the residual as its dict), for comparing two runs."""
    def plain(value):
        if isinstance(value, dict):
            return {k: plain(v) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [plain(v) for v in value]
        if isinstance(value, type):
            return f"{value.__module__}.{value.__name__}"
        if hasattr(value, "to_dict"):
            return value.to_dict()
        return value

    return {k: plain(v) for k, v in settings.items() if k not in _RESUMABLE}


def _differences(old: dict, new: dict, prefix: str = "") -> list[str]:
    out = []
    for key in sorted(set(old) | set(new), key=str):
        a, b = old.get(key, "<unset>"), new.get(key, "<unset>")
        if isinstance(a, dict) and isinstance(b, dict) and key in ("algo_kwargs", "env_kwargs", "policy_kwargs"):
            out += _differences(a, b, f"{prefix}{key}.")
        elif a != b:
            out.append(f"{prefix}{key} (was {a!r:.60}, now {b!r:.60})")
    return out


def _check_same_run(algo: str, settings: dict, config_path: Path, saved: Path, out: Path) -> None:
    """``--resume`` continues the run as it was configured: a configuration that differs in anything but the
    steps and the checkpoint period is refused (the metadata would contradict the model)."""
    if not saved.is_file():
        warn(f"resume: {out} has no {RUN_CONFIG} (a run from before it was written): the configuration is not "
             f"checked against the run's")
        return
    if config_path.resolve() == saved.resolve():
        return
    hp, extra = load_hyperparams(saved)
    before = validate_config(algo, hp, extra, saved)
    diff = _differences(_comparable(before), _comparable(settings))
    if diff:
        raise ConfigError(f"resume: config {config_path} differs from the run's ({saved}) in {'; '.join(diff[:3])}"
                          f"{'; ...' if len(diff) > 3 else ''}: resume without --config (the run's own), or train "
                          f"the new configuration into another --out")


def _build_envs(plan: RunPlan):
    """(training venv, evaluation venv on the held-out speeds)."""
    from stable_baselines3.common.vec_env import VecNormalize

    s = plan.settings
    gamma = float(s["algo_kwargs"].get("gamma", 0.99))
    try:
        # training and its model selection on the training rails (agents.common.rails): never an evaluation rail
        env_kwargs = training_env_kwargs(s["env_kwargs"], f"config {plan.config_path}: env_kwargs")
        venv = build_env(s["n_envs"], env_kwargs, plan.seed, s["normalize"], gamma, s["residual"])
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"config {plan.config_path}: env_kwargs: {exc}") from exc
    # the model-selection episodes: the schedule's speeds x vehicles, each reset with its identity's seed (the
    # episode of ``maglev evaluate`` of that cell, on the training rails: the same speeds and plant, another rail)
    vehicles = make_config(dict(env_kwargs)).vehicles
    seeds = schedule_seeds(s["eval_speeds_kmh"], vehicles, task_of(s["env_kwargs"]))
    eval_env = build_env(1, {**env_kwargs, "speed_schedule": s["eval_speeds_kmh"], "schedule_seeds": seeds},
                         plan.seed + 10_000, s["normalize"], gamma, s["residual"])
    if isinstance(eval_env, VecNormalize):
        eval_env.training = False
        eval_env.norm_reward = False
    return venv, eval_env


def _build_model(plan: RunPlan, venv, eval_env):
    """(model, venv it trains on, steps it starts from): a new model, or the newest loadable checkpoint."""
    from stable_baselines3.common.noise import NormalActionNoise

    s = plan.settings
    if plan.resume:
        model, venv, steps, ckpt_path = load_checkpoint(plan.ckpt_dir, plan.algo, venv, bool(s["normalize"]), None)
        print(f"resuming from {ckpt_path} ({steps} steps)")
        return model, venv, steps
    hp = dict(s["algo_kwargs"])
    if s["noise_type"] == "normal":
        hp["action_noise"] = NormalActionNoise(np.zeros(1), s["noise_std"] * np.ones(1))
    try:
        model = algo_class(plan.algo)(s["policy"], venv, seed=plan.seed, device="cpu", verbose=0,
                                      tensorboard_log=None, policy_kwargs=s["policy_kwargs"], **hp)
    except (AssertionError, TypeError, ValueError) as exc:
        venv.close()
        eval_env.close()
        raise ConfigError(f"config {plan.config_path}: {plan.algo.upper()} refused the hyperparameters: "
                          f"{' '.join(str(exc).split()) or type(exc).__name__}") from exc
    return model, venv, 0


def _callbacks(plan: RunPlan, eval_env, steps: int, eval_callback):
    """(evaluation callback, checkpoint callback); on resume the evaluation history up to ``steps`` is kept."""
    from .callbacks import AtomicCheckpointCallback, AtomicEvalCallback, SaveBestBundle

    s = plan.settings
    env_kwargs, n_envs = s["env_kwargs"], s["n_envs"]
    n_vehicles = len(env_kwargs["vehicle"]) if isinstance(env_kwargs.get("vehicle"), list) else 1
    eval_cb = AtomicEvalCallback(eval_env, n_eval_episodes=len(s["eval_speeds_kmh"]) * n_vehicles,
                                 eval_freq=max(s["eval_freq_steps"] // n_envs, 1),
                                 best_model_save_path=None, log_path=str(plan.out), deterministic=True,
                                 callback_on_new_best=SaveBestBundle(plan.out, plan.algo, env_kwargs, s["residual"]),
                                 callback_after_eval=eval_callback, verbose=1, out=plan.out)
    ckpt_cb = AtomicCheckpointCallback(save_freq=max(s["checkpoint_freq_steps"] // n_envs, 1),
                                       save_path=str(plan.ckpt_dir), name_prefix=plan.algo, save_vecnormalize=True,
                                       algo=plan.algo)
    if plan.resume and (plan.out / "evaluations.npz").is_file():
        _restore_evaluations(eval_cb, plan.out / "evaluations.npz", steps)
    return eval_cb, ckpt_cb


def _restore_evaluations(eval_cb, path: Path, steps: int) -> None:
    """The evaluation history (and the best return so far) of the run being resumed, up to ``steps``."""
    try:
        old = np.load(path)
        keep = old["timesteps"] <= int(steps)
        eval_cb.evaluations_timesteps = old["timesteps"][keep].tolist()
        eval_cb.evaluations_results = old["results"][keep].tolist()
        eval_cb.evaluations_length = old["ep_lengths"][keep].tolist()
        if "successes" in old.files and len(old["successes"]) == len(keep):
            eval_cb.evaluations_successes = old["successes"][keep].tolist()
        if keep.any():
            eval_cb.best_mean_reward = float(old["results"][keep].mean(axis=1).max())
    except (OSError, ValueError, KeyError) as exc:
        warn(f"resume: {path} is unreadable ({exc}); the evaluation history restarts")


def _chunk_record(plan: RunPlan, start_steps: int, model, elapsed: float, status: str) -> dict:
    return {"start_timesteps": start_steps, "timesteps": model.num_timesteps - start_steps,
            "timesteps_requested": plan.requested, "wall_s": elapsed, "resumed": plan.resume, "status": status}


def train(algo: str, config: str | Path | None = None, timesteps: int | None = None, seed: int = 0,
          out: str | Path | None = None, resume: bool = False, progress_bar: bool = True,
          checkpoint_freq_steps: int | None = None, eval_callback=None, label: str | None = None) -> Path:
    """Train ``algo`` on MaglevTwoSpan-v0; returns the output directory.

    ``eval_callback``: an SB3 callback run after every held-out evaluation (``EvalCallback``'s
    ``callback_after_eval``; its ``parent.last_mean_reward`` is the mean return), e.g. ``maglev sweep``'s
    pruning report; returning False stops training. ``label``: what this run is (``maglev sweep``: the study,
    trial and seed), printed before its lines.

    ``timesteps``: steps to train (with ``resume``: ADDITIONAL steps after the checkpoint), rounded up to whole
    rollouts (printed); default the config's ``n_timesteps``. ``checkpoint_freq_steps``: env steps between
    checkpoints (default the config's ``maglev_train.checkpoint_freq_steps``). ``resume``: continue from the
    newest loadable checkpoint in ``<out>/checkpoints``. Ctrl-C saves ``interrupted_model.zip`` and a checkpoint,
    then re-raises KeyboardInterrupt. Bad input raises ParameterError/ConfigError/OutputPathError/ModelLoadError
    (one line naming it) before anything is written.
    """
    import torch
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.utils import set_random_seed

    plan = plan_run(algo, config, timesteps, seed, out, resume, checkpoint_freq_steps)
    out, s = plan.out, plan.settings
    torch.set_num_threads(1)  # two cores: one for the env kernel, one for the network
    set_random_seed(plan.seed)
    venv, eval_env = _build_envs(plan)
    model, venv, steps = _build_model(plan, venv, eval_env)
    out.mkdir(parents=True, exist_ok=True)  # set up: from here on the output folder exists
    if plan.config_path.resolve() != (out / RUN_CONFIG).resolve() and not (resume and (out / RUN_CONFIG).is_file()):
        write_text_atomic(out / RUN_CONFIG, plan.config_path.read_text(encoding="utf-8"))
    from stable_baselines3.common.logger import configure

    # TensorBoard event files in <out>/tb/ itself (a resumed run appends to the same folder: one curve)
    model.set_logger(configure(str(out / "tb"), ["tensorboard"]))
    eval_cb, ckpt_cb = _callbacks(plan, eval_env, steps, eval_callback)
    chunks = read_training_time(out / "training_time.json") if resume else []
    note = "" if plan.planned == plan.requested else (
        f" ({plan.requested} requested, rounded up to whole rollouts of {plan.chunk} steps"
        f"{'' if plan.exact else ', at least: episode-based train_freq'})")
    print(f"{label + ': ' if label else ''}training {algo} for {plan.planned}{' more' if resume else ''} steps{note}"
          f"{f' into {out}' if label else ''}", flush=True)
    bundle = (algo, s["env_kwargs"], s["residual"])
    start_steps = model.num_timesteps if resume else 0
    start = time.perf_counter()
    try:
        with sigterm_as_interrupt():  # SIGTERM saves what Ctrl-C saves
            model.learn(plan.planned, callback=CallbackList([eval_cb, ckpt_cb]), progress_bar=progress_bar,
                        reset_num_timesteps=not resume, tb_log_name=algo)
            if not eval_cb.evaluations_timesteps:
                # a run shorter than the evaluation period: best_model.zip is always an evaluated model, so the
                # final model is evaluated once here (it becomes the best, with its evaluation on record)
                print(f"no evaluation in {model.num_timesteps} steps (eval_freq_steps "
                      f"{s['eval_freq_steps']}): evaluating the final model for best_model.zip", flush=True)
                eval_cb.evaluate_now()
    except KeyboardInterrupt as exc:
        with signals_deferred():  # a second Ctrl-C or SIGTERM does not cut the save short
            elapsed = time.perf_counter() - start
            venv = model.get_env() or venv
            save_bundle(model, venv, out / "interrupted_model.zip", *bundle)
            ckpt = save_checkpoint(model, plan.ckpt_dir, algo)
            chunks.append(_chunk_record(plan, start_steps, model, elapsed, "interrupted"))
            write_training_time(out, algo, plan.seed, chunks, model.num_timesteps)
            what = "terminated" if isinstance(exc, Terminated) else "interrupted"
            print(f"{what} after {model.num_timesteps - start_steps} steps: model saved to "
                  f"{out / 'interrupted_model.zip'} (with its statistics and .json); "
                  f"`maglev train --resume --out {out}` continues from {ckpt}", file=sys.stderr, flush=True)
            venv.close()
            eval_env.close()
        raise
    elapsed = time.perf_counter() - start
    venv = model.get_env() or venv
    save_bundle(model, venv, out / "final_model.zip", *bundle)
    if not (plan.ckpt_dir / f"{algo}_{model.num_timesteps}_steps.zip").is_file():
        save_checkpoint(model, plan.ckpt_dir, algo)  # a finished run can always be continued (--resume)
    if not (out / "best_model.zip").exists():  # every evaluation returned NaN: no best was ever recorded
        warn(f"no evaluation of this run was a best (non-finite returns?): {out / 'best_model.zip'} not written")
    chunks.append(_chunk_record(plan, start_steps, model, elapsed, "completed"))
    write_training_time(out, algo, plan.seed, chunks, model.num_timesteps)
    plot_training_curve(out)
    successes = [x for evaluation in eval_cb.evaluations_successes for x in evaluation]
    if successes and not any(successes):
        warn(f"the model crossed in none of its {len(successes)} evaluation episodes "
             f"({len(eval_cb.evaluations_successes)} evaluation(s) at {s['eval_speeds_kmh']} km/h): it has not "
             f"learnt to hold the gap; train longer or check the config")
    venv.close()
    eval_env.close()
    return out
