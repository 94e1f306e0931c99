"""Time to quality of the shipped configurations: J on the model-selection speeds (118.75 ... 443.75 km/h, both
vehicles, nominal plant; the geometric mean over the 12 cells of J / J_lqr) against training wall time and environment steps, mean and
95 % CI (Student t) over the seeds, per configuration, with gap-pid, lqr, the target (J_lqr + J_oracle)/2 and the
oracle on the same cells; and the wall time at which each seed first reaches gap-pid's J at every cell.

    python benchmarks/time_to_quality.py --run "distilled residual on lqr=runs/distill" --out docs/benchmark/time_to_quality.png

Reads each ``<run>/s*/curve.csv`` of ``maglev distill``. A ``maglev train`` run (SB3: no such curve, its held-out
evaluation logs the return and the mean J only) is measured from its checkpoints instead: each
``s*/checkpoints/<algo>_<N>_steps.zip`` is evaluated on the same 12 cells, its wall time read from the run's
TensorBoard events (the wall clock of the first logged step at or after N, less the run's start estimated from the
first event and its throughput), cached in ``s*/ttq_curve.csv``. Writes the PNG and a JSON beside it.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path

import numpy as np

MODEL_SELECTION_KMH = (118.75, 193.75, 268.75, 343.75, 406.25, 443.75)
VEHICLES = ("MG-1", "MG-2")


def reference(cache: Path, task: str = "smooth") -> dict:
    """J of the classic controllers on the 12 cells, as the curves measured them: the smooth task, or the rough task
    on its training rails (``rail_bank="train"``: where ``agents.training.dagger_ltv`` selects its models), with
    ltv-lqg (the rough recipe's teacher) beside them."""
    if cache.is_file():
        return json.loads(cache.read_text())
    from agents.common.rails import training_env_kwargs
    from agents.evaluation import evaluate
    from agents.training.distill import task_kwargs

    ref = {}
    kw = training_env_kwargs(task_kwargs(task)) if task != "smooth" else None
    names = ("gap-pid", "lqr", "oracle") + (("ltv-lqg",) if task != "smooth" else ())
    for name in names:
        eps, _ = evaluate(name, list(VEHICLES), list(MODEL_SELECTION_KMH), env_kwargs=kw, task=task)
        ref[name] = {f"J_{e['vehicle']}_{e['speed_kmh']}": e["cost"] for e in eps}
    cache.write_text(json.dumps(ref, indent=1) + "\n")
    return ref


def _read_csv(path: Path) -> list[dict]:
    with open(path, encoding="utf-8") as f:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]


def _elapsed_s_by_step(tb_dir: Path) -> list[tuple[int, float]]:
    """(step, seconds since the run started) of every logged throughput point of an SB3 run's TensorBoard events."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = []
    for f in sorted(tb_dir.glob("events.out.tfevents.*")):
        acc = EventAccumulator(str(f), size_guidance={"scalars": 0})
        acc.Reload()
        if "time/fps" in acc.Tags()["scalars"]:
            events += acc.Scalars("time/fps")
    if not events:
        raise SystemExit(f"{tb_dir}: no time/fps events to read the wall time from")
    events.sort(key=lambda e: e.step)
    first = events[0]
    start = first.wall_time - first.step / max(first.value, 1.0)  # the first rollout ran at the logged rate
    return [(e.step, e.wall_time - start) for e in events]


def checkpoint_curve(seed_dir: Path) -> list[dict]:
    """J on the 12 cells of every checkpoint of a ``maglev train`` run, with its wall time; cached in ttq_curve.csv."""
    cache = seed_dir / "ttq_curve.csv"
    if cache.is_file():
        return _read_csv(cache)
    from agents.evaluation import evaluate

    elapsed = _elapsed_s_by_step(seed_dir / "tb")
    ckpts = sorted(seed_dir.glob("checkpoints/*_steps.zip"), key=lambda p: int(p.stem.split("_")[-2]))
    rows = []
    for i, ck in enumerate(ckpts):
        steps = int(ck.stem.split("_")[-2])
        wall = next((t for s, t in elapsed if s >= steps), elapsed[-1][1])
        eps, _ = evaluate(str(ck), list(VEHICLES), list(MODEL_SELECTION_KMH))
        row = {"iteration": i, "wall_s": wall, "env_steps": steps}
        row.update({f"J_{e['vehicle']}_{e['speed_kmh']}": e["cost"] for e in eps})
        rows.append(row)
        print(f"{ck}: {wall:.0f} s", file=sys.stderr)
    with open(cache, "w", encoding="utf-8", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return rows


def read_curves(run: Path) -> list[list[dict]]:
    """One curve per seed folder ``run/s*``: maglev distill's curve.csv, else a maglev train run's checkpoints."""
    return [_read_csv(d / "curve.csv") if (d / "curve.csv").is_file() else checkpoint_curve(d)
            for d in _seed_dirs(run)]


def _seed_dirs(run: Path) -> list[Path]:
    """The seed folders ``run/s*`` holding a curve.csv or checkpoints; none: one line and exit 2."""
    dirs = [d for d in sorted(run.glob("s*")) if (d / "curve.csv").is_file() or (d / "checkpoints").is_dir()]
    if not dirs:
        print(f"time_to_quality.py: --run {run}: no s*/curve.csv nor s*/checkpoints", file=sys.stderr)
        raise SystemExit(2)
    return dirs


def ci95(values) -> tuple[float, float, float]:
    v = np.asarray(values, dtype=float)
    m = float(v.mean())
    if len(v) < 2:
        return m, m, m
    from scipy.stats import t

    h = float(t.ppf(0.975, len(v) - 1) * v.std(ddof=1) / math.sqrt(len(v)))
    return m, m - h, m + h


def main(argv=None) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = argparse.ArgumentParser()
    p.add_argument("--run", action="append", required=True, help="LABEL=DIR (DIR holds s*/curve.csv)")
    p.add_argument("--out", required=True)
    p.add_argument("--task", choices=("smooth", "rough"), default="smooth",
                   help="the task the curves were measured on (rough: its training rails, with ltv-lqg's J)")
    a = p.parse_args(argv)
    out = Path(a.out)
    for label_dir in a.run:  # every run readable before any work (the reference J takes a while)
        _seed_dirs(Path(label_dir.partition("=")[2]))
    out.parent.mkdir(parents=True, exist_ok=True)
    suffix = "" if a.task == "smooth" else f"_{a.task}"
    ref = reference(out.with_name(f"time_to_quality{suffix}_reference.json"), a.task)
    cells = list(ref["lqr"])
    def score(row) -> float:  # geometric mean over the cells of J / J_lqr (every speed counts alike)
        vals = [row[c] / ref["lqr"][c] for c in cells]
        return float(np.exp(np.mean(np.log(vals)))) if all(math.isfinite(v) and v > 0 for v in vals) else math.inf

    mean_ref = {k: score(ref[k]) for k in ref}
    mean_ref["target"] = score({c: 0.5 * (ref["lqr"][c] + ref["oracle"][c]) for c in cells})
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharey=True)
    report = {"reference_mean_J": mean_ref, "runs": {}}
    for label_dir in a.run:
        label, _, d = label_dir.partition("=")
        curves = read_curves(Path(d))
        n_it = min(len(c) for c in curves)
        xs_w, xs_s, ys, lo, hi = [], [], [], [], []
        for i in range(n_it):
            J = [score(c[i]) for c in curves]
            if not all(math.isfinite(j) for j in J):
                continue
            m, a_, b_ = ci95(J)
            xs_w.append(np.mean([c[i]["wall_s"] for c in curves]))
            xs_s.append(np.mean([c[i]["env_steps"] for c in curves]))
            ys.append(m)
            lo.append(a_)
            hi.append(b_)
        for ax, xs in zip(axes, (xs_w, xs_s)):
            ax.plot(xs, ys, "o-", label=f"{label} ({len(curves)} seeds)")
            ax.fill_between(xs, lo, hi, alpha=0.25)
        reach = []
        for c in curves:
            t = next((r["wall_s"] for r in c if all(r[k] <= ref["gap-pid"][k] for k in cells)), None)
            reach.append(t)
        report["runs"][label] = {"seeds": len(curves), "wall_s_to_gap_pid_J_every_cell": reach,
                                 "final_wall_s": [c[-1]["wall_s"] for c in curves],
                                 "final_env_steps": [c[-1]["env_steps"] for c in curves],
                                 "final_score": [score(c[-1]) for c in curves]}
    for ax, xl in zip(axes, ("training wall time (s, 2 shared cores)", "environment steps")):
        lines = (("gap-pid", "k--"), ("lqr", "b--"), ("target", "g:"), ("oracle", "r--"))
        for name, style in lines + ((("ltv-lqg", "m-."),) if "ltv-lqg" in mean_ref else ()):
            ax.axhline(mean_ref[name], ls=style[1:], color=style[0],
                       label=name if name != "target" else "target (J_lqr + J_oracle)/2")
        ax.set_xlabel(xl + " (log)")
        ax.set_xscale("log")  # distillation takes ~0.2 M steps, PPO up to 3 M: both readable on one axis
        ax.set_yscale("log")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("geometric mean of J / J_lqr, 12 cells (log)")
    axes[1].legend(fontsize=8)
    fig.suptitle("Time to quality: mean and 95 % CI over seeds (iterations whose student failed a crossing are left out)")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    out.with_suffix(".json").write_text(json.dumps(report, indent=1) + "\n")
    print(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
