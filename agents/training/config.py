"""An algorithm configuration: RL-Zoo-format YAML keyed by env id plus a ``maglev_train`` section, read and every
key validated before anything is built or written.

Unknown keys are checked against the SB3 class's ``__init__``; wrong types are refused (``n_envs: 2.7`` is not
truncated); ``policy_kwargs``/``normalize`` strings are parsed with ``ast`` (literals, ``dict(...)`` and
``nn.<Module>`` names only, never ``eval``); YAML syntax errors name the file, line and problem. Each failure
raises :class:`agents.common.errors.ConfigError` with one line naming the file and key.
"""
from __future__ import annotations

import ast
import inspect
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from maglev_env import ENV_ID
from maglev_env.messages import yaml_problem
from maglev_env.params import CONFIG_DIR, ParameterError, speed_m_s
from maglev_env.yaml_safe import safe_load

from ..common.errors import ConfigError
from ..policies import ResidualSpec, algo_class

# keys of the zoo's format that maglev train reads itself (the rest go to the SB3 class)
ZOO_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "env_kwargs", "policy_kwargs", "noise_type", "noise_std")
# SB3 __init__ arguments that train() sets itself and a config may not
_RESERVED = {"self", "policy", "env", "seed", "device", "verbose", "tensorboard_log", "policy_kwargs",
             "_init_setup_model", "action_noise"}
EXTRA_KEYS = ("eval_speeds_kmh", "eval_freq_steps", "checkpoint_freq_steps", "residual")
REQUIRED_EXTRA_KEYS = ("eval_speeds_kmh", "eval_freq_steps", "checkpoint_freq_steps")  # the YAML is their one source
MAX_ENVS = 1024
_RANGES = {  # (low, high, low_open): values SB3 would accept and then train nonsense with, or crash on later
    "learning_rate": (0.0, None, True), "gamma": (0.0, 1.0, False), "gae_lambda": (0.0, 1.0, False),
    "tau": (0.0, 1.0, True), "n_steps": (1, None, False), "batch_size": (1, None, False),
    "n_epochs": (1, None, False), "buffer_size": (1, None, False), "learning_starts": (0, None, False),
    "max_grad_norm": (0.0, None, True), "vf_coef": (0.0, None, False), "clip_range": (0.0, None, True),
    "policy_delay": (1, None, False), "target_update_interval": (1, None, False),
}
#: the configuration ``maglev train --algo A`` (and ``maglev sweep``) trains without ``--config``: each algorithm's
#: best documented recipe. PPO: the plain policy from scratch (5 ms control period, reward weights 5, 6 M steps;
#: docs/learning.md); configs/ppo.yaml is the earlier 1 kHz recipe it superseded, kept for the record.
#: SAC and TD3 have one recipe each (configs/sac.yaml, configs/td3.yaml).
DEFAULT_CONFIGS = {"ppo": "ppo_plain_scratch.yaml", "sac": "sac.yaml", "td3": "td3.yaml"}
MAX_TIMESTEPS = 10 ** 12  # beyond any run here (SB3 counts steps in int64; 1e12 steps are ~30 years at 1k/s)


def default_config_path(algo: str) -> Path:
    """The shipped configuration of ``algo`` used without ``--config`` (``DEFAULT_CONFIGS``)."""
    try:
        return CONFIG_DIR / DEFAULT_CONFIGS[algo]
    except KeyError:
        raise ParameterError(f"algo must be one of {', '.join(DEFAULT_CONFIGS)}, got {algo!r}") from None


# ---- the configuration ----------------------------------------------------------------------------------------
def load_hyperparams(path: str | Path, env_id: str = ENV_ID) -> tuple[dict, dict]:
    """(zoo hyperparameters for ``env_id``, maglev_train extras) from a YAML file; ConfigError if unreadable."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"config: no file {str(path)!r}")
    try:
        with open(path, encoding="utf-8") as handle:
            data = safe_load(handle) or {}  # duplicate keys refused
    except yaml.YAMLError as exc:
        raise ConfigError(f"config {path}: {yaml_problem(exc)}") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"config {path}: cannot read it: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"config {path}: expected a mapping keyed by env id ({env_id}), got {type(data).__name__}")
    if env_id not in data:
        raise ConfigError(f"config {path} has no section {env_id!r}")
    hp, extra = data[env_id], data.get("maglev_train", {}) or {}
    for name, section in ((env_id, hp), ("maglev_train", extra)):
        if not isinstance(section, dict):
            raise ConfigError(f"config {path}: section {name!r} must be a mapping, got {type(section).__name__}")
    return dict(hp), dict(extra)


def safe_literal(text: str, key: str, source: str | Path) -> Any:
    """Evaluate a zoo-style expression string (``"dict(net_arch=[64, 64])"``) without ``eval``.

    Allowed: Python literals, lists/tuples/dicts, ``dict(k=v, ...)`` and ``nn.<Module>`` (``th.nn``/``torch.nn``)
    class names such as ``nn.ReLU``; anything else raises ConfigError naming ``key``.
    """
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ConfigError(f"config {source}: {key} {text!r} does not parse: {exc.msg}") from None

    def refuse(node: ast.AST):
        raise ConfigError(f"config {source}: {key}: {ast.unparse(node)!r} is not allowed (only literals, "
                          f"dict(...), lists and nn.<Module> names)")

    def value(node: ast.AST) -> Any:
        if isinstance(node, ast.Constant):
            return node.value
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)) \
                and isinstance(node.operand, ast.Constant) and isinstance(node.operand.value, (int, float)):
            return -node.operand.value if isinstance(node.op, ast.USub) else node.operand.value
        if isinstance(node, ast.List):
            return [value(e) for e in node.elts]
        if isinstance(node, ast.Tuple):
            return tuple(value(e) for e in node.elts)
        if isinstance(node, ast.Dict):
            if any(k is None for k in node.keys):
                refuse(node)
            return {value(k): value(v) for k, v in zip(node.keys, node.values)}
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict" \
                and not node.args and all(kw.arg is not None for kw in node.keywords):
            return {kw.arg: value(kw.value) for kw in node.keywords}
        if isinstance(node, ast.Attribute):
            dotted = ast.unparse(node)
            for prefix in ("nn.", "th.nn.", "torch.nn."):
                if dotted.startswith(prefix) and dotted.count(".") == prefix.count("."):
                    import torch

                    cls = getattr(torch.nn, dotted[len(prefix):], None)
                    if isinstance(cls, type) and issubclass(cls, torch.nn.Module):
                        return cls
        refuse(node)

    return value(tree.body)


def _is_int(value: Any) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool) or \
        isinstance(value, float) and value.is_integer()


def _is_real(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool) \
        and math.isfinite(float(value))


def _check_int(key: str, value: Any, source: Any, low: int | None = None, high: int | None = None) -> int:
    if not _is_int(value):
        raise ConfigError(f"config {source}: {key} must be a whole number, got {value!r}")
    value = int(value)
    if (low is not None and value < low) or (high is not None and value > high):
        bounds = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise ConfigError(f"config {source}: {key} must be {bounds}, got {value}")
    return value


def _check_value(key: str, value: Any, default: Any, source: Any) -> Any:
    """``value`` of algorithm argument ``key`` checked against the type of its SB3 default."""
    if key == "train_freq":
        if isinstance(value, (list, tuple)) and len(value) == 2 and value[1] in ("step", "episode"):
            return (_check_int("train_freq[0]", value[0], source, 1), value[1])
        return _check_int(key, value, source, 1)
    if key in ("ent_coef", "target_entropy") and isinstance(value, str):
        if not re.fullmatch(r"auto(_\d+(\.\d*)?(e-?\d+)?)?", value):
            raise ConfigError(f"config {source}: {key} must be a number, 'auto' or 'auto_<init>', got {value!r}")
        return value
    if key.endswith("_kwargs"):
        if value is not None and not isinstance(value, dict):
            raise ConfigError(f"config {source}: {key} must be a mapping, got {value!r}")
        return value
    if key.endswith("_class"):
        raise ConfigError(f"config {source}: {key} cannot be set from a config file")
    if value is None and default is None:
        return None
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"config {source}: {key} must be true or false, got {value!r}")
        return value
    if isinstance(default, int) and key not in ("learning_rate",):
        low, high, _ = _RANGES.get(key, (None, None, False))
        return _check_int(key, value, source, low)
    if isinstance(default, (float, str)) or default is None or key == "learning_rate":
        if not _is_real(value):
            raise ConfigError(f"config {source}: {key} must be a number, got {value!r}")
        value = float(value)
        low, high, low_open = _RANGES.get(key, (None, None, False))
        if low is not None and (value < low or (low_open and value == low)) or high is not None and value > high:
            bounds = (f"{'>' if low_open else '>='} {low}" if high is None
                      else f"in {'(' if low_open else '['}{low}, {high}]")
            raise ConfigError(f"config {source}: {key} must be {bounds}, got {value}")
        return value
    return value


def validate_config(algo: str, hp: dict, extra: dict, source: str | Path, timesteps: int | None = None) -> dict:
    """Every key of a configuration checked (before anything is built); returns the settings train() uses."""
    from stable_baselines3.common.vec_env import VecNormalize

    cls = algo_class(algo)
    params = inspect.signature(cls.__init__).parameters
    allowed = [k for k in params if k not in _RESERVED]
    hp = dict(hp)
    unknown = sorted(k for k in hp if k not in ZOO_KEYS and k not in allowed)
    if unknown:
        raise ConfigError(f"config {source}: unknown key(s) {unknown} for {algo.upper()}; allowed: "
                          f"{', '.join(list(ZOO_KEYS) + allowed)}")
    out: dict[str, Any] = {}
    out["n_envs"] = _check_int("n_envs", hp.pop("n_envs", 8), source, 1, MAX_ENVS)
    n_timesteps = hp.pop("n_timesteps", 1e6)
    if timesteps is None:
        if not _is_real(n_timesteps) or not float(n_timesteps).is_integer() or n_timesteps <= 0:
            raise ConfigError(f"config {source}: n_timesteps must be a whole number > 0, got {n_timesteps!r}")
        timesteps = int(n_timesteps)
    out["timesteps"] = timesteps
    policy = hp.pop("policy", "MlpPolicy")
    if policy not in ("MlpPolicy",):
        raise ConfigError(f"config {source}: policy must be 'MlpPolicy' (the observation is a vector), got {policy!r}")
    out["policy"] = policy
    normalize = hp.pop("normalize", False)
    if isinstance(normalize, str):
        normalize = safe_literal(normalize, "normalize", source)
    if isinstance(normalize, dict):
        vn_keys = [k for k in inspect.signature(VecNormalize.__init__).parameters if k not in ("self", "venv")]
        bad = sorted(set(normalize) - set(vn_keys))
        if bad:
            raise ConfigError(f"config {source}: normalize: unknown key(s) {bad}; allowed: {', '.join(vn_keys)}")
    elif not isinstance(normalize, bool):
        raise ConfigError(f"config {source}: normalize must be true/false or a dict(...), got {normalize!r}")
    out["normalize"] = normalize
    env_kwargs = hp.pop("env_kwargs", None) or {}
    if not isinstance(env_kwargs, dict):
        raise ConfigError(f"config {source}: env_kwargs must be a mapping, got {env_kwargs!r}")
    out["env_kwargs"] = dict(env_kwargs)
    policy_kwargs = hp.pop("policy_kwargs", None)
    if isinstance(policy_kwargs, str):
        policy_kwargs = safe_literal(policy_kwargs, "policy_kwargs", source)
    if policy_kwargs is not None and not isinstance(policy_kwargs, dict):
        raise ConfigError(f"config {source}: policy_kwargs must be a dict(...), got {policy_kwargs!r}")
    out["policy_kwargs"] = policy_kwargs or {}
    noise_type = hp.pop("noise_type", None)
    if noise_type not in (None, "normal"):
        raise ConfigError(f"config {source}: noise_type must be 'normal' or absent, got {noise_type!r}")
    noise_std = hp.pop("noise_std", 0.1)
    if not _is_real(noise_std) or noise_std < 0:
        raise ConfigError(f"config {source}: noise_std must be a number >= 0, got {noise_std!r}")
    out["noise_type"], out["noise_std"] = noise_type, float(noise_std)
    out["algo_kwargs"] = {k: _check_value(k, v, params[k].default, source) for k, v in hp.items()}

    unknown = sorted(set(extra) - set(EXTRA_KEYS))
    if unknown:
        raise ConfigError(f"config {source}: unknown key(s) {unknown} in maglev_train; allowed: {', '.join(EXTRA_KEYS)}")
    missing = [k for k in REQUIRED_EXTRA_KEYS if k not in extra]
    if missing:
        raise ConfigError(f"config {source} lacks maglev_train.{', maglev_train.'.join(missing)} "
                          f"(required: {', '.join(REQUIRED_EXTRA_KEYS)})")
    speeds = extra["eval_speeds_kmh"]
    if not isinstance(speeds, list) or not speeds:
        raise ConfigError(f"config {source}: maglev_train.eval_speeds_kmh must be a non-empty list, got {speeds!r}")
    for speed in speeds:
        if not _is_real(speed):
            raise ConfigError(f"config {source}: maglev_train.eval_speeds_kmh must hold numbers, got {speed!r}")
        speed_m_s(speed, "maglev_train.eval_speeds_kmh")
    out["eval_speeds_kmh"] = [float(v) for v in speeds]
    for key in ("eval_freq_steps", "checkpoint_freq_steps"):
        out[key] = _check_int(f"maglev_train.{key}", extra[key], source, 1)
    try:
        out["residual"] = ResidualSpec.from_dict(extra.get("residual"))
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"config {source}: maglev_train.{exc}") from None
    return out


def rollout_steps(algo: str, settings: dict) -> tuple[int, bool]:
    """(steps SB3 collects per learning iteration, whether that is exact): totals are whole multiples of it."""
    n_envs = settings["n_envs"]
    kwargs = settings["algo_kwargs"]
    if algo == "ppo":
        return int(kwargs.get("n_steps", 2048)) * n_envs, True
    freq = kwargs.get("train_freq", 1)
    if isinstance(freq, tuple):
        return (freq[0] * n_envs, True) if freq[1] == "step" else (n_envs, False)
    return int(freq) * n_envs, True


def _check_seed(seed: Any) -> int:
    if not _is_int(seed) or isinstance(seed, float):
        raise ParameterError(f"seed must be a whole number, got {seed!r}")
    if not 0 <= int(seed) <= 2**32 - 1 - 10_000:  # the evaluation env uses seed + 10000; numpy takes < 2**32
        raise ParameterError(f"seed must be in [0, {2**32 - 1 - 10_000}], got {seed}")
    return int(seed)
