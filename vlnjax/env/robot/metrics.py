"""R2R metrics of driven (continuous) trajectories, as VLN-CE scores them, through ``vlnjax.env.metrics``' one
implementation (the same TL / NE / SR / OSR / SPL / nDTW / SDTW / CLS formulas and DTW).

What differs from the graph, and why:
  * Distances **to the goal** (NE, oracle error, OSR, SR and SPL's shortest length from the start) are geodesics on
    the occupancy grid (``grid.lookup`` on the goal's distance field): the robot's reachable space, not the graph.
  * TL is the length of the driven polyline (the pose after every action; a FORWARD is ~straight).
  * nDTW / SDTW / CLS compare the driven positions with the reference path **densified on the grid**: the grid
    geodesic through every reference viewpoint in order (``densify_reference``), resampled every ``spacing``
    metres. Point-to-point distances there are Euclidean, as VLN-CE's NDTW measure does on its densified
    ground-truth path (dense points are 0.25 m apart, so nearby points, the ones DTW matches, are what counts).
  * Consecutive identical positions (turns in place, STOP) are collapsed for nDTW / CLS, as the graph metrics
    collapse repeated viewpoints and VLN-CE records a location only when it changed.
  * ``collisions``: the number of actions that hit something, from the environment's own count.

Shapes: T poses per trajectory (entry 0 the start), M dense reference points, N episodes.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from vlnjax.env import metrics as M
from vlnjax.env.constants import SUCCESS_RADIUS
from vlnjax.env.robot import grid as G

METRIC_NAMES = M.METRIC_NAMES + ("collisions",)


class ReferenceError_(ValueError):
    """A reference path that does not fit the dense budget or cannot be driven (names the episode)."""


def _polyline_resample(pts, spacing: float, max_points: int):
    """Points every ``spacing`` metres along the polyline pts [P, 2] (zero-length pieces allowed), the last point
    included: (out [max_points, 2], count int32, total length, truncated bool)."""
    seg = jnp.linalg.norm(pts[1:] - pts[:-1], axis=-1)
    s = jnp.concatenate([jnp.zeros((1,), pts.dtype), jnp.cumsum(seg)])
    total = s[-1]
    count = jnp.ceil(total / spacing - 1e-6).astype(jnp.int32) + 1
    truncated = count > max_points
    count = jnp.clip(count, 1, max_points)
    u = jnp.minimum(jnp.arange(max_points) * spacing, total)
    u = jnp.where(jnp.arange(max_points) >= count - 1, total, u)
    i = jnp.clip(jnp.searchsorted(s, u, side="right") - 1, 0, len(s) - 2)
    t = jnp.clip((u - s[i]) / jnp.maximum(s[i + 1] - s[i], 1e-9), 0.0, 1.0)
    out = pts[i] + t[:, None] * (pts[i + 1] - pts[i])
    return out, count, total, truncated


def densify_reference(field_at, origin, res: float, ref_xy, ref_len, spacing: float = 0.25, max_points: int = 160,
                      seg_cells: int = 96):
    """The reference path densified on the grid, one episode.

    field_at(k) -> [ny, nx] the distance field to reference viewpoint k; ref_xy [L, 2]; ref_len scalar. Between
    consecutive viewpoints the path follows the grid's steepest descent (``grid.descend``, ``seg_cells`` cells at
    most per edge) and passes through the viewpoints themselves. Returns (points [max_points, 2], count int32,
    length of the densified path, ok bool: every edge reached its end within budget and nothing was truncated)."""
    l = ref_xy.shape[0]
    n = jnp.clip(ref_len, 1, l)
    goal = ref_xy[n - 1]

    def edge(k):
        cells = G.descend(field_at(k + 1), origin, res, ref_xy[k], seg_cells)  # [S, 2]
        valid = k + 1 < n
        reached = jnp.linalg.norm(cells[-1] - ref_xy[k + 1]) <= 2.0 * res
        pts = jnp.concatenate([cells, ref_xy[k + 1][None]], 0)
        return jnp.where(valid, pts, goal), ~valid | reached

    pts, reached = jax.lax.map(edge, jnp.arange(l - 1))  # [L-1, S+1, 2]
    pts = jnp.concatenate([ref_xy[:1], pts.reshape(-1, 2)], 0)
    out, count, total, truncated = _polyline_resample(pts, spacing, max_points)
    return out, count, total, reached.all() & ~truncated


@functools.partial(jax.jit, static_argnums=(7, 8, 9, 10))
def _dense(vp_fields, rows, origin, vp_pos, house, path, path_len, res, spacing, max_points, seg_cells):
    def one(args):
        h, p, pl = args
        r = rows[h]
        return densify_reference(lambda k: vp_fields[r, p[k]], origin[h], res, vp_pos[h, p, :2], pl, spacing,
                                 max_points, seg_cells)

    return jax.lax.map(one, (house, path, path_len))


def reference_paths(grids: G.Grids, vp_fields, rows, houses, episodes, spacing: float = 0.25, max_points: int = 160,
                    seg_cells: int = 96, check: bool = True):
    """Dense reference paths of N episodes: (points [N, max_points, 2], count [N] int32, length [N]).

    vp_fields [H', V, ny, nx] from ``grid.viewpoint_fields`` for the houses ``rows`` maps to (rows [H] int: the row
    of house h in vp_fields, -1 where absent). Episodes run one at a time (``lax.map``) so no [N, L, ny, nx] stack
    is built. ``check``: raise ReferenceError_ naming the first episode whose path could not be densified (a
    reference viewpoint unreachable for the robot, or more than ``max_points`` points)."""
    pts, count, length, ok = _dense(vp_fields, jnp.asarray(rows, jnp.int32), grids.origin, jnp.asarray(houses.vp_pos),
                                    jnp.asarray(episodes.house), jnp.asarray(episodes.path),
                                    jnp.asarray(episodes.path_len), grids.resolution, spacing, max_points, seg_cells)
    if check:
        bad = np.nonzero(~np.asarray(ok))[0]
        if len(bad):
            i = int(bad[0])
            raise ReferenceError_(
                f"episode {i} (path_id {int(np.asarray(episodes.path_id)[i])}, house {int(np.asarray(episodes.house)[i])}):"
                f" reference path not densifiable on the grid ({len(bad)} episodes: a reference viewpoint unreachable"
                f" for the robot, or longer than max_points={max_points} x spacing={spacing} m)")
    return pts, count, length


def episode_metrics(xy, traj_len, ref_pts, ref_count, goal_field, origin, res: float, window: int = 2,
                    collisions=0, success_radius=SUCCESS_RADIUS) -> dict:
    """Metrics of one driven episode. xy [T, 2] positions (entry 0 the start; entries >= traj_len ignored);
    ref_pts [M, 2] dense reference (start .. goal), ref_count its length; goal_field [ny, nx]. Returns
    {name: scalar float32} for METRIC_NAMES."""
    t, m = xy.shape[0], ref_pts.shape[0]
    n = jnp.clip(traj_len, 1, t)
    q = jnp.concatenate([xy, ref_pts], 0).astype(jnp.float32)  # nodes: driven 0..T-1, reference T..T+M-1
    geo = G.lookup(goal_field, origin, res, q, window)  # [T + M] grid geodesic to the goal
    # A position equal to the previous one reuses its index, so the one collapse rule drops it for nDTW / CLS.
    moved = jnp.concatenate([jnp.ones((1,), bool), jnp.linalg.norm(xy[1:] - xy[:-1], axis=-1) > 1e-4])
    idx = jax.lax.cummax(jnp.where(moved, jnp.arange(t), 0))

    def euclid(a, b):
        return jnp.linalg.norm(q[a] - q[b], axis=-1)

    out = M._metrics(euclid, t + m, idx, n, t + jnp.arange(m), ref_count, success_radius, jnp.float32,
                     to_goal=lambda a: geo[a])
    out["collisions"] = jnp.asarray(collisions, jnp.float32)
    return out


@functools.partial(jax.jit, static_argnames=("res", "window"))
def _batch(origin, house, xy, traj_len, ref_pts, ref_count, goal_fields, collisions, radius, res, window):
    def one(h, p, pl, r, rc, f, c):
        return episode_metrics(p, pl, r, rc, f, origin[h], res, window, c, radius)

    return jax.vmap(one)(house, xy, traj_len, ref_pts, ref_count, goal_fields, collisions)


def batch_metrics(grids: G.Grids, house, xy, traj_len, ref_pts, ref_count, goal_fields, collisions,
                  success_radius=SUCCESS_RADIUS) -> dict:
    """Metrics of N driven episodes: house [N]; xy [N, T, 2]; traj_len [N]; ref_pts [N, M, 2]; ref_count [N];
    goal_fields [N, ny, nx]; collisions [N]. Returns {name: [N] float32} for METRIC_NAMES."""
    a = [jnp.asarray(v) for v in (house, xy, traj_len, ref_pts, ref_count, goal_fields, collisions)]
    out = _batch(grids.origin, *a, jnp.float32(success_radius), res=grids.resolution, window=grids.window)
    return {k: out[k] for k in METRIC_NAMES}
