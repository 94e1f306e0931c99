"""Benchmark statistics as the field does them (Agarwal et al. 2021, "Deep RL at the edge of the statistical
precipice"), with the ``rliable`` library: scores normalised by gap-pid, interquartile mean (IQM) over runs x
tasks with a stratified-bootstrap 95 % confidence interval, performance profiles and the probability of
improvement.

* A task is one (vehicle, speed). A run is one trained model (one training seed or sweep trial); a classic
  controller is deterministic and counts as one run.
* Score of a run on a task: the mean over the evaluation episodes of that task (the nominal plant and the
  randomised plants, seeds 0..S-1) of s = J_gap-pid / J (``agents.evaluation.cost.score``; the reference episode is
  gap-pid on the same vehicle, speed and plant seed): 1 = as good as gap-pid, higher is better, 0 for a failed
  crossing. A task on which gap-pid itself failed has no scale and is left out (``score_matrices`` says which).
* Every bootstrap starts from the seed BOOTSTRAP_SEED, afresh per controller, so a controller's interval
  depends only on its own scores and the same inputs give the same output (see ``_interval`` for how).
* The probability of improvement P(X > Y) (Mann-Whitney U per task, averaged over tasks) is a point
  estimate: rliable's bootstrap of it costs minutes per pair of controllers on two cores, more than the whole
  benchmark.
"""
from __future__ import annotations

import math
import warnings
from collections import defaultdict
from collections.abc import Mapping, Sequence

import numpy as np

from maglev_env.files import savefig_atomic
from maglev_env.params import ParameterError

from ..controllers import ANCHOR_CONTROLLERS, CEILING_CONTROLLER
from ..evaluation.cost import REFERENCE_CONTROLLER, score

BOOTSTRAP_SEED = 0
ANCHORS = ANCHOR_CONTROLLERS  # the baselines of the probability of improvement (the registry's anchor records)
CONFIDENCE = 0.95


def _rliable():
    """rliable's library and metrics modules (imported lazily: they pull in arch, pandas and seaborn)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            from rliable import library, metrics
    except ImportError as exc:  # arch < 8 (rliable's pin) does not import with pandas >= 3
        raise ImportError(f"the benchmark statistics need rliable (pip install rliable 'pandas<3'): {exc}") from exc
    return library, metrics


def score_matrices(rows: Sequence[dict], runs: Mapping[str, Sequence[str]],
                   reference: str = REFERENCE_CONTROLLER) -> tuple[dict[str, np.ndarray], list[tuple], list[tuple]]:
    """Score matrices (n_runs x n_tasks) per controller group.

    ``rows``: episodes with ``controller`` (the run's label), ``vehicle``, ``speed_kmh``, ``seed`` and ``cost``
    (J, inf for a failed crossing). ``runs``: group name -> the labels of its runs. Returns the matrices, the
    tasks (vehicle, speed_kmh) of their columns, sorted, and the tasks left out because the reference failed.
    """
    ref_cost = {(r["vehicle"], r["speed_kmh"], r["seed"]): r["cost"] for r in rows if r["controller"] == reference}
    if not ref_cost:
        raise ParameterError(f"reference controller {reference!r} has no episodes: scores need it")
    per_run: dict[str, dict[tuple, list[float]]] = defaultdict(lambda: defaultdict(list))
    for r in rows:
        key = (r["vehicle"], r["speed_kmh"], r["seed"])
        if key not in ref_cost:
            raise ParameterError(f"episode {key} of {r['controller']!r} has no {reference} episode to be scored against")
        per_run[r["controller"]][key[:2]].append(score(r["cost"], ref_cost[key]))
    all_tasks = sorted({k[:2] for k in ref_cost})
    dropped = [t for t in all_tasks if any(not math.isfinite(c) for k, c in ref_cost.items() if k[:2] == t)]
    tasks = [t for t in all_tasks if t not in dropped]
    matrices = {}
    for group, labels in runs.items():
        if not labels:
            raise ParameterError(f"controller group {group!r} has no runs")
        missing = [label for label in labels if label not in per_run]
        if missing:
            raise ParameterError(f"controller group {group!r}: no episodes for run(s) {missing}")
        matrices[group] = np.array([[np.mean(per_run[label][t]) for t in tasks] for label in labels], dtype=float)
    return matrices, tasks, dropped


CEILING = CEILING_CONTROLLER  # the privileged, clairvoyant ceiling (the registry's privileged benchmark record)
GAP_CLOSED_FLOOR = -1.0  # a failed crossing, or one worse than gap-pid by more than gap-pid's distance to the ceiling


def ceiling_metrics(cost: float, reference_cost: float, ceiling_cost: float) -> tuple[float, float]:
    """(ceiling score J_oracle / J, gap closed c = (J_gap-pid - J) / (J_gap-pid - J_oracle)) of one episode.

    The ceiling score is 1 at the ceiling, 0 for a failed crossing; c is 1 at the ceiling, 0 at gap-pid, floored at
    ``GAP_CLOSED_FLOOR`` (a failed crossing). NaN where the reference or the ceiling failed, or where gap-pid is
    already at the ceiling (no gap to close).
    """
    if not (math.isfinite(reference_cost) and math.isfinite(ceiling_cost)):
        return math.nan, math.nan
    ceiling_score = 0.0 if math.isinf(cost) else (math.inf if cost == 0.0 else ceiling_cost / cost)
    room = reference_cost - ceiling_cost
    if room <= 0.0:
        return ceiling_score, math.nan
    closed = GAP_CLOSED_FLOOR if math.isinf(cost) else max((reference_cost - cost) / room, GAP_CLOSED_FLOOR)
    return ceiling_score, closed


def metric_matrices(rows: Sequence[dict], runs: Mapping[str, Sequence[str]], key: str,
                    tasks: Sequence[tuple]) -> dict[str, np.ndarray]:
    """Matrices (n_runs x n_tasks) of the per-episode value ``key`` (mean over plant seeds) on ``tasks``; a task
    whose value is NaN for any episode (no ceiling or reference there) is left out of every matrix."""
    per_run: dict[str, dict[tuple, list[float]]] = defaultdict(lambda: defaultdict(list))
    for r in rows:
        per_run[r["controller"]][(r["vehicle"], r["speed_kmh"])].append(float(r[key]))
    usable = [t for t in tasks if not any(math.isnan(v) for label in per_run for v in per_run[label].get(t, []))]
    return {group: np.array([[np.mean(per_run[label][t]) for t in usable] for label in labels], dtype=float)
            for group, labels in runs.items()}


def _iqm(scores: np.ndarray) -> np.ndarray:
    _, metrics = _rliable()
    return np.array([metrics.aggregate_iqm(scores)])


def _interval(scores, func, reps: int):
    """Point estimate and (lo, hi) of ``func`` by rliable's stratified bootstrap, seeded per call."""
    library, _ = _rliable()
    # rliable 1.2's StratifiedBootstrap draws its resamples from numpy's global generator (update_indices calls
    # np.random.choice) whatever random_state says: seed that one for the call, and give the caller's back
    saved = np.random.get_state()
    np.random.seed(BOOTSTRAP_SEED)
    try:
        with warnings.catch_warnings():
            # arch (under rliable) deprecates the RandomState that rliable passes it; the numbers are the same
            warnings.simplefilter("ignore", FutureWarning)
            point, interval = library.get_interval_estimates(
                {"x": scores}, func, reps=reps, confidence_interval_size=CONFIDENCE,
                random_state=np.random.RandomState(BOOTSTRAP_SEED))
    finally:
        np.random.set_state(saved)
    return point["x"], interval["x"]


def aggregate_scores(matrices: Mapping[str, np.ndarray], reps: int = 10_000, name: str = "score") -> dict[str, dict]:
    """{group: {"iqm_<name>", "ci95"/"ci95_<name>": [lo, hi], "n_runs", "n_tasks", "bootstrap_reps",
    "bootstrap_seed"}} (the score's interval is ``ci95``, another metric's ``ci95_<name>``)."""
    if int(reps) < 1:
        raise ParameterError(f"bootstrap reps must be >= 1, got {reps}")
    out = {}
    ci_key = "ci95" if name == "score" else f"ci95_{name}"
    for group, scores in matrices.items():
        scores = _check_matrix(group, scores)
        point, interval = _interval(scores, _iqm, int(reps))
        out[group] = {f"iqm_{name}": float(point[0]), ci_key: [float(interval[0][0]), float(interval[1][0])],
                      "n_runs": int(scores.shape[0]), "n_tasks": int(scores.shape[1]),
                      "bootstrap_reps": int(reps), "bootstrap_seed": BOOTSTRAP_SEED}
    return out


def improvement_probabilities(matrices: Mapping[str, np.ndarray], learned: Sequence[str],
                              baselines: Sequence[str]) -> dict[str, dict[str, float]]:
    """{learned group: {baseline: P(learned > baseline)}} (rliable.metrics.probability_of_improvement).

    Baselines missing from ``matrices`` (lqr when it is not available) are skipped.
    """
    _, metrics = _rliable()
    out: dict[str, dict[str, float]] = {}
    for x in learned:
        sx = _check_matrix(x, matrices[x])
        out[x] = {}
        for y in baselines:
            if y in matrices and y != x:
                sy = _check_matrix(y, matrices[y])
                out[x][y] = float(metrics.probability_of_improvement(sx, sy))
    return out


def performance_profiles(matrices: Mapping[str, np.ndarray], tau: np.ndarray, reps: int = 2000):
    """Score distributions (fraction of runs x tasks with score > tau) with stratified-bootstrap 95 % bands:
    rliable's ``create_performance_profile``, but with the seeded random state (it takes none)."""
    library, _ = _rliable()
    profiles, cis = {}, {}
    for group, scores in matrices.items():
        scores = _check_matrix(group, scores)
        if scores.shape[0] == 1:  # one run: every stratified resample is the run itself, the band has no width
            profiles[group] = library.score_distributions(scores, tau)
            cis[group] = np.stack([profiles[group], profiles[group]])
        else:
            profiles[group], cis[group] = _interval(scores, lambda s: library.score_distributions(s, tau), int(reps))
    return profiles, cis


def plot_performance_profile(path, matrices: Mapping[str, np.ndarray], title: str, reps: int = 2000) -> None:
    """``performance_profile.png``: the score distributions (rliable's performance profiles with their
    stratified-bootstrap 95 % bands), the gap-pid level (s = 1) marked; methods named, coloured and styled as in
    the per-speed plots (``plots.method_styles``: curves that coincide stay visible), the legend outside."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .plots import method_name, method_styles, pooled_legend_title

    finite = np.concatenate([m[np.isfinite(m) & (m > 0)].ravel() for m in matrices.values()] + [np.array([1.0])])
    # scores span decades (zn-pid ~ 1e-3, gap-pid 1): a log axis; a failed crossing (s = 0) is never > tau
    tau = np.geomspace(min(0.5 * float(finite.min()), 0.1), max(1.5, 1.1 * float(finite.max())), 241)
    profiles, cis = performance_profiles(matrices, tau, reps)
    styles = method_styles(matrices)
    fig, ax = plt.subplots(figsize=(9.5, 4.5))
    for group, scores in matrices.items():
        style = {**styles[group], "markevery": (list(matrices).index(group) * 7 % 24, 24)}
        ax.plot(tau, profiles[group], label=method_name(group, scores.shape[0]), **style)
        ax.fill_between(tau, cis[group][0], cis[group][1], color=style["color"], alpha=0.15, lw=0)
    ax.set_xscale("log")
    ax.axvline(1.0, color="0.4", ls=":", lw=1)
    ax.set_xlabel(r"score $\tau$ (s = J$_{gap-pid}$ / J)")
    ax.set_ylabel(r"fraction of runs x tasks with s > $\tau$")
    ax.set_ylim(-0.03, 1.03)
    ax.grid(alpha=0.3)
    ax.set_title(title, fontsize=11)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False, title_fontsize=7,
              title=pooled_legend_title({g: m.shape[0] for g, m in matrices.items()}))
    try:
        savefig_atomic(fig, path, dpi=120, bbox_inches="tight")  # an error names the file
    finally:
        plt.close(fig)


def _check_matrix(group: str, scores) -> np.ndarray:
    scores = np.asarray(scores, dtype=float)
    if scores.ndim != 2 or scores.shape[0] < 1 or scores.shape[1] < 1:
        raise ParameterError(f"scores of {group!r} must be a (n_runs >= 1) x (n_tasks >= 1) matrix, "
                             f"got shape {scores.shape}")
    if np.isnan(scores).any():
        raise ParameterError(f"scores of {group!r} contain NaN (a task whose reference failed was not left out)")
    return scores
