"""The stability map as Rerun draws it: a readable 2-D view with independent scales.

Rerun's 2-D view keeps a 1:1 aspect, so the map is not logged in its own units
(0-60 krad/s by 0-10 mm would be a 6:1 strip).  Instead :class:`MapFrame` maps
the *view* -- the range :func:`~chatter_monitor.recording.map_view.default_view`
chooses, the picture's range -- onto a fixed plot frame of ``WIDTH`` x ``HEIGHT``
units (y down, as Rerun draws 2-D space), and the blueprint's visual bounds show
that frame plus a margin for the tick labels.  Speeds and depths are in the
display units (rpm and mm by default) on the tick labels and axis titles.

Static entities under ``map/``:

- ``map/unstable``: an image of WIDTH x HEIGHT pixels, one per plot unit: the
  unstable intervals (pink), speeds at/above the instability threshold that are
  stable at that depth (violet: unstable without cutting) and speeds the spindle
  cannot run (grey); white elsewhere.  An image, not thick lines: a fill that
  ends on its boundary (round line caps bled past it);
- ``map/lobes``: the edges of the unstable intervals (map_view.boundary_segments), inside the frame;
- ``map/threshold``, ``map/spindle``: vertical lines;
- ``map/frame`` (blue rectangle), ``map/ticks`` (tick marks), ``map/tick_labels``
  and ``map/axis_titles``: all *outside* the frame, so no label sits on a line;
  ``map/grid``: faint depth gridlines across the frame (each depth label hangs under
  its tick's line: Rerun draws labels below their anchors, ``GRID_LABEL_REACH``).

Temporal, from a vibration input: ``map/observed`` (every measured chatter onset at
its speed and depth, labelled with its frequency) and ``map/corrected`` (an RGBA image
over the map: what ``observed_correction_width`` made unstable beyond the computed
map, orange).

Temporal ``map/operating_point`` (coloured by verdict, clamped to the frame's
edge when outside the view), ``map/trail`` and ``map/readout`` (one label above
the frame: verdict, speed and depth in display units).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from chatter_monitor.core.units import DisplayUnits
from chatter_monitor.recording import palette
from chatter_monitor.recording.map_view import MapView, boundary_segments

#: plot frame in Rerun units (one image pixel each)
WIDTH, HEIGHT = 1000, 760
#: margins of the visible bounds around the frame (tick labels, titles, readout)
MARGIN_LEFT, MARGIN_RIGHT, MARGIN_TOP, MARGIN_BOTTOM = 120, 40, 110, 150
#: rows of the labels outside the frame (plot units; y down): tick labels, the speed
#: axis title and the operating point's readout below the frame; the depth axis
#: title and the threshold's label above it -- one label per row, so none overlap
ROW_TICKS, ROW_SPEED_TITLE, ROW_READOUT = HEIGHT + 24, HEIGHT + 62, HEIGHT + 112
ROW_DEPTH_TITLE, ROW_THRESHOLD = -28.0, -78.0
LABEL_COLOR = (20, 20, 20, 255)
#: Rerun draws every label *below* its anchor (the label's box from 2 px under it, its
#: centre 13 px under it, whatever the zoom), so a value label cannot be centred on its
#: tick at every window size: the vertical axis's ticks run out under their labels
#: (from the frame to ``GRID_LABEL_REACH`` plot units left of it) and on across the
#: frame as faint gridlines -- each number hangs under its own line, and the lines carry
#: the values to the data (a label centred 13 px low read as 20 dB at the 15 dB line)
GRID_LABEL_REACH = 95.0


@dataclass(frozen=True)
class MapFrame:
    """SI (rad/s, m) <-> plot coordinates of the Rerun map view."""

    view: MapView
    units: DisplayUnits

    def x(self, speed_rad_s):
        v = self.view
        return (np.asarray(speed_rad_s, dtype=float) - v.speed_low_rad_s) / (
            v.speed_high_rad_s - v.speed_low_rad_s) * WIDTH

    def y(self, depth_m):
        return HEIGHT - np.asarray(depth_m, dtype=float) / self.view.depth_max_m * HEIGHT

    def xy(self, speed_rad_s: float, depth_m: float, clamp: bool = True) -> tuple[float, float]:
        """Plot position of one operating point; clamped onto the frame's edge when outside."""
        px, py = float(self.x(speed_rad_s)), float(self.y(depth_m))
        if clamp:
            px, py = min(max(px, 0.0), WIDTH), min(max(py, 0.0), HEIGHT)
        return px, py

    def bounds(self) -> tuple[list[float], list[float]]:
        """x and y ranges of the blueprint's visual bounds."""
        return [-MARGIN_LEFT, WIDTH + MARGIN_RIGHT], [-MARGIN_TOP, HEIGHT + MARGIN_BOTTOM]


def map_image(smap, frame: MapFrame) -> np.ndarray:
    """RGB image (HEIGHT, WIDTH, 3), row 0 at the top of the frame (the deepest cut)."""
    from chatter_monitor.recording.plots import unstable_raster
    v = frame.view
    mask, col_edges, _ = unstable_raster(smap, MapView(v.speed_low_rad_s, v.speed_high_rad_s, v.depth_max_m),
                                         columns=WIDTH, rows=HEIGHT)
    img = np.empty((HEIGHT, WIDTH, 3), dtype=np.uint8)
    img[:] = 255
    xs = 0.5 * (col_edges[:-1] + col_edges[1:])
    cols = np.ones(WIDTH, dtype=bool)
    th = smap.system_threshold
    if th is not None and math.isfinite(th):
        img[:, xs >= th] = palette.HIGH_SPEED_FILL[:3]
    if smap.spindle_range is not None:
        cols = (xs >= smap.spindle_range[0]) & (xs <= smap.spindle_range[1])
    img[:, ~cols] = palette.SPINDLE_SHADE[:3]
    unstable = mask[::-1] > 0           # unstable_raster has row 0 at zero depth
    img[unstable] = palette.UNSTABLE_FILL[:3]
    return img


def corrected_overlay(original, corrected, frame: MapFrame) -> np.ndarray:
    """RGBA image (HEIGHT, WIDTH, 4): :data:`palette.CORRECTED_FILL` where ``corrected``
    is unstable and ``original`` is not, transparent elsewhere (row 0 at the top)."""
    from chatter_monitor.recording.plots import unstable_raster
    v = frame.view
    view = MapView(v.speed_low_rad_s, v.speed_high_rad_s, v.depth_max_m)
    a, _, _ = unstable_raster(original, view, columns=WIDTH, rows=HEIGHT)
    b, _, _ = unstable_raster(corrected, view, columns=WIDTH, rows=HEIGHT)
    img = np.zeros((HEIGHT, WIDTH, 4), dtype=np.uint8)
    img[((b > 0) & ~(a > 0))[::-1]] = palette.CORRECTED_FILL
    return img


def log_observed(rec, rr, frame: MapFrame, points) -> None:
    """``map/observed``: the measured chatter onsets ``points`` ((speed rad/s, depth m,
    frequency Hz or None), ...) on the map, clamped onto the frame's edge when outside."""
    pos = [frame.xy(s, d) for s, d, _ in points]
    labels = [f"chatter {f:.0f} Hz" if f is not None and math.isfinite(f) else "chatter"
              for _, _, f in points]
    rec.log("map/observed", rr.Points2D(pos, colors=[palette.OBSERVED_MARK], radii=[-7.0],
                                        labels=labels, show_labels=True, draw_order=6.0))


def nice_ticks(lo: float, hi: float, count: int = 6) -> list[float]:
    """About ``count`` round tick values covering [lo, hi]."""
    span = hi - lo
    if not (span > 0 and math.isfinite(span)):
        return [lo]
    raw = span / count
    mag = 10 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw)
    first = math.ceil(lo / step) * step
    return [round(first + k * step, 10) for k in range(int((hi - first) / step + 1e-9) + 1)]


def log_static_map(rec, rr, smap, frame: MapFrame) -> None:
    """Log the static map entities (see the module docstring) to the stream ``rec``."""
    u, v = frame.units, frame.view
    rec.log("map/unstable", rr.Image(map_image(smap, frame), draw_order=-5.0), static=True)
    seg = boundary_segments(smap, v)
    if seg.size:
        px, py = frame.x(seg[..., 0]), frame.y(seg[..., 1])
        inside = np.all((px >= 0) & (px <= WIDTH) & (py >= 0) & (py <= HEIGHT), axis=1)
        strips = np.stack([px, py], axis=-1)[inside]
        rec.log("map/lobes", rr.LineStrips2D(strips, colors=[palette.LOBE_LINE], radii=[-1.2], draw_order=2.0),
                static=True)
    th = smap.system_threshold
    if th is not None and math.isfinite(th) and v.speed_low_rad_s < th < v.speed_high_rad_s:
        x = float(frame.x(th))
        rec.log("map/threshold", rr.LineStrips2D([[[x, 0.0], [x, HEIGHT]]], colors=[palette.THRESHOLD_LINE],
                                                 radii=[-2.0], draw_order=3.0), static=True)
    if smap.spindle_range is not None:
        lines = [[[float(frame.x(s)), 0.0], [float(frame.x(s)), HEIGHT]] for s in smap.spindle_range
                 if v.speed_low_rad_s < s < v.speed_high_rad_s]
        if lines:
            rec.log("map/spindle", rr.LineStrips2D(lines, colors=[palette.AXIS], radii=[-1.5], draw_order=3.0),
                    static=True)
    rec.log("map/frame", rr.LineStrips2D([[[0, 0], [WIDTH, 0], [WIDTH, HEIGHT], [0, HEIGHT], [0, 0]]],
                                         colors=[palette.FRAME], radii=[-1.5], draw_order=4.0), static=True)
    # ticks and their labels outside the frame: below it (speed) and left of it (depth)
    xt = nice_ticks(u.speed(v.speed_low_rad_s), u.speed(v.speed_high_rad_s), 6)
    yt = nice_ticks(0.0, u.depth(v.depth_max_m), 5)
    marks, pos, labels = [], [], []
    for t in xt:
        x = float(frame.x(u.speed_si(t)))
        marks.append([[x, HEIGHT], [x, HEIGHT + 10]])
        pos.append([x, ROW_TICKS])
        labels.append(f"{t:g}")
    grid = []
    for t in yt:
        y = float(frame.y(u.depth_si(t)))
        marks.append([[0, y], [-GRID_LABEL_REACH, y]])
        pos.append([-55, y])
        labels.append(f"{t:g}")
        if 0 < y < HEIGHT:
            grid.append([[0, y], [WIDTH, y]])
    rec.log("map/ticks", rr.LineStrips2D(marks, colors=[palette.AXIS], radii=[-1.0]), static=True)
    if grid:   # over the fill, under the lobes
        rec.log("map/grid", rr.LineStrips2D(grid, colors=[palette.GRID], radii=[-1.0], draw_order=-4.0),
                static=True)
    rec.log("map/tick_labels", rr.Points2D(pos, labels=labels, show_labels=True, radii=[0.0],
                                           colors=[LABEL_COLOR]), static=True)
    titles = [f"{u.speed_label('spindle speed')}", f"{u.depth_label('depth of cut')} (up)"]
    title_pos = [[WIDTH / 2, ROW_SPEED_TITLE], [0.1 * WIDTH, ROW_DEPTH_TITLE]]
    colors = [LABEL_COLOR, LABEL_COLOR]
    if th is not None and math.isfinite(th) and v.speed_low_rad_s < th < v.speed_high_rad_s:
        x = float(frame.x(th))
        titles.append(f"instability threshold {u.speed_text(th)}")
        title_pos.append([min(max(x, 0.2 * WIDTH), 0.8 * WIDTH), ROW_THRESHOLD])
        colors.append(palette.THRESHOLD_LINE)
    rec.log("map/axis_titles", rr.Points2D(title_pos, labels=titles, show_labels=True, radii=[0.0],
                                           colors=colors), static=True)


#: where the operating point's readout label sits (below the frame)
READOUT_POSITION = (0.5 * WIDTH, ROW_READOUT)
