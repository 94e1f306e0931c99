"""Say so on stderr before the simulation kernel compiles (numba's cache cold), in one line.

The kernel (``maglev_env.kernel``) is compiled by numba on its first call for each argument-type signature and
saved in numba's on-disk cache (``cache=True``: ``maglev_env/__pycache__/kernel.*.nbi`` index files beside
``kernel.py``, or under ``NUMBA_CACHE_DIR``). A fresh install therefore spends its first compiled calls compiling
(one signature per driver: the env's control period, the paper solver's plain advance, and with 16 or more
sub-envs the parallel driver) and every later process loads the compiled code from the cache. The cache is
rebuilt after an edit of kernel.py or another numba version. Without a word that wait looks like a hang (a
progress bar frozen at 0 %). The measured compile and load times, and why the compilation is not moved to a
background thread, are in docs/performance.md ("Compiling the kernel", ``python benchmarks/cold_start.py``).

* ``announce(dispatcher, args)`` is called by ``solver.SystemBatch.call`` before a driver's first call in the
  process. It looks the signature up the way numba will (the in-memory overloads, then the cache index, whose
  source stamp must match ``kernel.py``) and, only when it will be compiled, prints one line on stderr:
  ``maglev: compiling the simulation kernel (env step), once per install (~140 s) ...``.
  ``MAGLEV_COMPILE_NOTICE=0`` silences it.

The compilation runs in the calling thread, before the first call (no background thread: numba's compiler runs
mostly under the GIL; docs/performance.md).
"""
from __future__ import annotations

import os
import sys
import threading

#: the seconds the notice quotes per signature on a free core (the first env step's cold start of
#: benchmarks/readme_timings.py, docs/performance.md "Compiling the kernel")
ESTIMATE_S = {"env step": 140, "paper solver": 15}

_lock = threading.Lock()
_announced: set = set()


def _signature(dispatcher, args) -> tuple:
    return tuple(dispatcher.typeof_pyval(a) for a in args)


def is_compiled_or_cached(dispatcher, args) -> bool:
    """True when calling ``dispatcher(*args)`` will not compile: the signature is already compiled in this
    process or numba's cache holds it (for this numba version, CPU and the current ``kernel.py``).

    Reads numba's cache index through its own ``Cache`` object (``dispatcher._cache``); should that internal
    API change, falls back to the existence of the index file (a cache written by any earlier run)."""
    sig = _signature(dispatcher, args)
    if sig in dispatcher.overloads:
        return True
    cache = getattr(dispatcher, "_cache", None)
    try:
        key = cache._index_key(sig, dispatcher.targetctx.codegen())
        return key in cache._cache_file._load_index()
    except Exception:  # noqa: BLE001 - private numba API: fall back to the file test
        pass
    try:
        return os.path.exists(cache._cache_file._index_path)
    except Exception:  # noqa: BLE001
        return True  # cannot tell: say nothing rather than something wrong


def _busy_cores() -> float:
    """The load average over the last minute less one (this process), 0 where the OS does not say."""
    try:
        return max(os.getloadavg()[0] - 1.0, 0.0)
    except (AttributeError, OSError):
        return 0.0


def announce(dispatcher, args, what: str) -> bool:
    """Print the one-line notice when ``dispatcher(*args)`` is about to compile; True if it printed.

    ``what`` names the signature (e.g. "env step", "paper solver"). At most one line per signature and process."""
    if os.environ.get("MAGLEV_COMPILE_NOTICE", "1") == "0":
        return False
    key = (getattr(dispatcher, "__name__", repr(dispatcher)), what)
    with _lock:
        if key in _announced:
            return False
        _announced.add(key)
    try:
        if is_compiled_or_cached(dispatcher, args):
            return False
    except Exception:  # noqa: BLE001 - not a numba dispatcher (NUMBA_DISABLE_JIT=1) or arguments it cannot type
        return False
    seconds = ESTIMATE_S.get(what, ESTIMATE_S["env step"])
    if "parallel" in key[0]:
        what = f"{what}, parallel driver"
    # the estimate is a free machine's: compiling is one core's Python work, so a busy machine stretches it (5 min
    # seen at load 8 on 2 cores); the benchmark's bar counts the seconds it has lasted (agents/benchmark/progress.py)
    busy = _busy_cores()
    load = f"; this machine is busy (load {busy:.1f}): longer" if busy >= 1.0 else ""
    print(f"maglev: compiling the simulation kernel ({what}), once per install (~{seconds} s on a free core{load}); "
          f"later runs load it from numba's cache", file=sys.stderr, flush=True)
    return True
