"""Matplotlib figures of maps, paths and conflict zones (in the style of the paper's Fig. 1–2).

Functions return the :class:`~matplotlib.figure.Figure` and never call ``show()``; they use
only the object API, so they work with the Agg backend (no display needed).
"""

from __future__ import annotations

import numpy as np

from .errors import ProblemError

__all__ = ["plot_map", "plot_paths"]


def _axes(ax, figsize=(12, 4)):
    if ax is not None:
        return ax.figure, ax
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.add_subplot()


def plot_map(roadmap, ax=None, *, show_locations: bool = True, arrows: bool = False):
    """Draw racks, lanes (turns in a lighter colour), gates and storage locations.

    Parameters
    ----------
    roadmap
        A :class:`~traffic_opt.geometry.roadmap.Roadmap` or a
        :class:`~traffic_opt.geometry.warehouse.Warehouse`.
    ax
        Axes to draw into (default: a new figure).
    arrows
        Mark every lane's direction with an arrow at its middle.
    """
    from matplotlib.collections import LineCollection, PatchCollection
    from matplotlib.patches import Rectangle

    rm = getattr(roadmap, "roadmap", roadmap)
    fig, ax = _axes(ax)
    racks = [Rectangle((x0, y0), x1 - x0, y1 - y0) for x0, y0, x1, y1 in rm.racks_m]
    if racks:
        ax.add_collection(PatchCollection(racks, facecolor="0.75", edgecolor="0.45", lw=0.5,
                                          zorder=1))
    straight, curved = [], []
    for k, lane in enumerate(rm.lanes):
        _s, xy = rm.lane_polyline(k, 1e-2)
        (straight if lane.is_straight else curved).append(xy)
        if arrows:
            x, y, th, _ = lane.evaluate(lane.length_m / 2)
            ax.annotate("", (x[0] + 0.3 * np.cos(th[0]), y[0] + 0.3 * np.sin(th[0])),
                        (x[0], y[0]), arrowprops={"arrowstyle": "->", "lw": 0.5}, zorder=3)
    ax.add_collection(LineCollection(straight, colors="0.25", lw=0.6, zorder=2))
    ax.add_collection(LineCollection(curved, colors="tab:blue", lw=0.5, alpha=0.6, zorder=2))
    if show_locations and rm.locations:
        gates = set(rm.gates)
        pts = np.array([rm.position(q) for q in rm.locations if q not in gates]).reshape(-1, 2)
        ax.plot(pts[:, 0], pts[:, 1], ".", ms=2.5, color="tab:green", zorder=4,
                label="storage")
        if gates:
            g = np.array([rm.position(q) for q in rm.gates])
            ax.plot(g[:, 0], g[:, 1], "s", ms=6, mfc="none", color="tab:orange", zorder=4,
                    label="gates")
            for name, (x, y) in zip(rm.gates, g):
                ax.annotate(name, (x, y), (0, -9), textcoords="offset points", ha="center",
                            fontsize=6, color="tab:orange")
        ax.legend(loc="upper right", fontsize=7)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    return fig


def plot_paths(problem, ax=None, *, roadmap=None, vehicles=None, zones: bool = True,
               legend: bool | None = None):
    """Draw the vehicles' paths and, highlighted in red, the parts of them in conflict zones.

    Parameters
    ----------
    problem
        A :class:`~traffic_opt.Problem` with a ``geometry`` block.
    roadmap
        Optional map (or warehouse) drawn underneath.
    vehicles
        Ids to draw (default: all); zones are drawn between drawn vehicles only.
    """
    from matplotlib.collections import LineCollection

    if problem.geometry is None:
        raise ProblemError("the problem has no geometry block", "geometry")
    fig, ax = _axes(ax)
    if roadmap is not None:
        plot_map(roadmap, ax, show_locations=False)
    ids = list(problem.vehicle_ids if vehicles is None else vehicles)
    chosen = set(ids)
    cmap = __import__("matplotlib").colormaps["tab20"]
    geo = problem.geometry
    for n, vid in enumerate(ids):
        p = geo.paths[vid]
        colour = cmap(n % 20)
        ax.plot(p.x_m, p.y_m, color=colour, lw=1.2, zorder=5, label=vid)
        ax.plot(p.x_m[0], p.y_m[0], "o", color=colour, ms=4, zorder=6)
        ax.plot(p.x_m[-1], p.y_m[-1], "*", color=colour, ms=7, zorder=6)
    if zones:
        pieces = []
        for c in problem.conflicts:
            if not set(c.vehicles) <= chosen:
                continue
            for vid, (first, last) in zip(c.vehicles, c.segments):
                v = problem.vehicles[problem.vehicle_index(vid)]
                s0, s1 = v.segment_start_m[first], v.segment_start_m[last + 1]
                p = geo.paths[vid]
                inner = (p.s_m > s0) & (p.s_m < s1)
                s = np.concatenate(([s0], p.s_m[inner], [s1]))
                pieces.append(p.point(s))
        if pieces:
            ax.add_collection(LineCollection(pieces, colors="red", lw=4, alpha=0.35, zorder=4,
                                             label="conflict zones"))
    if legend if legend is not None else len(ids) <= 12:
        ax.legend(loc="upper right", fontsize=7, ncol=2)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    return fig
