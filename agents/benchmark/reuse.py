"""Episodes of an earlier benchmark, taken instead of rerun (``maglev benchmark --reuse EPISODES.csv``).

Every benchmark episode is fixed by its identity (controller, plant seed, vehicle, speed, task: its reset seed is a
hash of them, docs/model.md §7), so an earlier run of the same controller gives the same rows; taking them lets a
new model join a benchmark without rerunning the others (the rough task's full run is ~30 min). A job is reused
only when the file holds every one of its episodes for this task, vehicles and speeds; a controller is matched by
its label (a classic name, or a model's path label), so reuse a file only while those controllers and models are
unchanged (the summary names what was reused).
"""
from __future__ import annotations

import csv
from pathlib import Path

from maglev_env.params import ParameterError

_INTS = ("seed", "reset_seed", "steps")
_BOOLS = ("crossed", "on_grid")
_TEXT = ("controller", "group", "train_seed", "task", "vehicle", "end")


def _value(key: str, text: str):
    if key in _TEXT:
        return text
    if text == "":
        return None  # written back as it was read: an empty cell
    if key in _BOOLS:
        return text == "True"
    if key in _INTS:
        return int(text)
    return float(text)


def read_episodes(path: str | Path, task: str) -> dict:
    """{(controller, plant seed): {(vehicle, speed_kmh): row}} of ``path``'s episodes of ``task``; a file that is
    missing or not a benchmark's episodes.csv raises ParameterError naming ``--reuse``."""
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8") as handle:
            reader = csv.DictReader(handle)
            needed = {"controller", "task", "vehicle", "speed_kmh", "seed", "cost", "crossed"}
            if not reader.fieldnames or not needed <= set(reader.fieldnames):
                raise ParameterError(f"--reuse {path}: not a benchmark's episodes.csv (it needs the columns "
                                     f"{', '.join(sorted(needed))})")
            out: dict = {}
            for line in reader:
                if line["task"] != task:
                    continue
                row = {k: _value(k, v) for k, v in line.items() if k is not None}
                out.setdefault((row["controller"], row["seed"]), {})[(row["vehicle"], row["speed_kmh"])] = row
    except ParameterError:
        raise
    except (OSError, UnicodeDecodeError, ValueError, csv.Error) as exc:
        raise ParameterError(f"--reuse {path}: not a readable episodes.csv ({exc})") from None
    return out


def reused_episodes(earlier: dict, label: str, seed: int, vehicles, speeds_kmh) -> list[dict] | None:
    """The earlier rows of job (``label``, plant ``seed``) in the order the harness gives them (vehicle, then
    speed), or None unless every (vehicle, speed) is there."""
    rows = earlier.get((label, int(seed)))
    if not rows:
        return None
    wanted = [(v, float(s)) for v in vehicles for s in speeds_kmh]
    if any(key not in rows for key in wanted):
        return None
    return [dict(rows[key]) for key in wanted]
