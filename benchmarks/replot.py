"""Redraw a benchmark's figures from its ``episodes.csv``, without running an episode.

    python benchmarks/replot.py docs/benchmark/episodes.csv [--out DIR] [--task smooth]

Reads every row of the file, checked as ``maglev benchmark --reuse`` checks a row (``agents.benchmark.reuse``),
recomputes the scores from J (``_add_scores``) and writes ``cost.png``, ``max_gap_dev.png``,
``max_carriage_acc.png``, ``j_over_oracle.png`` (where the ceiling ran) and ``performance_profile.png`` with the
benchmark's own plotting (``agents.benchmark.run.write_figures``) into ``--out`` (default: the CSV's folder).
The controllers keep the file's order; the title is rebuilt from the file (task, speeds, plant seeds).
"""
from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def main(argv=None) -> int:
    from agents.benchmark.aggregates import score_matrices
    from agents.benchmark.reuse import NEEDED, _check_row, _value
    from agents.benchmark.run import QUICK_KMH, _add_scores, benchmark_title, write_figures
    from agents.common.tasks import TASK_CHOICES, task_name

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("episodes", help="a benchmark's episodes.csv")
    parser.add_argument("--out", default=None, help="folder of the figures (default: the CSV's folder)")
    parser.add_argument("--task", type=task_name, choices=TASK_CHOICES, default=None,
                        help="the task of the rows to draw (default: the file's first row's)")
    args = parser.parse_args(argv)
    path = Path(args.episodes)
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
    task = args.task or (rows[0]["task"] if rows else "smooth")
    rows = [r for r in rows if r["task"] == task]
    if not rows:
        raise SystemExit(f"{path}: no episodes of task {task!r}")
    _add_scores(rows)
    labels = list(dict.fromkeys(r["controller"] for r in rows))
    group_of = {r["controller"]: r["group"] for r in rows}
    groups: dict[str, list[str]] = {}
    for label in labels:
        groups.setdefault(group_of[label], []).append(label)
    matrices, tasks, _ = score_matrices(rows, groups)
    speeds = sorted({r["speed_kmh"] for r in rows})
    n_seeds = len({r["seed"] for r in rows})
    title = benchmark_title(task, speeds == [float(s) for s in QUICK_KMH] and n_seeds == 1, len(speeds), n_seeds)
    out = Path(args.out) if args.out else path.parent
    out.mkdir(parents=True, exist_ok=True)
    written = write_figures(out, rows, labels, group_of, matrices, len(tasks), title)
    print(f"wrote {', '.join(written)} to {out} ({len(rows)} episodes of {len(labels)} controllers, {title})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
