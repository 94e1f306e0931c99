"""What a sweep leaves behind: ``DIR/sweep.json`` (every trial, read by the benchmark; model paths relative to DIR) and
``DIR/best_<algo>.yaml`` (the best hpo trial's configuration in the RL Zoo format)."""
from __future__ import annotations

import json
from pathlib import Path

import yaml

from maglev_env import ENV_ID
from maglev_env.yaml_safe import safe_load

from ..common.files import (
    recorded_path,
    resolve_recorded_path,
    strict_json_data,
    write_json_atomic,
    write_text_atomic,
)
from .objective import _base_config
from .storage import trial_seed


def write_summary(study, spec: dict) -> dict:
    """DIR/sweep.json: the study, its mode and every trial (keys read by the benchmark)."""
    trials = []
    for t in study.get_trials(deepcopy=False):
        trials.append({"number": t.number, "state": t.state.name, "seed": trial_seed(t),
                       "params": t.user_attrs.get("hyperparams", {}),
                       # relative to DIR (the study keeps the absolute path): a moved or copied folder still works
                       "model_path": (recorded_path(t.user_attrs["model_path"], spec["out"])
                                      if t.user_attrs.get("model_path") else t.user_attrs.get("model_path")),
                       "train_time_s": t.user_attrs.get("train_time_s"), "metrics": t.user_attrs.get("metrics", {}),
                       "value": t.value, "objective": t.user_attrs.get("objective"), "host": t.user_attrs.get("host"),
                       **({"duplicate_of": t.user_attrs["duplicate_of"]} if "duplicate_of" in t.user_attrs else {})})
    summary = {"study": study.study_name, "algo": spec["algo"], "mode": spec["mode"], "trials": trials}
    write_json_atomic(Path(spec["out"]) / "sweep.json", summary)  # strict JSON: a failed value is null
    return strict_json_data(summary)


def write_best_config(study, spec: dict) -> Path | None:
    """DIR/best_<algo>.yaml: the best complete trial's configuration (RL Zoo format), or None if none."""
    from optuna.trial import TrialState

    complete = [t for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)) if t.value is not None]
    if not complete:
        return None
    best = min(complete, key=lambda t: t.value)
    source = Path(spec["out"]) / f"trial_{best.number}" / "config.yaml"
    with open(source, encoding="utf-8") as handle:
        data = safe_load(handle)
    if spec.get("n_envs"):  # a --n-envs override (small runs) is not part of the searched configuration
        base_hp, _ = _base_config(spec["config"], spec["algo"])
        data[ENV_ID]["n_envs"] = base_hp.get("n_envs", data[ENV_ID]["n_envs"])
    path = Path(spec["out"]) / f"best_{spec['algo']}.yaml"
    header = (f"# best of study {study.study_name!r}: trial {best.number}, value {best.value:.6g} "
              f"({best.user_attrs.get('objective')}), from maglev sweep\n")
    write_text_atomic(path, header + yaml.safe_dump(data, sort_keys=False))
    return path


def complete_models(sweep_json: str | Path) -> list[dict]:
    """The COMPLETE trials of a DIR/sweep.json (seed, model_path, value, metrics...), by trial number: what a
    benchmark over N training runs needs; ``model_path`` resolved (``resolve_recorded_path``: relative to DIR, or
    an older absolute path found again under a moved DIR)."""
    with open(sweep_json, encoding="utf-8") as handle:
        data = json.load(handle)
    folder = Path(sweep_json).parent
    return [{**t, "model_path": str(resolve_recorded_path(t["model_path"], folder)) if t.get("model_path") else
             t.get("model_path")} for t in data["trials"] if t["state"] == "COMPLETE"]
