"""Animation of a simulation run: the warehouse, the vehicles, their paths and conflict zones.

Uses matplotlib's ``FuncAnimation`` with ``PillowWriter`` (GIF), Agg backend (no display).
"""

from __future__ import annotations

import numpy as np

__all__ = ["animate"]


def animate(result, layout_or_roadmap, path, *, fps: int = 10, max_frames: int = 300,
            zones: bool = True, dpi: int = 80) -> int:
    """Write a GIF of ``result`` (a :class:`~traffic_opt.sim.SimResult` with positions).

    Frames are the logged positions, subsampled to at most ``max_frames``. Each vehicle is a
    disc of the footprint radius with a short trail; with ``zones`` the conflict zones of the
    run's busiest tick problem (the one with most zones) are drawn in red beneath, with
    that problem's paths. Returns the number of frames.
    """
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle

    from ..plotting import plot_map

    df = result.positions_frame()
    if df.empty:
        raise ValueError("the result has no position log (SimConfig.record_every_s)")
    rm = getattr(layout_or_roadmap, "roadmap", layout_or_roadmap)
    ids = sorted(df.vehicle.unique(), key=lambda v: (len(v), v))
    times = np.unique(df.t.to_numpy())
    step = max(1, int(np.ceil(times.size / max_frames)))
    frames = times[::step]
    by_t = {t: g.set_index("vehicle") for t, g in df[df.t.isin(frames)].groupby("t")}
    fig = Figure(figsize=(10, 4.5), layout="constrained")
    ax = fig.add_subplot()
    plot_map(rm, ax, show_locations=True)
    problem = getattr(result, "busiest_problem", None)
    if problem is not None and problem.geometry is not None:
        ax.add_collection(LineCollection(
            [np.column_stack([g.x_m, g.y_m]) for g in problem.geometry.paths.values()],
            colors="tab:purple", lw=0.8, alpha=0.35, zorder=3))
    zone_lines = _zone_lines(result)
    if zones and zone_lines:
        ax.add_collection(LineCollection(zone_lines, colors="red", lw=3, alpha=0.25, zorder=3))
    cmap = __import__("matplotlib").colormaps["tab10"]
    radius = 0.6
    discs, trails, labels = [], [], []
    for k, vid in enumerate(ids):
        c = cmap(k % 10)
        d = Circle((np.nan, np.nan), radius, color=c, zorder=6)
        ax.add_patch(d)
        discs.append(d)
        (tr,) = ax.plot([], [], "-", color=c, lw=1.5, alpha=0.6, zorder=5)
        trails.append(tr)
        labels.append(ax.annotate(vid, (0, 0), fontsize=6, ha="center", va="bottom",
                                  zorder=7))
    title = ax.set_title("")
    hist = {vid: [] for vid in ids}

    def draw(t):
        g = by_t[t]
        for k, vid in enumerate(ids):
            x, y = float(g.at[vid, "x"]), float(g.at[vid, "y"])
            discs[k].center = (x, y)
            hist[vid] = ([*hist[vid], (x, y)])[-20:]
            h = np.array(hist[vid])
            trails[k].set_data(h[:, 0], h[:, 1])
            labels[k].set_position((x, y + radius))
        title.set_text(f"t = {t:6.1f} s, {len(ids)} AGVs")
        return [*discs, *trails, *labels, title]

    anim = FuncAnimation(fig, draw, frames=frames, blit=False)
    anim.save(str(path), writer=PillowWriter(fps=fps), dpi=dpi)
    return int(frames.size)


def _zone_lines(result) -> list:
    """Conflict-zone polylines of the tick problem with the most zones (if kept)."""
    problem = getattr(result, "busiest_problem", None)
    if problem is None or problem.geometry is None:
        return []
    out = []
    geo = problem.geometry
    for c in problem.conflicts:
        for vid, (first, last) in zip(c.vehicles, c.segments):
            v = problem.vehicles[problem.vehicle_index(vid)]
            s0, s1 = v.segment_start_m[first], v.segment_start_m[last + 1]
            p = geo.paths[vid]
            inner = (p.s_m > s0) & (p.s_m < s1)
            out.append(p.point(np.concatenate(([s0], p.s_m[inner], [s1]))))
    return out
