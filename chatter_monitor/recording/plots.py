"""Pictures a person can read: the stability lobe diagram and the Campbell diagram.

:func:`lobe_figure` draws, in the display units (:class:`~chatter_monitor.core.units.DisplayUnits`):

- the unstable depth intervals of the map, filled (a mesh over the map's own
  grid speeds, so the fill ends exactly at each interval's edges), and the lobe
  boundaries, numbered j (eq. 49) at each lobe's lowest point in view;
- the system instability threshold (vertical line) and the high-speed region
  above it, shaded: there the bar whirls unstably whatever the depth;
- the spindle's speed range (speeds outside it shaded grey);
- the deepest stable pockets (:func:`~chatter_monitor.recording.map_view.map_pockets`),
  marked at their peak with speed and depth;
- optionally operating points (a bag), coloured by verdict;
- optionally, below, the Campbell diagram of the configuration: forward and
  backward whirl frequencies against spindle speed, the line f = speed whose
  crossing with the first backward branch is the critical speed, and every
  forward mode's internal-damping threshold.

:func:`save_figure` writes PNG, SVG or a self-contained HTML page (the SVG
inline) by the file's extension.  Matplotlib with the Agg backend: no display.
"""

from __future__ import annotations

import html
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from chatter_monitor.core.errors import ConfigError
from chatter_monitor.core.units import DisplayUnits
from chatter_monitor.recording import palette
from chatter_monitor.recording.map_view import MapView, boundary_segments, default_view, map_pockets

FORMATS = (".png", ".svg", ".html")
DPI = 120


@dataclass(frozen=True)
class OperatingPoints:
    """Operating points to overlay (SI) with their verdicts (same length)."""

    speeds_rad_s: np.ndarray
    depths_m: np.ndarray
    verdicts: tuple[str, ...]
    label: str = "operating points"


def _mpl():
    import matplotlib
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt
    return matplotlib, plt


def check_output(path: str | Path) -> Path:
    """The output path if its extension is one of :data:`FORMATS`, else ConfigError."""
    p = Path(path)
    if p.suffix.lower() not in FORMATS:
        raise ConfigError(f"-o {p}: unknown picture type {p.suffix or '(none)'!r}; "
                          f"use one of {', '.join(FORMATS)}")
    return p


def lobe_figure(smap, *, units: DisplayUnits, view: MapView | None = None,
                points: OperatingPoints | None = None, campbell=None, pockets: int = 3,
                title: str | None = None, size_in: tuple[float, float] | None = None):
    """A matplotlib Figure with the lobe diagram (and the Campbell diagram below when
    ``campbell`` is a ``(CampbellResults, ThresholdResults)`` pair).  Returns
    ``(figure, lobe_axes, campbell_axes or None)``."""
    _, plt = _mpl()
    if view is None:
        view = default_view(smap, speeds_rad_s=None if points is None else points.speeds_rad_s,
                            depths_m=None if points is None else points.depths_m)
    if campbell is not None:
        fig, (ax, axc) = plt.subplots(2, 1, figsize=size_in or (11, 11), dpi=DPI,
                                      gridspec_kw={"height_ratios": [3, 2]})
    else:
        fig, ax = plt.subplots(figsize=size_in or (11, 6.5), dpi=DPI)
        axc = None
    draw_lobes(ax, smap, units=units, view=view, points=points, pockets=pockets)
    name = title if title is not None else _map_name(smap)
    ax.set_title(name, fontsize=12)
    if axc is not None:
        draw_campbell(axc, *campbell, units=units)
    fig.tight_layout()
    return fig, ax, axc


def draw_lobes(ax, smap, *, units: DisplayUnits, view: MapView, points: OperatingPoints | None = None,
               pockets: int = 3) -> None:
    """Draw the lobe diagram of ``smap`` on ``ax`` (see the module docstring)."""
    matplotlib, _ = _mpl()
    from matplotlib.colors import ListedColormap
    c = palette.rgb01
    x0, x1 = units.speed(view.speed_low_rad_s), units.speed(view.speed_high_rad_s)
    y0, y1 = units.depth(view.depth_min_m), units.depth(view.depth_max_m)
    speeds = np.asarray(smap.speeds, dtype=float)

    # --- unstable fill, rasterised column by column at the picture's resolution with
    # each interval edge interpolated linearly between the two neighbouring grid speeds
    # (as the boundary lines are drawn), so the fill ends on the line
    if view.log_depth:
        mask, col_edges, row_edges = unstable_raster(smap, view, columns=800, rows=300)
        cmap = ListedColormap([(1, 1, 1, 0), c(palette.UNSTABLE_FILL)])
        ax.pcolormesh(units.speed(col_edges), units.depth(row_edges), mask, cmap=cmap, vmin=0, vmax=1,
                      shading="flat", rasterized=True, zorder=1)
    else:
        mask, _, _ = unstable_raster(smap, view, columns=1200, rows=700)
        rgba = np.zeros(mask.shape + (4,), dtype=np.uint8)     # transparent where stable
        rgba[mask > 0] = palette.UNSTABLE_FILL
        ax.imshow(rgba, origin="lower", aspect="auto", interpolation="nearest",
                  extent=(x0, x1, y0, y1), zorder=1, resample=False)

    # --- boundaries: the edges of the unstable intervals (so every line is the edge of
    # the fill beside it); lobe numbers (j of eq. 49) at the lowest point of each stored
    # lobe curve that lies inside the view (a number that would sit on another is left out)
    from matplotlib.collections import LineCollection
    seg = boundary_segments(smap, view)
    if seg.size:
        seg = np.stack([units.speed(seg[..., 0]), units.depth(seg[..., 1])], axis=-1)
        ax.add_collection(LineCollection(seg, colors=[c(palette.LOBE_LINE)], linewidths=1.0, zorder=3))
    placed: list[tuple[float, float]] = []
    for curve in smap.lobes:
        s = np.asarray(curve.speeds_rad_s, dtype=float)
        d = np.asarray(curve.depths_m, dtype=float)
        ok = np.isfinite(s) & np.isfinite(d)
        if np.count_nonzero(ok) < 2:
            continue
        s, d = s[ok], d[ok]
        if curve.kind != "lobe" or s.size < 5:
            continue
        k = int(np.argmin(d))
        xs, ds = units.speed(s[k]), d[k]
        fx = (xs - x0) / (x1 - x0)
        fy = (ds - view.depth_min_m) / (view.depth_max_m - view.depth_min_m)
        if not (0.03 < fx < 0.97 and 0.0 <= fy < 0.9) or k in (0, s.size - 1):
            continue    # lowest point not inside the view (or at the piece's end)
        if any(abs(fx - px) < 0.03 and abs(fy - py) < 0.06 for px, py in placed):
            continue    # would sit on a neighbouring number
        placed.append((fx, fy))
        ax.annotate(str(curve.index), (xs, units.depth(ds)), xytext=(0, -3), textcoords="offset points",
                    ha="center", va="top", fontsize=8, color=c(palette.LOBE_LINE), zorder=6,
                    bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.8))

    # --- threshold and high-speed region
    th = smap.system_threshold
    if th is not None and math.isfinite(th) and th < view.speed_high_rad_s:
        xt = units.speed(th)
        ax.axvspan(max(xt, x0), x1, color=c(palette.HIGH_SPEED_FILL), alpha=0.55, zorder=0.5, lw=0)
        ax.axvline(xt, color=c(palette.THRESHOLD_LINE), lw=1.6, ls="--", zorder=4)
        ax.text(xt, 0.5, f" instability threshold {units.speed_text(th)}\n high-speed region:\n"
                f" unstable at any depth", transform=ax.get_xaxis_transform(), ha="left", va="center", fontsize=8,
                color=c(palette.THRESHOLD_LINE), zorder=6,
                bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="none", alpha=0.85))

    # --- spindle range
    if smap.spindle_range is not None:
        s_lo, s_hi = (units.speed(v) for v in smap.spindle_range)
        for a, b, text, where in ((x0, s_lo, f"spindle min {units.speed_text(smap.spindle_range[0])}", s_lo),
                                  (s_hi, x1, f"spindle max {units.speed_text(smap.spindle_range[1])}", s_hi)):
            if b > a:
                ax.axvspan(a, b, color=c(palette.SPINDLE_SHADE), alpha=0.6, zorder=0.6, lw=0)
            if x0 < where < x1:
                ax.axvline(where, color=c(palette.AXIS), lw=1.2, zorder=4)
                ax.text(where, 0.02, f" {text} ", transform=ax.get_xaxis_transform(), rotation=90,
                        ha="right" if where == s_hi else "left", va="bottom", fontsize=8,
                        color=c(palette.AXIS), zorder=6)

    # --- recommended pockets: with operating points, the monitor's pockets at their deepest
    # cut (stable there with the warning margin, where a recommendation goes); else the
    # map's deepest pockets within the spindle's range, marked at their peak
    if pockets:
        placed_x: list[float] = []
        for n, (p, at_depth) in enumerate(_pockets_to_mark(smap, points, pockets, x0, x1, units), start=1):
            xp = units.speed(p.centre_speed_rad_s)
            centre_shown = x0 < xp < x1
            if not centre_shown:     # the pocket reaches into view, its centre does not
                xp = min(max(xp, x0 + 0.04 * (x1 - x0)), x1 - 0.04 * (x1 - x0))
            if at_depth is None:
                yp = min(units.depth(p.max_stable_depth_m), y1)
                text = (f"P{n}: {units.speed_text(p.centre_speed_rad_s)}\nstable to "
                        f"{units.depth_text(p.max_stable_depth_m)}")
                label = "stable pockets (peak)"
            else:
                yp = units.depth(at_depth)
                ax.plot([units.speed(p.speed_low_rad_s), units.speed(p.speed_high_rad_s)], [yp, yp],
                        color=c(palette.POCKET_MARK), lw=4, alpha=0.35, zorder=6.5, solid_capstyle="butt")
                text = (f"P{n}: {units.speed_text(p.centre_speed_rad_s)}\nstable to "
                        f"{units.depth_text(p.max_stable_depth_m)}")
                if not centre_shown:
                    text = (f"P{n} {units.speed_text(p.speed_low_rad_s)}-{units.speed_text(p.speed_high_rad_s)}"
                            f"\ncentre {units.speed_text(p.centre_speed_rad_s)}, stable to "
                            f"{units.depth_text(p.max_stable_depth_m)}")
                label = "recommended pockets at the deepest cut"
            ax.plot([xp], [yp], marker="v", ms=9, color=c(palette.POCKET_MARK), zorder=7, ls="none",
                    label=label if n == 1 else None)
            # a label next to another one goes one row lower, so the two do not overlap
            row = sum(1 for x in placed_x if abs(x - xp) < 0.14 * (x1 - x0))
            placed_x.append(xp)
            ax.annotate(text, (xp, yp), xytext=(0, -12 - 30 * row), textcoords="offset points", ha="center", va="top",
                        fontsize=8, color=c(palette.POCKET_MARK), zorder=7,
                        bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="none", alpha=0.85))

    # --- operating points
    if points is not None and len(points.verdicts):
        sp = units.speed(np.asarray(points.speeds_rad_s, dtype=float))
        dp = units.depth(np.asarray(points.depths_m, dtype=float))
        ax.plot(sp, dp, color=(0.3, 0.3, 0.3), lw=0.6, alpha=0.6, zorder=7.5)
        verdicts = np.asarray(points.verdicts)
        for verdict, color in palette.VERDICT_COLORS.items():
            sel = verdicts == verdict
            if sel.any():
                ax.scatter(sp[sel], dp[sel], s=22, color=c(color), edgecolors="none",
                           zorder=8, label=f"{points.label}: {verdict}")

    ax.set_xlim(x0, x1)
    if view.log_depth:
        ax.set_yscale("log")
    ax.set_ylim(y0, y1)
    ax.set_xlabel(units.speed_label("spindle speed"))
    ax.set_ylabel(units.depth_label("axial depth of cut"))
    ax.grid(True, color=(0.85, 0.85, 0.85), lw=0.5, zorder=0)
    ax.set_axisbelow(True)
    handles, labels = ax.get_legend_handles_labels()
    from matplotlib.patches import Patch
    handles.insert(0, Patch(color=c(palette.UNSTABLE_FILL), label="unstable (chatter)"))
    labels.insert(0, "unstable (chatter)")
    # lower right: below the critical depth (the bottom quarter by default) the map is stable,
    # so the legend hides no fill, lobe or pocket label there
    ax.legend(handles, labels, loc="lower right", fontsize=8, framealpha=0.9).set_zorder(9)


def _pockets_to_mark(smap, points, count, x0, x1, units):
    """[(Pocket, depth it is drawn at or None for its peak)] inside the speed axis."""
    if points is not None and len(points.verdicts):
        from chatter_monitor.monitor.evaluator import Evaluator
        depths = np.asarray(points.depths_m, dtype=float)
        depths = depths[np.isfinite(depths)]
        if depths.size and depths.max() > 0:
            deepest = float(depths.max())
            found = Evaluator(smap).best_pockets(deepest, count + 6)
            return [(p, deepest) for p in found if units.speed(p.speed_high_rad_s) > x0
                    and units.speed(p.speed_low_rad_s) < x1][:count]
    found = map_pockets(smap, count=count + 6)
    return [(p, None) for p in found if x0 < units.speed(p.centre_speed_rad_s) < x1][:count]


def unstable_raster(smap, view: MapView, columns: int = 1600, rows: int = 1000):
    """The unstable region inside ``view`` as a (rows, columns) 0/1 array (row 0 at the
    bottom), with the column edges (rad/s) and row edges (m).  Each column takes the
    intervals of its two neighbouring grid speeds, edges interpolated linearly when
    both have the same number of intervals (else those of the nearer speed)."""
    col_edges = np.linspace(view.speed_low_rad_s, view.speed_high_rad_s, columns + 1)
    row_edges = (np.geomspace(view.depth_min_m, view.depth_max_m, rows + 1) if view.log_depth
                 else np.linspace(0.0, view.depth_max_m, rows + 1))
    xs = 0.5 * (col_edges[:-1] + col_edges[1:])
    ys = 0.5 * (row_edges[:-1] + row_edges[1:])
    speeds = np.asarray(smap.speeds, dtype=float)
    mask = np.zeros((rows, columns))
    j = np.clip(np.searchsorted(speeds, xs), 1, speeds.size - 1)
    for k, (x, i) in enumerate(zip(xs, j)):
        if not (speeds[0] <= x <= speeds[-1]):
            continue
        a, b = smap.intervals[i - 1], smap.intervals[i]
        t = (x - speeds[i - 1]) / (speeds[i] - speeds[i - 1])
        if a.shape == b.shape:
            iv = (1 - t) * a + t * b
        else:
            iv = a if t < 0.5 else b
        for lo, hi in iv:
            mask[(ys >= lo) & (ys <= hi), k] = 1.0
    return mask, col_edges, row_edges


def draw_campbell(ax, campbell, thresholds, *, units: DisplayUnits, modes: int | None = None) -> None:
    """Whirl frequencies (Hz) over spindle speed (display unit), the f = speed line and
    its first crossing with the backward branch (critical speed), and each forward
    mode's instability threshold (decay rate 0); the lowest ``modes`` (default 4)."""
    _, _ = _mpl()
    n = min(4 if modes is None else modes, campbell.forward_frequency.shape[1])   # the lowest modes
    x = units.speed(campbell.speeds)
    colors = ["#1f77b4", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22", "#7f7f7f"]
    for j in range(n):
        col = colors[j % len(colors)]
        ax.plot(x, campbell.forward_frequency[:, j] / (2 * np.pi), color=col, lw=1.3, label=f"FW{j + 1}")
        ax.plot(x, campbell.backward_frequency[:, j] / (2 * np.pi), color=col, lw=1.0, ls="--",
                label=f"BW{j + 1}")
    ax.plot(x, campbell.speeds / (2 * np.pi), color="black", lw=0.8, ls=":", label="f = spindle speed")
    top = float(np.nanmax(campbell.forward_frequency[:, :n])) / (2 * np.pi)
    cs = thresholds.critical_speed
    if cs is not None:
        ax.plot([units.speed(cs)], [cs / (2 * np.pi)], marker="o", ms=7, color="black", zorder=5)
        ax.annotate(f"critical speed {units.speed_text(cs)}", (units.speed(cs), cs / (2 * np.pi)),
                    xytext=(8, 8), textcoords="offset points", fontsize=8, va="bottom",
                    bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="none", alpha=0.85))
    for j, t in enumerate(thresholds.mode_thresholds[:n]):
        if t is None:
            continue
        col = colors[j % len(colors)]
        mark = "  <- system threshold" if t == thresholds.system_threshold else ""
        ax.axvline(units.speed(t), color=col, lw=0.9, ls="-.", alpha=0.9)
        right = units.speed(t) > x[0] + 0.6 * (x[-1] - x[0])
        ax.text(units.speed(t), 0.97 - 0.06 * j, f" FW{j + 1} threshold {units.speed_text(t)}{mark} ",
                transform=ax.get_xaxis_transform(), fontsize=7.5, color=col, va="top",
                ha="right" if right else "left")
    ax.set_xlim(x[0], x[-1])
    ax.set_ylim(0, top * 1.05)
    ax.ticklabel_format(axis="x", style="plain", useOffset=False)
    ax.set_xlabel(units.speed_label("spindle speed"))
    ax.set_ylabel("whirl frequency (Hz)")
    ax.set_title("Campbell diagram: forward (solid) and backward (dashed) whirl", fontsize=11)
    ax.grid(True, color=(0.85, 0.85, 0.85), lw=0.5)
    ax.legend(loc="upper left", fontsize=7, ncol=2, framealpha=0.9)


def save_figure(fig, path: str | Path, *, title: str = "", summary: list[tuple[str, str]] | None = None,
                dpi: int | None = None) -> Path:
    """Write ``fig`` as PNG, SVG or self-contained HTML (by extension); closes it."""
    _, plt = _mpl()
    p = check_output(path)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        kind = p.suffix.lower()
        if kind == ".png":
            fig.savefig(p, dpi=dpi or fig.dpi)
        elif kind == ".svg":
            fig.savefig(p, format="svg")
        else:
            buf = io.StringIO()
            fig.savefig(buf, format="svg")
            svg = buf.getvalue()
            svg = svg[svg.index("<svg"):]        # drop the XML prolog and doctype
            rows = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>"
                           for k, v in (summary or []))
            p.write_text(
                "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
                f"<title>{html.escape(title or 'stability lobe diagram')}</title>"
                "<style>body{font-family:sans-serif;margin:1em}table{border-collapse:collapse}"
                "th,td{padding:2px 10px;text-align:left;border-bottom:1px solid #ddd}"
                "svg{max-width:100%;height:auto}</style></head><body>"
                f"<h1>{html.escape(title or 'stability lobe diagram')}</h1>"
                f"<table>{rows}</table>\n{svg}\n</body></html>\n", encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"-o {p}: cannot write: {exc.strerror}") from None
    finally:
        plt.close(fig)
    return p


def summary_rows(smap, units: DisplayUnits) -> list[tuple[str, str]]:
    """Key numbers of a map in display units (for the HTML page and the CLI)."""
    rows = [("speed range of the map", f"{units.speed_text(smap.speed_range[0])} - "
                                       f"{units.speed_text(smap.speed_range[1])}"),
            ("depth range of the map", f"0 - {units.depth_text(smap.depth_max)}")]
    if smap.critical_depth is not None:
        rows.append(("critical depth (chatter starts)", units.depth_text(smap.critical_depth)))
    if smap.system_threshold is not None:
        rows.append(("system instability threshold", units.speed_text(smap.system_threshold)))
    if smap.critical_speed is not None:
        rows.append(("critical speed", units.speed_text(smap.critical_speed)))
    if smap.spindle_range is not None:
        rows.append(("spindle range", f"{units.speed_text(smap.spindle_range[0])} - "
                                      f"{units.speed_text(smap.spindle_range[1])}"))
    return rows


def _map_name(smap) -> str:
    name = (smap.config or {}).get("name") if isinstance(smap.config, dict) else None
    return f"Stability lobe diagram: {name}" if name else "Stability lobe diagram"


__all__ = ["FORMATS", "OperatingPoints", "lobe_figure", "draw_lobes", "draw_campbell", "save_figure",
           "summary_rows", "check_output"]
