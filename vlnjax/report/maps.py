"""Top-down map of a house (matplotlib, Agg; no pyplot state is touched).

    fig = top_down_map(houses.index(0), path=[(ref_nodes, "tab:green", "reference"), (agent_nodes, "tab:red", "agent")])
    fig.savefig("house.png")
"""

from __future__ import annotations

import numpy as np

from vlnjax.env import constants as C


def _one(house):
    """NumPy leaves of one house (accepts a Houses with or without a leading H=1 axis)."""
    get = lambda k: np.asarray(getattr(house, k))  # noqa: E731
    if get("room_box").ndim == 3:
        if get("room_box").shape[0] != 1:
            raise ValueError("top_down_map draws one house: pass houses.index(h)")
        return {k: get(k)[0] for k in ("room_box", "room_type", "room_mask", "wall_seg", "wall_mask", "door_pos",
                                        "door_mask", "obj_pos", "obj_radius", "obj_colour", "obj_mask", "vp_pos",
                                        "vp_mask", "nbr", "nbr_mask")}
    return {k: get(k) for k in ("room_box", "room_type", "room_mask", "wall_seg", "wall_mask", "door_pos", "door_mask",
                                "obj_pos", "obj_radius", "obj_colour", "obj_mask", "vp_pos", "vp_mask", "nbr", "nbr_mask")}


def top_down_map(house, path=None, ax=None, title: str | None = None, node_ids: bool = False, figsize=None,
                 markers=None, tracks=None):
    """Draw one house from above and return the matplotlib Figure.

    Rooms are filled with their category colour (``ROOM_RGB``) and labelled; wall faces are dark lines
    (door openings are the gaps, marked by small ticks); objects are circles of their colour and true
    radius; the viewpoint graph is drawn as grey edges and dots. ``path`` is a list of
    ``(nodes, colour, label)`` (``nodes``: viewpoint indices) drawn on top, each with a start circle
    and a goal star; a bare sequence of nodes is drawn in red. ``ax``: draw into an existing Axes;
    ``figsize`` defaults to 10 inches wide with the house's aspect ratio; ``node_ids`` labels viewpoints.
    ``markers``: a list of ``(nodes, colour, marker, label)`` drawn as large markers on those viewpoints under the paths
    (e.g. where a detector puts a landmark).
    ``tracks``: continuous paths (the robot's driven trajectory, a densified reference), a list of
    ``(xy [T, 2], colour, label)`` or ``(xy, colour, label, collided [T] bool)``: a polyline with a start circle and an
    end square; positions where ``collided`` is true (the action that ended there hit a wall or an obstacle) are
    marked with black crosses (labelled "collision" once).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle, Rectangle

    h = _one(house)
    boxes = h["room_box"][h["room_mask"]]
    if ax is None:
        if figsize is None:
            dx, dy = (np.ptp(boxes[:, [0, 2]]), np.ptp(boxes[:, [1, 3]])) if len(boxes) else (1.0, 1.0)
            figsize = (10.0, float(np.clip(10.0 * (dy + 1) / (dx + 1), 3.0, 14.0)) + 1.2)
        fig = Figure(figsize=figsize)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot(1, 1, 1)
    else:
        fig = ax.figure
    ax.set_aspect("equal")
    for box, t, m in zip(h["room_box"], h["room_type"], h["room_mask"]):
        if not m:
            continue
        x0, y0, x1, y1 = (float(v) for v in box)
        rgb = C.ROOM_RGB[int(t)]
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, facecolor=rgb, edgecolor="none", alpha=0.55, zorder=0))
        ax.text((x0 + x1) / 2, y1 - 0.25, C.ROOM_TYPES[int(t)], ha="center", va="top", fontsize=8, color="0.15", zorder=6,
                bbox=dict(facecolor="white", alpha=0.6, edgecolor="none", pad=1.0))
    walls = h["wall_seg"][h["wall_mask"]]
    ax.add_collection(LineCollection(walls.reshape(-1, 2, 2), colors="0.1", linewidths=1.6, zorder=2))
    doors = h["door_pos"][h["door_mask"]]
    if len(doors):
        ax.scatter(doors[:, 0], doors[:, 1], marker="s", s=14, c="white", edgecolors="0.3", linewidths=0.6, zorder=3, label="door")
    for p, r, c, m in zip(h["obj_pos"], h["obj_radius"], h["obj_colour"], h["obj_mask"]):
        if m:
            ax.add_patch(Circle((float(p[0]), float(p[1])), float(r), facecolor=C.COLOUR_RGB[int(c)], edgecolor="0.2",
                                linewidth=0.6, alpha=0.9, zorder=4))
    vm = h["vp_mask"]
    xy = h["vp_pos"][:, :2]
    segs = []
    for i in np.nonzero(vm)[0]:
        for j, ok in zip(h["nbr"][i], h["nbr_mask"][i]):
            if ok and j > i:
                segs.append([xy[i], xy[j]])
    if segs:
        ax.add_collection(LineCollection(np.array(segs), colors="0.45", linewidths=0.7, alpha=0.7, zorder=5))
    ax.scatter(xy[vm, 0], xy[vm, 1], s=9, c="0.25", zorder=6)
    if node_ids:
        for i in np.nonzero(vm)[0]:
            ax.text(xy[i, 0], xy[i, 1], str(i), fontsize=5, color="0.1", zorder=7)
    for nodes, colour, marker, label in markers or ():
        nodes = np.asarray(nodes, np.int64).reshape(-1)
        if len(nodes):
            ax.scatter(xy[nodes, 0], xy[nodes, 1], marker=marker, s=120, facecolors="none", edgecolors=colour,
                       linewidths=1.8, zorder=7, label=label)
    if path is not None:
        if len(path) and not isinstance(path[0], (tuple, list)):
            path = [(path, "tab:red", None)]
        for nodes, colour, label in path:
            nodes = np.asarray(nodes, np.int64).reshape(-1)
            if len(nodes) == 0:
                continue
            p = xy[nodes]
            ax.plot(p[:, 0], p[:, 1], "-", color=colour, linewidth=2.4, alpha=0.9, label=label, zorder=8)
            ax.scatter(p[:1, 0], p[:1, 1], marker="o", s=90, facecolors="white", edgecolors=colour, linewidths=2.0, zorder=9)
            ax.scatter(p[-1:, 0], p[-1:, 1], marker="*", s=220, c=colour, edgecolors="black", linewidths=0.6, zorder=9)
    coll_label = "collision"
    for track in tracks or ():
        xy_t, colour, label = np.asarray(track[0], np.float64).reshape(-1, 2), track[1], track[2]
        if len(xy_t) == 0:
            continue
        ax.plot(xy_t[:, 0], xy_t[:, 1], "-", color=colour, linewidth=1.8, alpha=0.95, label=label, zorder=8)
        ax.scatter(xy_t[:1, 0], xy_t[:1, 1], marker="o", s=70, facecolors="white", edgecolors=colour, linewidths=1.8,
                   zorder=9)
        ax.scatter(xy_t[-1:, 0], xy_t[-1:, 1], marker="s", s=60, c=colour, edgecolors="black", linewidths=0.6, zorder=9)
        if len(track) > 3 and track[3] is not None:
            hit = np.asarray(track[3], bool).reshape(-1)[: len(xy_t)]
            if hit.any():
                ax.scatter(xy_t[hit, 0], xy_t[hit, 1], marker="x", s=60, c="black", linewidths=1.8, zorder=10,
                           label=coll_label)
                coll_label = None
    labelled = any(lbl for _, _, lbl in path) if path is not None else False
    labelled = labelled or any(t[2] for t in tracks or ())
    if labelled or any(m[3] for m in markers or ()):
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=4, fontsize=8, frameon=False)
    if len(boxes):
        ax.set_xlim(boxes[:, 0].min() - 0.5, boxes[:, 2].max() + 0.5)
        ax.set_ylim(boxes[:, 1].min() - 0.5, boxes[:, 3].max() + 0.5)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if title:
        ax.set_title(title)
    fig.tight_layout()
    return fig
