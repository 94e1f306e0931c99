"""Episodes as a text table and a time history as the CSV of ``maglev simulate``."""
from __future__ import annotations

import numpy as np

from maglev_env.solver import CSV_COLUMNS


def _trace_row(info: dict, i: int, t: float, venv) -> dict:
    return {"t": t, "x": float(info["x_m"][i]), "gap": float(info["gap_m"][i]), "y1": float(info["y1_m"][i]),
            "y2": float(info["y2_m"][i]), "y1_acc": float(info["acc_wheel_m_s2"][i]),
            "y2_acc": float(info["acc_carriage_m_s2"][i]), "e": float(info["flux_error"][i]),
            "current": float(info["current_A"][i]), "voltage": float(info["voltage_V"][i]),
            "mid1_acc": float(info["mid1_acc_m_s2"][i]), "mid2_acc": float(info["mid2_acc_m_s2"][i])}


def write_trace(path, trace: dict) -> None:
    data = np.column_stack([trace[c] for c in CSV_COLUMNS])
    np.savetxt(path, data, delimiter=",", header=",".join(CSV_COLUMNS), comments="", fmt="%.10g")


def convergence_note(episodes: list[dict]) -> str | None:
    """"solver: N of M episodes had a step that did not converge" where N > 0 (``solver_converged`` False)."""
    unconverged = sum(1 for e in episodes if e.get("solver_converged") is False)
    if not unconverged:
        return None
    return (f"solver: {unconverged} of {len(episodes)} episodes had a step that did not converge "
            f"(solver_converged false in --json)")


def format_table(episodes: list[dict]) -> str:
    """The episodes as a text table led by the ride-and-gap cost J ("inf" = did not cross)."""
    head = (f"{'vehicle':>7} {'km/h':>6} {'seed':>4} {'J':>9} {'crossed':>7} {'rms dev':>8} {'rms carr g':>10} "
            f"{'min gap mm':>10} {'max dev':>8} {'carr. g':>8} {'wheel g':>8} {'dV rms V':>8} {'return':>9}  end")
    lines = [head]
    for e in episodes:
        lines.append(f"{e['vehicle']:>7} {e['speed_kmh']:>6g} {e['seed']:>4} {e['cost']:>9.4g} {str(e['crossed']):>7} "
                     f"{e['rms_gap_dev']:>8.4f} {e['rms_acc_carriage_g']:>10.5f} "
                     f"{e['min_gap_m'] * 1e3:>10.3f} {e['max_gap_dev']:>8.3f} {e['max_acc_carriage_g']:>8.4f} "
                     f"{e['max_acc_wheel_g']:>8.4f} {e['voltage_effort_V']:>8.3f} {e['return']:>9.1f}  {e['end']}")
    note = convergence_note(episodes)
    if note:
        lines.append(note)
    return "\n".join(lines)
