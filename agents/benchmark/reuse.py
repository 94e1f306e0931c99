"""Episodes of an earlier benchmark, taken instead of rerun (``maglev benchmark --reuse EPISODES.csv``).

Every benchmark episode is fixed by its identity (controller, plant seed, vehicle, speed, task: its reset seed is a
hash of them, docs/model.md §7), so an earlier run of the same controller gives the same rows; taking them lets a
new model join a benchmark without rerunning the others (the rough task's full run is ~30 min).

What a job IS, not what it is called: each row carries ``model_sha256`` (``agents.benchmark.models.model_sha256``:
the SHA-256 of the model's zip, metadata and statistics files; empty for a classic controller) and
``env_sha256`` (the SHA-256 of the env settings the job ran with: the task's, the plant seed's randomisation and
the policy's own). A learned-model job is reused only from rows with its model's hash (whatever their label: a
copied or moved model is the same model, two models both labelled ``s0`` are not), a classic controller's by its
name (its code is the repository's: reuse a file only while the classic controllers are unchanged); both only
where the env hash, the task, the plant seed and every (vehicle, speed) of the job match. A file written before
these columns existed (``docs/benchmark/**/episodes.csv`` of earlier revisions) still reads: its classic
controllers are taken by name, task and plant seed as before, its learned models are never taken (no hash says
which model they were) and are rerun, which the summary says.

The file is an input and is checked like one before any episode: the columns a benchmark needs, every row as wide
as the header, no empty cell (but ``train_seed``, the ceiling columns and ``model_sha256``), numbers that parse,
booleans ``True``/``False`` (any case, or 1/0, as a spreadsheet writes them), J > 0 (finite when ``crossed``,
``inf`` when not), ``end`` = crossed exactly when ``crossed``, the reset seed equal to the hash of the row's own
identity (``maglev_env.tasks.episode_seed``) and no identity twice. A file that fails is refused in one line
naming the file, the line and the column.
"""
from __future__ import annotations

import csv
import hashlib
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from maglev_env.params import ParameterError
from maglev_env.tasks import episode_seed

_INTS = ("seed", "reset_seed", "steps")
_BOOLS = ("crossed", "on_grid", "solver_converged")
_TEXT = ("controller", "group", "train_seed", "task", "vehicle", "end", "model_sha256", "env_sha256")
#: columns every benchmark's episodes.csv has had (what the summary and the plots read from a reused row)
NEEDED = ("controller", "group", "train_seed", "task", "vehicle", "speed_kmh", "on_grid", "seed", "reset_seed",
          "cost", "crossed", "end", "rms_gap_dev", "rms_acc_carriage_g", "min_gap_m", "max_gap_dev",
          "rms_gap_err_m", "max_acc_carriage_g", "max_acc_wheel_g", "voltage_effort_V", "return",
          "max_mid1_acc_m_s2", "max_mid2_acc_m_s2", "steps")
#: cells that may be empty: no training seed (a classic controller), no ceiling in the run, no model (classic),
#: a metric the env did not report; the scores are recomputed from J on reuse
_MAY_BE_EMPTY = ("train_seed", "score", "j_over_oracle", "ceiling_score", "gap_closed", "model_sha256",
                 "delta_v_max_V", "saturation_fraction", "solver_converged")
_KNOWN = set(NEEDED) | set(_MAY_BE_EMPTY) | set(_BOOLS) | {"env_sha256"}
_HEX64 = re.compile(r"[0-9a-f]{64}")
_TRUE, _FALSE = ("true", "1"), ("false", "0")


def env_sha256(env_kwargs: dict) -> str:
    """SHA-256 of the canonical JSON of a job's env settings (sorted keys; tuples as lists)."""
    text = json.dumps(env_kwargs, sort_keys=True, separators=(",", ":"), default=repr)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def job_identity(label: str, model_hash: str) -> tuple[str, str]:
    """What a job's controller is: ("model", its hash) for a learned model, ("classic", its name) otherwise."""
    return ("model", model_hash) if model_hash else ("classic", label)


@dataclass
class EarlierEpisodes:
    """The checked rows of an earlier episodes.csv for one task: ``jobs`` = {(identity, plant seed, env hash or
    None): {(vehicle, speed_kmh): row}}; ``hashed``: whether the file has the hash columns (else a file of an
    earlier revision: classic controllers only, by name)."""

    path: Path
    hashed: bool
    jobs: dict = field(default_factory=dict)

    def episodes(self, label: str, model_hash: str, seed: int, env_hash: str, vehicles, speeds_kmh):
        """The earlier rows of the job in the order the harness gives them (vehicle, then speed), or None unless
        every (vehicle, speed) of it is there for this controller, plant seed and env."""
        if not self.hashed and model_hash:
            return None  # no hash in the file says which model a row was
        rows = self.jobs.get((job_identity(label, model_hash), int(seed), env_hash if self.hashed else None))
        if not rows:
            return None
        wanted = [(v, float(s)) for v in vehicles for s in speeds_kmh]
        if any(key not in rows for key in wanted):
            return None
        return [dict(rows[key]) for key in wanted]


def _refuse(path: Path, line: int, column: str, what: str):
    raise ParameterError(f"--reuse {path}: line {line}, column {column}: {what}")


def _value(path: Path, line: int, key: str, text: str):
    if key in _TEXT or key not in _KNOWN:
        return text  # a column this version does not know (a later one's): kept as it is
    if text == "":
        return None  # written back as it was read: an empty cell
    if key in _BOOLS:
        low = text.strip().lower()
        if low in _TRUE:
            return True
        if low in _FALSE:
            return False
        _refuse(path, line, key, f"{text!r:.40} is not a boolean (True/False or 1/0, any case)")
    try:
        return int(text) if key in _INTS else float(text)
    except ValueError:
        _refuse(path, line, key, f"{text!r:.40} is not {'an integer' if key in _INTS else 'a number'}")


def _check_row(path: Path, line: int, row: dict) -> None:
    """A row consistent with itself: J, crossed and end agree; the reset seed is its identity's."""
    cost, crossed = row["cost"], row["crossed"]
    if math.isnan(cost) or cost <= 0:
        _refuse(path, line, "cost", f"J = {cost!r} (a crossing's J is > 0, a failed one's inf)")
    if crossed and math.isinf(cost):
        _refuse(path, line, "cost", "J = inf but crossed is True (a crossing has a finite J)")
    if not crossed and math.isfinite(cost):
        _refuse(path, line, "cost", f"J = {cost!r} but crossed is False (a failed crossing has J = inf)")
    if (row["end"] == "crossed") != crossed:
        _refuse(path, line, "end", f"end {row['end']!r} contradicts crossed = {crossed}")
    if row["seed"] < 0:
        _refuse(path, line, "seed", f"plant seed {row['seed']} < 0")
    if not math.isfinite(row["speed_kmh"]) or row["speed_kmh"] <= 0:
        _refuse(path, line, "speed_kmh", f"{row['speed_kmh']!r} is not a speed > 0")
    expected = episode_seed(row["seed"], row["vehicle"], row["speed_kmh"], row["task"])
    if row["reset_seed"] != expected:
        _refuse(path, line, "reset_seed", f"{row['reset_seed']} is not the reset seed of this row's identity "
                                          f"(task {row['task']}, {row['vehicle']}, {row['speed_kmh']:g} km/h, plant "
                                          f"seed {row['seed']}: {expected}); copied from another row?")
    for key in ("model_sha256", "env_sha256"):
        if row.get(key) and not _HEX64.fullmatch(row[key]):
            _refuse(path, line, key, f"{row[key]!r:.40} is not a SHA-256 (64 hex digits)")


def read_episodes(path: str | Path, task: str) -> EarlierEpisodes:
    """The checked episodes of ``path`` for ``task`` (module docstring); a file that is missing, not a benchmark's
    episodes.csv or inconsistent raises ParameterError naming ``--reuse``, the file, the line and the column."""
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as handle:  # -sig: a spreadsheet's byte-order mark
            reader = csv.DictReader(handle)
            names = reader.fieldnames or []
            missing = [k for k in NEEDED if k not in names]
            if missing:
                raise ParameterError(f"--reuse {path}: not a benchmark's episodes.csv: no column "
                                     f"{', '.join(missing[:4])}{', ...' if len(missing) > 4 else ''}")
            hashed = "model_sha256" in names and "env_sha256" in names
            out = EarlierEpisodes(path, hashed)
            seen: dict = {}
            for line in reader:
                n = reader.line_num
                if None in line:
                    _refuse(path, n, f"{len(names) + 1} and after", f"the line has more cells than the header's "
                                                                   f"{len(names)} columns")
                short = [k for k, v in line.items() if v is None]
                if short:
                    _refuse(path, n, short[0], f"the line has fewer cells than the header's {len(names)} columns")
                empty = [k for k, v in line.items() if v.strip() == "" and k not in _MAY_BE_EMPTY]
                if empty:
                    _refuse(path, n, empty[0], "empty cell")
                row = {k: _value(path, n, k, v) for k, v in line.items()}
                if hashed and not row["env_sha256"]:
                    _refuse(path, n, "env_sha256", "empty cell")
                _check_row(path, n, row)
                identity = (row["controller"], row["seed"], row["vehicle"], row["speed_kmh"], row["task"])
                if identity in seen:
                    _refuse(path, n, "controller", f"the episode ({', '.join(map(str, identity))}) is also on line "
                                                   f"{seen[identity]}")
                seen[identity] = n
                if row["task"] != task or (not hashed and row["controller"] != row["group"]):
                    continue  # another task's; or, in a file without hashes, a learned model's (not a classic)
                key = (job_identity(row["controller"], row.get("model_sha256") or ""), row["seed"],
                       row["env_sha256"] if hashed else None)
                out.jobs.setdefault(key, {}).setdefault((row["vehicle"], row["speed_kmh"]), row)
    except ParameterError:
        raise
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ParameterError(f"--reuse {path}: not a readable episodes.csv ({exc})") from None
    return out
