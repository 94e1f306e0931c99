"""rgb_array frames of the crossing, drawn with Pillow into a reused image (no matplotlib figure per frame).

What a control engineer looks at, on one position axis x (m) shared by every panel:

* the guideway's deflection under the moving magnet (exaggerated vertically, the factor and a 5 mm scale bar
  shown), its supports, and the vehicle at x: the carriage, the magnet under the rail, coloured by its gap;
* the gap h against its limits: contact (h = 0), the nominal gap h0 and the loss of levitation
  (h = ``loss_gap_factor`` h0, where the episode ends);
* the coil voltage V against the chopper's range V0 +- delta_v_max (where the action saturates) and the coil
  current i against i0;
* a header with the vehicle, the speed, the simulated time, the carriage acceleration and the episode's state.

The traces are the samples this renderer has seen (``observe`` once per control period, ``draw`` when a frame
is wanted; ``render_frame`` does both), so a decimated video still shows every control period's trace.
Playback (``playback_metadata``): an env records one frame per control period, so its ``metadata["render_fps"]``
is not the control rate (1000 fps, a 0.5-2.5 s clip no player shows) but ``PLAYBACK_FPS`` (50) or the control
rate if lower, and ``metadata["render_slowdown"]`` states the slow motion that gives (20x at 1 kHz, 4x at 200 Hz);
``gymnasium.wrappers.RecordVideo`` (moviepy: ``pip install "maglev_env[video]"``) then writes a clip that plays,
and each frame's caption says how much slower than real time. ``maglev evaluate --video`` decimates instead
(``agents.evaluation.video``: 25 fps, 10x by default).
About 2-4 ms a frame at 1024 x 576 (``benchmarks/render_speed.py``). Pillow comes with matplotlib; the font is
matplotlib's DejaVu Sans (Pillow's own default font if that is missing).
"""
from __future__ import annotations

import numpy as np

from . import kernel as K

PLAYBACK_FPS = 50.0  # frames a second of a recording, one frame per control period (at most the control rate)
WIDTH, HEIGHT = 1024, 576  # both multiples of 16: video encoders take the frame as is
DEFLECTION_PX_PER_MM = 7.0  # vertical scale of the guideway's deflection in the top panel

_BG = (255, 255, 255)
_INK = (30, 30, 30)
_GREY = (150, 150, 150)
_LIGHT = (225, 225, 225)
_BEAM = (70, 70, 80)
_RED = (200, 30, 30)
_GREEN = (30, 150, 60)
_ORANGE = (230, 130, 20)
_BLUE = (30, 90, 200)
_PURPLE = (130, 60, 170)
_CARRIAGE = (240, 160, 60)

_LEFT, _RIGHT = 78, 96          # plot area margins (px): y tick labels left, limit labels right
_BEAM_BOTTOM = 212
_BEAM_Y0 = 112                  # the undeflected rail
#: the strips under the guideway: sample key, label (with its unit), unit of the value shown
_STRIPS = (("gap", "gap h (mm) against its limits", "mm"),
           ("gap_dev", "gap error (h - h0)/h0 (%); J's gap term is 1 at \u00b110 %", "%"),
           ("voltage", "coil voltage V (V) against the chopper's range", "V"),
           ("current", "coil current i (A)", "A"))
_STRIP_TOP, _STRIP_H, _STRIP_GAP = 234, 58, 20


def _font(size: int):
    from PIL import ImageFont

    try:
        import matplotlib

        return ImageFont.truetype(f"{matplotlib.get_data_path()}/fonts/ttf/DejaVuSans.ttf", size)
    except Exception:  # noqa: BLE001 - any missing piece: Pillow's own font
        try:
            return ImageFont.load_default(size)
        except TypeError:  # Pillow < 10.1
            return ImageFont.load_default()


class FrameRenderer:
    """Frames of sub-env ``index`` of a ``MaglevCore``: ``observe`` a control period, ``draw`` a frame."""

    def __init__(self, core, index: int = 0):
        from PIL import Image, ImageDraw

        self._Image, self._ImageDraw = Image, ImageDraw
        self.core, self.index = core, index
        self.length_m = float(core.guideway.length_m)
        self.x_grid = np.linspace(0.0, self.length_m, (WIDTH - _LEFT - _RIGHT) // 2 + 1)
        self.phi = core.batch.modes.shape(self.x_grid)  # (n_modes, points)
        self.px_grid = self._px(self.x_grid)
        self.font = _font(13)
        self.small = _font(11)
        self.title_font = _font(15)
        plot_w = WIDTH - _LEFT - _RIGHT
        # the exaggeration: vertical px per m of deflection over horizontal px per m of x
        self.exaggeration = DEFLECTION_PX_PER_MM * 1e3 / (plot_w / self.length_m)
        self._background_key = None
        self._background = None
        self.clear()

    # ---- samples ------------------------------------------------------------------------------------
    def clear(self) -> None:
        self._samples = {k: [] for k in ("t", "x", "gap", "voltage", "current")}

    def observe(self) -> None:
        """Add the sub-env's current read-out to the traces (a new episode, seen as time going back, clears them)."""
        b, i = self.core.batch, self.index
        t = float(b.time_s[i])
        s = self._samples
        if s["t"] and t < s["t"][-1]:
            self.clear()
        if s["t"] and t == s["t"][-1]:
            return
        s["t"].append(t)
        s["x"].append(float(b.meas[i, K.M_X]))
        s["gap"].append(float(b.meas[i, K.M_GAP]) * 1e3)
        s["voltage"].append(float(b.vext[i]))
        s["current"].append(float(b.meas[i, K.M_CURRENT]))

    # ---- geometry -----------------------------------------------------------------------------------
    def _px(self, x_m):
        return _LEFT + (np.asarray(x_m, dtype=float) / self.length_m) * (WIDTH - _LEFT - _RIGHT)

    def _limits(self) -> dict:
        core, i = self.core, self.index
        h0 = float(core.h0[i]) * 1e3
        loss = float(core.cfg.loss_gap_factor) * h0
        v0, dv = float(core.ed[i, K.ED_V0]), float(core.ed[i, K.ED_DV])
        i0 = float(core.i0[i])
        return {"gap": ((0.0, loss * 1.05), [(0.0, "contact", _RED), (h0, "h0", _GREY), (loss, "lost", _RED)]),
                "gap_dev": ((-12.0, 12.0), [(-10.0, "-10 %", _ORANGE), (0.0, "h0", _GREY), (10.0, "+10 %", _ORANGE)]),
                "voltage": ((v0 - dv * 1.08, v0 + dv * 1.08),
                            [(v0 - dv, "min", _RED), (v0, "V0", _GREY), (v0 + dv, "max", _RED)]),
                "current": ((0.0, 2.5 * i0), [(i0, "i0", _GREY)])}

    @staticmethod
    def _strip_box(k: int) -> tuple[int, int]:
        top = _STRIP_TOP + k * (_STRIP_H + _STRIP_GAP)
        return top, top + _STRIP_H

    # ---- the static part, drawn once per vehicle/limits ------------------------------------------------
    def _draw_background(self, limits: dict):
        img = self._Image.new("RGB", (WIDTH, HEIGHT), _BG)
        d = self._ImageDraw.Draw(img)
        x_lo, x_hi = _LEFT, WIDTH - _RIGHT
        core = self.core
        supports = [0.0, float(core.guideway.span_length_m), self.length_m][: core.guideway.n_spans + 1]
        # guideway panel: undeflected rail, supports, scale bar, exaggeration label
        d.line([(x_lo, _BEAM_Y0), (x_hi, _BEAM_Y0)], fill=_LIGHT, width=1)
        for xs in supports:
            px = float(self._px(xs))
            d.polygon([(px, _BEAM_Y0 + 6), (px - 9, _BEAM_Y0 + 22), (px + 9, _BEAM_Y0 + 22)], fill=_INK)
            d.line([(px - 14, _BEAM_Y0 + 23), (px + 14, _BEAM_Y0 + 23)], fill=_INK, width=2)
        bar = 5.0 * DEFLECTION_PX_PER_MM
        bx = 22
        d.line([(bx, _BEAM_Y0), (bx, _BEAM_Y0 + bar)], fill=_INK, width=2)
        for yy in (_BEAM_Y0, _BEAM_Y0 + bar):
            d.line([(bx - 4, yy), (bx + 4, yy)], fill=_INK, width=2)
        d.text((bx + 7, _BEAM_Y0 + bar / 2), "5 mm", font=self.small, fill=_INK, anchor="lm")
        d.text((x_lo, _BEAM_BOTTOM - 2), f"guideway deflection drawn x{self.exaggeration:.0f} (scale bar left); "
               f"vehicle and gap not to scale", font=self.small, fill=_GREY, anchor="ls")
        if self.caption:
            d.text((WIDTH - 8, 26), self.caption, font=self.small, fill=_GREY, anchor="ra")
        # strips: frame, grid, y ticks, limit lines with labels
        for k, (key, label, _unit) in enumerate(_STRIPS):
            top, bottom = self._strip_box(k)
            (lo, hi), lines = limits[key]
            d.rectangle([x_lo, top, x_hi, bottom], outline=_GREY, width=1)
            for xs in supports[1:-1]:
                px = float(self._px(xs))
                d.line([(px, top), (px, bottom)], fill=_LIGHT, width=1)
            for value, name, color in lines:
                y = self._y(value, lo, hi, top, bottom)
                _dashed(d, x_lo, x_hi, y, color if name not in ("h0", "V0", "i0") else _GREY)
                d.text((x_hi + 4, y), name if "%" in name else f"{name} {value:.3g}", font=self.small, fill=color,
                       anchor="lm")
            for value in _ticks(lo, hi):
                y = self._y(value, lo, hi, top, bottom)
                d.line([(x_lo - 4, y), (x_lo, y)], fill=_INK, width=1)
                d.text((x_lo - 6, y), f"{value:g}", font=self.small, fill=_INK, anchor="rm")
            d.text((x_lo, top - 3), label, font=self.font, fill=_INK, anchor="ls")
        # shared x axis under the last strip
        _, bottom = self._strip_box(len(_STRIPS) - 1)
        for xs in sorted(set(supports + [s / 2 for s in supports[1:]] + [(supports[i] + supports[i + 1]) / 2
                                                                            for i in range(len(supports) - 1)])):
            px = float(self._px(xs))
            d.line([(px, bottom), (px, bottom + 4)], fill=_INK, width=1)
            d.text((px, bottom + 5), f"{xs:g}", font=self.small, fill=_INK, anchor="ma")
        d.text((x_hi + 12, bottom + 5), "x (m)", font=self.small, fill=_INK, anchor="la")
        return img

    @staticmethod
    def _y(value, lo, hi, top, bottom):
        frac = (np.asarray(value, dtype=float) - lo) / (hi - lo)
        return bottom - np.clip(frac, -0.02, 1.02) * (bottom - top)

    # ---- one frame ----------------------------------------------------------------------------------
    def draw(self) -> np.ndarray:
        """An (HEIGHT, WIDTH, 3) uint8 frame of the current state with the traces observed so far."""
        core, i, b = self.core, self.index, self.core.batch
        limits = self._limits()
        key = (tuple(v for (rng, _) in limits.values() for v in rng), core.vehicle_of[i].name, self.caption)
        if key != self._background_key:
            self._background, self._background_key = self._draw_background(limits), key
        img = self._background.copy()
        d = self._ImageDraw.Draw(img)
        s = self._samples
        if not s["t"]:
            self.observe()
        x_now = float(b.meas[i, K.M_X])
        px_now = float(self._px(min(max(x_now, 0.0), self.length_m)))
        # the deflected rail
        u_mm = (b.q[i, 0] @ self.phi) * 1e3
        ys = _BEAM_Y0 + u_mm * DEFLECTION_PX_PER_MM
        d.line(list(zip(self.px_grid.tolist(), ys.tolist())), fill=_BEAM, width=5)
        mid_mm = float(np.max(np.abs(u_mm)))
        # the vehicle at x: carriage above the rail, arms around it, the magnet under it at its gap
        h0 = float(core.h0[i]) * 1e3
        gap = float(b.meas[i, K.M_GAP]) * 1e3
        rail_y = _BEAM_Y0 + float(b.meas[i, K.M_U]) * 1e3 * DEFLECTION_PX_PER_MM
        flags = core.flags[i]
        failed = bool(flags[K.F_CONTACT] or flags[K.F_LOST] or flags[K.F_DIVERGED])
        dev = abs(gap - h0) / h0
        magnet_color = _RED if failed or gap <= 0.0 else (_GREEN if dev < 0.3 else _ORANGE)
        half = 34
        gap_px = 4.0 + 12.0 * min(max(gap / h0, 0.0), 3.0)
        m_top = rail_y + 4 + gap_px
        d.rectangle([px_now - half, rail_y - 58, px_now + half, rail_y - 24], fill=_CARRIAGE, outline=_INK)
        for side in (-1, 1):
            ax_ = px_now + side * (half - 6)
            d.line([(ax_, rail_y - 24), (ax_, m_top + 4)], fill=_INK, width=3)
        d.rectangle([px_now - half + 6, m_top, px_now + half - 6, m_top + 9], fill=magnet_color, outline=_INK)
        right = px_now < WIDTH - _RIGHT - 110
        d.text((px_now + (half + 6 if right else -half - 6), m_top + 4), f"h = {gap:.2f} mm", font=self.small,
               fill=magnet_color, anchor="lm" if right else "rm")
        # traces
        xs_px = self._px(np.clip(np.asarray(s["x"]), 0.0, self.length_m))
        colors = {"gap": _GREEN if not failed else _RED, "voltage": _BLUE, "current": _PURPLE}
        colors["gap_dev"] = colors["gap"]
        for k, (key_, _label, unit) in enumerate(_STRIPS):
            top, bottom = self._strip_box(k)
            (lo, hi), _ = limits[key_]
            values = np.asarray(s[key_]) if key_ != "gap_dev" else (np.asarray(s["gap"]) / h0 - 1.0) * 100.0
            if values.size > 1:
                ys_ = self._y(values, lo, hi, top, bottom)
                d.line(list(zip(xs_px.tolist(), ys_.tolist())), fill=colors[key_], width=2)
            d.line([(px_now, top), (px_now, bottom)], fill=_ORANGE, width=1)
            d.text((WIDTH - _RIGHT, top - 3), f"{values[-1]:.2f} {unit}   (min {values.min():.2f}, "
                   f"max {values.max():.2f})", font=self.font, fill=colors[key_], anchor="rs")
        # header
        state = ("crossed" if flags[K.F_CROSSED] else "contact" if flags[K.F_CONTACT] else
                 "lost levitation" if flags[K.F_LOST] else "solver diverged" if flags[K.F_DIVERGED] else "running")
        acc_g = float(b.meas[i, K.M_ACC2]) / 9.80665
        d.text((8, 6), f"{core.vehicle_of[i].name}   {float(core.ed[i, K.ED_SPEED_KMH]):.0f} km/h   "
               f"t = {float(b.time_s[i]):.3f} s   x = {x_now:5.1f} m   carriage acc {acc_g:+.3f} g   "
               f"largest deflection now {mid_mm:.2f} mm", font=self.title_font, fill=_INK, anchor="la")
        d.text((WIDTH - 8, 6), state, font=self.title_font,
               fill=_RED if failed else (_GREEN if state == "crossed" else _INK), anchor="ra")
        return np.array(img)

    caption = ""  # a line under the state (e.g. the controller and the video's playback speed)


def _ticks(lo: float, hi: float) -> list[float]:
    span = hi - lo
    step = 10 ** np.floor(np.log10(span / 3))
    for m in (1, 2, 5, 10):
        if span / (m * step) <= 5:
            step *= m
            break
    first = np.ceil(lo / step) * step
    return [float(round(v, 10)) + 0.0 for v in np.arange(first, hi + 1e-9, step)]


def _dashed(d, x0, x1, y, color, dash=6, gap=4):
    x = x0
    while x < x1:
        d.line([(x, y), (min(x + dash, x1), y)], fill=color, width=1)
        x += dash + gap


def playback_metadata(period_s: float) -> dict:
    """``render_fps`` and ``render_slowdown`` of an env whose control period is ``period_s``: a recording of one
    frame per period plays at ``min(PLAYBACK_FPS, 1 / period_s)`` frames a second, ``render_slowdown`` times
    slower than real time (1.0 at or below 50 Hz control)."""
    rate = 1.0 / float(period_s)
    fps = min(PLAYBACK_FPS, rate)
    return {"render_fps": fps, "render_slowdown": rate / fps}


def playback_caption(metadata: dict) -> str:
    """The caption line of an env's frames: the slow motion of a recording at the env's ``render_fps`` ("" for
    metadata without ``render_slowdown``, e.g. the vector env's, whose ``render_fps`` is the control rate)."""
    slowdown = metadata.get("render_slowdown")
    if not slowdown:
        return ""
    period_ms = 1e3 / (float(metadata["render_fps"]) * float(slowdown))
    return (f"recorded at {float(metadata['render_fps']):g} fps, a frame per {period_ms:.3g} ms control period: "
            f"plays {float(slowdown):.3g}x slower than real time")


def render_frame(core, index: int, cache: dict, caption: str | None = None) -> np.ndarray:
    """An (H, W, 3) uint8 picture of sub-env ``index`` of ``core`` (a MaglevCore); ``cache`` keeps the renderer
    (and its traces) between calls; ``caption``, if given, is the line under the state."""
    renderer = cache.get("renderer")
    if renderer is None or renderer.core is not core or renderer.index != index:
        renderer = cache["renderer"] = FrameRenderer(core, index)
    if caption is not None:
        renderer.caption = caption
    renderer.observe()
    return renderer.draw()
