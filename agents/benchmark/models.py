"""Which learned models a benchmark runs, how they are grouped into training runs of one algorithm, and
the distinct label each carries in tables and plots.

Sources: ``--model PATH.zip`` (repeatable), ``--sweep DIR`` (the trials of a ``maglev sweep``, read from
``DIR/sweep.json`` = {"study", "algo", "mode", "trials": [{"number", "state", "seed", "params", "model_path",
"train_time_s", "metrics", "value"}]}: the COMPLETE trials with a model) and the policies shipped in
``agents/pretrained/`` (the default when neither is given). A model's algorithm comes from the ``<stem>.json``
that ``maglev train`` writes beside it (the sweep's "algo" for sweep trials); models of one algorithm are the
runs of that algorithm in the statistics (``agents.benchmark.aggregates``); a residual policy's group also names its base
("ppo+lqr").
"""
from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from maglev_env.params import ParameterError

from ..common.files import resolve_recorded_path
from ..policies import policy_metadata
from ..policies.bundle import model_files

PRETRAINED_DIR = Path(__file__).resolve().parents[1] / "pretrained"  # agents/pretrained
GENERIC_STEMS = ("best_model", "final_model")  # names maglev train gives every run: the folder says which run


@dataclass(frozen=True)
class ModelRun:
    """One trained model: ``path`` (.zip), ``group`` (its algorithm), ``label`` (distinct), ``seed`` (or None),
    ``sha256`` (``model_sha256``: what the model IS, for ``--reuse``; "" = not computed)."""

    path: Path
    group: str
    label: str
    seed: int | None = None
    sha256: str = ""


def model_sha256(path: str | Path) -> str:
    """SHA-256 of the model's files (``model_files``: the zip, its metadata and statistics), each fed as its role,
    its length and its bytes: the identity of a model in ``--reuse`` (a label says where a model is, not what)."""
    digest = hashlib.sha256()
    for role, file in model_files(path):
        try:
            data = file.read_bytes()
        except OSError as exc:
            raise ParameterError(f"model: cannot read {file}: {exc.strerror or exc}") from None
        digest.update(f"{role}\0{len(data)}\0".encode())
        digest.update(data)
    return digest.hexdigest()


def shipped_models(task: str | None = None) -> list[Path]:
    """The policies in ``agents/pretrained/``; with ``task``, those a benchmark of that task runs: a policy trained
    for a rough task (its JSON's ``env_id``, e.g. the memory policy of MaglevTwoSpanRough-v1) only on that task,
    one trained on the smooth task on every task (its transfer is part of the rough benchmark)."""
    paths = sorted(PRETRAINED_DIR.glob("*.zip"))
    if task is None:
        return paths
    from maglev_env.tasks import get_task

    smooth, own = get_task("smooth").env_id, get_task(task).env_id
    return [p for p in paths if _env_id_of(p, smooth) in (smooth, own)]


def _env_id_of(path: Path, default: str) -> str:
    """The env id a model's JSON names (``default`` without one: the model's loader reports a bad JSON)."""
    try:
        return str(json.loads(path.with_suffix(".json").read_text()).get("env_id", default))
    except (OSError, ValueError):
        return default


def path_labels(paths: Sequence[Path]) -> list[str]:
    """Shortest trailing path parts (without .zip) that tell each model from the others: runs/a/best_model.zip
    and runs/b/best_model.zip become "a" and "b" (a generic stem is named by its folder), x/sac.zip and
    y/sac.zip "x/sac" and "y/sac", while a unique stem stays alone ("ppo_maglev")."""
    parts = [list(Path(p).with_suffix("").parts) for p in paths]

    def label(k: int, p: list[str]) -> str:
        if k == 1 and p[-1] in GENERIC_STEMS and len(p) > 1:
            return p[-2]
        return "/".join(p[-k:])

    depth = [1] * len(parts)
    while True:
        labels = [label(k, p) for k, p in zip(depth, parts)]
        clash = [i for i, lab in enumerate(labels) if labels.count(lab) > 1]
        if not clash:
            return labels
        if all(depth[i] >= len(parts[i]) for i in clash):
            raise ParameterError(f"model: the same file is given twice in {[str(p) for p in paths]}")
        for i in clash:  # only the clashing labels grow, one folder at a time
            depth[i] = min(depth[i] + 1, len(parts[i]))


def _group_of(path: Path, algo: str | None = None) -> str:
    """The model's group in the statistics: its algorithm, and for a residual policy (agents/policies/residual.py) its base
    too ("ppo+lqr"): a residual policy and a plain one of the same algorithm are different methods."""
    meta = policy_metadata(path)
    algo = algo or str(meta["algo"])
    residual = meta.get("residual")
    group = f"{algo}+{residual['base']}" if isinstance(residual, dict) and residual.get("base") else algo
    if isinstance(meta.get("method"), str):  # e.g. "distill" (agents/training/distill.py): another method
        group = f"{meta['method']}:{group}"
    if meta.get("env_kwargs", {}).get("privileged_obs"):  # it reads privileged channels: marked as such
        group += " (privileged)"
    return group


def _seed_beside(path: Path) -> int | None:
    """The training seed from ``training_time.json`` in the model's folder (written by maglev train), if any."""
    info = path.parent / "training_time.json"
    if info.is_file():
        try:
            seed = json.loads(info.read_text()).get("seed")
            return int(seed) if seed is not None else None
        except (ValueError, TypeError):
            return None
    return None


def sweep_models(sweep_dir: str | Path) -> list[ModelRun]:
    """The COMPLETE trials of ``DIR/sweep.json`` that have a model file, grouped by the sweep's algorithm."""
    sweep_dir = Path(sweep_dir)
    index = sweep_dir / "sweep.json"
    if not index.is_file():
        raise ParameterError(f"sweep: no {index} (written by maglev sweep when it ends)")
    try:
        data = json.loads(index.read_text())
        algo, trials = str(data["algo"]), list(data["trials"])
    except (ValueError, KeyError, TypeError) as exc:
        raise ParameterError(f"sweep: {index} is not a sweep index ({{'algo', 'trials': [...]}}): {exc}") from None
    runs = []
    for trial in trials:
        if trial.get("state") != "COMPLETE" or not trial.get("model_path"):
            continue
        path = resolve_recorded_path(trial["model_path"], sweep_dir)  # relative to DIR; an old absolute one too
        if not path.is_file():
            raise ParameterError(f"sweep: trial {trial.get('number')} of {index}: no model file {str(path)!r}")
        seed = trial.get("seed")
        label = f"{sweep_dir.name}/trial{trial.get('number')}" + (f"_seed{seed}" if seed is not None else "")
        runs.append(ModelRun(path, _group_of(path, algo), label, int(seed) if seed is not None else None,
                             model_sha256(path)))
    if not runs:
        raise ParameterError(f"sweep: {index} lists no COMPLETE trial with a model")
    return runs


def collect_models(models: Sequence[str | Path] = (), sweeps: Sequence[str | Path] = (),
                   with_shipped: bool | None = None, task: str | None = None) -> list[ModelRun]:
    """Every model to benchmark, with distinct labels; ``with_shipped`` None = only when nothing else is given;
    ``task``: the shipped ones that task runs (``shipped_models``)."""
    paths = [Path(m) for m in models]
    for m in paths:
        if not m.is_file():
            raise ParameterError(f"model: no file {str(m)!r}")
        if m.suffix != ".zip":
            raise ParameterError(f"model: expected a .zip written by maglev train, got {str(m)!r}")
    from_sweeps = [run for d in sweeps for run in sweep_models(d)]
    if with_shipped or (with_shipped is None and not paths and not from_sweeps):
        paths = shipped_models(task) + paths
    resolved = [p.resolve() for p in paths] + [r.path.resolve() for r in from_sweeps]
    if len(set(resolved)) != len(resolved):
        raise ParameterError("model: the same model file is given twice (--model, --sweep or the shipped ones)")
    runs = [ModelRun(p, _group_of(p), label, _seed_beside(p), model_sha256(p))
            for p, label in zip(paths, path_labels(paths))]
    runs += from_sweeps
    seen: dict[str, int] = {}
    out = []
    for run in runs:  # a --model label may equal a sweep trial's: number the repeats
        n = seen.get(run.label, 0) + 1
        seen[run.label] = n
        out.append(run if n == 1 else ModelRun(run.path, run.group, f"{run.label}#{n}", run.seed, run.sha256))
    return out
