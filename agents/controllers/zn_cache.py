"""On-disk cache of zn-pid's Ziegler-Nichols tuning across runs, beside the oracle's plans.

A Z-N result (``maglev_env.tuning.ZNResult``: K_cr, T_cr and the gains of one vehicle at one speed) is a pure
function of the vehicle's values, the speed, the search (``tune`` one at a time or ``tune_many`` batched: they are
kept apart, so a hit is what that very search would give, bit for bit) and the physics package it runs on. The key
is the SHA-256 of the vehicle's ``repr``, the speed, the search's name, every ``.py`` and ``.yaml`` file of
``maglev_env`` and numpy's and numba's versions: an edit of the physics or its defaults misses instead of returning
stale gains. Stored as JSON (floats round-trip exactly), one ``zn-<key>.json`` per result in the plan cache's folder
(``agents.controllers.plan_cache.cache_dir``: ``MAGLEV_PLAN_CACHE``, ``0``/``off`` turns both off).

Why: the batched Z-N search of the benchmark's 29 speeds is about as long as the rest of zn-pid's job put together
(``benchmarks/benchmark_profile.py``, docs/performance_benchmark.md), and it is the same search every run.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import asdict
from functools import lru_cache
from pathlib import Path

from maglev_env.files import write_text_atomic

from .plan_cache import cache_dir

FORMAT_VERSION = 1


@lru_cache(maxsize=1)
def _physics_digest() -> bytes:
    import numba
    import numpy as np

    import maglev_env

    root = Path(maglev_env.__file__).resolve().parent
    h = hashlib.sha256(f"maglev zn gains v{FORMAT_VERSION} numpy {np.__version__} numba {numba.__version__}".encode())
    for path in sorted(p for p in root.rglob("*") if p.suffix in (".py", ".yaml") and p.is_file()):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.digest()


def _path(search: str, vehicle, speed_kmh: float) -> Path | None:
    folder = cache_dir()
    if folder is None:
        return None
    h = hashlib.sha256(_physics_digest())
    h.update(f"{search}\0{vehicle!r}\0{float(speed_kmh)!r}".encode())
    return folder / f"zn-{h.hexdigest()}.json"


def load(search: str, vehicle, speed_kmh: float):
    """The stored result of ``search`` for ``vehicle`` at ``speed_kmh``, or None (off, a miss, a damaged file)."""
    from maglev_env.tuning import ZNResult

    path = _path(search, vehicle, speed_kmh)
    if path is None or not path.is_file():
        return None
    try:
        return ZNResult(**json.loads(path.read_text()))
    except (OSError, ValueError, TypeError):
        return None


def store(search: str, vehicle, speed_kmh: float, result) -> None:
    """Keep ``result`` for later runs (atomically; a folder that cannot be written is left alone)."""
    path = _path(search, vehicle, speed_kmh)
    if path is None:
        return
    try:
        write_text_atomic(path, json.dumps(asdict(result)))
    except OSError:
        return
