"""Redraw a benchmark's figures from its ``episodes.csv``, without running an episode.

    python benchmarks/replot.py docs/benchmark/episodes.csv [--out DIR] [--task smooth]

Reads every row of the file, checked as ``maglev benchmark --reuse`` checks a row (``agents.benchmark.reuse``),
recomputes the scores from J (``agents.benchmark.scripts_common.replot``) and writes ``cost.png``, ``max_gap_dev.png``,
``max_carriage_acc.png``, ``j_over_oracle.png`` (where the ceiling ran) and ``performance_profile.png`` with the
benchmark's own plotting (``agents.benchmark.run.write_figures``) into ``--out`` (default: the CSV's folder).
The controllers keep the file's order; the title is rebuilt from the file (task, speeds, plant seeds).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from agents.benchmark.scripts_common import read_benchmark_episodes, replot
from maglev_env.tasks import TASK_CHOICES, task_name


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("episodes", help="a benchmark's episodes.csv")
    parser.add_argument("--out", default=None, help="folder of the figures (default: the CSV's folder)")
    parser.add_argument("--task", type=task_name, choices=TASK_CHOICES, default=None,
                        help="the task of the rows to draw (default: the file's first row's)")
    args = parser.parse_args(argv)
    path = Path(args.episodes)
    rows = read_benchmark_episodes(path)
    task = args.task or (rows[0]["task"] if rows else "smooth")
    rows = [r for r in rows if r["task"] == task]
    if not rows:
        raise SystemExit(f"{path}: no episodes of task {task!r}")
    out = Path(args.out) if args.out else path.parent
    written, title, n_labels = replot(rows, out)
    print(f"wrote {', '.join(written)} to {out} ({len(rows)} episodes of {n_labels} controllers, {title})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
