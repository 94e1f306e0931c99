"""``maglev sweep``: multi-seed training and hyperparameter search as one Optuna study on shared storage.

Two modes, one study per (``--study``) name:

* seeds (``--seeds 0-4``): one trial per seed, the configuration of ``--config`` unchanged. Every seed is
  enqueued once (a seed already waiting, running or complete is not enqueued again), and a trial trains only
  if it is the *canonical* trial of its seed: the lowest-numbered trial of that seed that is waiting, running
  or complete. Two machines that enqueue the same seed at the same instant therefore still train it once (the
  later trial sees the earlier one and ends PRUNED with ``duplicate_of``), and re-running a finished sweep
  trains nothing.
* hpo (``--trials N``): the RL Zoo's samplers (``rl_zoo3.hyperparams_opt``) under a TPE sampler and a median
  pruner. The pruner sees the mean return on the model-selection speeds (``maglev_train.eval_speeds_kmh`` of
  the algorithm YAML) at every evaluation of ``EvalCallback`` (reported negated: lower is better, as for the
  final value). ``N`` counts the trials of the study: a re-run only adds the missing ones.

The value of a trial (minimised) is the mean episode cost on the model-selection speeds, from
``agents.evaluation.evaluate`` of the trial's best model: the ``cost`` key (J) where the evaluation provides it,
else ``max_gap_dev`` (the relative gap excursion, which the reward penalises most). The metric used is
recorded as the user attribute ``objective``.

Storage: by default ``DIR/study.journal`` (Optuna ``JournalStorage`` with ``JournalFileBackend``: embedded,
several local processes, nothing to start); ``--storage URL`` any SQLAlchemy URL (``postgresql://...``) for
several machines. A worker killed mid-trial: on an RDB storage Optuna's heartbeat
(``heartbeat_interval``/``grace_period``) fails the trial and ``RetryFailedTrialCallback`` enqueues it again;
``JournalStorage`` has no heartbeat in Optuna, so the worker writes one itself (a trial system attribute every
``--heartbeat-s``) and the other workers fail and retry a trial whose heartbeat is older than twice that -- the
same callback, the same semantics.

Each trial records as user attributes: ``seed``, ``hyperparams`` (the sampled ones, as written in the YAML),
``model_path``, ``train_time_s``, ``metrics`` (mean/max over the evaluation episodes) and ``objective``.
``DIR/sweep.json`` lists them when the sweep ends; ``DIR/best_<algo>.yaml`` is the best HPO trial's
configuration in the RL Zoo format (loadable by ``maglev train --config``). Each trial's own configuration is in
``DIR/trial_<n>/config.yaml``, its models in ``DIR/trial_<n>/``.

Rooms: ``storage`` (storage, study, queue, heartbeat), ``objective`` (``SweepSpec`` and one trial), ``summary``
(``sweep.json``, the best configuration), ``run`` (arguments checked, workers, the command).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

from maglev_env.params import ParameterError

from ..common.files import check_output_path, refuse_output_is_input, write_json_atomic
from ..common.signals import Terminated, install_sigterm, signals_deferred
from ..policies import ALGOS
from .objective import Objective, SweepSpec
from .storage import _create_study, _retry_callback, enqueue_seeds, fail_stale_trials, make_storage, trial_seed
from .summary import write_best_config, write_summary


def parse_seeds(text: str) -> list[int]:
    """``"0-4"`` -> [0, 1, 2, 3, 4]; ``"0,2,5"`` -> [0, 2, 5]; mixed ``"0-2,7"``. Non-negative, no repeats."""
    if not isinstance(text, str) or not text.strip():
        raise ParameterError(f"seeds must be like '0-4' or '0,2,5', got {text!r}")
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part:
                low, high = (int(v) for v in part.split("-", 1))
                if high < low:
                    raise ValueError
                seeds.extend(range(low, high + 1))
            else:
                seeds.append(int(part))
        except ValueError:
            raise ParameterError(f"seeds must be like '0-4' or '0,2,5' (non-negative integers), got {text!r}") from None
    if any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
        raise ParameterError(f"seeds must be distinct non-negative integers, got {text!r}")
    return seeds


def check_args(args) -> None:
    """Every option of ``maglev sweep`` checked before any study is opened."""
    if args.algo not in ALGOS:
        raise ParameterError(f"algo must be one of {ALGOS}, got {args.algo!r}")
    for name, value, high in (("trials", args.trials, 10 ** 6), ("timesteps", args.timesteps, 10 ** 12),
                              ("workers", args.workers, 1024), ("n-eval-speeds", args.n_eval_speeds, 10 ** 6),
                              ("n-envs", args.n_envs, 4096)):
        if value is not None and not 1 <= value <= high:
            raise ParameterError(f"{name} must be in 1..{high:,}, got {str(value)[:40]}")
    if not 0 < args.heartbeat_s < float("inf"):
        raise ParameterError(f"heartbeat-s must be a finite number of seconds > 0, got {args.heartbeat_s}")
    if args.config is not None and not Path(args.config).is_file():
        raise ParameterError(f"config: no file {args.config!r}")
    out = check_output_path(args.out, "--out", "dir")
    if args.config is not None:  # the files the sweep writes in --out (a trial's config.yaml included)
        written = [out / name for name in (f"best_{args.algo}.yaml", "sweep.json", CLAIM, "study.journal")]
        written += sorted(out.glob("trial_*/config.yaml")) if out.is_dir() else []
        refuse_output_is_input([("--out", f) for f in written], [("--config", args.config)])


def spec_from_args(args) -> SweepSpec:
    """The ``SweepSpec`` of ``maglev sweep``'s parsed arguments."""
    mode = "seeds" if args.seeds is not None else "hpo"
    return SweepSpec(algo=args.algo, mode=mode, seeds=parse_seeds(args.seeds) if mode == "seeds" else [],
                     trials=args.trials, config=args.config, timesteps=args.timesteps, out=str(Path(args.out)),
                     storage=args.storage, study=args.study or f"{args.algo}-{mode}",
                     n_eval_speeds=args.n_eval_speeds, hpo_seed=args.hpo_seed, heartbeat_s=args.heartbeat_s,
                     n_envs=args.n_envs)


def _remaining(study, spec: dict) -> tuple[int, int]:
    """(trials still to start, trials waiting in the queue) of the sweep."""
    from optuna.trial import TrialState

    retry = _retry_callback()
    trials = study.get_trials(deepcopy=False)
    waiting = sum(t.state == TrialState.WAITING for t in trials)
    if spec["mode"] == "seeds":
        done = {trial_seed(t) for t in trials if t.state in (TrialState.COMPLETE, TrialState.RUNNING)}
        return len([s for s in spec["seeds"] if s not in done]), waiting
    retried = {n for t in trials for n in retry.retry_history(t)}
    counted = sum(t.state in (TrialState.COMPLETE, TrialState.PRUNED, TrialState.RUNNING)
                  or (t.state == TrialState.FAIL and t.number not in retried) for t in trials)
    return max(spec["trials"] - counted, 0), waiting


def _quiet_interrupts() -> None:
    """Optuna logs a trial ended by Ctrl-C/SIGTERM as a failure with its traceback (one per worker): dropped here,
    the worker says it in one line."""
    import logging

    class _NoInterrupt(logging.Filter):
        def filter(self, record: logging.LogRecord) -> bool:
            exc = record.exc_info[0] if record.exc_info else None
            return not (isinstance(exc, type) and issubclass(exc, KeyboardInterrupt))

    logging.getLogger("optuna.study._optimize").addFilter(_NoInterrupt())


def run_worker(spec: SweepSpec | dict) -> int:
    """One worker: runs trials of the study until none is left to run; returns how many it ran."""
    import optuna
    from optuna.trial import TrialState

    spec = SweepSpec.of(spec)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    _quiet_interrupts()
    storage = make_storage(spec["storage"], Path(spec["out"]), spec["heartbeat_s"])
    study = _create_study(storage, spec["study"], spec["mode"], spec["algo"], spec.fingerprint())
    objective = Objective(spec)
    ran = 0
    while True:
        fail_stale_trials(study, spec["heartbeat_s"])
        left, waiting = _remaining(study, spec)
        if waiting or (spec["mode"] == "hpo" and left):
            study.optimize(objective, n_trials=1, catch=(Exception,), gc_after_trial=True)
            ran += 1
            continue
        running = study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
        if not running:
            return ran  # seeds whose trials failed (errors, retries exhausted) are enqueued by the next run
        # another worker is on the last trials: wait, in case it dies and its trial comes back
        time.sleep(min(spec["heartbeat_s"], 5.0))


def worker_main(spec_json: str) -> int:
    """``python -m agents.sweep --worker SPEC``: SIGTERM handled as Ctrl-C (the trial's training saves its
    interrupted model); an interrupt ends the worker with one line, 130 (Ctrl-C) or 143 (SIGTERM)."""
    install_sigterm()
    try:
        run_worker(json.loads(spec_json))
    except Terminated:
        print(f"sweep worker {os.getpid()}: terminated", file=sys.stderr, flush=True)
        return Terminated.exit_status
    except KeyboardInterrupt:
        print(f"sweep worker {os.getpid()}: interrupted", file=sys.stderr, flush=True)
        return 130
    except ParameterError as exc:
        print(f"sweep worker {os.getpid()}: error: {exc}", file=sys.stderr, flush=True)
        return 2
    return 0


CLAIM = "sweep_study.json"  # which study an --out folder belongs to


def claim_out(spec: SweepSpec) -> None:
    """An --out folder holds ONE study (its trial_<n>/ folders are numbered by that study, sweep.json is its
    summary): a folder of another study is refused, before any work; a new one is claimed when the sweep starts."""
    out = Path(spec.out)
    for name in (CLAIM, "sweep.json"):
        path = out / name
        if not path.is_file():
            continue
        try:
            owner = json.loads(path.read_text(encoding="utf-8")).get("study")
        except (OSError, ValueError, AttributeError) as exc:
            raise ParameterError(f"--out {str(out)!r}: {path} is unreadable ({exc}); choose another --out") from None
        if owner is not None and owner != spec.study:
            raise ParameterError(f"--out {str(out)!r} holds study {owner!r}, not {spec.study!r} (trial folders and "
                                 f"sweep.json would mix): choose another --out, or --study {owner}")
        return
    if out.is_dir() and any(out.glob("trial_*")):
        raise ParameterError(f"--out {str(out)!r} holds trial folders of an unknown study: choose another --out")


def _write_claim(spec: SweepSpec) -> None:
    path = Path(spec.out) / CLAIM
    if not path.is_file():
        write_json_atomic(path, {"study": spec.study, "algo": spec.algo, "mode": spec.mode})


def outcome(study, spec: SweepSpec) -> list[str]:
    """What the sweep did not achieve, from its trials (empty: success). A trial whose worker died and whose
    retry completed counts as done: the outcome is the trials', not the worker processes' exit statuses."""
    from optuna.trial import TrialState

    trials = study.get_trials(deepcopy=False)
    if spec.mode == "seeds":
        done = {trial_seed(t) for t in trials if t.state == TrialState.COMPLETE}
        missing = [s for s in spec.seeds if s not in done]
        return [f"seed(s) {', '.join(map(str, missing))} have no complete trial (see sweep.json; a re-run "
                f"retries them)"] if missing else []
    retried = {n for t in trials for n in _retry_callback().retry_history(t)}
    failed = [t.number for t in trials if t.state == TrialState.FAIL and t.number not in retried]
    left, _ = _remaining(study, spec)
    problems = []
    if failed:
        problems.append(f"trial(s) {', '.join(map(str, failed))} failed (see sweep.json)")
    if left:
        problems.append(f"{left} trial(s) not run")
    return problems


def _worker_setup() -> None:  # pragma: no cover - runs in the child between fork and exec
    """The worker in its own process group (a terminal's Ctrl-C reaches it through the parent only, once) and,
    on Linux, sent SIGTERM if the sweep's parent dies (even by SIGKILL), so that no worker trains on alone."""
    import ctypes
    import signal

    os.setpgid(0, 0)
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass


def _run_workers(spec: SweepSpec, workers: int) -> list[int]:
    """``workers`` worker processes; a Ctrl-C or SIGTERM of this process is forwarded to each of them once (they
    are in their own process group, so a terminal's Ctrl-C reaches them only through here) and waited for while
    they save; returns their exit statuses."""
    import signal

    root = Path(__file__).resolve().parents[2]  # where the agents package lives (checkout or site-packages)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(root), os.environ.get("PYTHONPATH")) if p)}
    procs: list[subprocess.Popen] = []
    try:
        for _ in range(workers):
            procs.append(subprocess.Popen([sys.executable, "-m", "agents.sweep", "--worker", spec.to_json()],
                                          env=env, preexec_fn=_worker_setup if os.name == "posix" else None))
        return [p.wait() for p in procs]
    except KeyboardInterrupt as exc:
        sig = signal.SIGTERM if isinstance(exc, Terminated) else signal.SIGINT
        with signals_deferred():
            for p in procs:
                if p.poll() is None:
                    p.send_signal(sig)
            deadline = time.monotonic() + 300  # time to save the interrupted models
            for p in procs:
                try:
                    p.wait(timeout=max(deadline - time.monotonic(), 1))
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
        raise


def run_sweep(spec: SweepSpec | dict, workers: int = 1) -> dict:
    """Prepare the study (enqueue the seeds), run ``workers`` local workers, write DIR/sweep.json (also when
    interrupted: what is known). The summary's ``problems`` lists what the sweep did not achieve (empty: done)."""
    spec = SweepSpec.of(spec)
    claim_out(spec)
    out = Path(spec["out"])
    storage = make_storage(spec["storage"], out, spec["heartbeat_s"])  # a bad URL fails before --out is made
    study = _create_study(storage, spec["study"], spec["mode"], spec["algo"], spec.fingerprint())
    out.mkdir(parents=True, exist_ok=True)
    _write_claim(spec)
    if spec["mode"] == "seeds":
        enqueue_seeds(study, spec["seeds"])
    codes: list[int] = []
    try:
        if workers == 1:
            run_worker(spec)
        else:
            codes = _run_workers(spec, workers)
            if any(codes) and outcome(study, spec):
                # a worker died (killed, out of memory): finish its trials here (a stale one is retried)
                print(f"warning: sweep workers exited with {codes}; finishing the study's remaining trials in this "
                      f"process", file=sys.stderr, flush=True)
                run_worker(spec)
    finally:  # an interrupted sweep still leaves its summary
        summary = write_summary(study, spec)
        if spec["mode"] == "hpo":
            write_best_config(study, spec)
    summary["problems"] = outcome(study, spec)
    if any(codes) and not summary["problems"]:
        print(f"warning: sweep workers exited with {codes}, but every trial of the sweep completed (a killed "
              f"worker's trial was retried)", file=sys.stderr, flush=True)
    return summary


def cli_sweep(args) -> int:
    """``maglev sweep``: run (or join) the sweep; prints where its results are. Exit 0 when the sweep's trials
    are done (every seed complete; hpo: every trial run, none failed), 1 otherwise (named on stderr)."""
    check_args(args)
    spec = spec_from_args(args)
    summary = run_sweep(spec, args.workers)
    states: dict[str, int] = {}
    for t in summary["trials"]:
        states[t["state"]] = states.get(t["state"], 0) + 1
    print(f"study {summary['study']} ({summary['mode']}, {summary['algo']}): "
          + ", ".join(f"{n} {s.lower()}" for s, n in sorted(states.items()))
          + f"; {Path(spec['out']) / 'sweep.json'}")
    if summary["problems"]:
        print(f"maglev: sweep incomplete: {'; '.join(summary['problems'])}", file=sys.stderr)
        return 1
    return 0
