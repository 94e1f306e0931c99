"""On-disk cache of the oracle's plans, across runs: a plan is a pure function of what it is keyed on, so a hit
gives the plan a fresh computation would, bit for bit (the benchmark's episodes.csv is byte-identical with the
cache cold, warm or off: ``benchmarks/benchmark_profile.py --check``).

A plan (``agents.controllers.oracle.OracleController.plan``) depends on the model's ``PlantKey`` (vehicle, speed,
guideway, plant perturbation, solver settings, footprints), the episode's known inputs (``LTVModel.affine``'s c
and g: the rail), its initial state and period, the supply and the oracle's settings, and on the code that
computes it. The key is the SHA-256 of all of these: the values themselves (``repr`` of the frozen key, the
arrays' bytes) and the source of ``oracle.py``, ``ltv_model.py``, ``ltv_qp.py`` with numpy's, scipy's and OSQP's
versions, so an edit of that code or another library version misses instead of returning a stale plan. What is
stored is what the plan's search produced (the chosen effort, the feedforward sequence, J, the largest input,
J_bound); the Riccati gains are recomputed from the effort (``ltv_model.cached_gains``: ~0.05 s).

Where: ``MAGLEV_PLAN_CACHE`` (a folder; ``0``/``off`` turns the cache off), else
``$XDG_CACHE_HOME/maglev/oracle_plans`` (``~/.cache/...``). One ``.npz`` per plan (~20-60 kB; a full benchmark's
174 plans are a few MB); nothing evicts them (delete the folder to clear it). A folder that cannot be written
is used read-only, without a word after one warning; a damaged file is a miss.

Why: the oracle's plans are most of the benchmark's wall time where the supply binds (the input-constrained
optimum is an OSQP solve of seconds per window, docs/performance_benchmark.md).
"""
from __future__ import annotations

import hashlib
import os
import sys
import tempfile
from functools import lru_cache
from pathlib import Path

import numpy as np

CACHE_ENV = "MAGLEV_PLAN_CACHE"
#: raised when what a plan stores, or how it is keyed, changes
FORMAT_VERSION = 1
_SOURCES = ("oracle.py", "ltv_model.py", "ltv_qp.py")
_OFF = ("0", "off", "no", "false", "none")
_warned: set = set()


def cache_dir() -> Path | None:
    """The cache's folder (None: off), from ``MAGLEV_PLAN_CACHE`` or the user's cache folder."""
    value = os.environ.get(CACHE_ENV)
    if value is not None and value.strip().lower() in _OFF + ("",):
        return None
    if value:
        return Path(value).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "maglev" / "oracle_plans"


@lru_cache(maxsize=1)
def code_digest() -> bytes:
    """The digest of the code a plan comes from: the planning modules' source and the numeric libraries' versions."""
    import osqp
    import scipy

    h = hashlib.sha256(f"maglev oracle plan v{FORMAT_VERSION}".encode())
    here = Path(__file__).resolve().parent
    for name in _SOURCES:
        h.update(name.encode())
        h.update((here / name).read_bytes())
    for lib in (np, scipy, osqp):
        h.update(f"{lib.__name__} {getattr(lib, '__version__', '?')}".encode())
    return h.digest()


def digest(*parts) -> str:
    """The key of a plan: its inputs (arrays by dtype, shape and bytes; anything else by ``repr``) after the code's
    digest."""
    h = hashlib.sha256(code_digest())
    for part in parts:
        if isinstance(part, np.ndarray):
            a = np.ascontiguousarray(part)
            h.update(f"ndarray {a.dtype.str} {a.shape}".encode())
            h.update(a.tobytes())
        else:
            h.update(f"{type(part).__name__} {part!r}".encode())
        h.update(b"\x00")
    return h.hexdigest()


def _path(folder: Path, key: str) -> Path:
    return folder / key[:2] / f"{key}.npz"


def load(key: str) -> dict | None:
    """The stored plan of ``key`` ({name: array}) or None (off, missing or unreadable)."""
    folder = cache_dir()
    if folder is None:
        return None
    try:
        with np.load(_path(folder, key), allow_pickle=False) as data:
            return {name: data[name] for name in data.files}
    except (OSError, ValueError, KeyError, EOFError):
        return None


def store(key: str, **arrays) -> bool:
    """Write the plan of ``key`` (atomically: a temporary file moved in); False where the cache is off or the
    folder cannot be written (one warning per folder and process)."""
    folder = cache_dir()
    if folder is None:
        return False
    target = _path(folder, key)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{key[:8]}.", suffix=".partial")
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez(f, **{k: np.asarray(v) for k, v in arrays.items()})
            os.replace(tmp, target)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return True
    except OSError as exc:
        if str(folder) not in _warned:
            _warned.add(str(folder))
            print(f"maglev: note: the oracle's plan cache {folder} cannot be written ({exc.strerror or exc}); "
                  f"plans are computed anew ({CACHE_ENV}=0 turns the cache off)", file=sys.stderr)
        return False
