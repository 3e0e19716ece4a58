"""The mission picture: ground truth, explored map, scout and worker graphs, routes and goals, as a PNG.

``draw_mission(record, path)`` renders one mission record (see :func:`draw_mission`) with an
object-oriented matplotlib :class:`~matplotlib.figure.Figure` on an Agg canvas, so it never
touches pyplot's global state and is safe to call from services and worker threads.

Conventions: map frame = ROS REP-103, x to the right and y up, metres; grids have row 0 at the
bottom and cell (row, col) covers ``[x0 + col·res, x0 + (col+1)·res) × [y0 + row·res, ...)``,
as in nav2_map_server. Line widths and marker sizes are in points; graph details shrink with the
map span so a 365 m map stays legible, the goal and start markers keep one readable size.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import colormaps, patheffects
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.path import Path as MplPath

logger = logging.getLogger(__name__)
Extent = tuple[float, float, float, float]   # x0, x1, y0, y1 in metres, as imshow's extent

FIGURE_WIDTH_IN = 8.0
DPI = 150
_AXES_WIDTH_IN = 7.0          # what the axes get of the width after the y label and margins
_DECORATION_HEIGHT_IN = 1.8   # title (two lines), x label and a legend of up to three rows
_MAX_PLOT_HEIGHT_IN = 8.4
_MIN_PLOT_HEIGHT_IN = 2.4
_REFERENCE_SPAN_M = 40.0      # the map span at which graph details have scale 1

# Colours: Okabe-Ito for the mission elements, tab10/tab20 for the worker components.
TRUTH_RGBA = (0.45, 0.45, 0.45, 0.30)
FREE_RGBA = (0.87, 0.92, 0.96, 1.0)
OCCUPIED_RGBA = (0.12, 0.12, 0.14, 1.0)
SCOUT_GRAPH_COLOUR = "#8a96a3"
VISITED_COLOUR = "#2b3a4a"
SCOUT_PATH_COLOUR = "#0072B2"
PREFERRED_COLOUR = "#4d4d4d"
ROUTE_COLOUR = "#D81B60"
UNRESOLVED_COLOUR = "#E41A1C"
SCOUT_START_COLOUR = "#009E73"
WORKER_START_COLOUR = "#E69F00"
CLOSED_COLOUR = "#7B3294"

# tab10 / tab20 indices used for worker components: orange, green, purple, brown, olive, cyan.
_TAB10_COMPONENTS = np.array([1, 2, 4, 5, 8, 9])
_TAB20_COMPONENTS = np.array([2, 4, 8, 10, 16, 18, 3, 5, 9, 11, 17, 19])


class FigureRecordError(ValueError):
    """A mission record that cannot be drawn: nothing to draw, or an array of the wrong shape."""

    def __init__(self, field: str, reason: str):
        self.field = field
        self.reason = reason
        super().__init__(f"mission record field {field!r}: {reason}")


@dataclass(frozen=True)
class _Style:
    """Line widths and marker sizes in points for one map span; graph details shrink with the span."""

    graph_lw: float
    node_ms: float
    visited_mew: float
    component_lw: float
    path_lw: float
    route_lw: float

    @classmethod
    def for_span(cls, span_m: float) -> _Style:
        detail = float(np.clip(np.sqrt(_REFERENCE_SPAN_M / span_m), 0.3, 1.3))   # 1 at a 40 m span
        return cls(graph_lw=0.6 * detail, node_ms=2.6 * detail, visited_mew=0.9 * detail,
                   component_lw=4.5 * detail, path_lw=max(0.8, 1.4 * detail), route_lw=max(2.0, 3.0 * detail))


def figure_size_in(width_m: float, height_m: float) -> tuple[float, float]:
    """Figure (width, height) in inches for a map of ``width_m`` × ``height_m`` metres.

    The width is fixed at :data:`FIGURE_WIDTH_IN`; the height follows the map's aspect ratio,
    clipped, plus room for the title, the x label and the legend, rounded to 0.2 in so the PNG
    is a whole number of pixels at :data:`DPI`.
    """
    if not (width_m > 0 and height_m > 0):
        raise FigureRecordError("extent", f"map size must be positive, got {width_m} x {height_m} m")
    plot_h = float(np.clip(_AXES_WIDTH_IN * height_m / width_m, _MIN_PLOT_HEIGHT_IN, _MAX_PLOT_HEIGHT_IN))
    return FIGURE_WIDTH_IN, round((plot_h + _DECORATION_HEIGHT_IN) / 0.2) * 0.2


def draw_mission(record: dict[str, Any], path: str | Path, *, title: str | None = None) -> Path:
    """Draw one mission record to a PNG at ``path`` and return the path.

    Parameters
    ----------
    record : dict
        ``truth`` {obstacles bool (H, W), resolution_m, origin_xy_m} and/or ``map`` {cells int8
        (H, W) -1/0/100, resolution_m, origin_xy_m}, both row 0 at the bottom; optionally
        ``scenario``, ``method``, ``status`` ("validated" | "unresolved"), ``scout_distance_m``,
        ``scout_path`` (n, 2) m, ``scout_start`` / ``worker_start`` (x, y, yaw) m and rad,
        ``goals`` (m, 2) m without the worker start, ``scout_graph`` {poses (n, 3), edges (e, 2)
        indices into poses, visited (n,)}, ``worker_components`` {node_ids (k,), labels (k,),
        edges (f, 2)} where ids >= 0 index the scout graph poses and ``-1 - i`` is goal vertex i
        (0 = worker start) and edges hold ids, ``preferred_route`` (m+1, 2), ``route`` (r, 2)
        and ``unresolved`` (u, 2) goal pairs (0 = worker start), ``closed_region`` {mask bool (H, W) on the
        map's grid}: where the worker's disk is confined by observed obstacles, when infeasibility was proven.
        Missing or None keys are skipped.
    path : str or Path
        Where to write the PNG (the parent directory must exist).
    title : str, optional
        Replaces the first title line (scenario and method); the status line always follows.

    Raises
    ------
    FigureRecordError
        If the record has neither ``truth`` nor ``map``, or an array has the wrong shape.
    """
    path = Path(path)
    x0, x1, y0, y1 = _world_extent(record)
    style = _Style.for_span(max(x1 - x0, y1 - y0))
    fig = Figure(figsize=figure_size_in(x1 - x0, y1 - y0), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()

    goal_xy = _goal_points(record)
    handles: list[Any] = []
    handles += _draw_grids(ax, record)
    handles += _draw_closed_region(ax, record)
    handles += _draw_scout_graph(ax, record.get("scout_graph"), style)
    handles += _draw_components(ax, record.get("worker_components"), record.get("scout_graph"), goal_xy,
                                style)
    handles += _draw_paths(ax, record, goal_xy, style)
    handles += _draw_markers(ax, record, goal_xy)

    ax.set(xlim=(x0, x1), ylim=(y0, y1), aspect="equal", xlabel="x [m]", ylabel="y [m]")
    ax.tick_params(labelsize=8)
    ax.set_title(_title_text(record, title), fontsize=10)
    if handles:
        fig.legend(handles=handles, loc="outside lower center", ncol=min(4, len(handles)),
                   fontsize=7.5, frameon=False, handlelength=2.2, columnspacing=1.4)
    fig.savefig(path, dpi=DPI, format="png")
    logger.info("wrote mission figure %s (%s)", path, record.get("scenario", "?"))
    return path


def _grid_spec(grid: dict[str, Any], key: str, array_key: str) -> tuple[np.ndarray, Extent]:
    """The 2-D array of a grid entry and its extent [x0, x1, y0, y1] in metres."""
    arr = np.asarray(grid.get(array_key))
    if arr.ndim != 2 or 0 in arr.shape:
        raise FigureRecordError(f"{key}.{array_key}", f"must be a non-empty 2-D array, got shape {arr.shape}")
    res = float(grid.get("resolution_m", 0.0))
    if not res > 0:
        raise FigureRecordError(f"{key}.resolution_m", f"must be positive, got {res!r}")
    ox, oy = (float(v) for v in grid.get("origin_xy_m", (0.0, 0.0))[:2])
    h, w = arr.shape
    return arr, (ox, ox + w * res, oy, oy + h * res)


def _world_extent(record: dict[str, Any]) -> Extent:
    """The union of the truth and map extents, metres."""
    extents = [_grid_spec(record[k], k, a)[1] for k, a in (("truth", "obstacles"), ("map", "cells"))
               if record.get(k) is not None]
    if not extents:
        raise FigureRecordError("truth", "a record needs 'truth' or 'map' to be drawn")
    e = np.asarray(extents)
    return float(e[:, 0].min()), float(e[:, 1].max()), float(e[:, 2].min()), float(e[:, 3].max())


def _rgba_image(layers: list[tuple[np.ndarray, tuple[float, ...]]], shape: tuple[int, int]) -> np.ndarray:
    """An (H, W, 4) image, transparent where no mask is set; later masks paint over earlier ones."""
    img = np.zeros((*shape, 4), dtype=np.float32)
    for mask, rgba in layers:
        img[mask] = rgba
    return img


def _draw_grids(ax: Axes, record: dict[str, Any]) -> list[Any]:
    """Faint ground-truth obstacles, then the explored map: free light, occupied dark, unknown clear."""
    handles: list[Any] = []
    common = dict(origin="lower", interpolation="antialiased", interpolation_stage="rgba")
    if record.get("truth") is not None:
        obst, ext = _grid_spec(record["truth"], "truth", "obstacles")
        ax.imshow(_rgba_image([(obst.astype(bool), TRUTH_RGBA)], obst.shape), extent=ext, zorder=0, **common)
        handles.append(_patch(TRUTH_RGBA, "ground-truth obstacle"))
    if record.get("map") is not None:
        cells, ext = _grid_spec(record["map"], "map", "cells")
        img = _rgba_image([(cells == 0, FREE_RGBA), (cells > 0, OCCUPIED_RGBA)], cells.shape)
        ax.imshow(img, extent=ext, zorder=1, **common)
        handles += [_patch(FREE_RGBA, "observed free"), _patch(OCCUPIED_RGBA, "observed occupied")]
    return handles


def _draw_closed_region(ax: Axes, record: dict[str, Any]) -> list[Any]:
    """The boundary of the region the worker cannot leave (infeasible_proven), as a contour on the map's grid."""
    region = record.get("closed_region")
    if region is None or record.get("map") is None:
        return []
    mask = np.asarray(region["mask"], dtype=float)
    _, (x0, x1, y0, y1) = _grid_spec(record["map"], "map", "cells")
    rows, cols = mask.shape
    xs = np.linspace(x0, x1, cols, endpoint=False) + (x1 - x0) / cols / 2
    ys = np.linspace(y0, y1, rows, endpoint=False) + (y1 - y0) / rows / 2
    ax.contour(xs, ys, mask, levels=[0.5], colors=[CLOSED_COLOUR], linewidths=1.6, zorder=4.5)
    return [Line2D([], [], color=CLOSED_COLOUR, lw=1.6, label="closed off for the worker (proof)")]


def _patch(rgba: tuple[float, ...], label: str) -> Line2D:
    """A square legend swatch."""
    return Line2D([], [], ls="none", marker="s", ms=8, mfc=rgba, mec=(0.3, 0.3, 0.3, 0.6), mew=0.5,
                  label=label)


def _xy_array(value: Any, field: str, cols: int = 2) -> np.ndarray | None:
    """``value`` as an (n, cols) float array (only the first two columns kept), None if absent or empty."""
    if value is None:
        return None
    arr = np.asarray(value, dtype=float)
    if arr.size == 0:
        return None
    if arr.ndim != 2 or arr.shape[1] < cols:
        raise FigureRecordError(field, f"must have shape (n, {cols}), got {arr.shape}")
    return arr[:, :2]


def _edge_array(value: Any, field: str) -> np.ndarray:
    """``value`` as an (e, 2) int array, (0, 2) if absent or empty."""
    arr = np.zeros((0, 2), dtype=np.int64) if value is None else np.asarray(value, dtype=np.int64)
    if arr.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise FigureRecordError(field, f"must have shape (e, 2), got {arr.shape}")
    return arr


def _goal_points(record: dict[str, Any]) -> np.ndarray | None:
    """Goal vertex positions (m+1, 2) in metres: row 0 the worker start (NaN if unknown), row i goal i.

    What is missing is taken from the preferred route, which runs from the worker start through
    the goals in order.
    """
    goals = _xy_array(record.get("goals"), "goals")
    preferred = _xy_array(record.get("preferred_route"), "preferred_route")
    start = record.get("worker_start")
    if goals is None:
        goals = preferred[1:] if preferred is not None else np.zeros((0, 2))
    if start is not None:
        start_xy = np.asarray(start, dtype=float).ravel()[:2]
    else:
        start_xy = preferred[0] if preferred is not None else np.full(2, np.nan)
    if len(goals) == 0 and not np.isfinite(start_xy).all():
        return None
    return np.vstack([start_xy, goals])


def _dart(yaw_rad: float) -> MplPath:
    """A heading marker: an arrowhead pointing along ``yaw_rad`` (counter-clockwise from +x)."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    outline = np.array([[1.0, 0.0], [-0.7, 0.6], [-0.35, 0.0], [-0.7, -0.6], [1.0, 0.0]])
    return MplPath(outline @ np.array([[c, s], [-s, c]]), closed=True)


def _draw_scout_graph(ax: Axes, graph: dict[str, Any] | None, style: _Style) -> list[Any]:
    """G_S: edges as thin lines, nodes as small dots, visited nodes ringed."""
    if graph is None:
        return []
    poses = _xy_array(graph.get("poses"), "scout_graph.poses", cols=3)
    if poses is None:
        return []
    edges = _edge_array(graph.get("edges"), "scout_graph.edges")
    if edges.size and (edges.min() < 0 or edges.max() >= len(poses)):
        raise FigureRecordError("scout_graph.edges", f"indices must lie in [0, {len(poses)})")
    ax.add_collection(LineCollection(poses[edges], colors=SCOUT_GRAPH_COLOUR, linewidths=style.graph_lw,
                                     alpha=0.8, zorder=2))
    ax.plot(poses[:, 0], poses[:, 1], ls="none", marker="o", ms=style.node_ms, mfc=SCOUT_GRAPH_COLOUR,
            mec="none", zorder=3)
    handles = [Line2D([], [], color=SCOUT_GRAPH_COLOUR, lw=0.8, marker="o", ms=3, label="scout graph $G_S$")]
    visited = graph.get("visited")
    if visited is not None and np.any(visited):
        vis = np.asarray(visited, dtype=bool)
        if vis.shape != (len(poses),):
            raise FigureRecordError("scout_graph.visited",
                                    f"must have shape ({len(poses)},), got {vis.shape}")
        ax.plot(poses[vis, 0], poses[vis, 1], ls="none", marker="o", ms=style.node_ms * 2.2,
                mfc="none", mec=VISITED_COLOUR, mew=style.visited_mew, zorder=3.5)
        handles.append(Line2D([], [], ls="none", marker="o", ms=5, mfc="none", mec=VISITED_COLOUR,
                              mew=0.9, label="visited viewpoint"))
    return handles


def _component_colours(labels: np.ndarray) -> np.ndarray:
    """One RGBA row per label: tab10 for up to six components, tab20 (cycled) beyond.

    The blue, red, pink and grey hues are left out of both palettes: they belong to the scout
    path, the route, the unresolved pairs and the scout graph.
    """
    uniq, rank = np.unique(labels, return_inverse=True)
    if len(uniq) <= len(_TAB10_COMPONENTS):
        palette = colormaps["tab10"](_TAB10_COMPONENTS)
    else:
        palette = colormaps["tab20"](_TAB20_COMPONENTS)
    return np.asarray(palette)[rank % len(palette)]


def _vertex_xy(ids: np.ndarray, poses: np.ndarray | None,
               goal_xy: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Positions (k, 2) of worker vertex ids and a mask of the ids that could be placed."""
    xy = np.full((len(ids), 2), np.nan)
    if poses is not None:
        ok = (ids >= 0) & (ids < len(poses))
        xy[ok] = poses[ids[ok]]
    if goal_xy is not None:
        gi = -1 - ids
        ok = (ids < 0) & (gi < len(goal_xy))
        xy[ok] = goal_xy[gi[ok]]
    return xy, ~np.isnan(xy[:, 0])


def _draw_components(ax: Axes, comps: dict[str, Any] | None, graph: dict[str, Any] | None,
                     goal_xy: np.ndarray | None, style: _Style) -> list[Any]:
    """G_W: vertices and edges coloured by component label."""
    if comps is None or comps.get("node_ids") is None:
        return []
    ids = np.asarray(comps["node_ids"], dtype=np.int64).ravel()
    labels = np.asarray(comps.get("labels", np.zeros_like(ids)), dtype=np.int64).ravel()
    if labels.shape != ids.shape:
        raise FigureRecordError("worker_components.labels",
                                f"must match node_ids {ids.shape}, got {labels.shape}")
    if ids.size == 0:
        return []
    poses = _xy_array(graph.get("poses"), "scout_graph.poses", cols=3) if graph is not None else None
    colours = _component_colours(labels)
    xy, placed = _vertex_xy(ids, poses, goal_xy)
    if not placed.all():
        logger.warning("mission figure: %d worker vertices have no position (no scout graph pose or goal)",
                       int((~placed).sum()))
    edges = _edge_array(comps.get("edges"), "worker_components.edges")
    if edges.size:
        # An edge takes the colour of its first endpoint listed in node_ids (grey if neither is).
        order = np.argsort(ids)
        pos = np.clip(np.searchsorted(ids[order], edges), 0, len(ids) - 1)
        listed = ids[order][pos] == edges
        end = np.where(listed[:, 0], pos[:, 0], pos[:, 1])
        edge_rgba = np.where(listed.any(axis=1)[:, None], colours[order[end]], to_rgba("0.5"))
        exy, eok = _vertex_xy(edges.ravel(), poses, goal_xy)
        eok = eok.reshape(-1, 2).all(axis=1)
        ax.add_collection(LineCollection(exy.reshape(-1, 2, 2)[eok], colors=edge_rgba[eok],
                                         linewidths=style.component_lw, alpha=0.5, zorder=1.8,
                                         capstyle="round"))
    ax.scatter(xy[placed, 0], xy[placed, 1], s=(style.node_ms * 1.6) ** 2, c=colours[placed],
               edgecolors="none", zorder=3.2)
    n_comp = len(np.unique(labels))
    return [Line2D([], [], color=colours[0], lw=4.0, alpha=0.6, marker="o", ms=4,
                   label=f"worker graph $G_W$ ({n_comp} component{'s' if n_comp != 1 else ''})")]


def _draw_paths(ax: Axes, record: dict[str, Any], goal_xy: np.ndarray | None, style: _Style) -> list[Any]:
    """Scout path with a direction arrow, straight preferred route, certified route, unresolved pairs."""
    handles: list[Any] = []
    scout = _xy_array(record.get("scout_path"), "scout_path")
    if scout is not None:
        ax.plot(scout[:, 0], scout[:, 1], color=SCOUT_PATH_COLOUR, lw=style.path_lw, alpha=0.9,
                solid_joinstyle="round", zorder=5)
        ax.plot(*scout[0], ls="none", marker="o", ms=4, mfc="white", mec=SCOUT_PATH_COLOUR, mew=1.0, zorder=5)
        if len(scout) >= 2:
            ax.annotate("", xy=scout[-1], xytext=scout[-2], zorder=5,
                        arrowprops=dict(arrowstyle="-|>", color=SCOUT_PATH_COLOUR, lw=style.path_lw,
                                        mutation_scale=10, shrinkA=0, shrinkB=0))
        handles.append(Line2D([], [], color=SCOUT_PATH_COLOUR, lw=1.4, label="scout path"))
    preferred = _xy_array(record.get("preferred_route"), "preferred_route")
    if preferred is not None:
        ax.plot(preferred[:, 0], preferred[:, 1], color=PREFERRED_COLOUR, lw=1.1, ls=(0, (5, 3)), zorder=6)
        handles.append(Line2D([], [], color=PREFERRED_COLOUR, lw=1.1, ls=(0, (5, 3)),
                              label="preferred route (straight)"))
    route = _xy_array(record.get("route"), "route")
    if route is not None:
        halo = [patheffects.Stroke(linewidth=style.route_lw + 1.6, foreground="white"), patheffects.Normal()]
        ax.plot(route[:, 0], route[:, 1], color=ROUTE_COLOUR, lw=style.route_lw, solid_capstyle="round",
                solid_joinstyle="round", path_effects=halo, zorder=7)
        label = "validated worker route" if record.get("status") == "validated" else "worker route"
        handles.append(Line2D([], [], color=ROUTE_COLOUR, lw=2.6, label=label))
    pairs = _edge_array(record.get("unresolved"), "unresolved")
    if pairs.size and goal_xy is not None:
        ok = (pairs >= 0).all(axis=1) & (pairs < len(goal_xy)).all(axis=1)
        segments = goal_xy[pairs[ok]]
        segments = segments[np.isfinite(segments).all(axis=(1, 2))]
        ax.add_collection(LineCollection(segments, colors=UNRESOLVED_COLOUR, linewidths=1.8,
                                         linestyles=(0, (1, 2)), capstyle="round", zorder=7))
        handles.append(Line2D([], [], color=UNRESOLVED_COLOUR, lw=1.8, ls=(0, (1, 2)),
                              label="unresolved goal pair"))
    return handles


def _draw_markers(ax: Axes, record: dict[str, Any], goal_xy: np.ndarray | None) -> list[Any]:
    """Scout start (arrowhead along its yaw), worker start 'S' and goals numbered 1..m."""
    handles: list[Any] = []
    text = dict(ha="center", va="center", fontsize=6.5, fontweight="bold", zorder=9.5)
    start = record.get("scout_start")
    if start is not None:
        pose = np.asarray(start, dtype=float).ravel()
        x, y, yaw = pose[0], pose[1], (pose[2] if pose.size > 2 else 0.0)
        ax.plot(x, y, ls="none", marker=_dart(yaw), ms=13, mfc=SCOUT_START_COLOUR, mec="black",
                mew=0.7, zorder=9)
        handles.append(Line2D([], [], ls="none", marker=_dart(0.0), ms=9, mfc=SCOUT_START_COLOUR,
                              mec="black", mew=0.7, label="scout start (heading)"))
    if goal_xy is not None:
        if np.isfinite(goal_xy[0]).all():
            ax.plot(*goal_xy[0], ls="none", marker="s", ms=11, mfc=WORKER_START_COLOUR, mec="black",
                    mew=0.7, zorder=9)
            ax.text(*goal_xy[0], "S", **text)
            handles.append(Line2D([], [], ls="none", marker="s", ms=8, mfc=WORKER_START_COLOUR,
                                  mec="black", mew=0.7, label="worker start (S)"))
        goals = goal_xy[1:]
        ax.plot(goals[:, 0], goals[:, 1], ls="none", marker="o", ms=12, mfc="white", mec="black",
                mew=1.0, zorder=9)
        for i, (gx, gy) in enumerate(goals, start=1):   # m text labels, not a per-cell loop
            ax.text(gx, gy, str(i), **text)
        if len(goals):
            handles.append(Line2D([], [], ls="none", marker="o", ms=8, mfc="white", mec="black",
                                  label="goals 1..m, in order"))
    return handles


def _title_text(record: dict[str, Any], title: str | None) -> str:
    """Two lines: scenario and method (or ``title``), then status, scout distance and route length."""
    heading = title or " · ".join(str(record[k]) for k in ("scenario", "method") if record.get(k))
    status = record.get("status")
    parts = [str(status)] if status and status != "unresolved" else []
    if status == "unresolved":
        pairs = _edge_array(record.get("unresolved"), "unresolved")
        names = ", ".join(f"{'S' if a == 0 else a}–{'S' if b == 0 else b}" for a, b in pairs[:6])
        more = ", …" if len(pairs) > 6 else ""
        parts.append(f"UNRESOLVED goal pairs {names}{more}" if names else "UNRESOLVED")
    if record.get("scout_distance_m") is not None:
        parts.append(f"scout distance {float(record['scout_distance_m']):.1f} m")
    route = _xy_array(record.get("route"), "route")
    if route is not None:
        parts.append(f"route {float(np.linalg.norm(np.diff(route, axis=0), axis=1).sum()):.1f} m")
    return "\n".join(s for s in (heading, ", ".join(parts)) if s)
