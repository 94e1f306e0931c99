"""Threading policy of the compiled kernel: whether a batched call uses the parallel driver, and how many threads.

``use_parallel(n_systems)`` is called before every batched kernel call (once per env step). It returns
False (serial driver) below ``min_systems`` systems or when one thread is all this process should use; otherwise
it sets numba's thread count (``numba.set_num_threads``) for the calling thread and returns True.

The policy (its reasons and the measurements of ``benchmarks/contention.py`` behind them are in
docs/performance.md, "Several runs on one machine"):

* A ``prange`` over the batch is split statically into one chunk per thread and the call returns when the last
  chunk is done, so the thread count follows the cores that are free.
* Free cores = the cores this process may run on (``os.sched_getaffinity``) minus the CPU time other tasks
  used on them over the last ~0.2 s: the busy time of those cores in ``/proc/stat`` minus this process's own
  CPU time (``time.process_time``, all its threads), divided by the wall time. It is an average over the
  window, so it does not flicker as a snapshot of ``/proc/loadavg``'s running count does, and it does not
  count this process's own (possibly spinning) worker threads as competitors. Two processes under this
  policy each see the other using a core and both settle at one thread: together they get the single-thread
  rate twice, which is the best two cores can do for two runs. Sampling reads one small file per 0.2 s;
  between samples a call costs a clock read and a comparison (about a microsecond). The threshold is half a
  core: a competitor that gets only ~2/3 of a core while our threads spin must still be seen.
* The threading layer is left to numba (tbb if installed, else omp, else workqueue).
* Below ``min_systems`` (16) systems the parallel launch costs more than it saves: serial.
* Override: ``set_policy(num_threads=k)`` or the environment variable ``MAGLEV_NUM_THREADS=k`` fixes the count
  (1 = always serial); ``"auto"`` (the default) is the contention-aware count above. ``NUMBA_NUM_THREADS``
  still caps everything (numba cannot start more threads than its pool).
"""
from __future__ import annotations

import os
import threading
import time

import numba

PARALLEL_MIN_SYSTEMS = 16  # from this many systems on, one batched call may be spread over the CPU cores
SAMPLE_PERIOD_S = 0.2  # how often the other tasks' CPU use is re-read (one /proc/stat read per period)
ENV_VAR = "MAGLEV_NUM_THREADS"


def _parse_threads(value, name: str):
    """``"auto"``/None -> None, a positive integer -> int; anything else a ValueError naming ``name``."""
    if value is None or (isinstance(value, str) and value.strip().lower() in ("", "auto")):
        return None
    if isinstance(value, bool):
        raise TypeError(f"{name} must be a positive integer or 'auto', got {value!r}")
    try:
        count = int(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive integer or 'auto', got {value!r}") from None
    if count < 1 or (not isinstance(value, str) and count != value):
        raise ValueError(f"{name} must be a positive integer or 'auto', got {value!r}")
    return count


class _Policy:
    """State of the policy: the override, the threshold, and the last CPU-use sample."""

    def __init__(self) -> None:
        self.fixed = _parse_threads(os.environ.get(ENV_VAR), ENV_VAR)
        self.min_systems = PARALLEL_MIN_SYSTEMS
        try:
            self.cpus = sorted(os.sched_getaffinity(0))
        except AttributeError:  # not Linux: every core the OS reports
            self.cpus = list(range(os.cpu_count() or 1))
        self.pool = int(numba.config.NUMBA_NUM_THREADS)  # numba's pool size caps any count
        self.clock_tick = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
        self.threads = min(len(self.cpus), self.pool)  # until the first window is complete
        self.next_sample = 0.0
        self._last = self._read()

    def _read(self):
        """(wall s, busy s of our cores, own CPU s), or None where /proc/stat cannot be read."""
        wall, own = time.monotonic(), time.process_time()
        try:
            with open("/proc/stat", "rb") as handle:
                lines = handle.read().split(b"\n")
        except OSError:
            return None
        wanted = {f"cpu{c}".encode() for c in self.cpus}
        busy = 0
        for line in lines[1:]:
            fields = line.split()
            if not fields or not fields[0].startswith(b"cpu"):
                break
            if fields[0] in wanted:
                # user nice system idle iowait irq softirq steal: busy = all but idle and iowait
                values = [int(v) for v in fields[1:9]]
                busy += sum(values) - values[3] - values[4]
        return wall, busy / self.clock_tick, own

    def sample(self, now: float) -> None:
        """Re-estimate the free cores from the CPU time other tasks used over the last window."""
        self.next_sample = now + SAMPLE_PERIOD_S
        current = self._read()
        if current is None or self._last is None:
            self._last = current
            return
        wall = current[0] - self._last[0]
        if wall <= 0.0:
            return
        others_cores = max(((current[1] - self._last[1]) - (current[2] - self._last[2])) / wall, 0.0)
        self._last = current
        free = len(self.cpus) - others_cores
        self.threads = max(1, min(int(free + 0.5), len(self.cpus), self.pool))


_policy = _Policy()
_local = threading.local()  # numba's thread count is per calling thread: remember what each one was given


def set_policy(num_threads="auto", min_systems: int | None = None) -> None:
    """Override the policy for this process.

    ``num_threads``: a positive integer fixes the thread count (1: always the serial driver); ``"auto"`` or
    None: the contention-aware count (the default, also what ``MAGLEV_NUM_THREADS`` unset gives).
    ``min_systems``: the batch size from which the parallel driver may be used (default 16).
    """
    fixed = _parse_threads(num_threads, "num_threads")
    if min_systems is not None:
        if isinstance(min_systems, bool) or not isinstance(min_systems, int) or min_systems < 1:
            raise ValueError(f"min_systems must be a positive integer, got {min_systems!r}")
        _policy.min_systems = min_systems
    _policy.fixed = fixed
    _policy.next_sample = 0.0


def num_threads() -> int:
    """The thread count the next parallel call would use (re-sampling the CPU use if the window is over)."""
    if _policy.fixed is not None:
        return min(_policy.fixed, _policy.pool)
    now = time.monotonic()
    if now >= _policy.next_sample:
        _policy.sample(now)
    return _policy.threads


def use_parallel(n_systems: int) -> bool:
    """True when a call over ``n_systems`` systems should use the parallel driver; the thread count is then set.

    Cheap (a clock read between samples): it is called once per env step.
    """
    if n_systems < _policy.min_systems:
        return False
    count = num_threads()
    if count <= 1:
        return False
    if getattr(_local, "threads", None) != count:
        numba.set_num_threads(count)
        _local.threads = count
    return True
