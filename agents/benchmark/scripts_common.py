"""What the scripts of ``benchmarks/`` share, as a module they import normally (no ``sys.path`` edits, no
script importing another's private helpers).

* ``refuse``: a script's bad input, one line naming the option, exit 2, before any work;
* ``read_room_results``: the per-cell tuned-lqr results of an earlier output of ``benchmarks/rough_room.py``;
* ``WEIGHT_RANGES``, ``suggest_weights``, ``optimize_weights``: the Optuna search of the LQG's design weights
  (``benchmarks/rough_room.py`` per cell, ``benchmarks/rough_lqr_schedule.py`` per speed band);
* ``read_benchmark_episodes``, ``replot``: a benchmark's ``episodes.csv`` read and checked row by row as ``maglev
  benchmark --reuse`` checks it, and its figures redrawn from it (``benchmarks/replot.py``).
"""
from __future__ import annotations

import csv
import math
import sys
from pathlib import Path

#: search ranges (log-uniform) of the six design weights tuned, in the order they are drawn; wide enough that no
#: optimum found lies on a bound (a first scan with effort >= 1e-6, gap <= 30, comfort >= 0.1 put its optima on
#: those three bounds)
WEIGHT_RANGES = {"effort": (1e-9, 1e-2), "gap": (0.1, 1000.0), "comfort": (0.003, 10.0), "integral": (0.01, 10.0),
                 "rail_psd_scale": (0.1, 10.0), "rail_acc_m_s2": (2.0, 200.0)}


def refuse(message: str) -> None:
    """Bad input: one line naming the option (prefixed by the script's name), exit 2, before any work."""
    print(f"{Path(sys.argv[0]).name}: {message}", file=sys.stderr)
    raise SystemExit(2)


def geometric_mean(values) -> float:
    """The geometric mean of positive J values; inf if any is not finite (a lost crossing)."""
    values = list(values)
    if not all(math.isfinite(v) for v in values):
        return math.inf
    return math.exp(sum(math.log(v) for v in values) / len(values))


def checked_report_path(out) -> Path | None:
    """``--out`` of a script writing one Markdown report: None, or a file path that can be written (refused, exit 2,
    before any work otherwise: a folder, an unwritable place)."""
    if out is None:
        return None
    from agents.common.files import OutputPathError, check_output_path

    try:
        return check_output_path(out, "--out", "file")
    except OutputPathError as exc:
        refuse(str(exc))


def write_report(lines: list[str], out: Path | None) -> int:
    """Print a report's lines and write them to ``out`` (if given); 0 (the script's exit status), or one line and
    exit 2 where the file cannot be written after all (the report stays printed)."""
    text = "\n".join(lines) + "\n"
    print(text)
    if out is not None:
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(text)
        except OSError as exc:
            refuse(f"--out: {out} cannot be written ({exc.strerror or exc})")
        print(f"wrote {out}")
    return 0


def read_room_results(path: Path) -> dict:
    """{(vehicle, speed): (tuned J, weights text)} from an earlier output of ``benchmarks/rough_room.py`` (its tuned
    J, or its best classic x tuned/best where it predates the J column)."""
    out = {}
    for line in Path(path).read_text(encoding="utf-8").splitlines()[1:]:
        tokens = line.split()
        parts = [t for t in tokens if "=" not in t]
        weights = " ".join(t for t in tokens if "=" in t)
        vehicle, speed = parts[0].split("@")
        tuned = float(parts[4]) if len(parts) > 4 else float(parts[1]) * float(parts[3])
        out[(vehicle, float(speed))] = (tuned, weights.strip())
    return out


def suggest_weights(trial):
    """The trial's draw of the six weights of ``WEIGHT_RANGES`` (the others as ``LQRWeights`` has them)."""
    from ..controllers.lqr import LQRWeights

    return LQRWeights(**{name: trial.suggest_float(name, low, high, log=True)
                         for name, (low, high) in WEIGHT_RANGES.items()})


def optimize_weights(objective, trials: int, seed: int = 0) -> tuple[float, dict]:
    """Optuna TPE (seeded) minimising ``objective(trial)``, its first trial ``ROUGH_WEIGHTS`` (so the best is never
    worse than that set on the objective): (best value, its weights)."""
    import optuna

    from ..controllers.lqr import ROUGH_WEIGHTS

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(sampler=optuna.samplers.TPESampler(seed=seed))
    study.enqueue_trial({name: getattr(ROUGH_WEIGHTS, name) for name in WEIGHT_RANGES})
    study.optimize(objective, n_trials=trials)
    return study.best_value, study.best_params


def read_benchmark_episodes(path: Path) -> list[dict]:
    """Every row of a benchmark's ``episodes.csv``, typed and checked as ``maglev benchmark --reuse`` checks a row
    (``agents.benchmark.reuse``); SystemExit naming the file where it is not one."""
    from .reuse import NEEDED, _check_row, _value

    rows = []
    with open(path, newline="", encoding="utf-8-sig") as handle:
        reader = csv.DictReader(handle)
        missing = [k for k in NEEDED if k not in (reader.fieldnames or [])]
        if missing:
            raise SystemExit(f"{path}: not a benchmark's episodes.csv (no column {', '.join(missing[:4])})")
        for line in reader:
            row = {k: _value(path, reader.line_num, k, v) for k, v in line.items()}
            _check_row(path, reader.line_num, row)
            rows.append(row)
    return rows


def replot(rows: list[dict], out: Path) -> tuple[list[str], str, int]:
    """The benchmark's figures of the episodes ``rows`` (one task's) redrawn into ``out``, the scores recomputed from
    J; the controllers keep the rows' order, the title is rebuilt from them (task, speeds, plant seeds). Returns
    the files written, the title and the number of controllers."""
    from .aggregates import score_matrices
    from .run import QUICK_KMH, _add_scores, benchmark_title, write_figures

    _add_scores(rows)
    labels = list(dict.fromkeys(r["controller"] for r in rows))
    group_of = {r["controller"]: r["group"] for r in rows}
    groups: dict[str, list[str]] = {}
    for label in labels:
        groups.setdefault(group_of[label], []).append(label)
    matrices, tasks, _ = score_matrices(rows, groups)
    speeds = sorted({r["speed_kmh"] for r in rows})
    n_seeds = len({r["seed"] for r in rows})
    title = benchmark_title(rows[0]["task"], speeds == [float(s) for s in QUICK_KMH] and n_seeds == 1, len(speeds),
                            n_seeds)
    out.mkdir(parents=True, exist_ok=True)
    return write_figures(out, rows, labels, group_of, matrices, len(tasks), title), title, len(labels)
