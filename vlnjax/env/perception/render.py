"""Jittable raycaster over the floor plan: egocentric RGB, depth and semantics at any continuous pose.

The world (DESIGN 3.1) is 2.5-D: rooms are axis-aligned boxes with a floor at ``z = 0`` and a ceiling at
``z = CEILING_HEIGHT`` (none outdoors: the sky), walls are vertical rectangles from 0 to the ceiling
height standing on 2-D segments, and objects are vertical cylinders spanning ``obj_z = (z0, z1)``.
The camera is a pinhole at ``pose = (x, y, z, heading, elevation)`` (heading in radians clockwise
from +y, elevation in radians above the horizon, no roll). Every pixel's ray is the exact 3-D ray
through its pixel centre; nothing assumes a level camera.

Outputs (``View``): ``rgb`` float32 ``[h, w, 3]`` in [0, 1]; ``depth`` float32 ``[h, w]`` metres,
**z-depth** (distance along the optical axis, as R2R/Matterport depth images), sky pixels set to
``cfg.far`` and everything clipped to ``cfg.far``; ``kind`` int32 surface kind (``SKY``, ``WALL``,
``FLOOR``, ``CEILING``, ``OBJECT``); ``room`` int32 room *category* (index into ROOM_TYPES) of the wall,
floor or ceiling hit (-1 for objects, sky and floor outside every room); ``obj`` int32 object index
(-1 where no object). Walls take the wall colour of the room owning the face (``Houses.room_wall_rgb``: the
category's ``ROOM_RGB`` in appearance v1; faces whose normal points along x are a little darker), floors and
ceilings the floor / ceiling colour of the room containing the hit point, darker; appearance v2's patterns
(striped or panelled walls, plank or tile floors) darken half of a surface (``_pattern_shade``); objects
``COLOUR_RGB`` (caps a little darker than sides). Door openings are gaps in the wall
faces, so they see through; a cylinder with ``z0 > 0`` (a painting) shows the wall beneath it.

How it is computed (2.5-D casting in the horizontal image coordinate xi): the horizontal part of the ray
through pixel ``(x, y)`` (image-plane coordinates) of a camera pitched by ``e`` is the ray of the
*level* camera through ``xi = x / (cos e - y sin e)``. Every wall is full height, so which wall a ray
meets first depends on xi alone; the ray's height and depth then follow exactly from its vertical
component. Two exact strategies (``RenderConfig.method``):

- ``"cells"``: the view's xi range is cut into ``cfg.cells`` cells; per cell the walls that can be the
  nearest somewhere in it (they overlap it and are not behind a wall covering all of it; along a wall
  1/forward-distance is linear in xi, so the bounds are exact) and the objects in front of that wall
  are selected once (``[C, W+O]`` work per view), nearest first, K of each. Each pixel intersects its
  ray with its cell's candidates only (``[h, w, K]``). A pixel whose hit is not provably nearer than
  every candidate left out is redone against all walls and objects (a few per view); ``render_stats``
  counts them and any beyond that budget (``unresolved``: 0 means exact, as on every generated house
  tested).
- ``"brute"``: every pixel against every wall and object (``[h, w, W+O]``, fused into reductions).

``"auto"`` (default) picks brute on CPU (about 2x faster there at 16-32 px) and cells on GPU. Shapes are
static; the passes are elementwise maps, small reductions and small gathers, which XLA fuses.

Poses must be inside some room box (x, y), strictly between floor and ceiling, and with
``|elevation| + vfov/2 < 90 deg``: ``pose_valid`` is the jittable mask, ``render`` the host-side
wrapper that raises on invalid poses. An invalid pose still renders something finite under jit.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import NamedTuple

import flax.struct as struct
import jax
import jax.numpy as jnp
import numpy as np

from vlnjax.env import constants as C
from vlnjax.env.world.types import Houses

# Surface kinds (per-pixel ``View.kind``).
SKY, WALL, FLOOR, CEILING, OBJECT = range(5)
KIND_NAMES = ("sky", "wall", "floor", "ceiling", "object")
OUTDOORS = C.ROOM_INDEX["outdoors"]

# Shading (shared with the NumPy reference in render_ref.py and the maps).
SKY_RGB = (0.62, 0.78, 0.95)
VOID_RGB = (0.35, 0.35, 0.35)  # floor seen outside every room box (should not occur in closed houses)
FLOOR_SHADE = 0.6
CEILING_SHADE = 0.8
WALL_SHADE_X = 0.85  # walls whose normal points along x (segments along y); along-x segments are 1.0
CAP_SHADE = 0.8  # top/bottom discs of objects; sides are 1.0
NEAR = 1e-4  # metres: hits closer than this along the forward axis are ignored


@dataclasses.dataclass(frozen=True)
class RenderConfig:
    """Camera and raycaster settings (hashable: a static jit argument and a cache-key part).

    height, width: pixels (square pixels; horizontal FOV follows from the aspect ratio).
    vfov_deg: vertical field of view (R2R: 60).
    far: depth of sky pixels and clip distance (metres).
    cells: xi cells of the per-view candidate pass (default 2 * width).
    wall_candidates, object_candidates: candidates kept per cell (K); exact while no cell needs more.
    method: "cells" (the candidate pass, then K candidates per pixel), "brute" (every pixel against every
      wall and object: more arithmetic, fewer passes), "scan" (brute force as running minima over the walls
      and objects: the same hits without the [pixels, W + O] intermediates; ~6x faster than brute at 64 px on
      a CPU) or "auto" (brute on CPU, where XLA runs it about 2x faster at 16-32 px; cells on accelerators).
      All are exact; they differ only in speed.
    """

    height: int = 32
    width: int = 32
    vfov_deg: float = 60.0
    far: float = 50.0
    cells: int | None = None
    wall_candidates: int = 6
    object_candidates: int = 6
    method: str = "auto"

    def __post_init__(self):
        if self.method not in ("auto", "cells", "brute", "scan"):
            raise ValueError(f"RenderConfig.method must be 'auto', 'cells', 'brute' or 'scan', got {self.method!r}")
        for name in ("height", "width"):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"RenderConfig.{name} must be a positive int (zero-size images are not allowed), got {v!r}")
        if not 0.0 < self.vfov_deg < 180.0:
            raise ValueError(f"RenderConfig.vfov_deg must be in (0, 180), got {self.vfov_deg}")
        if not self.far > 0:
            raise ValueError(f"RenderConfig.far must be > 0, got {self.far}")
        if self.cells is not None and self.cells < 1:
            raise ValueError(f"RenderConfig.cells must be >= 1 or None, got {self.cells}")
        if self.wall_candidates < 1 or self.object_candidates < 1:
            raise ValueError("RenderConfig.wall_candidates and object_candidates must be >= 1")
        if self.hfov_deg >= 180.0:
            raise ValueError(f"horizontal FOV {self.hfov_deg:.1f} deg (from vfov and aspect) must be < 180")

    @property
    def num_cells(self) -> int:
        return self.cells if self.cells is not None else 2 * self.width

    @property
    def hfov_deg(self) -> float:
        ty = math.tan(math.radians(self.vfov_deg) / 2)
        return math.degrees(2 * math.atan(ty * self.width / self.height))

    @property
    def max_elevation(self) -> float:
        """Largest |elevation| (radians) the 2.5-D casting accepts: the top/bottom rows stay off vertical."""
        return math.pi / 2 - math.radians(self.vfov_deg) / 2 - 1e-3


@struct.dataclass
class View:
    """A rendered view (or a batch: leading axes before ``h, w``)."""

    rgb: jax.Array  # [..., h, w, 3] float32
    depth: jax.Array  # [..., h, w] float32 z-depth metres
    kind: jax.Array  # [..., h, w] int32 SKY / WALL / FLOOR / CEILING / OBJECT
    room: jax.Array  # [..., h, w] int32 room category, -1 none
    obj: jax.Array  # [..., h, w] int32 object index, -1 none


class Scene(NamedTuple):
    """The render-relevant arrays of one house (or a stack: leading H)."""

    room_box: jax.Array
    room_type: jax.Array
    room_mask: jax.Array
    room_wall_rgb: jax.Array
    room_floor_rgb: jax.Array
    room_ceiling_rgb: jax.Array
    room_wall_pattern: jax.Array
    room_floor_pattern: jax.Array
    wall_seg: jax.Array
    wall_room: jax.Array
    wall_mask: jax.Array
    obj_pos: jax.Array
    obj_radius: jax.Array
    obj_z: jax.Array
    obj_colour: jax.Array
    obj_mask: jax.Array


def scene_of(houses: Houses | Scene) -> Scene:
    """Only the arrays the renderer reads (so batched gathers never touch the V x V tables)."""
    if not isinstance(houses, Scene):
        houses = Scene(**{k: getattr(houses, k) for k in Scene._fields})
    return Scene(*(jnp.asarray(x) for x in houses))


# ----------------------------------------------------------------------------- camera


def pixel_grid(cfg: RenderConfig):
    """Image-plane coordinates of pixel centres: xs [w] (right positive), ys [h] (row 0 at the top, up positive)."""
    ty = math.tan(math.radians(cfg.vfov_deg) / 2)
    tx = ty * cfg.width / cfg.height
    xs = (2.0 * (np.arange(cfg.width) + 0.5) / cfg.width - 1.0) * tx
    ys = (1.0 - 2.0 * (np.arange(cfg.height) + 0.5) / cfg.height) * ty
    return xs.astype(np.float32), ys.astype(np.float32)


def panorama_poses(xyz):
    """The 36 R2R panorama poses at camera positions ``xyz [..., 3]``: ``[..., 36, 5]``.

    View i has heading ``(i % 12) * 30 deg`` and elevation ``(i // 12 - 1) * 30 deg`` (DESIGN 3.3:
    views 0-11 look down, 12-23 level, 24-35 up), the order ``nav.view_index`` uses.
    """
    xyz = jnp.asarray(xyz, jnp.float32)
    i = np.arange(C.NUM_VIEWS)
    heading = np.radians((i % C.NUM_HEADINGS) * C.HEADING_STEP).astype(np.float32)
    elev = np.radians(np.array(C.ELEVATIONS_DEG)[i // C.NUM_HEADINGS]).astype(np.float32)
    he = jnp.broadcast_to(jnp.stack([heading, elev], -1), xyz.shape[:-1] + (C.NUM_VIEWS, 2))
    pos = jnp.broadcast_to(xyz[..., None, :], xyz.shape[:-1] + (C.NUM_VIEWS, 3))
    return jnp.concatenate([pos, he], -1)


def pose_valid(house: Houses | Scene, pose, cfg: RenderConfig = RenderConfig()):
    """Jittable: the pose is inside some room box, strictly between floor and ceiling, elevation in range."""
    s = scene_of(house)
    x, y, z, e = pose[..., 0], pose[..., 1], pose[..., 2], pose[..., 4]
    box = s.room_box
    inside = s.room_mask & (x[..., None] >= box[..., 0]) & (x[..., None] <= box[..., 2])
    inside &= (y[..., None] >= box[..., 1]) & (y[..., None] <= box[..., 3])
    ok = inside.any(-1) & (z > NEAR) & (z < C.CEILING_HEIGHT - NEAR) & (jnp.abs(e) <= cfg.max_elevation)
    return ok & jnp.all(jnp.isfinite(pose), -1)


# ----------------------------------------------------------------------------- core


def _palettes(s: Scene):
    col_rgb = jnp.asarray(np.array(C.COLOUR_RGB, np.float32))
    wall_type = s.room_type[s.wall_room]
    e = s.wall_seg[:, 2:] - s.wall_seg[:, :2]
    along_x = jnp.abs(e[:, 0]) / jnp.maximum(jnp.sqrt((e * e).sum(-1)), 1e-12)
    wall_shade = WALL_SHADE_X + (1.0 - WALL_SHADE_X) * along_x
    wall_rgb = s.room_wall_rgb[s.wall_room] * wall_shade[:, None]
    obj_rgb = col_rgb[s.obj_colour]
    return wall_type, wall_rgb, obj_rgb, s.wall_room


def _pattern_shade(s: Scene, kind, hit_x, hit_y, hit_z, wall_room, rid):
    """Brightness factor of the surface patterns (appearance v2): 1 on plain surfaces and on the lighter half of a
    pattern (so v1 houses, all plain, render exactly as before), ``*_PATTERN_SHADE`` on the darker half. Walls are
    axis-aligned, so ``x + y`` runs along every wall."""
    r = jnp.maximum(rid, 0)
    wp = s.room_wall_pattern[wall_room]
    fp = jnp.where(rid >= 0, s.room_floor_pattern[r], 0)
    stripe = jnp.floor((hit_x + hit_y) / C.STRIPE_PERIOD) % 2 == 1
    panel = hit_z < C.PANEL_HEIGHT
    dark_wall = ((wp == 1) & stripe) | ((wp == 2) & panel)
    plank = jnp.floor(hit_x / C.PLANK_WIDTH) % 2 == 1
    tile = (jnp.floor(hit_x / C.TILE_SIZE) + jnp.floor(hit_y / C.TILE_SIZE)) % 2 == 1
    dark_floor = ((fp == 1) & plank) | ((fp == 2) & tile)
    wshade = jnp.asarray(C.WALL_PATTERN_SHADE, jnp.float32)[wp]
    fshade = jnp.asarray(C.FLOOR_PATTERN_SHADE, jnp.float32)[fp]
    one = jnp.ones(kind.shape, jnp.float32)
    out = jnp.where((kind == WALL) & dark_wall, wshade, one)
    return jnp.where((kind == FLOOR) & dark_floor, fshade, out)


def _cells(cfg: RenderConfig, alpha):
    """xi range and cell edges of a view. alpha [h] = cos e - y sin e (> 0)."""
    xs, _ = pixel_grid(cfg)
    xi_max = float(np.abs(xs).max()) / jnp.maximum(alpha.min(), 1e-3) * (1.0 + 1e-6) + 1e-9
    n = cfg.num_cells
    step = 2.0 * xi_max / n
    a = -xi_max + jnp.arange(n, dtype=jnp.float32) * step
    b = a + step
    m = 1e-3 * step + 1e-6
    return xi_max, step, a - m, b + m


def _top_k(score, k: int):
    """Top k along the last axis by k rounds of argmax (for small k this beats the full sort XLA's
    ``top_k`` lowers to). Ties go to the lower index; values sorted descending."""
    n = score.shape[-1]
    iota = jnp.arange(n, dtype=jnp.int32)
    vals, idxs = [], []
    for _ in range(k):
        i = jnp.argmax(score, -1).astype(jnp.int32)
        vals.append(jnp.take_along_axis(score, i[..., None], -1)[..., 0])
        idxs.append(i)
        score = jnp.where(iota == i[..., None], -jnp.inf, score)
    return jnp.stack(vals, -1), jnp.stack(idxs, -1)


def _walls_in_camera(s: Scene, cam):
    """Walls in level-camera coordinates (forward f, lateral l): params [W, 5] = (f0, l0, df, dl, cross), visible [W]."""
    cx, cy, hx, hy, rx, ry = cam
    p0, p1 = s.wall_seg[:, :2], s.wall_seg[:, 2:]
    q0x, q0y, q1x, q1y = p0[:, 0] - cx, p0[:, 1] - cy, p1[:, 0] - cx, p1[:, 1] - cy
    f0, l0 = q0x * hx + q0y * hy, q0x * rx + q0y * ry
    f1, l1 = q1x * hx + q1y * hy, q1x * rx + q1y * ry
    df, dl = f1 - f0, l1 - l0
    params = jnp.stack([f0, l0, df, dl, f0 * dl - l0 * df], -1)
    vis = s.wall_mask & (jnp.maximum(f0, f1) > NEAR)
    return params, vis, (f0, l0, f1, l1)


def _wall_candidates(params, vis, ends, a, b, k):
    """Per cell [C], the k walls that may be nearest somewhere in it (nearest first).

    Returns table [C, k, 5], ids [C, k] (-1 unused), count [C] of walls needed, bound [C] (every ray of
    the cell meets a wall at forward distance <= 1/bound) and next_inv [C] (1/forward lower bound of the
    walls left out; 0 if none).
    """
    f0, l0, f1, l1 = ends

    def clip(fa, la, fb, lb):  # move endpoint a onto the near plane f = NEAR if behind it
        t = jnp.where(fa < NEAR, (NEAR - fa) / jnp.where(fb - fa > 0, fb - fa, 1.0), 0.0)
        return jnp.maximum(fa + t * (fb - fa), NEAR), la + t * (lb - la)

    cf0, cl0 = clip(f0, l0, f1, l1)
    cf1, cl1 = clip(f1, l1, f0, l0)
    xa, xb, ia, ib = cl0 / cf0, cl1 / cf1, 1.0 / cf0, 1.0 / cf1
    swap = xa > xb
    lo, hi = jnp.where(swap, xb, xa), jnp.where(swap, xa, xb)
    i_lo, i_hi = jnp.where(swap, ib, ia), jnp.where(swap, ia, ib)
    span = hi - lo
    flat = span <= 1e-9
    slope = jnp.where(flat, 0.0, (i_hi - i_lo) / jnp.where(flat, 1.0, span))
    i_lo = jnp.where(flat, jnp.maximum(ia, ib), i_lo)
    # [C, W]: 1/forward is linear in xi along a wall, so its extremes over a cell are at the clipped ends.
    inv0 = i_lo + slope * (jnp.clip(a[:, None], lo, hi) - lo)
    inv1 = i_lo + slope * (jnp.clip(b[:, None], lo, hi) - lo)
    near, far = jnp.maximum(inv0, inv1), jnp.minimum(inv0, inv1)
    over = vis & (lo <= b[:, None]) & (hi >= a[:, None])
    cover = vis & (lo <= a[:, None]) & (hi >= b[:, None])
    bound = jnp.max(jnp.where(cover, far, 0.0), -1)
    cand = over & (near >= bound[:, None] * (1.0 - 1e-4))
    score = jnp.where(cand, near, -1.0)
    n = score.shape[-1]
    k = min(k, n)
    top, idx = _top_k(score, min(k + 1, n))
    next_inv = jnp.maximum(top[:, k], 0.0) if n > k else jnp.zeros(top.shape[:1], top.dtype)
    top, idx = top[:, :k], idx[:, :k]
    return params[idx], jnp.where(top >= 0.0, idx, -1), cand.sum(-1), bound, next_inv


def _objects_in_camera(s: Scene, cam, cz):
    """Objects in level-camera coordinates: params [O, 5] = (fo, lo, fo^2+lo^2-r^2, z0-cz, z1-cz), usable [O]."""
    cx, cy, hx, hy, rx, ry = cam
    qx, qy = s.obj_pos[:, 0] - cx, s.obj_pos[:, 1] - cy
    fo, lo = qx * hx + qy * hy, qx * rx + qy * ry
    rho = s.obj_radius
    cq = fo * fo + lo * lo - rho * rho
    params = jnp.stack([fo, lo, cq, s.obj_z[:, 0] - cz, s.obj_z[:, 1] - cz], -1)
    return params, s.obj_mask & (s.obj_z[:, 1] > s.obj_z[:, 0])


def _object_candidates(params, usable, rho, a, b, bound, k):
    """Per cell, the k objects nearest (by a forward lower bound) among those overlapping it in front
    of the covering wall. Returns table [C, k, 5], ids [C, k], count [C], next_near [C] (forward lower
    bound of the objects left out; inf if none)."""
    fo, lo, cq = params[:, 0], params[:, 1], params[:, 2]
    dist = jnp.sqrt(fo * fo + lo * lo)
    # xi interval of the forward-facing part of the circle (tangent directions clipped to +-90 deg)
    centre = jnp.arctan2(lo, fo)
    half = jnp.where(cq > 0, jnp.arcsin(jnp.clip(rho / jnp.maximum(dist, 1e-12), 0.0, 1.0)), jnp.pi)
    lim = jnp.pi / 2 - 1e-6
    xlo = jnp.tan(jnp.clip(centre - half, -lim, lim))
    xhi = jnp.tan(jnp.clip(centre + half, -lim, lim))
    vis = usable & (centre + half > -jnp.pi / 2) & (centre - half < jnp.pi / 2)
    # lower bound on the forward distance of circle points seen inside the cell
    edge = jnp.maximum(jnp.abs(a), jnp.abs(b))[:, None]
    near = jnp.maximum(fo - rho, (dist - rho) / jnp.sqrt(1.0 + edge * edge))  # [C, O]
    over = vis & (xlo <= b[:, None]) & (xhi >= a[:, None]) & (near * bound[:, None] < 1.0 + 1e-4)
    score = jnp.where(over, -near, -jnp.inf)
    n = score.shape[-1]
    k = min(k, n)
    top, idx = _top_k(score, min(k + 1, n))
    next_near = -top[:, k] if n > k else jnp.full(top.shape[:1], jnp.inf, top.dtype)
    top, idx = top[:, :k], idx[:, :k]
    return params[idx], jnp.where(jnp.isfinite(top), idx, -1), over.sum(-1), next_near


def _wall_f(x, p):
    """Forward distance at which the level ray with horizontal coordinate x meets wall p (inf: misses)."""
    f0, l0, df, dl, cross = p
    den = dl - x * df
    okd = jnp.abs(den) > 1e-12
    inv = 1.0 / jnp.where(okd, den, 1.0)
    f = cross * inv
    u = (x * f0 - l0) * inv
    return jnp.where(okd & (u >= 0.0) & (u <= 1.0) & (f > NEAR), f, jnp.inf)


def _object_f(x, a2, inv_a2, inv_rate, p):
    """Forward distance of the ray's entry into cylinder p (inf: misses) and whether it enters by the side."""
    fo, lo, cq, g0, g1 = p
    bb = fo + x * lo
    disc = bb * bb - a2 * cq
    sq = jnp.sqrt(jnp.maximum(disc, 0.0))
    f_in, f_out = (bb - sq) * inv_a2, (bb + sq) * inv_a2
    za, zb = g0 * inv_rate, g1 * inv_rate
    z_lo, z_hi = jnp.minimum(za, zb), jnp.maximum(za, zb)
    entry, exit_ = jnp.maximum(f_in, z_lo), jnp.minimum(f_out, z_hi)
    ok = (disc >= 0.0) & (entry <= exit_) & (entry > NEAR)
    return jnp.where(ok, entry, jnp.inf), f_in >= z_lo


def _ray_terms(xi, alpha, vz):
    a2 = 1.0 + xi * xi
    vz_safe = jnp.where(vz >= 0, jnp.maximum(vz, 1e-9), jnp.minimum(vz, -1e-9))
    return a2, 1.0 / a2, alpha / vz_safe  # inv_rate: forward distance per metre of height


def _hits_candidates(xi, alpha, vz, cell, wtab, wid, otab, oid):
    """Nearest wall / object among the cell's candidates, per pixel.

    wtab [C, K*5] and otab [C, L*5] (candidate-major packed parameters), wid [C, K], oid [C, L] ids
    (-1 unused); xi, alpha, vz, cell [h, w]. One gather per table, then a running minimum unrolled over
    the few candidates: elementwise, so XLA fuses the pass into one loop over pixels.
    """
    a2, inv_a2, inv_rate = _ray_terms(xi, alpha, vz)
    wp, wi, op, oi = wtab[cell], wid[cell], otab[cell], oid[cell]  # [h, w, ...]
    f_wall = jnp.full(xi.shape, jnp.inf, xi.dtype)
    wall_id = jnp.full(xi.shape, -1, jnp.int32)
    for k in range(wi.shape[-1]):
        i = wi[..., k]
        f = jnp.where(i >= 0, _wall_f(xi, tuple(wp[..., 5 * k + j] for j in range(5))), jnp.inf)
        better = f < f_wall
        f_wall, wall_id = jnp.where(better, f, f_wall), jnp.where(better, i, wall_id)
    f_obj = jnp.full(xi.shape, jnp.inf, xi.dtype)
    obj_id = jnp.full(xi.shape, -1, jnp.int32)
    side = jnp.zeros(xi.shape, bool)
    for k in range(oi.shape[-1]):
        i = oi[..., k]
        f, sd = _object_f(xi, a2, inv_a2, inv_rate, tuple(op[..., 5 * k + j] for j in range(5)))
        f = jnp.where(i >= 0, f, jnp.inf)
        better = f < f_obj
        f_obj, obj_id, side = jnp.where(better, f, f_obj), jnp.where(better, i, obj_id), jnp.where(better, sd, side)
    return f_wall, wall_id, f_obj, obj_id, side


def _hits_all(xi, alpha, vz, wparams, wid, oparams, oid):
    """Nearest wall / object among all of them for a few pixels xi [M] (reductions over [M, W] / [M, O])."""
    a2, inv_a2, inv_rate = (t[:, None] for t in _ray_terms(xi, alpha, vz))
    x = xi[:, None]
    big = jnp.iinfo(jnp.int32).max

    def first_min(f, ids):
        fmin = f.min(-1)
        i = jnp.min(jnp.where((f == fmin[:, None]) & (ids >= 0), ids, big), -1)
        return fmin, jnp.where(jnp.isfinite(fmin), i, -1)

    fw = jnp.where(wid >= 0, _wall_f(x, tuple(wparams[:, j] for j in range(5))), jnp.inf)
    f_wall, wall_id = first_min(fw, wid)
    fo, sd = _object_f(x, a2, inv_a2, inv_rate, tuple(oparams[:, j] for j in range(5)))
    fo = jnp.where(oid >= 0, fo, jnp.inf)
    f_obj, obj_id = first_min(fo, oid)
    side = jnp.any(sd & (oid == obj_id[:, None]), -1)
    return f_wall, wall_id, f_obj, obj_id, side


def _hits_scan(xi, alpha, vz, wparams, wid, oparams, oid):
    """``_hits_all`` as running minima over the walls, then the objects (``lax.scan``): the same tests in the same
    order with the same tie-break (first index), so the same hits, but no ``[pixels, W + O]`` intermediates: at
    64 px on a CPU this is ~6x faster than the reductions."""
    a2, inv_a2, inv_rate = _ray_terms(xi, alpha, vz)

    def wall(carry, p):
        f_best, i_best = carry
        f = jnp.where(p[1] >= 0, _wall_f(xi, tuple(p[0][j] for j in range(5))), jnp.inf)
        better = f < f_best
        return (jnp.where(better, f, f_best), jnp.where(better, p[1], i_best)), None

    def obj(carry, p):
        f_best, i_best, side = carry
        f, sd = _object_f(xi, a2, inv_a2, inv_rate, tuple(p[0][j] for j in range(5)))
        f = jnp.where(p[1] >= 0, f, jnp.inf)
        better = f < f_best
        return (jnp.where(better, f, f_best), jnp.where(better, p[1], i_best), jnp.where(better, sd, side)), None

    inf = jnp.full(xi.shape, jnp.inf, xi.dtype)
    none = jnp.full(xi.shape, -1, jnp.int32)
    (f_wall, wall_id), _ = jax.lax.scan(wall, (inf, none), (wparams, wid), unroll=2)
    (f_obj, obj_id, side), _ = jax.lax.scan(obj, (inf, none, jnp.zeros(xi.shape, bool)), (oparams, oid), unroll=2)
    return f_wall, wall_id, f_obj, obj_id, side


def _surface(s: Scene, pal, cam, cz, xs, alpha, vz, hits, far):
    """Resolve the nearest of wall / object / floor / ceiling per pixel ([...] leading shape)."""
    cx, cy, hx, hy, rx, ry = cam
    f_wall, wall_id, f_obj, obj_id, side = hits
    lam_floor = jnp.where(vz < -1e-9, -cz / jnp.minimum(vz, -1e-9), jnp.inf)
    lam_ceil = jnp.where(vz > 1e-9, (C.CEILING_HEIGHT - cz) / jnp.maximum(vz, 1e-9), jnp.inf)
    lam_plane = jnp.minimum(lam_floor, lam_ceil)
    is_floor = vz < 0
    lp = jnp.where(jnp.isfinite(lam_plane), lam_plane, 0.0)
    px = cx + lp * (alpha * hx + xs * rx)
    py = cy + lp * (alpha * hy + xs * ry)
    rid = jnp.full(xs.shape, -1, jnp.int32)  # first room (by index) whose box holds the hit point
    for r in range(s.room_box.shape[0]):
        x0, y0, x1, y1 = (s.room_box[r, j] for j in range(4))
        inside = s.room_mask[r] & (px >= x0) & (px <= x1) & (py >= y0) & (py <= y1)
        rid = jnp.where((rid < 0) & inside, r, rid)
    rid = _barrier(rid)
    in_any = rid >= 0
    rtype = jnp.where(in_any, s.room_type[jnp.maximum(rid, 0)], -1)

    lam_wall, lam_obj = f_wall / alpha, f_obj / alpha
    obj_first = lam_obj < jnp.minimum(lam_wall, lam_plane)
    wall_first = ~obj_first & (lam_wall <= lam_plane) & jnp.isfinite(lam_wall)
    plane = ~obj_first & ~wall_first & jnp.isfinite(lam_plane)
    sky_ceiling = plane & ~is_floor & ((rtype < 0) | (rtype == OUTDOORS))
    kind = jnp.full(xs.shape, SKY, jnp.int32)
    kind = jnp.where(plane & is_floor, FLOOR, kind)
    kind = jnp.where(plane & ~is_floor & ~sky_ceiling, CEILING, kind)
    kind = jnp.where(wall_first, WALL, kind)
    kind = jnp.where(obj_first, OBJECT, kind)
    lam = jnp.where(obj_first, lam_obj, jnp.where(wall_first, lam_wall, lam_plane))
    kind, lam = _barrier((kind, lam))
    depth = jnp.where(kind == SKY, far, jnp.minimum(lam, far))

    wall_type, wall_rgb, obj_rgb, wall_room = pal
    wall_id0, obj_id0 = jnp.maximum(wall_id, 0), jnp.maximum(obj_id, 0)
    is_plane = (kind == FLOOR) | (kind == CEILING)
    r0 = jnp.maximum(rid, 0)
    plane_rgb = jnp.where((kind == FLOOR)[..., None], s.room_floor_rgb[r0], s.room_ceiling_rgb[r0])
    floor_rgb = jnp.where(in_any[..., None], plane_rgb, jnp.asarray(VOID_RGB, jnp.float32))
    plane_shade = jnp.where(kind == FLOOR, FLOOR_SHADE, CEILING_SHADE)[..., None]
    lh = jnp.where(jnp.isfinite(lam), lam, 0.0)  # the hit point, for the surface patterns
    pattern = _pattern_shade(s, kind, cx + lh * (alpha * hx + xs * rx), cy + lh * (alpha * hy + xs * ry),
                             cz + lh * vz, wall_room[wall_id0], rid)[..., None]
    rgb = jnp.broadcast_to(jnp.asarray(SKY_RGB, jnp.float32), xs.shape + (3,))
    rgb = jnp.where(is_plane[..., None], floor_rgb * plane_shade * pattern, rgb)
    rgb = jnp.where((kind == WALL)[..., None], wall_rgb[wall_id0] * pattern, rgb)
    rgb = jnp.where((kind == OBJECT)[..., None], obj_rgb[obj_id0] * jnp.where(side, 1.0, CAP_SHADE)[..., None], rgb)
    room = jnp.where(kind == WALL, wall_type[wall_id0], jnp.where(is_plane, rtype, -1))
    view = View(
        rgb=rgb.astype(jnp.float32),
        depth=depth.astype(jnp.float32),
        kind=kind,
        room=room.astype(jnp.int32),
        obj=jnp.where(kind == OBJECT, obj_id, -1).astype(jnp.int32),
    )
    # forward distance of the hit; a ray that crossed the ceiling plane outdoors meets nothing later
    f_star = jnp.where(jnp.isfinite(lam), lam, jnp.inf) * alpha
    return view, f_star


def _render(s: Scene, pose, cfg: RenderConfig):
    cx, cy, cz, th, el = (pose[i] for i in range(5))
    hx, hy = jnp.sin(th), jnp.cos(th)  # forward (level)
    cam = (cx, cy, hx, hy, hy, -hx)  # ..., right = (cos th, -sin th)
    xs_np, ys_np = pixel_grid(cfg)
    ce, se = jnp.cos(el), jnp.sin(el)
    alpha_r = jnp.maximum(ce - jnp.asarray(ys_np) * se, 1e-6)  # [h] forward ray component per unit z-depth
    shape = (cfg.height, cfg.width)
    alpha = jnp.broadcast_to(alpha_r[:, None], shape)
    vz = jnp.broadcast_to((se + jnp.asarray(ys_np) * ce)[:, None], shape)  # vertical ray component
    xs = jnp.broadcast_to(jnp.asarray(xs_np)[None, :], shape)
    xi = xs / alpha  # horizontal image coordinate of the level camera
    xi_max, step, a, b = _cells(cfg, alpha_r)
    pal = _palettes(s)

    wparams, wvis, ends = _walls_in_camera(s, cam)
    oparams, ousable = _objects_in_camera(s, cam, cz)
    wid_all = jnp.where(wvis, jnp.arange(wparams.shape[0]), -1)
    oid_all = jnp.where(ousable, jnp.arange(oparams.shape[0]), -1)
    method = cfg.method if cfg.method != "auto" else ("brute" if jax.default_backend() == "cpu" else "cells")
    if method in ("brute", "scan"):
        fn = _hits_all if method == "brute" else _hits_scan
        hits = fn(xi.reshape(-1), alpha.reshape(-1), vz.reshape(-1), wparams, wid_all, oparams, oid_all)
        hits = _barrier(tuple(x.reshape(shape) for x in hits))
        view, _ = _surface(s, pal, cam, cz, xs, alpha, vz, hits, cfg.far)
        zero = jnp.zeros((), jnp.int32)
        return view, (zero, zero, jnp.ones(shape, bool), zero)
    wtab, wid_c, wcount, bound, w_next = _wall_candidates(wparams, wvis, ends, a, b, cfg.wall_candidates)
    otab, oid_c, ocount, o_next = _object_candidates(oparams, ousable, s.obj_radius, a, b, bound, cfg.object_candidates)
    cell = jnp.clip(jnp.floor((xi + xi_max) / step), 0, cfg.num_cells - 1).astype(jnp.int32)  # [h, w]
    hits = _hits_candidates(xi, alpha, vz, cell, wtab.reshape(wtab.shape[0], -1), wid_c, otab.reshape(otab.shape[0], -1), oid_c)
    hits = _barrier(hits)
    view, f_star = _surface(s, pal, cam, cz, xs, alpha, vz, hits, cfg.far)

    # Pixels not proven exact (a wall or object left out of their cell could be nearer): redo up to
    # M of them against every wall and object.
    proven = (f_star * w_next[cell] <= 1.0) & (f_star <= o_next[cell])
    bad = ~proven.reshape(-1)
    m = _fallback_pixels(cfg)
    npix = bad.shape[0]
    order = jnp.arange(npix, dtype=jnp.int32)
    _, sel = _top_k(jnp.where(bad, npix - order, 0), m)  # the first m unproven pixels
    take = bad[sel]
    flat = lambda x: x.reshape(-1)[sel]  # noqa: E731
    hits2 = _hits_all(flat(xi), flat(alpha), flat(vz), wparams, wid_all, oparams, oid_all)
    view2, _ = _surface(s, pal, cam, cz, flat(xs), flat(alpha), flat(vz), hits2, cfg.far)
    view2, sel, take = _barrier((view2, sel, take))

    def patch(full, part):  # elementwise merge (no scatter): pixel sel[k] takes part[k]
        for k in range(m):
            hit = ((order == sel[k]) & take[k]).reshape(shape + (1,) * (full.ndim - 2))
            full = jnp.where(hit, part[k], full)
        return full

    view = jax.tree_util.tree_map(patch, view, view2)
    unresolved = jnp.maximum(bad.sum() - m, 0)
    return view, (wcount, ocount, proven, unresolved)


def _materialise_leaf(x):
    if x.dtype == jnp.bool_:
        return _materialise_leaf(x.astype(jnp.int8)).astype(jnp.bool_)
    low = -jnp.inf if jnp.issubdtype(x.dtype, jnp.floating) else jnp.iinfo(x.dtype).min
    return jnp.max(jnp.stack([x, jnp.full_like(x, low)]), 0)


def _barrier(tree):
    """Compute ``tree`` once and store it: XLA's CPU fusion otherwise duplicates a large elementwise
    producer into every consumer (it drops ``optimization_barrier`` before fusing). A max against a
    constant is the cheapest op it will not duplicate."""
    return jax.tree_util.tree_map(_materialise_leaf, tree)


def _fallback_pixels(cfg: RenderConfig) -> int:
    """Pixels per view redone against every wall and object (the generated houses need at most ~5 at
    the default cells; see render_stats)."""
    return max(4, (cfg.height * cfg.width) // 128)


# ----------------------------------------------------------------------------- public API


def render_view(house: Houses | Scene, pose, cfg: RenderConfig = RenderConfig()) -> View:
    """One view of one house (unbatched leaves) at ``pose [5]``. Pure; jit with ``cfg`` static, vmap freely."""
    return _render(scene_of(house), jnp.asarray(pose, jnp.float32), cfg)[0]


def render_stats(house: Houses | Scene, pose, cfg: RenderConfig = RenderConfig()) -> dict:
    """Diagnostics of one view: the most wall / object candidates any cell needed, how many pixels the
    candidate pass could not prove exact (they are redone against every wall and object), and how many
    of those exceeded the redo budget (``unresolved``: 0 means the view is exact). Method "cells" only
    (brute force is always exact and reports zeros)."""
    _, (wc, oc, proven, unresolved) = _render(scene_of(house), jnp.asarray(pose, jnp.float32), cfg)
    return {"wall_candidates": wc.max(), "object_candidates": oc.max(), "unproven": (~proven).sum(), "unresolved": unresolved}


@functools.partial(jax.jit, static_argnames=("cfg",))
def render_batch(houses: Houses | Scene, house_idx, poses, cfg: RenderConfig = RenderConfig()) -> View:
    """A batch over a stack of houses: ``house_idx [B]`` int, ``poses [B, 5]`` -> View with leading B."""
    s = scene_of(houses)
    return jax.vmap(lambda i, p: render_view(jax.tree_util.tree_map(lambda x: x[i], s), p, cfg))(house_idx, poses)


@functools.partial(jax.jit, static_argnames=("cfg",))
def render_panorama_batch(houses: Houses | Scene, house_idx, xyz, cfg: RenderConfig = RenderConfig()) -> View:
    """Panoramas for ``house_idx [B]`` at ``xyz [B, 3]``: View with leading (B, 36)."""
    s = scene_of(houses)

    def one(i, p):
        h = jax.tree_util.tree_map(lambda x: x[i], s)
        return jax.vmap(lambda q: render_view(h, q, cfg))(panorama_poses(p))

    return jax.vmap(one)(house_idx, xyz)


@functools.partial(jax.jit, static_argnames=("cfg",))
def _valid_batch(s, house_idx, poses, cfg):
    return jax.vmap(lambda i, p: pose_valid(jax.tree_util.tree_map(lambda x: x[i], s), p, cfg))(house_idx, poses)


def render(houses: Houses | Scene, house_idx, poses, cfg: RenderConfig = RenderConfig()) -> View:
    """Host-side wrapper of ``render_batch``: checks inputs, raises ``ValueError`` on poses outside
    every room (or at a bad height / elevation), returns a View with NumPy leaves.

    ``houses`` is a stack (leading H); ``house_idx`` an int or [B] ints; ``poses`` [5] or [B, 5].
    """
    s = scene_of(houses)
    poses = np.asarray(poses, np.float32)
    single = poses.ndim == 1
    if poses.ndim not in (1, 2) or poses.shape[-1] != 5:
        raise ValueError(f"poses must be [5] or [B, 5] (x, y, z, heading, elevation), got shape {poses.shape}")
    poses = poses.reshape(-1, 5)
    idx = np.broadcast_to(np.asarray(house_idx, np.int32).reshape(-1), (len(poses),)).copy()
    n_houses = np.asarray(s.room_mask).shape[0]
    if len(idx) and (idx.min() < 0 or idx.max() >= n_houses):
        raise ValueError(f"house index out of range [0, {n_houses}): {idx[(idx < 0) | (idx >= n_houses)][:5].tolist()}")
    if len(poses) == 0:
        raise ValueError("render: empty batch of poses")
    s = jax.tree_util.tree_map(jnp.asarray, s)
    ok = np.asarray(_valid_batch(s, jnp.asarray(idx), jnp.asarray(poses), cfg))
    if not ok.all():
        bad = np.nonzero(~ok)[0]
        i = int(bad[0])
        raise ValueError(
            f"render: {len(bad)} pose(s) outside every room of their house, outside 0 < z < {C.CEILING_HEIGHT}, "
            f"or with |elevation| > {math.degrees(cfg.max_elevation):.1f} deg; first: index {i}, house {int(idx[i])}, "
            f"pose (x, y, z, heading, elevation) = {tuple(round(float(v), 3) for v in poses[i])}"
        )
    out = jax.tree_util.tree_map(np.asarray, render_batch(s, jnp.asarray(idx), jnp.asarray(poses), cfg))
    if single:
        out = jax.tree_util.tree_map(lambda x: x[0], out)
    return out
