"""Landmark detectors of the modular navigator: per view of a viewpoint, jittable, interchangeable.

Every detector maps one viewpoint's panorama to the same ``PanoDetections``:

- ``present [36, KEYS]``: confidence that a landmark key is visible in each of the 36 views, a key being an
  (object class, colour) pair indexed ``class * NUM_COLOURS + colour`` (the layout of ``features.obj_entry``);
- ``near [36, KEYS]``: confidence that such an object is visible *and* close -- "the landmark is at this viewpoint":
  the detection confidence times a nearness that is 1 up to ``near_full`` metres (horizontal distance from the camera
  to the object's surface) and falls linearly to 0 at ``near_radius``;
- ``room [NUM_ROOM_TYPES]``: probabilities of the room category the viewpoint stands in.

The three detectors, so that errors can be attributed (ground truth > classical > learned is not assumed):

- ``ground_truth`` (**the upper bound**): reads the renderer's semantic channel (``View.obj``: which object each pixel
  shows) and the house's object table for the exact distance of the visible objects; the room is the viewpoint's
  labelled room (``Houses.vp_room``). Exact about what is *visible*: an object hidden behind a wall is not detected.
- ``classical``: no learning, no semantic channel. Colour thresholding of the rendered RGB pixels against the fixed
  object palette (``COLOUR_RGB``, side and cap shading), connected components over same-colour pixels of continuous
  depth (iterated min-label propagation), then each blob's metric size from depth and the camera geometry (radius from
  its angular width and range, bottom and top heights from its rows) matched against the catalogue of nominal object
  sizes (``house.OBJECT_SHAPE``: radius, z0, z1; a side cut by the image border only bounds the size). Classes of equal
  nominal size (chair / sink, table / desk) share the probability. The room (``DetectorConfig.room_cue``): "floor",
  the floor colour under the camera (bottom rows of the 12 downward views) matched against the category palette
  (appearance v1, where floors are coloured by category); "objects", the category whose typical furniture
  (``appearance.FURNITURE_V2``: what a classical system knows of houses) best explains the object classes it detected
  in the panorama (appearance v2, where colours say nothing). ``default_config(houses)`` picks the cue by the houses'
  appearance.
- ``learned``: a small MLP trained supervised on the view features (``features.py``) of train houses only, with the
  ground-truth detector's per-view labels (not navigation data): per-view key presence and nearness, plus class and
  colour presence heads, and the viewpoint's room from the pooled 36 views.

``build_tables`` renders every viewpoint's panorama once and runs the ground-truth and classical detectors on it
(chunks under jit, cached on disk), so navigation is table lookups; ``learned_tables`` applies trained detector params
to the feature table. ``DetectionMaps`` is what the planner reads.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import sys
from pathlib import Path

import flax.linen as nn
import flax.struct as struct
import jax
import jax.numpy as jnp
import numpy as np
import optax
from tqdm import tqdm

from vlnjax import fileio
from vlnjax.env import constants as C
from vlnjax.env.perception import render as R
from vlnjax.env.world import appearance as app_lib
from vlnjax.env.world import house as house_lib
from vlnjax.env.world.types import Houses

KEYS = C.NUM_OBJECT_CLASSES * C.NUM_COLOURS
DETECTORS = ("ground_truth", "classical", "learned")
TABLE_VERSION = "2"

# Catalogue of nominal object sizes (radius, z0, z1) by class index: what a classical detector knows about objects.
_SHAPES = np.array([house_lib.OBJECT_SHAPE[c] for c in C.OBJECT_CLASSES], np.float32)
RADIUS_JITTER = 0.15  # the generator's radius spread (+-15%)


def key_mask(obj_class, colour):
    """[..., KEYS] bool: the keys a landmark slot (class or -1 = any, colour or -1 = any) matches; all False when
    both are absent (no landmark) and for an open-class landmark (class ``parser.OPEN_OBJECT`` = -2: "the
    fireplace", "the white pillar" -- no detector knows the class, and its colour alone is not the landmark)."""
    cls = jnp.arange(KEYS) // C.NUM_COLOURS
    col = jnp.arange(KEYS) % C.NUM_COLOURS
    oc, cc = jnp.asarray(obj_class)[..., None], jnp.asarray(colour)[..., None]
    ok = ((oc == -1) | (cls == oc)) & ((cc < 0) | (col == cc))
    return ok & ((oc >= 0) | (cc >= 0))


@dataclasses.dataclass(frozen=True)
class DetectorConfig:
    """Settings shared by the detectors (hashable: static under jit, part of the table cache key).

    resolution: square render size per view for ground truth and classical (pixels, 60 deg FOV).
    near_full, near_radius: metres from the camera to an object's surface where "the landmark is at this viewpoint"
      is fully true / no longer true (linear in between).
    colour_tol: max per-channel |rgb - palette| for an object-colour pixel (palette colours are >= 0.04 apart from
      every wall / floor / ceiling shade of the renderer; see ``test_modular``).
    floor_tol: the same for floor colours (floor palette entries are 0.03 apart).
    min_pixels: smallest blob counted.
    label_iters: min-label propagation rounds of the connected components (>= blob diameter in pixels).
    depth_jump: metres (+ 10% of the depth) between neighbouring pixels that still join one blob.
    max_blobs: the largest blobs of a view that are classified.
    size_sigma: scale of the size tolerances (radius, heights) when matching a blob to the catalogue.
    room_cue: how the classical detector tells the room (module docstring).
    """

    resolution: int = 32
    near_full: float = 1.0
    near_radius: float = 3.0
    colour_tol: float = 0.02
    floor_tol: float = 0.012
    min_pixels: int = 2
    label_iters: int = 40
    depth_jump: float = 0.25
    max_blobs: int = 12
    size_sigma: float = 0.4
    room_cue: str = "floor"  # classical room: "floor" (colour, appearance v1) or "objects" (furniture, v2)

    def __post_init__(self):
        if self.room_cue not in ("floor", "objects"):
            raise ValueError(f"DetectorConfig.room_cue must be 'floor' or 'objects', got {self.room_cue!r}")

    @property
    def render_config(self) -> R.RenderConfig:
        return R.RenderConfig(height=self.resolution, width=self.resolution, vfov_deg=60.0)


@struct.dataclass
class PanoDetections:
    """Detections at one viewpoint (or a batch: leading axes)."""

    present: jax.Array  # [..., 36, KEYS] float32 in [0, 1]
    near: jax.Array  # [..., 36, KEYS] float32 in [0, 1]
    room: jax.Array  # [..., NUM_ROOM_TYPES] float32, sums to 1


@struct.dataclass
class DetectionMaps:
    """Per house x viewpoint tables the planner reads (leading [H, V])."""

    near: jax.Array  # [H, V, KEYS] max over the 36 views of PanoDetections.near
    present: jax.Array  # [H, V, 36, KEYS] PanoDetections.present (uint8 = round(255 p) on the host)
    room: jax.Array  # [H, V, NUM_ROOM_TYPES]


def nearness(d, cfg: DetectorConfig):
    """1 up to ``near_full`` metres, linear down to 0 at ``near_radius``."""
    return jnp.clip((cfg.near_radius - d) / (cfg.near_radius - cfg.near_full), 0.0, 1.0)


# ----------------------------------------------------------------------------- camera geometry of a view


def _view_geometry(view: R.View, elevation, cfg: DetectorConfig):
    """Per pixel: lateral (right), level-forward and vertical offsets of the hit from the camera [h, w] (metres)."""
    xs, ys = R.pixel_grid(cfg.render_config)
    x = jnp.asarray(xs)[None, :]
    y = jnp.asarray(ys)[:, None]
    ce, se = jnp.cos(elevation), jnp.sin(elevation)
    d = view.depth
    right = d * x
    fwd = d * (ce - y * se)
    up = d * (se + y * ce)
    return right, fwd, up


# ----------------------------------------------------------------------------- (a) ground truth


def ground_truth(view: R.View, obj_class, obj_colour, obj_pos, obj_radius, obj_mask, xyz, room_type_here,
                 cfg: DetectorConfig = DetectorConfig()) -> PanoDetections:
    """The upper-bound detector from the semantic channel.

    view: the 36-view panorama (leaves [36, h, w]); obj_*: the house's object table [O]; xyz [3] the camera;
    room_type_here: room category of the viewpoint (int, -1 unknown -> uniform).
    """
    o = obj_class.shape[0]
    pix = view.obj.reshape(view.obj.shape[0], -1)  # [36, P]
    visible = jax.vmap(lambda p: jnp.zeros((o,), bool).at[jnp.maximum(p, 0)].max(p >= 0))(pix)  # [36, O]
    visible &= obj_mask[None]
    dist = jnp.linalg.norm(obj_pos - xyz[None, :2], axis=-1) - obj_radius  # [O] surface distance
    key = jnp.where(obj_mask, obj_class * C.NUM_COLOURS + obj_colour, KEYS)
    present = jax.vmap(lambda v: jnp.zeros((KEYS + 1,)).at[key].max(v.astype(jnp.float32))[:KEYS])(visible)
    near_obj = jnp.where(visible, nearness(dist, cfg)[None], 0.0)
    near = jax.vmap(lambda v: jnp.zeros((KEYS + 1,)).at[key].max(v)[:KEYS])(near_obj)
    room = jnp.where(room_type_here >= 0, jax.nn.one_hot(room_type_here, C.NUM_ROOM_TYPES),
                     jnp.full((C.NUM_ROOM_TYPES,), 1.0 / C.NUM_ROOM_TYPES))
    return PanoDetections(present=present, near=near, room=room)


# ----------------------------------------------------------------------------- (b) classical


def _components(cid, depth, cfg: DetectorConfig):
    """Connected components of same-colour pixels with continuous depth: label [h, w] (pixel index of the smallest
    member; P where the pixel has no object colour)."""
    h, w = cid.shape
    big = h * w
    lab = jnp.where(cid >= 0, jnp.arange(big, dtype=jnp.int32).reshape(h, w), big)

    def joinable(a_c, b_c, a_d, b_d):
        return (a_c >= 0) & (a_c == b_c) & (jnp.abs(a_d - b_d) < cfg.depth_jump + 0.1 * jnp.minimum(a_d, b_d))

    # neighbour links (right and down), fixed for all rounds
    link_r = joinable(cid[:, :-1], cid[:, 1:], depth[:, :-1], depth[:, 1:])  # [h, w-1]
    link_d = joinable(cid[:-1], cid[1:], depth[:-1], depth[1:])  # [h-1, w]

    lr = jnp.pad(link_r, ((0, 0), (0, 1)))  # lr[i, j]: pixel (i, j) joins (i, j + 1)
    ll = jnp.pad(link_r, ((0, 0), (1, 0)))  # ll[i, j]: pixel (i, j) joins (i, j - 1)
    ld = jnp.pad(link_d, ((0, 1), (0, 0)))
    lu = jnp.pad(link_d, ((1, 0), (0, 0)))

    def body(_, lab):  # elementwise shifts (no scatter): one fused loop per round
        right = jnp.pad(lab[:, 1:], ((0, 0), (0, 1)), constant_values=big)
        left = jnp.pad(lab[:, :-1], ((0, 0), (1, 0)), constant_values=big)
        down = jnp.pad(lab[1:], ((0, 1), (0, 0)), constant_values=big)
        up = jnp.pad(lab[:-1], ((1, 0), (0, 0)), constant_values=big)
        new = jnp.minimum(lab, jnp.where(lr, right, big))
        new = jnp.minimum(new, jnp.where(ll, left, big))
        new = jnp.minimum(new, jnp.where(ld, down, big))
        return jnp.minimum(new, jnp.where(lu, up, big))

    return jax.lax.fori_loop(0, cfg.label_iters, body, lab)


def _classify_blobs(r_est, z_top, z_bot, cut_side, cut_top, cut_bot, rng, scale: float = 1.0):
    """Consistency [..., 21] in (0, 1] of blobs with each class's nominal size (a likelihood ratio to a perfect fit,
    not a posterior: classes of equal size both score high, so "the red chair" also matches a red sink)."""
    r_c, z0_c, z1_c = (jnp.asarray(_SHAPES[:, i]) for i in range(3))
    sig_r = scale * (RADIUS_JITTER * r_c + 0.04 + 0.03 * rng[..., None])
    sig_z = scale * (0.08 + 0.03 * rng[..., None])
    dr = r_est[..., None] - r_c
    e_r = jnp.where(cut_side[..., None], jnp.maximum(r_est[..., None] - (1 + RADIUS_JITTER) * r_c, 0.0), dr) / sig_r
    dt = z_top[..., None] - z1_c
    e_t = jnp.where(cut_top[..., None], jnp.maximum(dt, 0.0), dt) / sig_z
    db = z_bot[..., None] - z0_c
    e_b = jnp.where(cut_bot[..., None], jnp.minimum(db, 0.0), db) / sig_z
    return jnp.exp(-0.5 * (e_r ** 2 + e_t ** 2 + e_b ** 2))


def classical_view(view: R.View, elevation, cam_z, cfg: DetectorConfig = DetectorConfig(), debug: bool = False):
    """One view (leaves [h, w]) -> (present [KEYS], near [KEYS]) from RGB and depth only (``debug``: also the
    blobs' measurements)."""
    h, w = view.depth.shape
    pal = jnp.asarray(np.array(C.COLOUR_RGB, np.float32))  # [8, 3]
    rgb = view.rgb[..., None, :]  # [h, w, 1, 3]
    err = jnp.minimum(jnp.abs(rgb - pal).max(-1), jnp.abs(rgb - pal * R.CAP_SHADE).max(-1))  # [h, w, 8]
    match = err < cfg.colour_tol
    cid = jnp.where(match.any(-1), jnp.argmax(match, -1), -1).astype(jnp.int32)
    depth = view.depth
    lab = _components(cid, depth, cfg).reshape(-1)
    right, fwd, up = _view_geometry(view, elevation, cfg)
    rng = jnp.sqrt(right ** 2 + fwd ** 2).reshape(-1)
    bearing = jnp.arctan2(right, jnp.maximum(fwd, 1e-6)).reshape(-1)
    z = (cam_z + up).reshape(-1)
    n = h * w
    seg = jnp.minimum(lab, n)  # n = background segment
    rows = jnp.repeat(jnp.arange(h), w)
    cols = jnp.tile(jnp.arange(w), h)
    # one segment_max over stacked per-pixel statistics (min x = -max(-x)); per segment = per root pixel
    stats = jnp.stack([-rng, -bearing, bearing, z, -z, (cols == 0) | (cols == w - 1), rows == 0, rows == h - 1], -1)
    smax = jax.ops.segment_max(stats.astype(jnp.float32), seg, n + 1)[:n]
    count = jax.ops.segment_sum(jnp.ones((n,), jnp.float32), seg, n + 1)[:n]
    colour = cid.reshape(-1)  # a segment's id is the index of its smallest pixel, so its colour is that pixel's
    real = (lab == jnp.arange(n)) & (count >= cfg.min_pixels) & (colour >= 0)
    # the largest blobs only (a 32 x 32 view holds few objects)
    m = min(cfg.max_blobs, n)
    _, top = jax.lax.top_k(jnp.where(real, count, -1.0), m)
    ok = real[top]
    st = smax[top]
    rmin, bmin, bmax, zmax, zmin = -st[:, 0], -st[:, 1], st[:, 2], st[:, 3], -st[:, 4]
    cut_side, cut_top, cut_bot = st[:, 5] > 0, st[:, 6] > 0, st[:, 7] > 0
    blob_col = colour[top]
    # metric size: a pixel subtends ~vfov/h radians; the blob's angular width plus one pixel is the chord angle
    pix_ang = math.radians(cfg.render_config.vfov_deg) / h
    half = 0.5 * (bmax - bmin + pix_ang)
    sn = jnp.sin(jnp.clip(half, 0.0, 1.2))
    r_est = rmin * sn / jnp.maximum(1.0 - sn, 1e-3)
    pad = 0.5 * pix_ang * rmin
    probs = _classify_blobs(r_est, zmax + pad, zmin - pad, cut_side, cut_top, cut_bot, rmin,
                            cfg.size_sigma)  # [m, 21]
    probs = jnp.where(ok[:, None], probs, 0.0)
    key = jnp.arange(C.NUM_OBJECT_CLASSES)[None, :] * C.NUM_COLOURS + jnp.maximum(blob_col, 0)[:, None]  # [m, 21]
    present = jnp.zeros((KEYS,)).at[key.reshape(-1)].max(probs.reshape(-1))
    close = nearness(rmin, cfg)[:, None]
    near = jnp.zeros((KEYS,)).at[key.reshape(-1)].max((close * probs).reshape(-1))
    if debug:
        return present, near, dict(ok=ok, colour=blob_col, range=rmin, radius=r_est, top=zmax + pad, bottom=zmin - pad,
                                   cut_side=cut_side, cut_top=cut_top, cut_bottom=cut_bot, probs=probs)
    return present, near


def classical_room(views: R.View, cfg: DetectorConfig = DetectorConfig()):
    """Room category probabilities [11] from the floor colour under the camera: bottom quarter rows of the 12
    downward views (leaves [36, h, w]) matched against the floor palette; uniform if no floor pixel matches."""
    h = views.depth.shape[-2]
    low = views.rgb[: C.NUM_HEADINGS, h - max(1, h // 4):]  # [12, rows, w, 3]
    pal = jnp.asarray(np.array(C.ROOM_RGB, np.float32)) * R.FLOOR_SHADE  # [11, 3]
    err = jnp.abs(low[..., None, :] - pal).max(-1)  # [12, rows, w, 11]
    hit = (err < cfg.floor_tol).astype(jnp.float32).sum((0, 1, 2))
    tot = hit.sum()
    return jnp.where(tot > 0, hit / jnp.maximum(tot, 1.0), jnp.full((C.NUM_ROOM_TYPES,), 1.0 / C.NUM_ROOM_TYPES))


def _furniture_presence() -> np.ndarray:
    """[NUM_ROOM_TYPES, NUM_OBJECT_CLASSES]: the chance that a v2 room of each type holds a class (core items with
    their probabilities, ~3 uniform extras), clipped to [0.02, 0.98]: the classical detector's house knowledge."""
    q = np.zeros((C.NUM_ROOM_TYPES, C.NUM_OBJECT_CLASSES))
    for t, name in enumerate(C.ROOM_TYPES):
        core, extra = app_lib.FURNITURE_V2[name]
        for c, cls in enumerate(C.OBJECT_CLASSES):
            miss = np.prod([1 - p for n, p in core if n == cls]) * (1 - extra.count(cls) / len(extra)) ** 3
            q[t, c] = 1 - miss
    return np.clip(q, 0.02, 0.98).astype(np.float32)


def classical_room_from_objects(present):
    """Room category probabilities [11] from the object classes detected anywhere in the panorama (``present``
    [36, KEYS]): a Bernoulli naive Bayes over ``_furniture_presence`` with a uniform prior."""
    q = jnp.asarray(_furniture_presence())
    seen = present.reshape(C.NUM_VIEWS, C.NUM_OBJECT_CLASSES, C.NUM_COLOURS).max((0, 2))  # [21] in [0, 1]
    ll = seen @ jnp.log(q).T + (1.0 - seen) @ jnp.log(1.0 - q).T
    return jax.nn.softmax(ll)


def classical(view: R.View, cam_z, cfg: DetectorConfig = DetectorConfig()) -> PanoDetections:
    """The classical detector on a 36-view panorama (leaves [36, h, w]) at camera height ``cam_z``."""
    elev = jnp.radians(jnp.asarray(C.ELEVATIONS_DEG, jnp.float32))[jnp.arange(C.NUM_VIEWS) // C.NUM_HEADINGS]
    present, near = jax.vmap(lambda v, e: classical_view(v, e, cam_z, cfg))(view, elev)
    room = classical_room(view, cfg) if cfg.room_cue == "floor" else classical_room_from_objects(present)
    return PanoDetections(present=present, near=near, room=room)


def default_config(houses: Houses) -> DetectorConfig:
    """The detector settings for these houses: the classical room cue by their appearance (v2 rooms have named,
    per-instance colours: the floor says nothing about the category there)."""
    names = np.asarray(houses.room_wall_colour)[np.asarray(houses.room_mask, bool)]
    return DetectorConfig(room_cue="objects" if (names >= 0).any() else "floor")


# ----------------------------------------------------------------------------- tables (render once)


@functools.partial(jax.jit, static_argnames=("cfg", "which"))
def _detect_chunk(houses: Houses, house_idx, node, cfg: DetectorConfig, which=("ground_truth", "classical")):
    """Detections of B viewpoints by the detectors named in ``which``: a tuple of PanoDetections with leading B."""
    s = R.scene_of(houses)
    xyz = houses.vp_pos[house_idx, node]

    def one(h, v, p):
        sc = jax.tree_util.tree_map(lambda x: x[h], s)
        pano = jax.vmap(lambda q: R.render_view(sc, q, cfg.render_config))(R.panorama_poses(p))
        r = houses.vp_room[h, v]
        rtype = jnp.where(r >= 0, houses.room_type[h, jnp.maximum(r, 0)], -1)
        out = []
        for name in which:
            if name == "ground_truth":
                out.append(ground_truth(pano, houses.obj_class[h], houses.obj_colour[h], houses.obj_pos[h],
                                        houses.obj_radius[h], houses.obj_mask[h], p, rtype, cfg))
            elif name == "classical":
                out.append(classical(pano, p[2], cfg))
            else:
                raise ValueError(f"unknown rendered detector {name!r}; choose from ('ground_truth', 'classical')")
        return tuple(out)

    return jax.vmap(one)(house_idx, node, xyz)


def _q8(x):
    return np.round(np.clip(np.asarray(x, np.float32), 0.0, 1.0) * 255).astype(np.uint8)


def compute_tables(houses: Houses, cfg: DetectorConfig = DetectorConfig(), chunk: int = 16, progress: bool = True,
                   which: tuple[str, ...] = ("ground_truth", "classical")) -> dict:
    """Render every real viewpoint's panorama once; {detector in ``which``: DetectionMaps} (NumPy; present as uint8 =
    round(255 p); padded viewpoints are zero) plus "labels_near_view" (ground truth per view) when it is computed."""
    vm = np.asarray(houses.vp_mask)
    n_h, n_v = vm.shape
    out = {name: dict(near=np.zeros((n_h, n_v, KEYS), np.float16), present=np.zeros((n_h, n_v, C.NUM_VIEWS, KEYS),
                      np.uint8), room=np.zeros((n_h, n_v, C.NUM_ROOM_TYPES), np.float32))
           for name in which}
    near_view = np.zeros((n_h, n_v, C.NUM_VIEWS, KEYS), np.uint8)  # ground truth per view: the learned one's labels
    hv = np.argwhere(vm).astype(np.int32)
    dev = jax.tree_util.tree_map(jnp.asarray, houses)
    starts = range(0, len(hv), chunk)
    if progress:
        starts = tqdm(starts, desc="render + detect", unit="chunk", leave=False)
    for st in starts:
        part = hv[st: st + chunk]
        pad = np.concatenate([part, np.repeat(part[-1:], chunk - len(part), 0)]) if len(part) < chunk else part
        res = _detect_chunk(dev, jnp.asarray(pad[:, 0]), jnp.asarray(pad[:, 1]), cfg, tuple(which))
        for name, det in zip(which, res):
            det = jax.device_get(det)
            k = len(part)
            t = out[name]
            t["near"][part[:, 0], part[:, 1]] = np.asarray(det.near[:k]).max(1).astype(np.float16)
            t["present"][part[:, 0], part[:, 1]] = _q8(det.present[:k])
            t["room"][part[:, 0], part[:, 1]] = np.asarray(det.room[:k])
            if name == "ground_truth":
                near_view[part[:, 0], part[:, 1]] = _q8(det.near[:k])
    tables = {k: DetectionMaps(**v) for k, v in out.items()}
    if "ground_truth" in which:
        tables["labels_near_view"] = near_view
    return tables


def _cache_key(houses: Houses, cfg: DetectorConfig) -> str:
    h = hashlib.sha256()
    for k in ("vp_pos", "vp_mask", "obj_pos", "obj_class", "obj_colour", "wall_seg", "room_box", "room_type",
              "room_wall_rgb", "room_floor_rgb", "room_ceiling_rgb", "room_wall_pattern", "room_floor_pattern"):
        h.update(np.ascontiguousarray(np.asarray(getattr(houses, k))).tobytes())
    h.update(json.dumps(dataclasses.asdict(cfg), sort_keys=True).encode())
    h.update(TABLE_VERSION.encode())
    return h.hexdigest()[:16]


def build_tables(houses: Houses, cfg: DetectorConfig | None = None, cache_dir: Path | None = None,
                 name: str = "houses", progress: bool = True) -> dict:
    """``compute_tables`` with an on-disk cache keyed by the houses' content and the config (default
    ``default_config(houses)``): {"ground_truth", "classical": DetectionMaps, "labels_near_view": [H, V, 36, KEYS]
    uint8 (ground-truth nearness per view)}."""
    cfg = default_config(houses) if cfg is None else cfg
    path = (cache_dir or fileio.default_cache_dir()) / f"detections-{name}-{_cache_key(houses, cfg)}.npz"
    if path.exists():
        try:
            with np.load(path) as z:
                out = {d: DetectionMaps(**{f: z[f"{d}.{f}"] for f in ("near", "present", "room")})
                       for d in ("ground_truth", "classical")}
                out["labels_near_view"] = z["labels_near_view"]
                return out
        except (OSError, KeyError, ValueError, EOFError) as e:
            print(f"warning: unreadable detection cache {path} ({e}): rebuilding it", file=sys.stderr)
    tables = compute_tables(houses, cfg, progress=progress)
    fileio.save_npz(path, {"labels_near_view": tables["labels_near_view"],
                           **{f"{d}.{f}": getattr(tables[d], f) for d in ("ground_truth", "classical")
                              for f in ("near", "present", "room")}}, "detection cache")
    return tables


# ----------------------------------------------------------------------------- evaluation against ground truth


def _pr(pred, gold) -> tuple[float, float, int]:
    tp = float((pred & gold).sum())
    return (tp / max(float(pred.sum()), 1.0), tp / max(float(gold.sum()), 1.0), int(gold.sum()))


def detection_scores(pred: DetectionMaps, gold: DetectionMaps, vp_mask, threshold: float = 0.5) -> dict:
    """Precision / recall of a detector's tables against the ground-truth detector's on the real viewpoints of
    ``vp_mask [H, V]``: per-view presence of a key (class + colour), of a class (any colour), of a colour (any class),
    viewpoint-level nearness of a key, and room accuracy. Returns {name: (precision, recall, positives)} plus
    ``room_acc``. ``present`` tables may be uint8 (255 = 1)."""
    vm = np.asarray(vp_mask, bool)

    def prob(x):
        x = np.asarray(x)[vm]
        return x.astype(np.float32) / 255.0 if x.dtype == np.uint8 else x.astype(np.float32)

    pp, gp = prob(pred.present), prob(gold.present) >= 0.5
    shape = pp.shape[:-1] + (C.NUM_OBJECT_CLASSES, C.NUM_COLOURS)
    pk = pp >= threshold
    out = {"key": _pr(pk, gp)}
    out["class"] = _pr((pp.reshape(shape).max(-1)) >= threshold, gp.reshape(shape).any(-1))
    out["colour"] = _pr(np.minimum(pp.reshape(shape).sum(-2), 1.0) >= threshold, gp.reshape(shape).any(-2))
    out["near"] = _pr(prob(pred.near) >= threshold, prob(gold.near) >= 0.5)
    out["room_acc"] = float((prob(pred.room).argmax(-1) == prob(gold.room).argmax(-1)).mean())
    return out


def scores_markdown(scores: dict[str, dict]) -> str:
    """Rows per detector: P / R (%) of key, class, colour presence and key nearness; room accuracy."""
    lines = ["| detector | key P / R | class P / R | colour P / R | near P / R | room acc |", "|---|---:|---:|---:|---:|---:|"]
    for name, s in scores.items():
        cells = " | ".join(f"{100 * s[k][0]:.1f} / {100 * s[k][1]:.1f}" for k in ("key", "class", "colour", "near"))
        lines.append(f"| {name} | {cells} | {100 * s['room_acc']:.1f} |")
    return "\n".join(lines)


# ----------------------------------------------------------------------------- (c) learned from view features


@dataclasses.dataclass(frozen=True)
class LearnedConfig:
    """The supervised view-feature detector (trained on train houses only, ground-truth labels per view).

    pos_weight: weight of the positive labels in the per-view key / nearness / class / colour losses (a view shows a
    few of the 168 keys: with features that carry objects weakly, ``features="cnn"``, an unweighted loss learns the
    base rates and the detector finds nothing); standardise: the view features are standardised per dimension by
    their mean and sd over the training views (kept with the parameters, applied at inference). The defaults are
    the earlier (``semantic``) recipe; ``for_features`` gives each feature kind's (tuned on val_seen)."""

    hidden: int = 128
    steps: int = 1500
    batch: int = 16  # viewpoints per step (x 36 views)
    lr: float = 2e-3
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    pos_weight: float = 1.0
    standardise: bool = False

    @classmethod
    def for_features(cls, kind: str, **kw) -> "LearnedConfig":
        """The recipe for a feature table kind ("semantic": the defaults; "cnn": standardised, positives weighted
        ``CNN_POS_WEIGHT``, chosen by val_seen SR: docs/results_learned_recipe.md)."""
        if kind == "cnn":
            kw = {"pos_weight": CNN_POS_WEIGHT, "standardise": True, **kw}
        return cls(**kw)


CNN_POS_WEIGHT = 4.0


class ViewDetector(nn.Module):
    """Per-view heads on a shared 2-layer MLP of the view feature; the room head pools the 36 views."""

    hidden: int = 128

    @nn.compact
    def __call__(self, feat):  # [..., 36, F] -> dict of logits
        x = nn.relu(nn.Dense(self.hidden)(feat.astype(jnp.float32)))
        x = nn.relu(nn.Dense(self.hidden)(x))
        pooled = jnp.concatenate([x.mean(-2), x.max(-2)], -1)
        room = nn.Dense(C.NUM_ROOM_TYPES)(nn.relu(nn.Dense(self.hidden)(pooled)))
        return {"key": nn.Dense(KEYS)(x), "near": nn.Dense(KEYS)(x), "class": nn.Dense(C.NUM_OBJECT_CLASSES)(x),
                "colour": nn.Dense(C.NUM_COLOURS)(x), "room": room}


def _standardised(params, feat):
    """(the network's variables, the features as it reads them): standardised when the params carry the training
    views' statistics (``LearnedConfig.standardise``)."""
    stats = params.get("feature_stats") if hasattr(params, "get") else None
    if stats is None:
        return params, feat
    x = (feat.astype(jnp.float32) - stats["mean"]) / stats["std"]
    return {k: v for k, v in params.items() if k != "feature_stats"}, x


def learned(params, feat, cfg: LearnedConfig = LearnedConfig()) -> PanoDetections:
    """The learned detector on one viewpoint's (or a batch's) 36 view features ``[..., 36, F]``."""
    variables, feat = _standardised(params, feat)
    out = ViewDetector(cfg.hidden).apply(variables, feat)
    return PanoDetections(present=jax.nn.sigmoid(out["key"]), near=jax.nn.sigmoid(out["near"]),
                          room=jax.nn.softmax(out["room"], -1))


def _labels(gt: DetectionMaps, near_view, houses: Houses):
    pres = np.asarray(gt.present) >= 128
    shape = pres.shape[:-1] + (C.NUM_OBJECT_CLASSES, C.NUM_COLOURS)
    r = np.asarray(houses.vp_room)
    rt = np.take_along_axis(np.asarray(houses.room_type), np.maximum(r, 0), 1)
    return dict(key=pres, near=np.asarray(near_view) >= 128, cls=pres.reshape(shape).any(-1),
                colour=pres.reshape(shape).any(-2), room=np.where(r >= 0, rt, -1).astype(np.int32))


def train_learned(features, tables: dict, houses: Houses, train_mask, cfg: LearnedConfig = LearnedConfig(),
                  progress: bool = True):
    """Train ``len(cfg.seeds)`` detectors at once (vmapped over seeds) on the viewpoints of ``train_mask [H, V]``
    (train houses only). Labels come from the ground-truth detector's tables. Returns params with a leading seed axis
    and the loss curve [steps, seeds]."""
    lab = _labels(tables["ground_truth"], tables["labels_near_view"], houses)
    hv = np.argwhere(np.asarray(train_mask, bool) & np.asarray(houses.vp_mask, bool))
    if len(hv) == 0:
        raise ValueError("train_learned: no training viewpoints (train_mask selects nothing)")
    feats = jnp.asarray(features)
    labs = {k: jnp.asarray(v) for k, v in lab.items()}
    model = ViewDetector(cfg.hidden)
    opt = optax.adam(cfg.lr)
    f_dim = features.shape[-1]
    stats = None
    if cfg.standardise:  # per-dimension statistics of the training views (float64 sums: 10^5 views)
        x = np.asarray(features)[hv[:, 0], hv[:, 1]].reshape(-1, f_dim).astype(np.float64)
        stats = {"mean": jnp.asarray(x.mean(0), jnp.float32), "std": jnp.asarray(np.maximum(x.std(0), 1e-3),
                                                                                  jnp.float32)}

    def init(seed):
        p = model.init(jax.random.PRNGKey(seed), jnp.zeros((1, C.NUM_VIEWS, f_dim)))
        return p, opt.init(p)

    def loss_fn(p, idx):
        h, v = idx[:, 0], idx[:, 1]
        x = feats[h, v] if stats is None else (feats[h, v].astype(jnp.float32) - stats["mean"]) / stats["std"]
        out = model.apply(p, x)

        def bce(lg, y):
            y = y.astype(jnp.float32)
            return (optax.sigmoid_binary_cross_entropy(lg, y) * (1.0 + (cfg.pos_weight - 1.0) * y)).mean()
        room = labs["room"][h, v]
        ce = optax.softmax_cross_entropy_with_integer_labels(out["room"], jnp.maximum(room, 0))
        ce = jnp.sum(jnp.where(room >= 0, ce, 0.0)) / jnp.maximum((room >= 0).sum(), 1)
        return (bce(out["key"], labs["key"][h, v]) + bce(out["near"], labs["near"][h, v])
                + bce(out["class"], labs["cls"][h, v]) + bce(out["colour"], labs["colour"][h, v])) * 10.0 + ce

    def step(carry, idx):
        p, s = carry
        loss, g = jax.value_and_grad(loss_fn)(p, idx)
        upd, s = opt.update(g, s, p)
        return (optax.apply_updates(p, upd), s), loss

    @jax.jit
    def run(carry, idx):  # idx [chunk, seeds, B, 2]
        return jax.lax.scan(jax.vmap(step), carry, idx)

    seeds = jnp.asarray(cfg.seeds)
    carry = jax.vmap(init)(seeds)
    rng = np.random.default_rng(list(cfg.seeds))
    chunk = 100
    losses = []
    it = range(0, cfg.steps, chunk)
    if progress:
        it = tqdm(it, desc="learned detector", unit=f"x{chunk} steps", leave=False)
    for _ in it:
        idx = hv[rng.integers(0, len(hv), size=(chunk, len(cfg.seeds), cfg.batch))]
        carry, loss = run(carry, jnp.asarray(idx))
        losses.append(np.asarray(loss))
    params = carry[0]
    if stats is not None:
        params = {**params, "feature_stats": jax.tree_util.tree_map(
            lambda a: jnp.broadcast_to(a, (len(cfg.seeds),) + a.shape), stats)}
    return params, np.concatenate(losses)[: cfg.steps]


def learned_tables(params, features, vp_mask, cfg: LearnedConfig = LearnedConfig(), chunk: int = 256) -> DetectionMaps:
    """DetectionMaps of one trained detector (params without a seed axis) over the feature table [H, V, 36, F]."""
    f = jax.jit(lambda p, x: learned(p, x, cfg))
    h, v = np.asarray(vp_mask).shape
    flat = np.asarray(features).reshape(h * v, C.NUM_VIEWS, -1)
    near = np.zeros((h * v, KEYS), np.float16)
    present = np.zeros((h * v, C.NUM_VIEWS, KEYS), np.uint8)
    room = np.zeros((h * v, C.NUM_ROOM_TYPES), np.float32)
    for s in range(0, h * v, chunk):
        x = flat[s: s + chunk]
        n = len(x)
        if n < chunk:
            x = np.concatenate([x, np.zeros((chunk - n,) + x.shape[1:], x.dtype)])
        d = jax.device_get(f(params, jnp.asarray(x)))
        near[s: s + n] = np.asarray(d.near[:n]).max(1)
        present[s: s + n] = _q8(d.present[:n])
        room[s: s + n] = np.asarray(d.room[:n])
    vm = np.asarray(vp_mask, bool).reshape(-1)
    near[~vm], present[~vm], room[~vm] = 0, 0, 0
    return DetectionMaps(near=near.reshape(h, v, KEYS), present=present.reshape(h, v, C.NUM_VIEWS, KEYS),
                         room=room.reshape(h, v, C.NUM_ROOM_TYPES))
