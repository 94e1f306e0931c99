"""The ``maglev`` command line's parser: every command, option and help text in one place.

Every option's help shows its default; a parse error is one line (``ParameterError``), not a usage dump.
"""
from __future__ import annotations

import argparse

from maglev_env.params import ParameterError, load_solver
from maglev_env.tasks import TASK_CHOICES, TASKS, task_name

from ..common.defaults import SPEED_GRID_KMH
from ..controllers import controller_help
from ..policies.algos import ALGOS
from ..sweep.storage import DEFAULT_HEARTBEAT_S
from ..training.config import DEFAULT_CONFIGS
from . import commands

#: the shipped YAML each algorithm uses without --config (agents.training.config.DEFAULT_CONFIGS, read from
#: maglev_env/configs; configs/ at the repository root holds the same files), for the help texts
DEFAULT_CONFIG_HELP = ", ".join(f"{algo} maglev_env/configs/{name}" for algo, name in DEFAULT_CONFIGS.items())

# help texts of ``maglev train``: one source for the documented behaviour (resume, rounding, ...)
TRAIN_HELP = {
    "algo": "algorithm: ppo, sac or td3",
    "config": "RL-Zoo-format YAML keyed by env id, plus a maglev_train section "
              f"(default: the algorithm's shipped recipe, {DEFAULT_CONFIG_HELP})",
    "timesteps": "environment steps to train, rounded up to whole rollouts (n_steps x n_envs for PPO, "
                 "train_freq x n_envs for SAC/TD3); with --resume: ADDITIONAL steps (default: the config's "
                 "n_timesteps)",
    "seed": "seed of the networks, the envs and the evaluation env (seed + 10000); default 0",
    "out": "output folder (default runs/<algo>_seed<S>); checked before any work, created once the run is set up",
    "resume": "continue from the newest loadable checkpoint in <out>/checkpoints (unloadable ones are skipped "
              "with a warning); --timesteps then counts additional steps; training_time.json lists every chunk",
    "checkpoint_freq": "env steps between checkpoints in <out>/checkpoints (default: the config's "
                       "maglev_train.checkpoint_freq_steps)",
    "no_progress": "no progress bar",
}

class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows "(default: X)" after every option's help, unless the help already states its default."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "default" in text.lower() or action.default in (None, argparse.SUPPRESS) or action.required:
            return text
        return super()._get_help_string(action)


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):  # one line, no usage dump
        raise ParameterError(message)


def _command(sub, name: str, help: str) -> argparse.ArgumentParser:
    """A sub-command whose ``maglev NAME --help`` opens with its one-line help (plain text, no markup)."""
    return sub.add_parser(name, help=help, description=help[:1].upper() + help[1:] + ".")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="maglev", description="Maglev vehicle on a flexible two-span guideway: physics, env, controllers")
    p.add_argument("--debug", action="store_true", help="show the Python traceback of an error (before or after the command)")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    solver = load_solver()  # the defaults shown in the help are the YAML's (configs/solver.yaml)

    def common(sp, dt=True):
        sp.add_argument("--guideway", default=None, help="guideway YAML (default maglev_env/configs/guideway.yaml)")
        if dt:
            sp.add_argument("--dt", type=float, default=None, help=f"solver time step (s), default {solver.time_step_s:g}")
            sp.add_argument("--modes", type=int, default=None, help=f"number of guideway modes, default {solver.n_modes}")
            sp.add_argument("--h0", type=float, default=None, help="nominal gap h0 in (0, 1] m (default: the vehicle's own, 10 mm MG-1, 20 mm MG-2)")

    sp = _command(sub, "modes", help="guideway frequencies and periods")
    sp.add_argument("--n", type=int, default=12, help="number of modes, 1..500")
    sp.add_argument("--json", action="store_true", help="print JSON {omega, period} instead of a table")
    common(sp, dt=False)
    sp.set_defaults(func=commands.cmd_modes)

    sp = _command(sub, "simulate", help="paper solver with the PID inside (Eqs. 11-15), CSV out")
    sp.add_argument("--vehicle", default="MG-1", help="vehicle: MG-1 or MG-2")
    sp.add_argument("--speed-kmh", default="150", help="speed in km/h, (0, 1000]")
    sp.add_argument("--kp", type=float, required=True, help="proportional gain Kp >= 0 (V m/A), required")
    sp.add_argument("--ki", type=float, default=0.0, help="integral gain Ki >= 0 (V/A)")
    sp.add_argument("--kd", type=float, default=0.0, help="derivative gain Kd >= 0 (V s m/A)")
    sp.add_argument("--out", required=True, help="CSV path of the time history, required")
    common(sp)
    sp.set_defaults(func=commands.cmd_simulate)

    sp = _command(sub, "tune", help="Ziegler-Nichols search of the paper (docs/model.md §5)")
    sp.add_argument("--vehicle", default="MG-1", help="vehicle name(s), comma separated")
    sp.add_argument("--speed-kmh", default="150", help="speed(s) in km/h, comma separated")
    sp.add_argument("--sweep", action="store_true", help=f"all speeds {SPEED_GRID_KMH[0]:g}..{SPEED_GRID_KMH[-1]:g} km/h in steps of "
                         f"{SPEED_GRID_KMH[1] - SPEED_GRID_KMH[0]:g}")
    sp.add_argument("--json", action="store_true", help="print JSON rows instead of a table")
    common(sp)
    sp.set_defaults(func=commands.cmd_tune)

    sp = _command(sub, "evaluate", help="episodes of the Gymnasium env with a controller")
    sp.add_argument("--controller", required=True, help=controller_help() + " or PATH.zip")
    sp.add_argument("--kp", type=float, default=None, help="Kp >= 0 of --controller paper-pid (required there; "
                    "default: none)")
    sp.add_argument("--ki", type=float, default=None, help="Ki >= 0 of paper-pid (default 0)")
    sp.add_argument("--kd", type=float, default=None, help="Kd >= 0 of paper-pid (default 0)")
    sp.add_argument("--vehicle", default="MG-1", help="vehicle name(s), comma separated")
    sp.add_argument("--speed-kmh", default="150", help="speed(s) in km/h, comma separated, each in (0, 1000]")
    sp.add_argument("--seed", type=int, default=0, help="plant seed, 0 .. 2**31 - 1: 0 the nominal plant, 1.. the benchmark's randomised "
                    "plants (guideway EI +-5 %%, damping +-20 %%, sensor noise); each episode is reset with a stable "
                    "hash of (plant seed, vehicle, speed, task), the same alone, in a list or in maglev benchmark "
                    "(--json reports it as reset_seed; docs/model.md §7)")
    sp.add_argument("--json", action="store_true", help="print JSON episodes instead of a table")
    sp.add_argument("--trace", default=None, help="CSV time history of the first episode (default: none written)")
    sp.add_argument("--video", default=None, metavar="FILE",
                    help="video of the first episode (first vehicle and speed), FILE.mp4 (needs imageio-ffmpeg: "
                         "pip install \"maglev_env[video]\") or FILE.gif (Pillow only); default: none written")
    sp.add_argument("--video-slowdown", type=float, default=10.0, metavar="X",
                    help="the video plays X times slower than real time, 25 frames a second (a crossing lasts "
                         "0.5-2.5 s); default 10")
    add_task_argument(sp)
    sp.set_defaults(func=commands.cmd_evaluate)

    sp = _command(sub, "train", help="train an SB3 agent from an RL-Zoo-format YAML "
                                       f"(default: {DEFAULT_CONFIG_HELP})")
    H = TRAIN_HELP
    sp.add_argument("--algo", required=True, choices=list(ALGOS), help=H["algo"])
    sp.add_argument("--config", default=None, help=H["config"])
    sp.add_argument("--timesteps", type=int, default=None, help=H["timesteps"])
    sp.add_argument("--seed", type=int, default=0, help=H["seed"])
    sp.add_argument("--out", default=None, help=H["out"])
    sp.add_argument("--resume", action="store_true", help=H["resume"])
    sp.add_argument("--checkpoint-freq", type=int, default=None, help=H["checkpoint_freq"])
    sp.add_argument("--no-progress", action="store_true", help=H["no_progress"])
    sp.set_defaults(func=commands.cmd_train)

    sp = _command(sub, "benchmark", help="learned vs classic controllers over speeds and vehicles, ranked by J")
    add_benchmark_arguments(sp)
    sp.set_defaults(func=commands.cmd_benchmark)

    sp = _command(sub, "reproduce", help="the paper's Table 1 and Figs. 3-10")
    sp.add_argument("--out", default="reproduce_out", help="output folder of the figures, CSV and report.md")
    sp.set_defaults(func=commands.cmd_reproduce)

    sp = _command(sub, "distill", help="a policy learned from the privileged oracle by DAgger: a residual on lqr or "
                  "a plain policy (agents/training/distill.py)")
    add_distill_arguments(sp)
    sp.set_defaults(func=commands.cmd_distill)

    sp = _command(sub, "sweep", help="multi-seed training or hyperparameter search as one Optuna study")
    add_sweep_arguments(sp)
    sp.set_defaults(func=commands.cmd_sweep)
    return p



def task_help() -> str:
    """The tasks as ``--task``'s help lists them, from the records (``maglev_env.tasks.TASKS``)."""
    return "; ".join(f"{t.name}" + (f" (or {', '.join(t.aliases)})" if t.aliases else "") + f": {t.summary}"
                     for t in TASKS.values())


def add_task_argument(parser: argparse.ArgumentParser, lead: str = "") -> argparse.ArgumentParser:
    """``--task``, as every command that takes it defines it: a task's name or alias, parsed as the task's name."""
    parser.add_argument("--task", type=task_name, choices=TASK_CHOICES, default="smooth",
                        help=(f"{lead}: " if lead else "") + task_help() + " (default smooth)")
    return parser


def add_benchmark_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The options of ``maglev benchmark`` (for the command-line module to install on its subparser)."""
    parser.add_argument("--quick", action="store_true",
                        help="grid speeds in steps of 50 km/h, the nominal plant only (under a minute)")
    parser.add_argument("--out", default="benchmark_out", help="output folder (default benchmark_out)")
    parser.add_argument("--model", action="extend", nargs="+", default=[], metavar="ZIP",
                        help="model zip(s) to benchmark beside the classic controllers (several after one --model, "
                             "as a shell glob gives them, or --model repeated; runs of one algorithm are pooled in "
                             "the statistics; default: the shipped policies)")
    parser.add_argument("--sweep", action="append", default=[], metavar="DIR",
                        help="a maglev sweep folder: its COMPLETE trials (DIR/sweep.json) as runs (repeatable)")
    parser.add_argument("--with-shipped", action="store_true",
                        help="also benchmark the shipped policies when --model or --sweep is given")
    parser.add_argument("--seeds", type=int, default=None,
                        help="plant seeds: 0 nominal, 1.. randomised (default 1 with --quick, else 3)")
    parser.add_argument("--bootstrap-reps", type=int, default=None,
                        help="bootstrap samples of the confidence intervals (default 2000 quick, 10000 full)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    add_task_argument(parser)
    parser.add_argument("--reuse", default=None, metavar="EPISODES_CSV",
                        help="an earlier benchmark's episodes.csv: jobs it holds in full (the same model by its "
                             "content hash, a classic controller by name; same task, plant, speeds) are taken from it "
                             "instead of rerun; the file is checked row by row first (default: none, every job runs)")
    return parser



def add_sweep_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The options of ``maglev sweep`` (for a sub-parser of the ``maglev`` command)."""
    parser.add_argument("--algo", choices=ALGOS, default="ppo", help="algorithm (default ppo)")
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--seeds", help="seeds mode: train the configuration once per seed, e.g. 0-4 or 0,2,5 (one of --seeds/--trials is required; no default)")
    mode.add_argument("--trials", type=int, help="hpo mode: total number of trials of the study (no default)")
    parser.add_argument("--config", help="RL-Zoo-format YAML (default: the algorithm's shipped recipe, "
                                           f"{DEFAULT_CONFIG_HELP})")
    parser.add_argument("--timesteps", type=int, help="training steps per trial (default: the config's n_timesteps)")
    parser.add_argument("--workers", type=int, default=1, help="local worker processes on this machine (default 1)")
    parser.add_argument("--storage", help="Optuna storage URL, e.g. postgresql://user:pw@host/db "
                                          "(default: a journal file DIR/study.journal)")
    parser.add_argument("--study", help="study name (default: <algo>-seeds or <algo>-hpo)")
    parser.add_argument("--out", default="runs/sweep", help="output directory DIR (default runs/sweep)")
    parser.add_argument("--n-eval-speeds", type=int, default=None,
                        help="evaluate each trial on the first N model-selection speeds (default: all)")
    parser.add_argument("--hpo-seed", type=int, default=0, help="training seed of every hpo trial (default 0)")
    parser.add_argument("--heartbeat-s", type=float, default=DEFAULT_HEARTBEAT_S,
                        help="worker heartbeat period (s); a trial silent for 2x this is retried (default 60)")
    parser.add_argument("--n-envs", type=int, default=None, help="override the config's n_envs (small tests; default: the config's)")
    return parser


def add_distill_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The options of ``maglev distill`` (defaults: ``agents.training.distill.DistillConfig``'s)."""
    parser.add_argument("--seed", type=int, default=0, help="seed of the net, the speeds and the noise, 0..2**32-1")
    parser.add_argument("--out", required=True, help="output folder (best_model.zip, curve.csv, summary.json), required")
    parser.add_argument("--iterations", type=int, default=10, help="DAgger iterations, >= 1")
    parser.add_argument("--speeds-per-vehicle", type=int, default=12, help="training crossings per vehicle and iteration")
    parser.add_argument("--scale", type=float, default=1.0, help="the residual's scale, in (0, 2] of the normalised action")
    parser.add_argument("--epochs", type=int, default=10, help="passes over the aggregated data per iteration")
    parser.add_argument("--lr", type=float, default=1e-3, help="the fit's learning rate, in (0, 1]")
    parser.add_argument("--teacher-effort", type=float, default=0.1, help="the oracle's voltage weight while teaching, > 0")
    parser.add_argument("--beta-decay", type=float, default=0.0,
                        help="the teacher's share of the applied action at iteration i: beta_decay**i, in [0, 1]")
    parser.add_argument("--action-noise", type=float, default=0.0,
                        help="DART noise on the applied action while collecting, sd in [0, 1]")
    parser.add_argument("--plain", action="store_true", help="a plain policy (no residual base; anchor gap-pid)")
    parser.add_argument("--no-privileged", action="store_true", help="the student sees the 10 sensor channels only")
    parser.add_argument("--randomize", action="store_true", help="train on the benchmark's perturbed plants")
    parser.add_argument("--select", default="min_c", choices=("min_c", "max_ratio"),
                        help="model selection: the worst cell's gap closed, or its J / J_anchor")
    add_task_argument(parser, "the task every env of the run is on")
    return parser
