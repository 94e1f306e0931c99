"""``maglev benchmark``: learned versus classic controllers over speeds and vehicles, on one plant, ranked by
the ride-and-gap cost J (``agents.evaluation.cost``, docs/model.md §7) with the field's statistics (``aggregates``).

Controllers: the registry's benchmark records (``agents.controllers.registry``, ``in_benchmark``): ``zn-pid`` (the
paper's baseline, per-speed Z-N gains), ``gap-pid`` (the stabilising cascade, the score's reference), ``lqr`` (the
LQG anchor), ``mpc``, ``ltv-lqg`` (causal, model-based) and the privileged ``oracle`` (the ceiling, its row last),
and the learned models (``models``: ``--model``, ``--sweep`` or the shipped policies),
grouped by algorithm into training runs. Speeds 100-450 km/h in steps of 25 (the grid) plus the midpoints
between them (off-grid; training draws speeds uniformly and selects its best model on other speeds, 118.75,
193.75, ... km/h), MG-1 and MG-2, plant seed 0 nominal and seeds 1.. with the mild randomisation below.
``--quick`` (the README's main job): grid speeds in steps of 50 km/h, seed 0 only, fewer bootstrap samples.
``--task rough`` runs every episode on the rough task (``maglev_env.tasks``: MaglevTwoSpanRough-v1's seeded rail
irregularity, distributed magnet, slew-rate supply and sensor delay, one profile per episode from the episode's
seed, the same for every controller; ``--task rough-v0``: MaglevTwoSpanRough-v0's); the default ``smooth`` is the
paper's guideway.

Writes, to ``--out``:

* ``episodes.csv``: every episode, led by J (``cost``, ``inf`` = did not cross) and its score
  s = J_gap-pid / J on the same plant (0 for a failed crossing);
* ``aggregates.json``: {group: {"iqm_score", "ci95": [lo, hi], "n_runs", "n_tasks", "bootstrap_reps",
  "bootstrap_seed"}} for every controller group, and for each learned group "probability_of_improvement":
  {"gap-pid": p, "lqr": p} (P that a run of the group scores above the baseline on a task, averaged over tasks);
* ``summary.md``: the aggregate table, J per controller and vehicle, the worst J per speed;
* ``cost.png``, ``max_gap_dev.png``, ``max_carriage_acc.png`` (worst over plant seeds per speed, log axes; a
  crossing that failed is a red x in a strip above the axes, never a point on the curve), ``j_over_oracle.png``
  (where the ceiling ran) and ``performance_profile.png`` (``write_figures``; ``benchmarks/replot.py`` redraws
  them from an ``episodes.csv`` without running an episode).
"""
from __future__ import annotations

import hashlib
import math
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from maglev_env.files import dumps_strict
from maglev_env.params import ParameterError
from maglev_env.tasks import RANDOMIZATION, TASK_ENV_IDS, env_settings, smooth_defaults, task_env_kwargs  # noqa: F401

from ..common.defaults import COMFORT_LIMIT_G, SPEED_GRID_KMH
from ..common.files import check_output_path, refuse_output_is_input, restaged_error, write_text_atomic
from ..controllers import BENCHMARK_CONTROLLERS
from ..evaluation import REFERENCE_CONTROLLER, evaluate, score
from ..policies import policy_env_kwargs
from ..policies.bundle import model_files
from .aggregates import (
    ANCHORS,
    CEILING,
    aggregate_scores,
    ceiling_metrics,
    improvement_probabilities,
    metric_matrices,
    plot_performance_profile,
    score_matrices,
)
from .models import ModelRun, collect_models, shipped_models  # noqa: F401  (shipped_models: API)
from .plots import plot_metric
from .reuse import env_sha256, read_episodes
from .summary import CSV_KEYS, _write_csv, _write_summary  # noqa: F401  (CSV_KEYS: API)

GRID_KMH = list(SPEED_GRID_KMH)
OFF_GRID_KMH = [s + 12.5 for s in GRID_KMH[:-1]]
QUICK_KMH = GRID_KMH[::2]  # 100, 150, ..., 450
VEHICLES = ("MG-1", "MG-2")
# seeds >= 1: what a deployed controller faces beyond the nominal plant (payload changes are not
# included: no controller here has an integral on the gap except gap-pid)
COMFORT_G = COMFORT_LIMIT_G
#: the classic controllers the benchmark runs: the registry's ``in_benchmark`` records, the ceiling row last
CLASSIC_CONTROLLERS = BENCHMARK_CONTROLLERS
BOOTSTRAP_REPS = {"quick": 2000, "full": 10_000}
MAX_SEEDS = 1000  # plant seeds of one benchmark (each is a full sweep of every controller)
MAX_BOOTSTRAP_REPS = 10_000_000


def run_benchmark(out: str | Path, quick: bool = False, models: list[str] | None = None,
                  n_seeds: int | None = None, sweeps: list[str] | None = None, with_shipped: bool | None = None,
                  progress: bool = True, bootstrap_reps: int | None = None, task: str = "smooth",
                  reuse: str | Path | None = None) -> Path:
    """Run every controller on every (vehicle, speed, plant seed) and write the files of the module docstring.

    ``models``/``sweeps``/``with_shipped``: see ``agents.benchmark.models.collect_models``; ``n_seeds``: plant
    seeds (default 1 quick, 3 full); ``progress``: a tqdm bar on stderr, one step per controller x seed;
    ``task``: "smooth" or "rough" (``maglev_env.tasks``). ``reuse``: an earlier ``episodes.csv``; a
    (controller, plant seed) job whose every episode it holds (the same model by its content hash, or classic controller by name; task, env
    settings, vehicles and speeds) takes them
    from it instead of running them (``agents.benchmark.reuse``), so adding a model to a benchmark runs only its
    episodes; the summary's eval time of a reused controller is ~0.
    """
    out = check_output_path(out, "--out", "dir")  # validate, run, then write: nothing is written before the end
    n_seeds = n_seeds if n_seeds is not None else (1 if quick else 3)
    if isinstance(n_seeds, bool) or not isinstance(n_seeds, (int, np.integer)) or not 1 <= n_seeds <= MAX_SEEDS:
        raise ParameterError(f"seeds must be an integer in 1..{MAX_SEEDS}, got {n_seeds!r:.40}")
    reps = bootstrap_reps if bootstrap_reps is not None else BOOTSTRAP_REPS["quick" if quick else "full"]
    if isinstance(reps, bool) or not isinstance(reps, (int, np.integer)) or not 1 <= reps <= MAX_BOOTSTRAP_REPS:
        raise ParameterError(f"bootstrap_reps must be an integer in 1..{MAX_BOOTSTRAP_REPS:,}, got {reps!r:.40}")
    runs = collect_models(models or [], sweeps or [], with_shipped, task)  # every model checked before any episode
    _refuse_inputs_as_outputs(out, runs, sweeps or [], reuse)
    speeds = QUICK_KMH if quick else GRID_KMH + OFF_GRID_KMH
    earlier = read_episodes(reuse, task) if reuse is not None else None  # checked before any episode too
    notes = []
    classic = list(CLASSIC_CONTROLLERS)
    # (label, spec, group, train seed, model hash)
    controllers = [(c, c, c, None, "") for c in classic] + [(r.label, str(r.path), r.group, r.seed, r.sha256)
                                                             for r in runs]
    rows, timings = _run_episodes(controllers, speeds, n_seeds, progress, task, earlier)
    reused = sorted({r["controller"] for r in rows if r.get("reused")})
    if reused:
        notes.append(f"episodes taken from {reuse} (not rerun): {', '.join(reused)}")
    if earlier and not earlier.hashed and runs:
        notes.append(f"{reuse} has no model hashes (written before model_sha256 was recorded): its learned-model "
                     f"episodes were not taken, every model ran ({', '.join(r.label for r in runs)})")
        print(f"maglev: note: {notes[-1]}", file=sys.stderr)
    if progress:  # the statistics' bootstrap and the figures take seconds more after the bar's last step
        print(f"maglev: scoring {len(rows)} episodes, {int(reps):,} bootstrap samples, figures ...", file=sys.stderr,
              flush=True)
    _write_benchmark(out, rows, controllers, timings, notes, task, quick, len(speeds), n_seeds, int(reps), classic)
    return out


#: the env hash of a reused learned job whose env settings were not recorded: the SHA-256 of the text "unrecorded",
#: which no job's settings hash to, so it is never matched (the model runs again)
UNRECORDED_ENV_SHA256 = hashlib.sha256(b"unrecorded").hexdigest()
_BOOL_COLUMNS = {"crossed", "on_grid", "reused", "solver_converged"}
_INT_COLUMNS = {"seed", "reset_seed", "steps", "train_seed"}
_TEXT_COLUMNS = {"controller", "group", "task", "vehicle", "end", "model_sha256", "env_sha256"}


def _typed(row: dict) -> dict:
    """A row of a benchmark's episodes.csv with the types ``evaluate`` gives (bools, ints, floats, None)."""
    out = {}
    for k, v in row.items():
        if k in _TEXT_COLUMNS or v is None:
            out[k] = v
        elif v == "" or v == "None":
            out[k] = None
        elif k in _BOOL_COLUMNS:
            out[k] = v.strip().lower() in ("true", "1")
        elif k in _INT_COLUMNS:
            out[k] = int(float(v)) if k != "reset_seed" else int(v)
        else:
            try:
                out[k] = float(v)
            except ValueError:
                out[k] = v
    return out


def rescore_benchmark(out: str | Path, earlier: str | Path, rerun: tuple = ("ltv-lqg", CEILING), task: str = "rough",
                      progress: bool = True, bootstrap_reps: int | None = None) -> Path:
    """A full benchmark's outputs with the classic controllers ``rerun`` run anew (a corrected ceiling, a new
    controller) and every other job's episodes taken from the benchmark's own ``earlier`` episodes.csv as they are,
    learned models included (whose model files need not be at hand): the same env episodes, bit for bit, so only the
    rerun rows and everything scored against the ceiling change. Written as ``run_benchmark`` writes (staged)."""
    import csv

    out = check_output_path(out, "--out", "dir")
    bad = [c for c in rerun if c not in CLASSIC_CONTROLLERS]
    if bad:
        raise ParameterError(f"rerun must name classic controllers of the benchmark ({', '.join(CLASSIC_CONTROLLERS)}), got {bad}")
    with open(earlier, newline="") as f:
        old = [_typed(r) for r in csv.DictReader(f) if r.get("task") == task]
    if not old:
        raise ParameterError(f"{earlier} holds no {task} episodes")
    kept = [r for r in old if r["controller"] not in rerun]
    speeds = sorted({r["speed_kmh"] for r in old})
    n_seeds = max(r["seed"] for r in old) + 1
    reps = bootstrap_reps if bootstrap_reps is not None else BOOTSTRAP_REPS["full"]
    controllers, seen = [], set()
    classic = list(CLASSIC_CONTROLLERS)
    for c in classic:
        controllers.append((c, c, c, None, ""))
        seen.add(c)
    for r in kept:
        if r["controller"] not in seen:
            seen.add(r["controller"])
            controllers.append((r["controller"], r["controller"], r["group"], r.get("train_seed"),
                                r.get("model_sha256") or ""))
    new_rows, timings = _run_episodes([(c, c, c, None, "") for c in rerun], speeds, n_seeds, progress, task, None)
    for r in kept:
        r["reused"] = True
        if not r.get("env_sha256"):   # a file from before the hash columns: the classic jobs' hashes are computable,
            # a learned job's depends on its model's own env settings (its file may not be here): never matched
            r["env_sha256"] = (env_sha256(env_settings(task, r["seed"]))
                               if r["controller"] in CLASSIC_CONTROLLERS else UNRECORDED_ENV_SHA256)
    rows = kept + new_rows
    present = {r["controller"] for r in rows}
    controllers = [c for c in controllers if c[0] in present]
    classic = [c for c in classic if c in present]
    for label, *_ in controllers:
        timings.setdefault(label, 0.0)
    notes = [f"rescored: {', '.join(rerun)} rerun; every other job's episodes taken from {earlier} unchanged"]
    _write_benchmark(Path(out), rows, controllers, timings, notes, task, False, len(speeds), n_seeds, int(reps), classic)
    return Path(out)


def _write_benchmark(out: Path, rows: list[dict], controllers: list[tuple], timings: dict, notes: list[str], task: str,
                     quick: bool, n_speeds: int, n_seeds: int, reps: int, classic: list[str]) -> None:
    """Scores, aggregates, summary and figures of the episodes ``rows`` of ``controllers`` (label, spec, group, train
    seed, model hash) into ``out``, staged and moved in whole."""
    task_kwargs = task_env_kwargs(task)
    notes.append(_convergence_note(rows))
    _add_scores(rows)
    groups: dict[str, list[str]] = {}
    for label, _, group, _, _ in controllers:
        groups.setdefault(group, []).append(label)
    matrices, tasks, dropped = score_matrices(rows, groups)
    if dropped:
        notes.append(f"left out of the statistics (gap-pid did not cross, so no score scale): {dropped}")
    aggregates = aggregate_scores(matrices, reps=reps)
    if CEILING in groups:
        _add_ceiling_aggregates(rows, groups, tasks, aggregates, reps)
    learned = [g for g in groups if g not in classic]
    for group, probs in improvement_probabilities(matrices, learned, ANCHORS).items():
        aggregates[group]["probability_of_improvement"] = probs
    # every output is written into a staging folder beside --out, then moved in: a failure while writing
    # (a plot, a full disk) leaves no half set of files that looks finished
    out.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.", suffix=".partial"))
    try:
        # strict JSON: a non-finite figure (the median J / J_oracle of a controller failing most crossings) is null
        write_text_atomic(stage / "aggregates.json", dumps_strict(aggregates) + "\n")
        labels = [c[0] for c in controllers]
        group_of = {c[0]: c[2] for c in controllers}
        _write_csv(stage / "episodes.csv", rows)
        title = benchmark_title(task, quick, n_speeds, n_seeds)
        if task != "smooth":  # the task's settings in the summary's notes, not in every title
            defaults = smooth_defaults()
            notes.append(f"task {task}: " + ", ".join(f"{k}={v}" for k, v in task_kwargs.items()
                                                       if v != defaults.get(k)))
        _write_summary(stage / "summary.md", rows, labels, group_of, aggregates, timings, title, notes, classic)
        write_figures(stage, rows, labels, group_of, matrices, len(tasks), title, reps=min(reps, 2000))
        out.mkdir(parents=True, exist_ok=True)
        for item in sorted(stage.iterdir()):
            os.replace(item, out / item.name)
    except OSError as exc:  # a full disk: the error names the file in --out (every writer names its file)
        raise restaged_error(exc, stage, out) from exc
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def benchmark_title(task: str, quick: bool, n_speeds: int, n_seeds: int) -> str:
    """The title of the summary and the figures: the task by name and env id, the sweep's size (the task's
    settings go to the summary's notes: a title is one short line over a figure)."""
    size = f"{'quick' if quick else 'full'}: {n_speeds} speeds x {len(VEHICLES)} vehicles x {n_seeds} plant seed(s)"
    return size if task == "smooth" else f"{task} task ({TASK_ENV_IDS.get(task, task)}), {size}"


def write_figures(folder: Path, rows: list[dict], labels: list[str], group_of: dict, matrices: dict, n_tasks: int,
                  title: str, reps: int = 2000) -> list[str]:
    """The benchmark's figures into ``folder`` from its episodes (scores added: ``_add_scores``); the names of the
    files written. J, J / J_oracle and the deviations span decades (zn-pid's are ~1000x the others'): log axes."""
    plot_metric(folder / "cost.png", rows, labels, group_of, "cost", "worst J over plant seeds (log)",
                f"Ride-and-gap cost J per crossing ({title})", log=True)
    plot_metric(folder / "max_gap_dev.png", rows, labels, group_of, "max_gap_dev", "worst max |h - h0| / h0 (log)",
                f"Largest gap deviation ({title})", log=True)
    plot_metric(folder / "max_carriage_acc.png", rows, labels, group_of, "max_acc_carriage_g",
                "worst max carriage acceleration (g, log)", f"Largest carriage acceleration ({title})", log=True,
                limit=(COMFORT_G, f"{COMFORT_G:g} g comfort limit"))
    written = ["cost.png", "max_gap_dev.png", "max_carriage_acc.png"]
    if CEILING in group_of.values():
        plot_metric(folder / "j_over_oracle.png", rows, [c for c in labels if group_of[c] != CEILING], group_of,
                    "j_over_oracle", "worst J / J_oracle over plant seeds (log)",
                    f"Distance from the ceiling: J / J_oracle per crossing ({title})", log=True)
        written.append("j_over_oracle.png")
    plot_performance_profile(folder / "performance_profile.png", matrices,
                             f"Score distribution over runs x {n_tasks} tasks (s = J_gap-pid / J; 0 = failed)",
                             reps=reps)
    return written + ["performance_profile.png"]


def _convergence_note(rows: list[dict]) -> str:
    """The summary's count of episodes with a solver step that did not converge (column ``solver_converged``)."""
    bad = [r for r in rows if r.get("solver_converged") is False]
    unknown = sum(1 for r in rows if r.get("solver_converged") is None)
    if unknown == len(rows):
        return "solver convergence not recorded (episodes from a file without the solver_converged column)"
    text = (f"solver: every step of the {len(rows) - unknown} episodes converged" if not bad else
            f"solver: {len(bad)} of {len(rows) - unknown} episodes had a step that did not converge "
            f"(solver_converged False in episodes.csv): "
            + ", ".join(sorted({f"{r['controller']} {r['vehicle']} {r['speed_kmh']:g} km/h" for r in bad})[:5])
            + (", ..." if len(bad) > 5 else ""))
    return text + (f"; {unknown} episodes do not say (reused from a file without the column)" if unknown else "")


#: every file a benchmark writes into --out
OUTPUT_FILES = ("aggregates.json", "episodes.csv", "summary.md", "cost.png", "max_gap_dev.png",
                "max_carriage_acc.png", "j_over_oracle.png", "performance_profile.png")


def _refuse_inputs_as_outputs(out: Path, runs, sweeps, reuse) -> None:
    """No output may replace an input (a model's files, a sweep index); ``--reuse DIR/episodes.csv`` with ``--out
    DIR`` is the one exception: it is read in full before any episode and replaced only at the end, atomically (the
    way a model is added to a benchmark in place)."""
    inputs = [(f"--model {run.label}", f) for run in runs for _, f in model_files(run.path)]
    inputs += [("--sweep", Path(d) / "sweep.json") for d in sweeps]
    outputs = [("--out", out / name) for name in OUTPUT_FILES]
    if reuse is not None:
        target = out / "episodes.csv"
        in_place = Path(reuse).is_file() and target.is_file() and os.path.samefile(reuse, target)
        if not in_place:
            inputs.append(("--reuse", Path(reuse)))
    refuse_output_is_input(outputs, inputs)


def _run_episodes(controllers, speeds, n_seeds: int, progress: bool, task: str = "smooth", earlier=None):
    from .progress import Progress, unit_weight

    rows, timings = [], {}
    jobs = [(c, seed) for c in controllers for seed in range(n_seeds)]
    # one bar step per vehicle of a job (evaluate batches per vehicle anyway), the phase and an ETA weighted by
    # the controllers' costs shown beside it and redrawn every second (agents.benchmark.progress)
    units = [(c[0], unit_weight(c[0], c[1])) for c, _ in jobs for _ in VEHICLES]
    with Progress(units, enabled=progress) as bar:
        unit = 0
        for (label, spec, group, train_seed, model_hash), seed in jobs:
            bar.start(unit, f"{label} plant seed {seed}")
            start = time.perf_counter()
            # the task's settings over the policy's own, the plant's over both (maglev_env.tasks)
            kwargs = env_settings(task, seed, policy_env_kwargs(spec) if spec.endswith(".zip") else {})
            env_hash = env_sha256(kwargs)
            episodes = earlier.episodes(label, model_hash, seed, env_hash, VEHICLES, speeds) if earlier else None
            reused = episodes is not None
            if reused:
                for _ in VEHICLES:
                    bar.done()
                unit += len(VEHICLES)
            else:
                episodes = []
                for vehicle in VEHICLES:
                    bar.start(unit, f"{label} plant seed {seed} {vehicle}")
                    part, _ = evaluate(spec, [vehicle], speeds, seeds=(seed,), env_kwargs=kwargs, task=task)
                    episodes.extend(part)
                    bar.done()
                    unit += 1
            timings[label] = timings.get(label, 0.0) + time.perf_counter() - start
            for e in episodes:
                e.update(controller=label, group=group, train_seed=train_seed, on_grid=e["speed_kmh"] in GRID_KMH,
                         reused=reused, model_sha256=model_hash, env_sha256=env_hash)
            rows.extend(episodes)
    return rows, timings


def _add_scores(rows: list[dict]) -> None:
    """Each episode's score against gap-pid and, where the ceiling ran, J / J_oracle, the ceiling score
    J_oracle / J and the share of gap-pid's distance to the ceiling that it closed (``ceiling_metrics``)."""
    key = lambda r: (r["vehicle"], r["speed_kmh"], r["seed"])
    ref = {key(r): r["cost"] for r in rows if r["controller"] == REFERENCE_CONTROLLER}
    ceiling = {key(r): r["cost"] for r in rows if r["controller"] == CEILING}
    for r in rows:
        r["score"] = score(r["cost"], ref[key(r)])
        if ceiling:
            j_or = ceiling[key(r)]
            r["j_over_oracle"] = r["cost"] / j_or if math.isfinite(j_or) and j_or > 0 else math.nan
            r["ceiling_score"], r["gap_closed"] = ceiling_metrics(r["cost"], ref[key(r)], j_or)


def _add_ceiling_aggregates(rows, groups, tasks, aggregates, reps: int) -> None:
    """Per group beside its score: IQM [95 % CI] of the ceiling score and of the gap closed, and the median and
    worst J / J_oracle over its episodes (``aggregates[group]["ceiling"]``)."""
    rivals = {g: labels for g, labels in groups.items() if g != CEILING}
    for name in ("ceiling_score", "gap_closed"):
        matrices = metric_matrices(rows, rivals, name, tasks)
        if not all(m.size for m in matrices.values()):
            continue
        for group, agg in aggregate_scores(matrices, reps=reps, name=name).items():
            entry = aggregates[group].setdefault("ceiling", {})
            entry[f"iqm_{name}"], entry[f"ci95_{name}"] = agg[f"iqm_{name}"], agg[f"ci95_{name}"]
            entry["n_tasks"] = agg["n_tasks"]
    for group, labels in rivals.items():
        ratios = [r["j_over_oracle"] for r in rows if r["controller"] in labels and not math.isnan(r["j_over_oracle"])]
        if ratios and "ceiling" in aggregates[group]:
            finite = [x for x in ratios if math.isfinite(x)]
            aggregates[group]["ceiling"]["median_j_over_oracle"] = float(np.median(ratios)) if finite else None
            aggregates[group]["ceiling"]["worst_j_over_oracle"] = max(finite) if len(finite) == len(ratios) else None
