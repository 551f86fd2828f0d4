"""The paper's figures as PNGs (matplotlib, object API on the Agg canvas; no pyplot global state).

From Arrichiello et al. 2009: the path over the map with the targets (numbered by mission sequence), the
safety zones (the plan's fences) and the true obstacles and shore (the world); desired vs measured speed
(``U_NSB`` vs ``U``); desired vs measured course (``CHI_NSB`` vs ``CHI``, what the heading autopilot steers,
unwrapped so a course through south does not jump by 360 deg); the heading error (``E_CHI``, wrapped). Each
for the first 300 s of the mission and for the whole mission. Everything arrives here already in the local
frame (metres north/east) and in seconds; this module does no file reading.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mavlink_sim.runner.tlog_read import Series
from mavlink_sim.runner.track import FloatArray

if TYPE_CHECKING:
    from matplotlib.figure import Figure
    from matplotlib.legend import Legend

__all__ = ["FIGURES", "FIRST_WINDOW_S", "MapLayers", "PathData", "draw_figures", "unwrapped_deg"]

FIRST_WINDOW_S = 300.0
NorthEast = tuple[float, float]


@dataclass(frozen=True)
class MapLayers:
    """What is drawn under the path, in local metres.

    Attributes
    ----------
    targets
        ``(seq, north_m, east_m)``.
    zone_circles
        Safety zones from the plan: ``(north_m, east_m, radius_m, inclusion)``.
    zone_polygons
        ``(vertices, inclusion)``.
    obstacle_circles
        True obstacles from the world: ``(name, north_m, east_m, radius_m)``.
    obstacle_polygons
        ``(name, vertices)``.
    shore
        The shore polygon (inclusion), may be empty.
    restore
        The restore point (rally point, else home), if any.
    """

    targets: tuple[tuple[int, float, float], ...] = ()
    zone_circles: tuple[tuple[float, float, float, bool], ...] = ()
    zone_polygons: tuple[tuple[tuple[NorthEast, ...], bool], ...] = ()
    obstacle_circles: tuple[tuple[str, float, float, float], ...] = ()
    obstacle_polygons: tuple[tuple[str, tuple[NorthEast, ...]], ...] = ()
    shore: tuple[NorthEast, ...] = ()
    restore: NorthEast | None = None


@dataclass(frozen=True)
class PathData:
    """The path to draw: time (s, same clock as ``t0_s`` in :func:`draw_figures`) and local position.

    ``contacts`` are marked with a red cross, ``deepest`` (if any) with a marker and its label.
    """

    t_s: FloatArray
    north_m: FloatArray
    east_m: FloatArray
    label: str = "path"
    contacts: tuple[NorthEast, ...] = field(default=())
    deepest: tuple[float, float, str] | None = None
    """The deepest entry into a safety zone: ``(north_m, east_m, label)``, e.g. ``"2.90 m into circle 22"``."""


def _window(t_s: FloatArray, t0_s: float, span_s: float | None) -> np.ndarray:
    rel = t_s - t0_s
    if span_s is None:
        return np.asarray(rel >= 0.0)
    return np.asarray((rel >= 0.0) & (rel <= span_s))


def _closed(vertices: Sequence[NorthEast]) -> tuple[list[float], list[float]]:
    east = [v[1] for v in vertices] + [vertices[0][1]]
    north = [v[0] for v in vertices] + [vertices[0][0]]
    return east, north


def _draw_map(fig: Figure, layers: MapLayers, path: PathData, *, t0_s: float, span_s: float | None, title: str) -> None:
    ax = fig.add_subplot(1, 1, 1)
    theta = np.linspace(0.0, 2.0 * math.pi, 73)
    if layers.shore:
        east, north = _closed(layers.shore)
        ax.plot(east, north, color="saddlebrown", linewidth=2.0, label="shore")
    for i, (name, n, e, r) in enumerate(layers.obstacle_circles):
        ax.fill(e + r * np.sin(theta), n + r * np.cos(theta), color="dimgray", label="obstacle" if i == 0 else None)
        ax.annotate(name, (e, n - r), textcoords="offset points", xytext=(0, -7), fontsize=6, ha="center",
                    color="dimgray")  # fmt: skip
    for i, (name, vertices) in enumerate(layers.obstacle_polygons):
        east, north = _closed(vertices)
        label = "obstacle" if i == 0 and not layers.obstacle_circles else None
        ax.fill(east, north, color="dimgray", label=label)
        ax.annotate(name, (float(np.mean(east[:-1])), float(min(north))), textcoords="offset points",
                    xytext=(0, -7), fontsize=6, ha="center", color="dimgray")  # fmt: skip
    labelled: set[bool] = set()  # legend entries drawn: exclusion zone (False), keep-in fence (True)

    def zone_label(inclusion: bool) -> str | None:
        if inclusion in labelled:
            return None
        labelled.add(inclusion)
        return "keep-in fence" if inclusion else "safety zone"

    for n, e, r, inclusion in layers.zone_circles:
        style = "-" if inclusion else "--"
        ax.plot(e + r * np.sin(theta), n + r * np.cos(theta), style, color="tab:red", linewidth=1.0,
                label=zone_label(inclusion))  # fmt: skip
    for vertices, inclusion in layers.zone_polygons:
        east, north = _closed(vertices)
        ax.plot(east, north, "-" if inclusion else "--", color="tab:red", linewidth=1.0,
                label=zone_label(inclusion))  # fmt: skip
    if layers.targets:
        ax.scatter([t[2] for t in layers.targets], [t[1] for t in layers.targets], marker="x", color="tab:blue",
                   zorder=5, label="target")  # fmt: skip
        for seq, n, e in layers.targets:
            ax.annotate(str(seq), (e, n), textcoords="offset points", xytext=(3, 3), fontsize=7, color="tab:blue")
    if layers.restore is not None:
        ax.scatter([layers.restore[1]], [layers.restore[0]], marker="*", s=80, color="tab:green", zorder=6,
                   label="restore")  # fmt: skip
    mask = _window(path.t_s, t0_s, span_s)
    if not mask.any():
        mask = np.ones_like(path.t_s, dtype=bool)
    if mask.any():
        ax.plot(path.east_m[mask], path.north_m[mask], color="black", linewidth=1.0, label=path.label)
        start = int(np.argmax(mask))
        ax.scatter([path.east_m[start]], [path.north_m[start]], marker="o", color="black", zorder=6)
    for n, e in path.contacts:
        ax.scatter([e], [n], marker="X", s=90, color="red", zorder=7, label="contact")
    if path.deepest is not None:
        n, e, text = path.deepest
        ax.scatter([e], [n], marker="v", s=70, color="darkorange", edgecolors="black", linewidths=0.6, zorder=8,
                   label="deepest zone entry")  # fmt: skip
        ax.annotate(text, (e, n), textcoords="offset points", xytext=(6, -12), fontsize=7, color="darkorange",
                    fontweight="bold", zorder=8)  # fmt: skip
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_title(title)
    ax.grid(True, linewidth=0.3)
    ax.legend(loc="best", fontsize=7)


def _wrapped_deg(values_rad: FloatArray) -> FloatArray:
    """Degrees in [-180, 180), with NaN inserted where the angle wraps so the line is not drawn across."""
    deg = np.degrees(np.mod(values_rad + math.pi, 2.0 * math.pi) - math.pi)
    jumps = np.abs(np.diff(deg)) > 180.0
    out = deg.astype(np.float64).copy()
    out[1:][jumps] = np.nan
    return out


def unwrapped_deg(
    values_rad: FloatArray, t_s: FloatArray, reference: tuple[FloatArray, FloatArray] | None
) -> FloatArray:
    """Angles in degrees without the jumps at +-180 (a course through south stays continuous).

    Without ``reference`` the series is unwrapped on its own. With ``reference`` (its unwrapped degrees and
    times) each value is put on the reference's turn: ``reference + wrap(value - reference)``, so a desired
    course is drawn next to the measured one it is compared with, never 360 deg away.
    """
    if reference is None:
        return np.degrees(np.unwrap(values_rad)).astype(np.float64)
    ref_deg, ref_t = reference
    if not len(ref_deg):
        return np.degrees(np.unwrap(values_rad)).astype(np.float64)
    ref = np.interp(t_s, ref_t, ref_deg)
    delta = np.mod(np.degrees(values_rad) - ref + 180.0, 360.0) - 180.0
    return np.asarray(ref + delta, dtype=np.float64)


def _draw_series(
    fig: Figure,
    curves: Sequence[tuple[Series, str, str]],
    *,
    t0_s: float,
    span_s: float | None,
    ylabel: str,
    title: str,
    angle: bool,
    unwrap: bool = False,
) -> None:
    """One figure of time series.

    ``angle``: radians drawn in degrees, wrapped to [-180, 180) with gaps at a wrap; with ``unwrap``
    unwrapped instead, the last curve (the measured one) on its own and the others on its turns
    (:func:`unwrapped_deg`).
    """
    ax = fig.add_subplot(1, 1, 1)
    reference: tuple[FloatArray, FloatArray] | None = None
    for series, label, color in curves[::-1] if unwrap else curves:
        mask = _window(series.t_s, t0_s, span_s)
        t_s, raw = series.t_s[mask], series.value[mask]
        if angle and unwrap:
            values = unwrapped_deg(raw, t_s, reference)
            if reference is None:
                reference = (values, t_s)
        else:
            values = _wrapped_deg(raw) if angle else raw
        ax.plot(t_s - t0_s, values, color=color, linewidth=0.9, label=label)
    ax.set_xlabel("time since mission start [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, linewidth=0.3)
    ax.legend(loc="best", fontsize=8)


def _save(fig: Figure, path: Path) -> Path:
    if _REMEMBER_BEST_LEGEND:
        _remember_best_legend(fig)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


_REMEMBER_BEST_LEGEND = True
"""Off only in the test that proves the figures the same without it."""


def _remember_best_legend(fig: Figure) -> None:
    """Search each ``loc="best"`` legend's place once per layout, not at every call during a save.

    matplotlib searches the place again each time the legend's extent is asked for (the layout asks
    once, the save four more times), and each search goes through every vertex of every line: with a
    whole mission's series that is about half of drawing a figure. Between those calls nothing that
    the search reads changes (the figure is complete before it is laid out and saved) except the
    axes' place in pixels (the layout, the save's dpi), which is part of the key: the answer is the one
    matplotlib's own search gives, so the figure is the same (``tests/runner/test_plots_and_tlog.py``).
    A matplotlib without that search method is left alone.
    """
    for ax in fig.axes:
        legend = ax.get_legend()
        search = getattr(legend, "_find_best_position", None)
        if legend is not None and search is not None:
            setattr(legend, "_find_best_position", _RememberedSearch(legend, search))  # noqa: B010 - this one's own


class _RememberedSearch:
    """A legend's ``_find_best_position``, searched once per (legend size, axes place in pixels)."""

    def __init__(self, legend: Legend, search: Callable[[float, float, object], tuple[float, float]]) -> None:
        self.legend = legend
        self.search = search
        self.found: dict[tuple[float, ...], tuple[float, float]] = {}

    def __call__(self, width: float, height: float, renderer: object) -> tuple[float, float]:
        key = (width, height, *self.legend.get_bbox_to_anchor().bounds)
        if key not in self.found:
            self.found[key] = self.search(width, height, renderer)
        return self.found[key]


#: Every figure, in the order :func:`draw_figures` writes them (file name without ``.png``).
FIGURES = tuple(
    f"{kind}_{suffix}" for suffix in ("300s", "full") for kind in ("path", "speed", "heading", "heading_error")
)


def draw_figures(
    out_dir: str | Path,
    layers: MapLayers,
    path: PathData | None,
    named: dict[str, Series],
    *,
    t0_s: float,
    title: str = "",
    only: Collection[str] | None = None,
) -> list[Path]:
    """Write the figures; returns the files written.

    Parameters
    ----------
    out_dir
        Directory (created if needed).
    layers
        Map layers.
    path
        The path (truth track or logged position), or None to skip the map.
    named
        NAMED_VALUE_FLOAT series (``U_NSB``, ``U``, ``CHI_NSB``, ``CHI``, ``E_CHI``); missing ones skip
        their figure.
    t0_s
        Mission start on the series' clock; the time axes start there.
    title
        Prefix for the figure titles (the scenario name).
    only
        Draw only these of :data:`FIGURES` (None: all); the files come back in :data:`FIGURES` order.
    """
    from matplotlib.figure import Figure  # noqa: PLC0415 - matplotlib (~0.5 s to import) only where something is drawn

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    prefix = f"{title}: " if title else ""
    wanted = set(FIGURES if only is None else only)
    for span_s, suffix, span_text in ((FIRST_WINDOW_S, "300s", "first 300 s"), (None, "full", "whole mission")):
        if f"path_{suffix}" in wanted and path is not None and len(path.t_s):
            fig = Figure(figsize=(6.4, 7.2))
            _draw_map(fig, layers, path, t0_s=t0_s, span_s=span_s, title=f"{prefix}path, {span_text}")
            written.append(_save(fig, out / f"path_{suffix}.png"))
        if f"speed_{suffix}" in wanted and "U_NSB" in named and "U" in named:
            fig = Figure(figsize=(8.0, 3.6))
            curves = [(named["U_NSB"], "desired $U_{NSB}$", "tab:red"), (named["U"], "measured $U$", "tab:blue")]
            _draw_series(
                fig,
                curves,
                t0_s=t0_s,
                span_s=span_s,
                ylabel="speed [m/s]",
                title=f"{prefix}speed, {span_text}",
                angle=False,
            )
            written.append(_save(fig, out / f"speed_{suffix}.png"))
        if f"heading_{suffix}" in wanted and "CHI_NSB" in named and "CHI" in named:
            fig = Figure(figsize=(8.0, 3.6))
            curves = [
                (named["CHI_NSB"], "desired $\\chi_{NSB}$", "tab:red"),
                (named["CHI"], "measured $\\chi$", "tab:blue"),
            ]
            _draw_series(
                fig,
                curves,
                t0_s=t0_s,
                span_s=span_s,
                ylabel="course [deg] (unwrapped)",
                title=f"{prefix}course, desired vs measured, {span_text}",
                angle=True,
                unwrap=True,
            )
            written.append(_save(fig, out / f"heading_{suffix}.png"))
        if f"heading_error_{suffix}" in wanted and "E_CHI" in named:
            fig = Figure(figsize=(8.0, 3.6))
            curves = [(named["E_CHI"], "$\\chi_{NSB} - \\chi$", "tab:purple")]
            _draw_series(
                fig,
                curves,
                t0_s=t0_s,
                span_s=span_s,
                ylabel="heading error [deg]",
                title=f"{prefix}heading error, {span_text}",
                angle=True,
            )
            written.append(_save(fig, out / f"heading_error_{suffix}.png"))
    return written
