"""What the room below lqr is made of: ltv-lqg with one part of its design removed at a time, on rough-v1 cells
(nominal plant), against lqr and the full design.

    python benchmarks/ltv_lqg_ablation.py --out docs/benchmark/rough/ltv_lqg_ablation.md

Ablations (``agents.controllers.ltv_lqg.ABLATIONS``): "load" (no moving load in the design model: no moving-load
feedforward), "tv_gains" (the mid-crossing gains throughout: an LTI design on the LTV model), "rail" (no shaping
filter: the rail is left to the filter's noise; the camber stays known).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

CELLS = (("MG-1", 150.0), ("MG-1", 300.0), ("MG-1", 400.0), ("MG-2", 150.0), ("MG-2", 300.0), ("MG-2", 400.0))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    from agents.controllers import PlantScales
    from agents.controllers.ltv_lqg import ABLATIONS, LTVLQGController
    from agents.evaluation import evaluate
    from maglev_env.tasks import task_env_kwargs

    kw = task_env_kwargs("rough")
    variants = {"lqr": "lqr", "ltv-lqg": ()}
    variants.update({f"ltv-lqg without {a}": (a,) for a in ABLATIONS})
    J = {}
    for label, spec in variants.items():
        for vehicle in sorted({v for v, _ in CELLS}):
            speeds = [s for v, s in CELLS if v == vehicle]
            if isinstance(spec, str):
                ctrl = spec
            else:
                ctrl = lambda veh, config, a=spec: LTVLQGController(PlantScales.from_config(veh, config), config, a)  # noqa: E731
            eps, _ = evaluate(ctrl, [vehicle], speeds, env_kwargs=kw, task="rough")
            for e in eps:
                J[(label, vehicle, e["speed_kmh"])] = e["cost"]
        print(f"  {label} done", file=sys.stderr, flush=True)
    head = "| variant | " + " | ".join(f"{v} {s:g}" for v, s in CELLS) + " |"
    lines = ["# ltv-lqg ablations, MaglevTwoSpanRough-v1, nominal plant (J; lower is better)", "",
             "`python benchmarks/ltv_lqg_ablation.py`", "", head, "|---" * (len(CELLS) + 1) + "|"]
    for label in variants:
        lines.append(f"| {label} | " + " | ".join(f"{J[(label, v, s)]:.4g}" for v, s in CELLS) + " |")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out is not None:
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
