"""rgb_array frames of the crossing: the deflected guideway (exaggerated), the vehicle and a gap gauge.

Imported only when a frame is asked for, so that training never pays for matplotlib.
"""
from __future__ import annotations

import numpy as np

from . import kernel as K

DEFLECTION_EXAGGERATION = 300.0  # 10 mm of deflection drawn as 3 m


def render_frame(core, index: int, cache: dict) -> np.ndarray:
    """An (H, W, 3) uint8 picture of sub-env ``index`` of ``core`` (a MaglevCore)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if "fig" not in cache:
        fig = Figure(figsize=(6.4, 3.2), dpi=100)
        canvas = FigureCanvasAgg(fig)
        ax = fig.add_axes([0.06, 0.15, 0.74, 0.75])
        gauge = fig.add_axes([0.86, 0.15, 0.05, 0.75])
        x_grid = np.linspace(0.0, core.guideway.length_m, 281)
        cache.update(fig=fig, canvas=canvas, ax=ax, gauge=gauge, x=x_grid, phi=core.batch.modes.shape(x_grid))
    fig, canvas, ax, gauge = cache["fig"], cache["canvas"], cache["ax"], cache["gauge"]
    x_grid, phi = cache["x"], cache["phi"]
    b = core.batch
    u = b.q[index, 0] @ phi
    L2 = core.guideway.length_m
    ax.clear()
    ax.plot(x_grid, -u * DEFLECTION_EXAGGERATION, color="0.3", lw=3)
    supports = [0.0, core.guideway.span_length_m, L2][: core.guideway.n_spans + 1]
    ax.plot(supports, [-0.4] * len(supports), "^", color="k", ms=10)
    x = float(b.meas[index, K.M_X])
    gap = float(b.meas[index, K.M_GAP])
    h0 = core.h0[index]
    u_here = float(b.meas[index, K.M_U])
    rail = -u_here * DEFLECTION_EXAGGERATION
    magnet_top = rail - 0.25 - gap / h0 * 0.5   # the magnet hangs under the rail, its gap drawn to scale
    ax.add_patch(_rect(x - 2.0, magnet_top - 0.6, 4.0, 0.6, "tab:blue"))
    ax.plot([x - 1.8, x - 1.8], [magnet_top, rail + 0.6], color="tab:blue", lw=2)   # the bogie's arm around
    ax.add_patch(_rect(x - 6.0, rail + 0.6, 12.0, 1.6, "tab:orange"))              # the carriage above
    ax.set_xlim(-2.0, L2 + 2.0)
    ax.set_ylim(-6.0, 5.0)
    ax.set_xlabel("x (m)")
    ax.set_title(f"{core.vehicle_of[index].name}  {core.speed_kmh[index]:.0f} km/h  t = {b.time_s[index]:.3f} s  "
                 f"(deflection x{DEFLECTION_EXAGGERATION:.0f})", fontsize=9)
    ax.set_yticks([])
    gauge.clear()
    gauge.bar([0], [gap * 1e3], color="tab:green" if 0.7 * h0 < gap < 1.3 * h0 else "tab:red")
    gauge.axhline(h0 * 1e3, color="k", lw=1)
    gauge.set_ylim(0.0, 3.0 * h0 * 1e3)
    gauge.set_xticks([])
    gauge.set_title("gap\n(mm)", fontsize=8)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def _rect(x, y, w, h, color):
    from matplotlib.patches import Rectangle

    return Rectangle((x, y), w, h, color=color)
