"""Rescore a full benchmark with some classic controllers rerun (the corrected oracle, the new ltv-lqg) and every
other job's episodes taken from its episodes.csv unchanged (learned models included, whose files need not be here).

    python benchmarks/rescore.py docs/benchmark/rough/episodes.csv --task rough --out docs/benchmark/rough
    python benchmarks/rescore.py docs/benchmark/episodes.csv --task smooth --out docs/benchmark
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("episodes", type=Path)
    ap.add_argument("--task", default="rough")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--rerun", default="ltv-lqg,oracle")
    args = ap.parse_args(argv)
    if not args.episodes.is_file():
        print(f"rescore: {args.episodes} is not a file", file=sys.stderr)
        return 2
    from agents.benchmark.run import rescore_benchmark
    from agents.common.files import OutputPathError
    from maglev_env.params import ParameterError

    # the input may sit in --out: it is read in full first, and the outputs are staged and moved in at the end
    try:
        rescore_benchmark(args.out, args.episodes, tuple(args.rerun.split(",")), args.task)
    except (ParameterError, OutputPathError) as exc:
        print(f"rescore: {exc}", file=sys.stderr)
        return 2
    print(f"wrote the rescored benchmark to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
