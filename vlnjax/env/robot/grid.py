"""Occupancy grids of the houses and geodesic distance fields on them (the robot's continuous-space geodesics).

A grid cell is **free** when a robot centred on it touches nothing: the cell centre lies inside some room's box
(the floor plan; outside every box is the exterior) and is farther than ``inflation = robot_radius + margin`` from
every wall face and farther than ``obstacle radius + inflation`` from every obstacle. Obstacles are the objects a
low robot hits (``obstacle_mask``: bottom below ``obstacle_height``, top above ``min_obstacle_top``), so rugs are
driven over and paintings / mirrors / a wall-hung tv are not in the way. Door openings are the gaps in the wall
faces (``vlnjax.env.world.house``), so they are free where the gap is wider than ``2 * inflation``.

Layout: ``Grids.free`` is ``[H, ny, nx]`` (row i is y, column j is x), every house padded to the same shape;
cell (i, j) has its centre at ``origin[h] + (j, i) * resolution`` (metres, the houses' x / y frame).

Distance fields are shortest paths on the free cells of the 16-connected grid (king moves of ``res`` or
``res * sqrt 2`` and knight moves of ``res * sqrt 5``, every cell the straight step passes through free, so no
corner is cut; a straight line is at most 2.75% longer on it, against 8.2% with ``connectivity=8``), computed under
jit by relaxation (every cell takes the min over its neighbours of field + step) in a ``lax.while_loop`` until
nothing changes.
The source is a continuous point: the free cells of the 3 x 3 block around it start at their Euclidean distance.
``lookup`` reads a field at continuous points (min over a small window of field + Euclidean offset), which also
serves points a little inside the inflated band, where a physical robot may stand.
"""

from __future__ import annotations

import dataclasses
import math

import flax.struct as struct
import jax
import jax.numpy as jnp
import numpy as np

from vlnjax.env.world.house import WALL_HALF
from vlnjax.env.world.types import Houses

SQRT2 = math.sqrt(2.0)
# Neighbour offsets (di, dj): the 8 king moves, then the 8 knight moves of the 16-connected neighbourhood.
OFFSETS = ((-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1),
           (-1, -2), (-1, 2), (1, -2), (1, 2), (-2, -1), (-2, 1), (2, -1), (2, 1))
CONNECTIVITY = (8, 16)


def step_cells(di: int, dj: int) -> float:
    return math.hypot(di, dj)


def via_cells(di: int, dj: int) -> tuple:
    """Cells (relative to the step's first end) besides both ends that the straight step passes through and that
    must be free: the two side cells of a diagonal (no corner cutting), the two middle cells of a knight move."""
    if abs(di) == 1 and abs(dj) == 1:
        return ((di, 0), (0, dj))
    if abs(dj) == 2:
        return ((0, dj // 2), (di, dj // 2))
    if abs(di) == 2:
        return ((di // 2, 0), (di // 2, dj))
    return ()


class GridError(ValueError):
    """A grid configuration or house that cannot be gridded (names the field / house and the value)."""


@dataclasses.dataclass(frozen=True)
class GridConfig:
    """How the houses are gridded. Lengths in metres."""

    resolution: float = 0.1  # cell side
    robot_radius: float = 0.105  # chassis radius (TurtleBot3-like); pass the physics model's value
    margin: float = 0.05  # clearance kept beyond the radius (the teacher's paths stay this far off contact)
    obstacle_height: float = 0.3  # objects starting below this height block the robot ...
    min_obstacle_top: float = 0.05  # ... unless they are flatter than this (rugs, 0.02 m)
    lookup_window: float = 0.2  # ``lookup`` searches free cells this far (L-inf) around a point
    connectivity: int = 16  # 8 (king moves: up to 8.2% longer than straight lines) or 16 (+ knight: <= 2.75%)
    shape: tuple[int, int] | None = None  # padded (ny, nx); None: fit the houses given to build_grids

    def __post_init__(self):
        if not self.resolution > 0:
            raise GridError(f"GridConfig.resolution must be > 0, got {self.resolution}")
        if not self.robot_radius > WALL_HALF:
            # Free space between two rooms' faces (the wall's thickness) must be occupied.
            raise GridError(f"GridConfig.robot_radius must exceed the half wall thickness {WALL_HALF} m, "
                            f"got {self.robot_radius}")
        if self.margin < 0:
            raise GridError(f"GridConfig.margin must be >= 0, got {self.margin}")
        if self.connectivity not in CONNECTIVITY:
            raise GridError(f"GridConfig.connectivity must be one of {CONNECTIVITY}, got {self.connectivity}")
        if self.shape is not None and (len(self.shape) != 2 or min(self.shape) < 3):
            raise GridError(f"GridConfig.shape must be (ny, nx) with both >= 3, got {self.shape}")

    @property
    def inflation(self) -> float:
        return self.robot_radius + self.margin

    @property
    def window_cells(self) -> int:
        return max(1, int(round(self.lookup_window / self.resolution)))


@struct.dataclass
class Grids:
    """Occupancy grids of H houses. free [H, ny, nx] bool; origin [H, 2] float32 (centre of cell (0, 0))."""

    free: jax.Array
    origin: jax.Array
    resolution: float = struct.field(pytree_node=False, default=0.1)
    window: int = struct.field(pytree_node=False, default=2)
    connectivity: int = struct.field(pytree_node=False, default=16)

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.free.shape[-2:])

    def index(self, h) -> "Grids":
        return self.replace(free=self.free[h], origin=self.origin[h])


def obstacle_mask(houses: Houses, cfg: GridConfig = GridConfig()) -> jax.Array:
    """[..., O] bool: the objects that are obstacles for the robot (the physics should collide with the same)."""
    z = houses.obj_z
    return houses.obj_mask & (z[..., 0] < cfg.obstacle_height) & (z[..., 1] > cfg.min_obstacle_top)


def _extent(houses: Houses):
    """Per house (x0, y0, x1, y1) of the union of its room boxes (NumPy)."""
    box = np.asarray(houses.room_box)
    m = np.asarray(houses.room_mask)
    return (np.where(m, box[..., 0], np.inf).min(-1), np.where(m, box[..., 1], np.inf).min(-1),
            np.where(m, box[..., 2], -np.inf).max(-1), np.where(m, box[..., 3], -np.inf).max(-1))


def fit_shape(houses: Houses, cfg: GridConfig = GridConfig()) -> tuple[int, int]:
    """(ny, nx) that holds every house's floor plan plus one border cell on each side."""
    x0, y0, x1, y1 = _extent(houses)
    nx = int(np.ceil(((x1 - x0) / cfg.resolution).max())) + 3
    ny = int(np.ceil(((y1 - y0) / cfg.resolution).max())) + 3
    return ny, nx


def _seg_dist(px, py, seg):
    """Distance from points (px, py) [...] to segments seg [W, 4]: [..., W]."""
    ax, ay, bx, by = seg[:, 0], seg[:, 1], seg[:, 2], seg[:, 3]
    dx, dy = bx - ax, by - ay
    t = ((px[..., None] - ax) * dx + (py[..., None] - ay) * dy) / jnp.maximum(dx * dx + dy * dy, 1e-12)
    t = jnp.clip(t, 0.0, 1.0)
    return jnp.hypot(px[..., None] - (ax + t * dx), py[..., None] - (ay + t * dy))


def _house_free(house: Houses, origin, shape, cfg: GridConfig):
    """free [ny, nx] of one house (leaves without the H axis)."""
    ny, nx = shape
    res = cfg.resolution
    ys = origin[1] + jnp.arange(ny, dtype=jnp.float32) * res
    xs = origin[0] + jnp.arange(nx, dtype=jnp.float32) * res

    def row(y):  # one grid row at a time keeps the [nx, W] temporaries small
        px, py = xs, jnp.full_like(xs, y)
        box = house.room_box
        inside = ((px[:, None] >= box[:, 0]) & (px[:, None] <= box[:, 2]) & (py[:, None] >= box[:, 1])
                  & (py[:, None] <= box[:, 3]) & house.room_mask).any(-1)
        dw = jnp.where(house.wall_mask, _seg_dist(px, py, house.wall_seg), jnp.inf).min(-1)
        do = jnp.hypot(px[:, None] - house.obj_pos[:, 0], py[:, None] - house.obj_pos[:, 1]) - house.obj_radius
        do = jnp.where(obstacle_mask(house, cfg), do, jnp.inf).min(-1)
        return inside & (dw > cfg.inflation) & (do > cfg.inflation)

    return jax.lax.map(row, ys)


def build_grids(houses: Houses, cfg: GridConfig = GridConfig()) -> Grids:
    """Occupancy grids of every house in ``houses`` (NumPy or device leaves), padded to ``cfg.shape`` or fitted.

    Raises GridError naming the house when its floor plan does not fit the padded shape."""
    shape = cfg.shape or fit_shape(houses, cfg)
    x0, y0, x1, y1 = _extent(houses)
    need_x = np.ceil((x1 - x0) / cfg.resolution) + 3
    need_y = np.ceil((y1 - y0) / cfg.resolution) + 3
    for h in range(len(x0)):
        if need_y[h] > shape[0] or need_x[h] > shape[1]:
            raise GridError(f"house {h}: floor plan {x1[h] - x0[h]:.2f} x {y1[h] - y0[h]:.2f} m needs a grid of "
                            f"({int(need_y[h])}, {int(need_x[h])}) cells at {cfg.resolution} m; GridConfig.shape "
                            f"is {shape}")
    origin = np.stack([x0 - cfg.resolution, y0 - cfg.resolution], -1).astype(np.float32)
    hs = jax.tree_util.tree_map(jnp.asarray, houses)
    free = jax.jit(lambda hs, o: jax.lax.map(lambda a: _house_free(a[0], a[1], shape, cfg), (hs, o)))(
        hs, jnp.asarray(origin))
    return Grids(free=free, origin=jnp.asarray(origin), resolution=float(cfg.resolution), window=cfg.window_cells,
                 connectivity=cfg.connectivity)


# ----------------------------------------------------------------------------- distance fields


def _shift(a, di: int, dj: int, fill):
    """out[i, j] = a[i + di, j + dj] (``fill`` outside)."""
    ny, nx = a.shape
    w = max(abs(di), abs(dj), 1)
    p = jnp.pad(a, w, constant_values=fill)
    return jax.lax.dynamic_slice(p, (w + di, w + dj), (ny, nx))


def _edge_costs(free, res: float, connectivity: int = 16):
    """Per offset k < connectivity: cost [ny, nx] of the step between cell (i, j) and (i, j) + OFFSETS[k] (symmetric);
    inf where an end or a passed-through cell (``via_cells``) is occupied."""
    costs = []
    for di, dj in OFFSETS[:connectivity]:
        ok = free & _shift(free, di, dj, False)
        for vi, vj in via_cells(di, dj):
            ok = ok & _shift(free, vi, vj, False)
        costs.append(jnp.where(ok, jnp.float32(step_cells(di, dj) * res), jnp.inf))
    return costs


def seed_field(free, origin, res: float, xy) -> jax.Array:
    """[ny, nx] float32: Euclidean distance from ``xy`` [2] at the free cells of its 3 x 3 block, inf elsewhere."""
    ny, nx = free.shape
    c = (xy - origin) / res
    j0, i0 = jnp.round(c[0]).astype(jnp.int32), jnp.round(c[1]).astype(jnp.int32)
    ii, jj = jnp.arange(ny)[:, None], jnp.arange(nx)[None, :]
    near = (jnp.abs(ii - i0) <= 1) & (jnp.abs(jj - j0) <= 1)
    d = jnp.hypot(origin[0] + jj * res - xy[0], origin[1] + ii * res - xy[1])
    return jnp.where(near & free, d, jnp.inf).astype(jnp.float32)


def relax(free, init, res: float, max_sweeps: int | None = None, connectivity: int = 16):
    """Shortest-path field on ``free`` [ny, nx] from the initial values ``init`` [ny, nx] (inf: not a source).

    Returns (field [ny, nx] float32, sweeps int32). A sweep sets every free cell to the min over its allowed
    neighbours of field + step (16 static slices of one padded copy). Stops at the fixed point (the
    exact Dijkstra distances of the 8- or 16-connected grid; the number of sweeps is about the longest shortest path
    in steps) or after ``max_sweeps`` (default 4 (ny + nx)). Measured on the 2-core CPU: min-plus line scans per sweep
    need ~4x fewer sweeps but cost more than they save (0.43 s vs 0.10 s per 8-connected field on 142 x 306 cells),
    and unrolling several sweeps per convergence check was slower too."""
    ny, nx = free.shape
    max_sweeps = 4 * (ny + nx) if max_sweeps is None else max_sweeps
    costs = _edge_costs(free, res, connectivity)
    init = jnp.where(free, init, jnp.inf).astype(jnp.float32)

    w = 2 if connectivity == 16 else 1

    def sweep(d):
        p = jnp.pad(d, w, constant_values=jnp.inf)
        best = d
        for (di, dj), c in zip(OFFSETS, costs):
            best = jnp.minimum(best, p[w + di:w + di + ny, w + dj:w + dj + nx] + c)
        return best

    def cond(s):
        _, changed, n = s
        return changed & (n < max_sweeps)

    def body(s):
        d, _, n = s
        new = sweep(d)
        return new, jnp.any(new < d), n + 1

    d, _, n = jax.lax.while_loop(cond, body, (init, jnp.array(True), jnp.int32(0)))
    return d, n


def distance_field(grids: Grids, house, xy, max_sweeps: int | None = None) -> jax.Array:
    """Geodesic distance (metres) from the point ``xy`` [2] to every cell of house ``house``: [ny, nx] float32, inf
    at occupied or unreachable cells. Jittable; vmap over (house, xy) for many fields (``distance_fields``)."""
    free, origin = grids.free[house], grids.origin[house]
    xy = jnp.asarray(xy, jnp.float32)
    d, _ = relax(free, seed_field(free, origin, grids.resolution, xy), grids.resolution, max_sweeps,
                 connectivity=grids.connectivity)
    return d


def distance_fields(grids: Grids, house, xy, max_sweeps: int | None = None, vectorize: bool = False) -> jax.Array:
    """Batched ``distance_field``: house [N] int, xy [N, 2] -> [N, ny, nx] float32. ``vectorize=False`` (CPU) runs
    the fields one after another (``lax.map``: each stops at its own convergence); True vmaps them into one while
    loop that runs until the slowest converges (for accelerators)."""
    def one(h, p):
        return distance_field(grids, h, p, max_sweeps)

    house, xy = jnp.asarray(house), jnp.asarray(xy, jnp.float32)
    if vectorize:
        return jax.vmap(one)(house, xy)
    return jax.lax.map(lambda a: one(*a), (house, xy))


def cell_of(origin, res: float, xy):
    """Nearest cell (i, j) int32 of points xy [..., 2] (not clipped)."""
    c = (xy - origin) / res
    return jnp.round(c[..., 1]).astype(jnp.int32), jnp.round(c[..., 0]).astype(jnp.int32)


def lookup(field, origin, res: float, xy, window: int = 2) -> jax.Array:
    """Geodesic distance at continuous points: min over the cells c within ``window`` cells (L-inf) of the point's
    nearest cell of ``field[c] + |xy - centre(c)|``. field [ny, nx]; origin [2]; xy [..., 2] -> [...] (inf when no
    reachable cell is in the window). With the window smaller than a wall's thickness plus twice the inflation, a
    point never reads a cell behind a wall (0.2 m window vs 0.1 m wall + 2 x 0.155 m inflation by default)."""
    ny, nx = field.shape
    i0, j0 = cell_of(origin, res, xy)
    off = jnp.arange(-window, window + 1)
    ii = i0[..., None, None] + off[:, None]  # [..., w, 1]
    jj = j0[..., None, None] + off[None, :]  # [..., 1, w]
    inside = (ii >= 0) & (ii < ny) & (jj >= 0) & (jj < nx)
    f = field[jnp.clip(ii, 0, ny - 1), jnp.clip(jj, 0, nx - 1)]
    cx = origin[0] + jj * res
    cy = origin[1] + ii * res
    d = f + jnp.hypot(cx - xy[..., 0, None, None], cy - xy[..., 1, None, None])
    return jnp.where(inside, d, jnp.inf).min((-1, -2))


def is_free(grids: Grids, house, xy) -> jax.Array:
    """[...] bool: the nearest cell of each point xy [..., 2] in house ``house`` ([...] or scalar) is free."""
    ny, nx = grids.shape
    i, j = cell_of(grids.origin[house], grids.resolution, xy)
    inside = (i >= 0) & (i < ny) & (j >= 0) & (j < nx)
    return inside & grids.free[house, jnp.clip(i, 0, ny - 1), jnp.clip(j, 0, nx - 1)]


def descend(field, origin, res: float, xy, max_cells: int, connectivity: int = 16):
    """The cell path of steepest descent on ``field`` from the point ``xy`` [2]: [max_cells, 2] float32 cell centres
    (the start's best cell first; after reaching a minimum the last cell repeats). Each step moves to the
    neighbour (of the field's connectivity) that minimises field + step length, i.e. along a shortest path to the
    source."""
    ny, nx = field.shape
    i0, j0 = cell_of(origin, res, xy[None])
    i0, j0 = i0[0], j0[0]
    # Start from the best cell in the 3 x 3 block (the point's own cell may be occupied).
    off = jnp.array([(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1)], jnp.int32)
    ci = jnp.clip(i0 + off[:, 0], 0, ny - 1)
    cj = jnp.clip(j0 + off[:, 1], 0, nx - 1)
    k = jnp.argmin(field[ci, cj])
    start = jnp.stack([ci[k], cj[k]])
    nb = jnp.array(OFFSETS[:connectivity], jnp.int32)
    # Allowed steps as in ``relax`` (costs[k][c]: the step between c and c + OFFSETS[k]); unreachable cells are inf,
    # so treating them as occupied leaves every step of a shortest path allowed.
    costs = jnp.stack(_edge_costs(jnp.isfinite(field), res, connectivity))  # [C, ny, nx]
    pad = jnp.pad(field, 2, constant_values=jnp.inf)

    def body(c, _):
        fn = pad[c[0] + 2 + nb[:, 0], c[1] + 2 + nb[:, 1]]
        k = jnp.argmin(fn + costs[:, c[0], c[1]])
        # Move only while it strictly lowers the field (the source region is the minimum).
        nxt = jnp.where(fn[k] < field[c[0], c[1]], c + nb[k], c)
        return nxt, c

    _, cells = jax.lax.scan(body, start, None, length=max_cells)
    return jnp.stack([origin[0] + cells[:, 1] * res, origin[1] + cells[:, 0] * res], -1).astype(jnp.float32)


def viewpoint_fields(grids: Grids, houses: Houses, house_ids) -> jax.Array:
    """Distance fields to every viewpoint of the houses ``house_ids`` [H'] (indices into ``grids`` / ``houses``):
    [H', V, ny, nx] float32 (padded viewpoints get a field too; never read them). The table the teacher and the
    metrics gather from (``fields[row, goal]``, ``fields[row, path[k]]``)."""
    house_ids = np.asarray(house_ids, np.int32)
    v = houses.vp_pos.shape[1]
    hh = np.repeat(house_ids, v)
    xy = np.asarray(houses.vp_pos)[hh, np.tile(np.arange(v), len(house_ids)), :2]
    out = jax.jit(distance_fields)(grids, jnp.asarray(hh), jnp.asarray(xy, jnp.float32))
    return out.reshape((len(house_ids), v) + grids.shape)


def clearance(houses: Houses, house, xy, cfg: GridConfig = GridConfig()) -> jax.Array:
    """Exact distance (metres) from points xy [..., 2] to the nearest wall face or obstacle surface of house
    ``house`` (an int or [...] int): [...]. Negative inside an obstacle. A robot of radius r touches something
    where this is < r (the kinematic simulator's collision rule)."""
    seg = houses.wall_seg[house]  # [..., W, 4]
    p = xy[..., None, :]
    a, b = seg[..., :2], seg[..., 2:]
    d = b - a
    t = jnp.clip(((p - a) * d).sum(-1) / jnp.maximum((d * d).sum(-1), 1e-12), 0.0, 1.0)
    dw = jnp.linalg.norm(p - (a + t[..., None] * d), axis=-1)
    dw = jnp.where(houses.wall_mask[house], dw, jnp.inf).min(-1)
    do = jnp.linalg.norm(p - houses.obj_pos[house], axis=-1) - houses.obj_radius[house]
    do = jnp.where(obstacle_mask(houses, cfg)[house], do, jnp.inf).min(-1)
    return jnp.minimum(dw, do)


def crosses_wall(houses: Houses, house, p0, p1) -> jax.Array:
    """[...] bool: the straight segment p0 -> p1 ([..., 2] each) crosses a wall face of house ``house``."""
    seg = houses.wall_seg[house]  # [..., W, 4]
    a, b = p0[..., None, :], p1[..., None, :]
    c, d = seg[..., :2], seg[..., 2:]

    def orient(u, v, w):
        return (v[..., 0] - u[..., 0]) * (w[..., 1] - u[..., 1]) - (v[..., 1] - u[..., 1]) * (w[..., 0] - u[..., 0])

    d1, d2 = orient(c, d, a), orient(c, d, b)
    d3, d4 = orient(a, b, c), orient(a, b, d)
    hit = (d1 * d2 <= 0) & (d3 * d4 <= 0) & ~((d1 == 0) & (d2 == 0) & (d3 == 0) & (d4 == 0))
    return (hit & houses.wall_mask[house]).any(-1)
