"""The study's storage and its bookkeeping: a journal file or an RDB URL, the study, the seeds' queue, and the
heartbeat that lets another worker retry a trial whose worker died (Optuna's own for RDB storages, one written
here for the journal, which has none).

Imports of optuna are inside functions: importing this module is cheap.
"""
from __future__ import annotations

import re
import threading
import time
from pathlib import Path

from maglev_env.messages import one_line
from maglev_env.params import ParameterError

DEFAULT_HEARTBEAT_S = 60.0
HEARTBEAT_ATTR = "maglev_heartbeat"  # journal storage only: wall-clock time (s) of the worker's last beat
MAX_RETRY = 3  # a trial whose worker died is retried this many times


def _is_journal(storage) -> bool:
    from optuna.storages import JournalStorage

    return isinstance(storage, JournalStorage)


def make_storage(url: str | None, out: Path, heartbeat_s: float):
    """The study's storage: a journal file in ``out`` by default, else the RDB at ``url`` with a heartbeat."""
    import optuna
    from optuna.storages import RDBStorage
    from optuna.storages.journal import JournalFileBackend, JournalStorage

    if url is None or url.startswith("journal:"):
        path = Path(url[len("journal:"):]) if url else Path(out) / "study.journal"
        if url is not None and not path.parent.is_dir():
            raise ParameterError(f"--storage {url}: the folder {str(path.parent)!r} does not exist")
        path.parent.mkdir(parents=True, exist_ok=True)
        import warnings

        warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
        try:
            _check_journal_lines(path)
            storage = JournalStorage(JournalFileBackend(str(path)))
            storage.get_all_studies()  # reads the whole journal: a corrupt one fails here, named
        except (ValueError, KeyError, TypeError, OSError) as exc:
            raise ParameterError(f"--storage: the journal {path} is unreadable (corrupt or not an Optuna journal: "
                                 f"{one_line(exc)}); move it away or choose another --out/--storage") from exc
        return storage
    import inspect
    import warnings

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    # heartbeat and retry are marked experimental by Optuna: the warning says nothing a sweep user can act on
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    # Optuna 4.9 renamed failed_trial_callback; pass whichever this Optuna has
    key = ("heartbeat_stale_trial_callback" if "heartbeat_stale_trial_callback" in
           inspect.signature(RDBStorage.__init__).parameters else "failed_trial_callback")
    if url.startswith("sqlite:///") and url != "sqlite:///:memory:":
        folder = Path(url[len("sqlite:///"):]).parent
        if not folder.is_dir():
            raise ParameterError(f"--storage {url}: the folder {str(folder)!r} of the database does not exist")
    try:
        return RDBStorage(_with_driver(url), heartbeat_interval=max(int(round(heartbeat_s)), 1),
                          grace_period=max(int(round(2 * heartbeat_s)), 2),
                          engine_kwargs={"pool_pre_ping": True}, **{key: _retry_callback()(max_retry=MAX_RETRY)})
    except Exception as exc:  # noqa: BLE001 - SQLAlchemy: unknown dialect, no server, bad credentials, ...
        raise ParameterError(f"--storage {_shown(url)}: cannot open the study storage: {_reason(exc)}") from exc


def _check_journal_lines(path: Path) -> None:
    """Every complete line of the journal at ``path`` is a JSON object (Optuna skips a bad LAST line, taking it
    for a write in progress, and fails only once a line follows it: here a corrupt journal fails at once)."""
    import json

    if not path.is_file():
        return
    with open(path, "rb") as handle:
        for number, line in enumerate(handle, 1):
            if not line.endswith(b"\n") or not line.strip():
                continue  # the last line, being written by another worker
            try:
                entry = json.loads(line)
            except json.JSONDecodeError as exc:  # its own "line 1 column C" is the line's, not the file's
                raise ValueError(f"line {number}, column {exc.colno}: not JSON ({exc.msg})") from None
            except UnicodeDecodeError:
                raise ValueError(f"line {number}: not UTF-8 text") from None
            if not isinstance(entry, dict):
                raise ValueError(f"line {number} is not a JSON object")


def _shown(url: str) -> str:
    """``url`` with its password hidden."""
    try:
        from sqlalchemy.engine import make_url

        return make_url(url).render_as_string(hide_password=True)
    except Exception:  # noqa: BLE001 - not a URL SQLAlchemy parses: shown as given, less any user:password@
        return re.sub(r"//[^/@]*@", "//***@", url)


def _reason(exc: BaseException) -> str:
    """The first line of a storage error, without SQLAlchemy's background link."""
    text = str(getattr(exc, "orig", None) or exc).strip().splitlines()
    first = text[0] if text else type(exc).__name__
    name = type(exc).__name__
    if name == "NoSuchModuleError" or "Can't load plugin" in first:
        return f"unknown database scheme ({first}); use postgresql://, mysql://, sqlite:/// or journal:PATH"
    return one_line(first)


def _retry_callback():
    """Optuna's retry-on-stale-heartbeat callback (renamed in Optuna 4.9; the old name before)."""
    import optuna.storages as storages

    return getattr(storages, "RetryHeartbeatStaleTrialCallback", None) or storages.RetryFailedTrialCallback


def _with_driver(url: str) -> str:
    """A bare ``postgresql://`` URL with the driver that is installed: SQLAlchemy 2.1 defaults to psycopg (3),
    the project's dev extra installs psycopg2-binary."""
    import importlib.util

    if url.startswith("postgresql://") and importlib.util.find_spec("psycopg") is None \
            and importlib.util.find_spec("psycopg2") is not None:
        return "postgresql+psycopg2://" + url[len("postgresql://"):]
    return url


def _create_study(storage, name: str, mode: str, algo: str, fingerprint: dict | None = None):
    import optuna

    sampler = optuna.samplers.TPESampler(n_startup_trials=5, seed=None) if mode == "hpo" else None
    pruner = (optuna.pruners.MedianPruner(n_startup_trials=5, n_warmup_steps=1) if mode == "hpo"
              else optuna.pruners.NopPruner())
    study = optuna.create_study(storage=storage, study_name=name, direction="minimize", sampler=sampler,
                                pruner=pruner, load_if_exists=True)
    attrs = study.user_attrs
    if "mode" not in attrs:
        study.set_user_attr("mode", mode)
        study.set_user_attr("algo", algo)
    elif attrs.get("mode") != mode or attrs.get("algo") != algo:
        raise ParameterError(f"study {name!r} is a {attrs.get('algo')} {attrs.get('mode')} sweep, not {algo} {mode}: "
                             f"choose another --study")
    if fingerprint is not None:
        known = attrs.get("fingerprint")
        if known is None:
            study.set_user_attr("fingerprint", fingerprint)
        else:
            diff = [k for k in sorted(set(known) | set(fingerprint)) if known.get(k) != fingerprint.get(k)]
            if diff:
                shown = "; ".join(f"{FINGERPRINT_OPTIONS.get(k, k)} (study: {known.get(k)!r:.50}, now "
                                  f"{fingerprint.get(k)!r:.50})" for k in diff)
                raise ParameterError(f"study {name!r} was run with other settings: {shown}; its trials would not be "
                                     f"comparable: choose another --study (and --out), or the study's settings")
    return study


#: the fingerprint's keys and the options they come from
FINGERPRINT_OPTIONS = {"config_sha256": "--config (its content)", "timesteps": "--timesteps", "n_envs": "--n-envs",
                       "n_eval_speeds": "--n-eval-speeds", "hpo_seed": "--hpo-seed"}


def trial_seed(trial) -> int | None:
    """The training seed of a (frozen) trial: a user attribute, the param, or the enqueued fixed param."""
    if "seed" in trial.user_attrs:
        return int(trial.user_attrs["seed"])
    if "seed" in trial.params:
        return int(trial.params["seed"])
    fixed = trial.system_attrs.get("fixed_params", {})
    return int(fixed["seed"]) if "seed" in fixed else None


def _live_states():
    from optuna.trial import TrialState

    return (TrialState.WAITING, TrialState.RUNNING, TrialState.COMPLETE)


def enqueue_seeds(study, seeds: list[int]) -> list[int]:
    """Enqueue one trial per seed that has no waiting, running or complete trial yet; returns those enqueued."""
    present = {trial_seed(t) for t in study.get_trials(deepcopy=False, states=_live_states())}
    missing = [s for s in seeds if s not in present]
    for seed in missing:
        study.enqueue_trial({"seed": seed}, user_attrs={"seed": seed})
    return missing


class _JournalHeartbeat:
    """Writes the running trial's heartbeat every ``period_s`` in a daemon thread."""

    def __init__(self, storage, trial_id: int, period_s: float):
        self._storage, self._trial_id, self._period = storage, trial_id, period_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while True:
            try:
                self._storage.set_trial_system_attr(self._trial_id, HEARTBEAT_ATTR, time.time())
            except Exception:  # the trial finished meanwhile
                return
            if self._stop.wait(self._period):
                return

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()


def fail_stale_trials(study, heartbeat_s: float) -> list[int]:
    """Fail RUNNING trials whose worker stopped beating and enqueue their retry; returns their numbers.

    RDB storages: Optuna's own ``fail_stale_trials``. Journal: a trial whose last heartbeat (or start, before
    the first beat) is older than ``2 * heartbeat_s``. Only the worker whose state change succeeds retries it.
    """
    import optuna
    from optuna.trial import TrialState

    storage = study._storage
    if not _is_journal(storage):
        before = {t.number for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))}
        optuna.storages.fail_stale_trials(study)
        after = {t.number for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))}
        return sorted(before - after)
    failed = []
    now = time.time()
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        beat = trial.system_attrs.get(HEARTBEAT_ATTR)
        last = float(beat) if beat is not None else (trial.datetime_start.timestamp() if trial.datetime_start else now)
        if now - last <= 2.0 * heartbeat_s:
            continue
        try:
            if not storage.set_trial_state_values(trial._trial_id, TrialState.FAIL):
                continue
        except Exception:  # another worker failed it first, or it finished
            continue
        _retry_callback()(max_retry=MAX_RETRY)(study, storage.get_trial(trial._trial_id))
        failed.append(trial.number)
    return failed
