"""The benchmark's progress bar: what it is doing now, moving every second, and an ETA that is not the first slow
step's.

A job's units (one per vehicle of a (controller, plant seed) job) differ by two orders of magnitude in cost (the
oracle's plans against gap-pid's batched steps), and a cold install first compiles the kernel for a minute: a rate
averaged over the units done says 40 min after the first. So:

* **what**: a watcher thread looks at the main thread's stack once a second and names the innermost phase it knows
  (``PHASES``: numba compiling the kernel, the Z-N tuning, the oracle's plans and their constrained solves,
  ltv-lqg's designs, mpc's solves, loading a model; else "running episodes"), with the seconds it has lasted;
  the bar is redrawn with it, so the elapsed time moves during a long step;
* **ETA**: from expected relative costs per controller (``JOB_WEIGHTS``, measured with
  ``benchmarks/benchmark_profile.py``, unknown controllers = a learned policy's), scaled by the seconds per weight
  of the units done, the compile time left out (paid once). "ETA ~?" until a unit is done.
"""
from __future__ import annotations

import sys
import threading
import time

#: (function name, a fragment of its file's path, what the bar says): the innermost frame that matches wins
PHASES = (
    ("_compile_for_args", "numba", "compiling the simulation kernel (once per install)"),
    ("constrained_feedforward", "ltv_qp", "oracle: input-constrained plan (OSQP)"),
    ("plan", "oracle", "oracle: planning a crossing"),
    ("prime_zn_cache", "controllers", "tuning Z-N gains"),
    ("tune_many", "tuning", "tuning Z-N gains"),
    ("build_design", "ltv_lqg", "ltv-lqg: designing"),
    ("_solver", "mpc", "mpc: constrained solves"),
    ("load_policy", "policies", "loading the model"),
)
COMPILING = PHASES[0][2]
#: relative seconds of one unit (a vehicle of a job) per controller, the full smooth benchmark's shares
#: (benchmarks/benchmark_profile.py, docs/performance_benchmark.md); a controller not named: LEARNED_WEIGHT
JOB_WEIGHTS = {"zn-pid": 3.0, "gap-pid": 1.0, "lqr": 1.0, "mpc": 4.0, "ltv-lqg": 10.0, "oracle": 30.0}
LEARNED_WEIGHT = 2.0


def phase_of(frame) -> str | None:
    """The innermost ``PHASES`` entry on the stack from ``frame`` outward (None: none of them)."""
    while frame is not None:
        code = frame.f_code
        for name, fragment, text in PHASES:
            if code.co_name == name and fragment in code.co_filename:
                return text
        frame = frame.f_back
    return None


def _fmt(seconds: float) -> str:
    seconds = max(0, int(round(seconds)))
    return f"{seconds // 60}:{seconds % 60:02d}" if seconds >= 60 else f"{seconds} s"


class Progress:
    """A tqdm bar over ``units`` (label, weight) with the phase and the ETA above; ``with Progress(...) as p``,
    ``p.start(i, text)`` before unit i, ``p.done()`` after it. ``enabled=False``: nothing is drawn."""

    def __init__(self, units: list[tuple[str, float]], enabled: bool = True, interval_s: float = 1.0):
        from tqdm.auto import tqdm

        self.weights = [w for _, w in units]
        self.enabled = enabled
        self.interval = interval_s
        self.bar = tqdm(total=len(units), file=sys.stderr, disable=not enabled, unit="vehicle", dynamic_ncols=True,
                        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} [{elapsed}{postfix}]")
        self.index = 0
        self.t0 = time.perf_counter()
        self.compile_s = 0.0
        self._phase, self._phase_t = None, self.t0
        self._shown_t = self.t0   # the clock beside the phase: since the phase or the unit began
        self._main = threading.main_thread().ident
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = None

    def __enter__(self) -> Progress:
        if self.enabled:
            self._thread = threading.Thread(target=self._watch, name="maglev-progress", daemon=True)
            self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2 * self.interval)
        self.bar.close()

    def start(self, index: int, text: str) -> None:
        with self._lock:
            self.index = index
            self._shown_t = max(self._phase_t, time.perf_counter()) if self._phase != COMPILING else self._phase_t
            self.bar.set_description_str(text, refresh=False)
            self._draw()

    def done(self) -> None:
        with self._lock:
            self.index += 1
            self.bar.update(1)
            self._draw()

    def eta_s(self) -> float | None:
        """Seconds left: the seconds per weight of the units done (compiling left out) times the weight left."""
        done = sum(self.weights[:self.index])
        if done <= 0:
            return None
        now = time.perf_counter()
        compiling = self.compile_s + (now - self._phase_t if self._phase == COMPILING else 0.0)
        return max(now - self.t0 - compiling, 0.0) / done * sum(self.weights[self.index:])

    def _watch(self) -> None:
        while not self._stop.wait(self.interval):
            frame = sys._current_frames().get(self._main)
            phase = phase_of(frame)
            now = time.perf_counter()
            with self._lock:
                if phase != self._phase:
                    if self._phase == COMPILING:
                        self.compile_s += now - self._phase_t
                    self._phase, self._phase_t, self._shown_t = phase, now, now
                self._draw()

    def _draw(self) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        phase = self._phase or "running episodes"
        eta = self.eta_s()
        text = f"{phase} {_fmt(now - self._shown_t)}, ETA " + ("~?" if eta is None else f"~{_fmt(eta)}")
        self.bar.set_postfix_str(text, refresh=True)


def unit_weight(label: str, spec: str) -> float:
    return JOB_WEIGHTS.get(label, LEARNED_WEIGHT if spec.endswith(".zip") else 1.0)
