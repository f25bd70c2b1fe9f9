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
(-1 where no object). Walls take ``ROOM_RGB`` of the room owning the face (faces whose normal points
along x are a little darker), floors and ceilings the colour of the room containing the hit point,
darker; objects ``COLOUR_RGB`` (caps a little darker than sides). Door openings are gaps in the wall
faces, so they see through; a cylinder with ``z0 > 0`` (a painting) shows the wall beneath it.

How it is fast (2.5-D casting in the horizontal image coordinate xi): the horizontal part of the ray
through pixel ``(x, y)`` (image-plane coordinates) of a camera pitched by ``e`` is the ray of the
*level* camera through ``xi = x / (cos e - y sin e)``. Every wall is full height, so which wall a ray
meets first depends on xi alone, and along a wall 1/forward-distance is linear in xi. The view's
xi range is cut into ``cfg.cells`` cells; per cell the walls that can be the nearest somewhere in the
cell (they overlap it and are not behind a wall covering the whole cell) and the objects in front of
that covering wall are selected once (``[C, W+O]`` work per view). Each pixel then intersects its ray
exactly with the few candidates of its cell (``[h, w, K]``), the floor and ceiling planes and the room
boxes. The result is exact whenever no cell has more candidates than ``cfg.wall_candidates`` /
``cfg.object_candidates`` (``candidate_counts`` reports the counts; the defaults cover the generated
houses, see tests). Shapes are static and all steps are elementwise, small reductions, ``top_k`` and
small gathers, which XLA fuses.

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
from vlnjax.env.types import Houses

# Surface kinds (per-pixel ``View.kind``).
SKY, WALL, FLOOR, CEILING, OBJECT = range(5)
KIND_NAMES = ("sky", "wall", "floor", "ceiling", "object")
NUM_KINDS = len(KIND_NAMES)
OUTDOORS = C.ROOM_INDEX["outdoors"]

# Shading (shared with the NumPy reference in render_ref.py and the maps).
SKY_RGB = (0.62, 0.78, 0.95)
VOID_RGB = (0.35, 0.35, 0.35)  # floor seen outside every room box (should not occur in closed houses)
FLOOR_SHADE = 0.6
CEILING_SHADE = 0.8
WALL_SHADE_X = 0.85  # walls whose normal points along x (segments along y); along-x segments are 1.0
CAP_SHADE = 0.8  # top/bottom discs of objects; sides are 1.0
NEAR = 1e-4  # metres: hits closer than this along the forward axis are ignored

_BIG = 1e9


@dataclasses.dataclass(frozen=True)
class RenderConfig:
    """Camera and raycaster settings (hashable: a static jit argument and a cache-key part).

    height, width: pixels (square pixels; horizontal FOV follows from the aspect ratio).
    vfov_deg: vertical field of view (R2R: 60).
    far: depth of sky pixels and clip distance (metres).
    cells: xi cells of the per-view candidate pass (default 2 * width).
    wall_candidates, object_candidates: candidates kept per cell (K); exact while no cell needs more.
    """

    height: int = 32
    width: int = 32
    vfov_deg: float = 60.0
    far: float = 50.0
    cells: int | None = None
    wall_candidates: int = 6
    object_candidates: int = 6

    def __post_init__(self):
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
    if isinstance(houses, Scene):
        return houses
    return Scene(**{k: getattr(houses, k) for k in Scene._fields})


# ----------------------------------------------------------------------------- camera


def pixel_grid(cfg: RenderConfig):
    """Image-plane coordinates of pixel centres: xs [w] (right positive), ys [h] (row 0 at the top, up positive)."""
    ty = math.tan(math.radians(cfg.vfov_deg) / 2)
    tx = ty * cfg.width / cfg.height
    xs = (2.0 * (np.arange(cfg.width) + 0.5) / cfg.width - 1.0) * tx
    ys = (1.0 - 2.0 * (np.arange(cfg.height) + 0.5) / cfg.height) * ty
    return xs.astype(np.float32), ys.astype(np.float32)


def make_pose(x, y, z=C.CAMERA_HEIGHT, heading=0.0, elevation=0.0):
    """Stack pose components (broadcasting) into ``[..., 5]`` float32: (x, y, z, heading, elevation)."""
    parts = jnp.broadcast_arrays(*[jnp.asarray(v, jnp.float32) for v in (x, y, z, heading, elevation)])
    return jnp.stack(parts, -1)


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
    room_rgb = jnp.asarray(np.array(C.ROOM_RGB, np.float32))
    col_rgb = jnp.asarray(np.array(C.COLOUR_RGB, np.float32))
    wall_type = s.room_type[s.wall_room]
    e = s.wall_seg[:, 2:] - s.wall_seg[:, :2]
    along_x = jnp.abs(e[:, 0]) / jnp.maximum(jnp.sqrt((e * e).sum(-1)), 1e-12)
    wall_shade = WALL_SHADE_X + (1.0 - WALL_SHADE_X) * along_x
    wall_rgb = room_rgb[wall_type] * wall_shade[:, None]
    obj_rgb = col_rgb[s.obj_colour]
    return wall_type, wall_rgb, obj_rgb, room_rgb[s.room_type]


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


def _wall_candidates(s: Scene, cam, a, b, k):
    """Per cell [C], the k walls that may be nearest somewhere in it. Returns (table [C,k,5], id [C,k], count [C])."""
    cx, cy, hx, hy, rx, ry = cam
    p0, p1 = s.wall_seg[:, :2], s.wall_seg[:, 2:]
    q0x, q0y, q1x, q1y = p0[:, 0] - cx, p0[:, 1] - cy, p1[:, 0] - cx, p1[:, 1] - cy
    f0, l0 = q0x * hx + q0y * hy, q0x * rx + q0y * ry
    f1, l1 = q1x * hx + q1y * hy, q1x * rx + q1y * ry
    df, dl = f1 - f0, l1 - l0
    cross0 = f0 * dl - l0 * df
    vis = s.wall_mask & (jnp.maximum(f0, f1) > NEAR)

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
    s0 = jnp.clip(a[:, None], lo, hi)
    s1 = jnp.clip(b[:, None], lo, hi)
    inv0 = i_lo + slope * (s0 - lo)
    inv1 = i_lo + slope * (s1 - lo)
    near, far = jnp.maximum(inv0, inv1), jnp.minimum(inv0, inv1)
    over = vis & (lo <= b[:, None]) & (hi >= a[:, None])
    cover = vis & (lo <= a[:, None]) & (hi >= b[:, None])
    bound = jnp.max(jnp.where(cover, far, 0.0), -1)  # [C] every ray of the cell meets a wall by 1/bound
    cand = over & (near >= bound[:, None] * (1.0 - 1e-4))
    score = jnp.where(cand, near, -1.0)
    k = min(k, score.shape[-1])
    top, idx = jax.lax.top_k(score, k)
    table = jnp.stack([f0, l0, df, dl, cross0], -1)[idx]  # [C, k, 5]
    ids = jnp.where(top >= 0.0, idx, -1)
    return table, ids, cand.sum(-1), bound


def _object_candidates(s: Scene, cam, cz, a, b, bound, k):
    """Per cell, the k nearest objects overlapping it in front of the covering wall."""
    cx, cy, hx, hy, rx, ry = cam
    qx, qy = s.obj_pos[:, 0] - cx, s.obj_pos[:, 1] - cy
    fo, lo = qx * hx + qy * hy, qx * rx + qy * ry
    rho = s.obj_radius
    cq = fo * fo + lo * lo - rho * rho
    ahead = fo > rho * (1.0 + 1e-6)
    den = jnp.where(ahead, fo * fo - rho * rho, 1.0)
    sq = rho * jnp.sqrt(jnp.maximum(cq, 0.0))
    xlo = jnp.where(ahead, (fo * lo - sq) / den, -_BIG)  # tangent directions; unbounded when beside the camera
    xhi = jnp.where(ahead, (fo * lo + sq) / den, _BIG)
    vis = s.obj_mask & (fo > -rho) & (s.obj_z[:, 1] > s.obj_z[:, 0])
    near = fo - rho
    over = vis & (xlo <= b[:, None]) & (xhi >= a[:, None]) & (near * bound[:, None] < 1.0 + 1e-4)
    score = jnp.where(over, -near, -jnp.inf)
    k = min(k, score.shape[-1])
    top, idx = jax.lax.top_k(score, k)
    table = jnp.stack([fo, lo, cq, s.obj_z[:, 0] - cz, s.obj_z[:, 1] - cz], -1)[idx]  # [C, k, 5]
    ids = jnp.where(jnp.isfinite(top), idx, -1)
    return table, ids, over.sum(-1)


def _render(s: Scene, pose, cfg: RenderConfig):
    cx, cy, cz, th, el = (pose[i] for i in range(5))
    hx, hy = jnp.sin(th), jnp.cos(th)  # forward (level)
    rx, ry = hy, -hx  # right
    cam = (cx, cy, hx, hy, rx, ry)
    xs_np, ys_np = pixel_grid(cfg)
    xs, ys = jnp.asarray(xs_np), jnp.asarray(ys_np)
    ce, se = jnp.cos(el), jnp.sin(el)
    alpha = jnp.maximum(ce - ys * se, 1e-6)  # [h] forward component of the ray per unit of z-depth
    vz = se + ys * ce  # [h] vertical component
    xi = xs[None, :] / alpha[:, None]  # [h, w]
    xi_max, step, a, b = _cells(cfg, alpha)

    wtab, wid_c, wcount, bound = _wall_candidates(s, cam, a, b, cfg.wall_candidates)
    otab, oid_c, ocount = _object_candidates(s, cam, cz, a, b, bound, cfg.object_candidates)
    cell = jnp.clip(jnp.floor((xi + xi_max) / step), 0, cfg.num_cells - 1).astype(jnp.int32)  # [h, w]

    # --- walls: exact 2-D intersection of the pixel's horizontal ray with the cell's candidates
    W = wtab[cell]  # [h, w, k, 5]
    wid = wid_c[cell]
    xi_ = xi[..., None]
    den = W[..., 3] - xi_ * W[..., 2]
    okd = jnp.abs(den) > 1e-12
    inv = 1.0 / jnp.where(okd, den, 1.0)
    f = W[..., 4] * inv
    u = (xi_ * W[..., 0] - W[..., 1]) * inv
    hit = (wid >= 0) & okd & (u >= 0.0) & (u <= 1.0) & (f > NEAR)
    fw = jnp.where(hit, f, jnp.inf)
    wbest = jnp.argmin(fw, -1)
    f_wall = jnp.min(fw, -1)
    wall_id = jnp.take_along_axis(wid, wbest[..., None], -1)[..., 0]

    # --- objects: cylinder entry (side or cap) of the cell's candidates
    O = otab[cell]  # [h, w, k, 5]
    oid = oid_c[cell]
    a2 = 1.0 + xi * xi  # [h, w]
    bb = O[..., 0] + xi_ * O[..., 1]
    disc = bb * bb - a2[..., None] * O[..., 2]
    sq = jnp.sqrt(jnp.maximum(disc, 0.0))
    inv_a = 1.0 / a2[..., None]
    f_in, f_out = (bb - sq) * inv_a, (bb + sq) * inv_a
    vz_safe = jnp.where(vz >= 0, jnp.maximum(vz, 1e-9), jnp.minimum(vz, -1e-9))
    inv_rate = (alpha / vz_safe)[:, None, None]  # forward distance per metre of height
    za, zb = O[..., 3] * inv_rate, O[..., 4] * inv_rate
    z_lo, z_hi = jnp.minimum(za, zb), jnp.maximum(za, zb)
    entry, exit_ = jnp.maximum(f_in, z_lo), jnp.minimum(f_out, z_hi)
    ohit = (oid >= 0) & (disc >= 0.0) & (entry <= exit_) & (entry > NEAR)
    fo_ = jnp.where(ohit, entry, jnp.inf)
    obest = jnp.argmin(fo_, -1)
    f_obj = jnp.min(fo_, -1)
    obj_id = jnp.take_along_axis(oid, obest[..., None], -1)[..., 0]
    side = jnp.take_along_axis(f_in >= z_lo, obest[..., None], -1)[..., 0]

    # --- floor / ceiling planes, in z-depth units
    vz2 = vz[:, None]
    lam_floor = jnp.where(vz2 < -1e-9, -cz / jnp.minimum(vz2, -1e-9), jnp.inf)
    lam_ceil = jnp.where(vz2 > 1e-9, (C.CEILING_HEIGHT - cz) / jnp.maximum(vz2, 1e-9), jnp.inf)
    lam_plane = jnp.broadcast_to(jnp.minimum(lam_floor, lam_ceil), xi.shape)
    is_floor = jnp.broadcast_to(vz2 < 0, xi.shape)
    lp = jnp.where(jnp.isfinite(lam_plane), lam_plane, 0.0)
    al = alpha[:, None]
    px = cx + lp * (al * hx + xs[None, :] * rx)
    py = cy + lp * (al * hy + xs[None, :] * ry)
    box = s.room_box
    inside = s.room_mask & (px[..., None] >= box[:, 0]) & (px[..., None] <= box[:, 2])
    inside &= (py[..., None] >= box[:, 1]) & (py[..., None] <= box[:, 3])
    in_any = inside.any(-1)
    rid = jnp.where(in_any, jnp.argmax(inside, -1), -1)
    rtype = jnp.where(in_any, s.room_type[jnp.maximum(rid, 0)], -1)

    # --- resolve nearest surface
    lam_wall = f_wall / al
    lam_obj = f_obj / al
    obj_first = lam_obj < jnp.minimum(lam_wall, lam_plane)
    wall_first = ~obj_first & (lam_wall <= lam_plane) & jnp.isfinite(lam_wall)
    plane = ~obj_first & ~wall_first & jnp.isfinite(lam_plane)
    sky_ceiling = plane & ~is_floor & ((rtype < 0) | (rtype == OUTDOORS))
    kind = jnp.full(xi.shape, SKY, jnp.int32)
    kind = jnp.where(plane & is_floor, FLOOR, kind)
    kind = jnp.where(plane & ~is_floor & ~sky_ceiling, CEILING, kind)
    kind = jnp.where(wall_first, WALL, kind)
    kind = jnp.where(obj_first, OBJECT, kind)
    lam = jnp.where(obj_first, lam_obj, jnp.where(wall_first, lam_wall, lam_plane))
    depth = jnp.where(kind == SKY, cfg.far, jnp.minimum(lam, cfg.far))

    wall_type, wall_rgb, obj_rgb, room_rgb = _palettes(s)
    wall_id0, obj_id0 = jnp.maximum(wall_id, 0), jnp.maximum(obj_id, 0)
    floor_rgb = jnp.where(in_any[..., None], room_rgb[jnp.maximum(rid, 0)], jnp.asarray(VOID_RGB, jnp.float32))
    plane_shade = jnp.where(kind == FLOOR, FLOOR_SHADE, CEILING_SHADE)[..., None]
    rgb = jnp.broadcast_to(jnp.asarray(SKY_RGB, jnp.float32), xi.shape + (3,))
    rgb = jnp.where(((kind == FLOOR) | (kind == CEILING))[..., None], floor_rgb * plane_shade, rgb)
    rgb = jnp.where((kind == WALL)[..., None], wall_rgb[wall_id0], rgb)
    obj_shade = jnp.where(side, 1.0, CAP_SHADE)[..., None]
    rgb = jnp.where((kind == OBJECT)[..., None], obj_rgb[obj_id0] * obj_shade, rgb)
    room = jnp.where(kind == WALL, wall_type[wall_id0], jnp.where((kind == FLOOR) | (kind == CEILING), rtype, -1))
    view = View(
        rgb=rgb.astype(jnp.float32),
        depth=depth.astype(jnp.float32),
        kind=kind,
        room=room.astype(jnp.int32),
        obj=jnp.where(kind == OBJECT, obj_id, -1).astype(jnp.int32),
    )
    return view, (wcount, ocount)


# ----------------------------------------------------------------------------- public API


def render_view(house: Houses | Scene, pose, cfg: RenderConfig = RenderConfig()) -> View:
    """One view of one house (unbatched leaves) at ``pose [5]``. Pure; jit with ``cfg`` static, vmap freely."""
    return _render(scene_of(house), jnp.asarray(pose, jnp.float32), cfg)[0]


def candidate_counts(house: Houses | Scene, pose, cfg: RenderConfig = RenderConfig()):
    """Largest number of wall and object candidates any cell of the view needed: (walls, objects).

    The view is exact when they are <= ``cfg.wall_candidates`` / ``cfg.object_candidates``.
    """
    _, (wc, oc) = _render(scene_of(house), jnp.asarray(pose, jnp.float32), cfg)
    return wc.max(), oc.max()


@functools.partial(jax.jit, static_argnames=("cfg",))
def render_poses(house: Houses | Scene, poses, cfg: RenderConfig = RenderConfig()) -> View:
    """Many poses ``[N, 5]`` in one house: View with leading N."""
    s = scene_of(house)
    return jax.vmap(lambda p: render_view(s, p, cfg))(poses)


@functools.partial(jax.jit, static_argnames=("cfg",))
def render_batch(houses: Houses | Scene, house_idx, poses, cfg: RenderConfig = RenderConfig()) -> View:
    """A batch over a stack of houses: ``house_idx [B]`` int, ``poses [B, 5]`` -> View with leading B."""
    s = scene_of(houses)
    return jax.vmap(lambda i, p: render_view(jax.tree_util.tree_map(lambda x: x[i], s), p, cfg))(house_idx, poses)


@functools.partial(jax.jit, static_argnames=("cfg",))
def render_panorama(house: Houses | Scene, xyz, cfg: RenderConfig = RenderConfig()) -> View:
    """The 36-view R2R panorama (DESIGN 3.3 order) at ``xyz [3]`` of one house: View with leading 36."""
    s = scene_of(house)
    return jax.vmap(lambda p: render_view(s, p, cfg))(panorama_poses(xyz))


@functools.partial(jax.jit, static_argnames=("cfg",))
def render_panorama_batch(houses: Houses | Scene, house_idx, xyz, cfg: RenderConfig = RenderConfig()) -> View:
    """Panoramas for ``house_idx [B]`` at ``xyz [B, 3]``: View with leading (B, 36)."""
    s = scene_of(houses)

    def one(i, p):
        h = jax.tree_util.tree_map(lambda x: x[i], s)
        return jax.vmap(lambda q: render_view(h, q, cfg))(panorama_poses(p))

    return jax.vmap(one)(house_idx, xyz)


def render(houses: Houses | Scene, house_idx, poses, cfg: RenderConfig = RenderConfig()) -> View:
    """Host-side wrapper of ``render_batch``: checks inputs, raises ``ValueError`` on poses outside
    every room (or at a bad height / elevation), returns a View with NumPy leaves.

    ``houses`` is a stack (leading H); ``house_idx`` an int or [B] ints; ``poses`` [5] or [B, 5].
    """
    s = scene_of(houses)
    poses = np.asarray(poses, np.float32)
    single = poses.ndim == 1
    poses = poses.reshape(-1, 5) if poses.size else poses.reshape(0, 5)
    if poses.shape[-1:] != (5,):
        raise ValueError(f"poses must be [..., 5] (x, y, z, heading, elevation), got shape {poses.shape}")
    idx = np.broadcast_to(np.asarray(house_idx, np.int32).reshape(-1), (len(poses),)).copy()
    n_houses = np.asarray(s.room_mask).shape[0]
    if len(idx) and (idx.min() < 0 or idx.max() >= n_houses):
        raise ValueError(f"house index out of range [0, {n_houses}): {idx[(idx < 0) | (idx >= n_houses)][:5].tolist()}")
    if len(poses) == 0:
        raise ValueError("render: empty batch of poses")
    s_np = jax.tree_util.tree_map(np.asarray, s)
    ok = np.asarray(jax.vmap(lambda i, p: pose_valid(jax.tree_util.tree_map(lambda x: x[i], s_np), p, cfg))(idx, poses))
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
