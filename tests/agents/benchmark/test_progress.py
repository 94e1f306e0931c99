"""The benchmark's progress (agents/benchmark/progress.py): the phase named from the stack, the ETA weighted by
the controllers' costs with the compile time left out."""
from __future__ import annotations

import sys
import time

from agents.benchmark import progress as P


def _frame_in(name: str, path: str):
    """A frame whose code is named ``name`` in file ``path`` (as numba's or the oracle's), called from here."""
    src = f"def {name}():\n    import sys\n    return sys._getframe()\n"
    scope: dict = {}
    exec(compile(src, path, "exec"), scope)
    return scope[name]()


def test_the_innermost_known_phase_is_named():
    assert P.phase_of(_frame_in("_compile_for_args", "/site-packages/numba/core/dispatcher.py")) == P.COMPILING
    assert P.phase_of(_frame_in("plan", "/repo/agents/controllers/oracle.py")).startswith("oracle: planning")
    assert P.phase_of(sys._getframe()) is None          # nothing known on this stack: "running episodes"


def test_the_eta_weights_units_by_controller_and_leaves_out_the_compile():
    with P.Progress([("gap-pid", 1.0), ("oracle", 30.0)], enabled=False) as bar:
        bar.start(0, "gap-pid")
        assert bar.eta_s() is None                       # nothing done: no rate yet
        bar.compile_s = 100.0                            # a minute and more of compiling during the first unit
        bar.t0 -= 101.0                                  # ... and one second of work
        bar.done()
        eta = bar.eta_s()
    assert 29.0 <= eta <= 32.0                           # 1 s per weight x the oracle's 30, not 101 s x 30
    assert P.unit_weight("oracle", "oracle") == 30.0 and P.unit_weight("m", "runs/m.zip") == P.LEARNED_WEIGHT


def test_the_bar_moves_while_a_unit_runs(capsys):
    with P.Progress([("lqr", 1.0)], enabled=True, interval_s=0.05) as bar:
        bar.start(0, "lqr plant seed 0 MG-1")
        time.sleep(0.3)
        bar.done()
    err = capsys.readouterr().err
    assert "running episodes" in err and "ETA ~?" in err and err.count("lqr plant seed 0 MG-1") >= 3
