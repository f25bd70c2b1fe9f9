"""The ``features`` observation mode: one vector per panorama view, made from what the view sees.

Pipeline (DESIGN 3.3), per view: render it at low resolution with ``render.py`` (``FeatureConfig.resolution``
square, 60 deg vertical FOV), summarise what is visible in a fixed-layout **descriptor** (``descriptor``):

- ``obj``: per (object class x colour), the share of the view's pixels it covers (apparent size), 21 x 8;
- ``obj_class`` / ``obj_colour``: the same summed over colours / classes (21 + 8);
- ``wall`` / ``floor`` / ``ceiling``: per room category, the share of pixels on that room's walls /
  floor / ceiling (3 x 11); ``sky``: share of sky pixels (1);
- ``depth``: mean and minimum z-depth (metres / 10, clipped at 10 m) and a histogram over
  ``DEPTH_EDGES`` (2 + 9).

then map it through a fixed random "frozen encoder" (a 2-layer ReLU MLP whose weights come from
``FeatureConfig.seed`` alone, so they are the same for every house; shares enter as square roots so
small objects count) whose output is scaled to unit RMS, and add noise seeded by the house index:
``noise`` (independent per view) and ``house_noise`` (one offset vector per house). ``compute_features``
precomputes the ``[H, V, 36, F]`` table for every viewpoint of every house (float16 by default; padded
viewpoints are zero) in jitted, vmapped chunks. ``pixels`` serves rendered RGB-D views of (house, node,
view) to pixel-based models.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

from vlnjax.env import constants as C
from vlnjax.env.perception import render as R
from vlnjax.env.world.types import Houses

DEPTH_EDGES = (0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0)  # metres; 9 bins
DEPTH_CLIP = 10.0

_NOBJ = C.NUM_OBJECT_CLASSES * C.NUM_COLOURS
_LAYOUT = {}
_o = 0
for _name, _n in (
    ("obj", _NOBJ),
    ("obj_class", C.NUM_OBJECT_CLASSES),
    ("obj_colour", C.NUM_COLOURS),
    ("wall", C.NUM_ROOM_TYPES),
    ("floor", C.NUM_ROOM_TYPES),
    ("ceiling", C.NUM_ROOM_TYPES),
    ("sky", 1),
    ("depth", 2 + len(DEPTH_EDGES) + 1),
):
    _LAYOUT[_name] = slice(_o, _o + _n)
    _o += _n
DESCRIPTOR_DIM = _o
SHARE_DIMS = _LAYOUT["depth"].start  # entries before this are pixel shares in [0, 1]


def descriptor_layout() -> dict[str, slice]:
    """Name -> slice of the descriptor vector (``obj`` is indexed ``class * NUM_COLOURS + colour``)."""
    return dict(_LAYOUT)


def obj_entry(cls: int, colour: int) -> int:
    """Descriptor index of the (object class, colour) share."""
    return _LAYOUT["obj"].start + cls * C.NUM_COLOURS + colour


@dataclasses.dataclass(frozen=True)
class FeatureConfig:
    """Settings of the feature table (all fields can go into a cache key).

    dim: F, feature size (R2R ResNet features: 2048; default 512).
    resolution: square render size per view (pixels).
    hidden: width of the frozen encoder's hidden layer.
    noise: std of per-view Gaussian noise (features have unit RMS), seeded by (seed, house, viewpoint).
    house_noise: std of a per-house offset vector, seeded by (seed, house).
    seed: encoder weights and noise.
    dtype: of the precomputed table ("float16" or "float32").
    chunk: viewpoints per jitted call in ``compute_features`` (memory / speed only, not the values).
    """

    dim: int = 512
    resolution: int = 16
    hidden: int = 512
    noise: float = 0.1
    house_noise: float = 0.05
    seed: int = 0
    dtype: str = "float16"
    chunk: int = 32

    def __post_init__(self):
        if self.dim < 1 or self.hidden < 1:
            raise ValueError(f"FeatureConfig.dim and hidden must be >= 1, got {self.dim}, {self.hidden}")
        if self.resolution < 1:
            raise ValueError(f"FeatureConfig.resolution must be >= 1, got {self.resolution}")
        if self.noise < 0 or self.house_noise < 0:
            raise ValueError(f"FeatureConfig noise scales must be >= 0, got {self.noise}, {self.house_noise}")
        if self.dtype not in ("float16", "float32"):
            raise ValueError(f"FeatureConfig.dtype must be 'float16' or 'float32', got {self.dtype!r}")
        if self.chunk < 1:
            raise ValueError(f"FeatureConfig.chunk must be >= 1, got {self.chunk}")

    @property
    def render_config(self) -> R.RenderConfig:
        return R.RenderConfig(height=self.resolution, width=self.resolution, vfov_deg=60.0)


# ----------------------------------------------------------------------------- descriptor


def descriptor(view: R.View, obj_class, obj_colour):
    """What a view shows, as a fixed-layout vector ``[..., DESCRIPTOR_DIM]`` (see module doc).

    ``view`` has leaves ``[..., h, w]``; ``obj_class`` / ``obj_colour`` ``[..., O]`` the house's objects
    (leading axes matching the view's, or none). Built by one scatter-add of two entries per pixel
    (what it shows, which depth bin) into the share part of the vector.
    """
    h, w = view.kind.shape[-2:]
    lead = view.kind.shape[:-2]
    if h * w == 0:
        raise ValueError("descriptor of an empty view")
    flat = lambda x: x.reshape((-1, h * w))  # noqa: E731
    kind, obj, room, depth = flat(view.kind), flat(view.obj), flat(view.room), flat(view.depth)
    n = kind.shape[0]
    ocls = jnp.broadcast_to(obj_class, lead + obj_class.shape[-1:]).reshape(n, -1)
    ocol = jnp.broadcast_to(obj_colour, lead + obj_colour.shape[-1:]).reshape(n, -1)
    o = jnp.maximum(obj, 0)
    cc = jnp.take_along_axis(ocls, o, -1) * C.NUM_COLOURS + jnp.take_along_axis(ocol, o, -1)
    lay = _LAYOUT
    r = jnp.maximum(room, 0)
    what = jnp.full(kind.shape, -1, jnp.int32)  # index into the share part (-1: counted nowhere)
    what = jnp.where(kind == R.OBJECT, lay["obj"].start + cc, what)
    what = jnp.where((kind == R.WALL) & (room >= 0), lay["wall"].start + r, what)
    what = jnp.where((kind == R.FLOOR) & (room >= 0), lay["floor"].start + r, what)
    what = jnp.where((kind == R.CEILING) & (room >= 0), lay["ceiling"].start + r, what)
    what = jnp.where(kind == R.SKY, lay["sky"].start, what)
    d = jnp.minimum(depth, DEPTH_CLIP)
    dbin = (d[..., None] >= jnp.asarray(DEPTH_EDGES, jnp.float32)).sum(-1).astype(jnp.int32)
    hist_start = lay["depth"].start + 2
    idx = jnp.concatenate([what, hist_start + dbin], -1)  # [n, 2P]
    size = DESCRIPTOR_DIM
    idx = jnp.where(idx >= 0, idx, size)  # dropped (out of range)

    def one(ix):
        return jnp.zeros((size,), jnp.float32).at[ix].add(1.0 / (h * w), mode="drop")

    vec = jax.vmap(one)(idx)
    per_cls = vec[:, lay["obj"]].reshape(n, C.NUM_OBJECT_CLASSES, C.NUM_COLOURS)
    vec = vec.at[:, lay["obj_class"]].set(per_cls.sum(-1))
    vec = vec.at[:, lay["obj_colour"]].set(per_cls.sum(-2))
    stats = jnp.stack([d.mean(-1), d.min(-1)], -1) / DEPTH_CLIP
    vec = vec.at[:, hist_start - 2 : hist_start].set(stats)
    return vec.reshape(lead + (size,))


# ----------------------------------------------------------------------------- frozen encoder


def encoder_params(cfg: FeatureConfig) -> dict:
    """The frozen random encoder (depends on ``cfg.seed``, ``cfg.hidden`` and ``cfg.dim`` only)."""
    k1, k2, k3, k4 = jax.random.split(jax.random.PRNGKey(cfg.seed), 4)
    d = DESCRIPTOR_DIM
    return {
        "w1": jax.random.normal(k1, (d, cfg.hidden)) * math.sqrt(2.0 / d) * 3.0,
        "b1": jax.random.normal(k2, (cfg.hidden,)) * 0.5,
        "w2": jax.random.normal(k3, (cfg.hidden, cfg.dim)) * math.sqrt(1.0 / cfg.hidden),
        "b2": jax.random.normal(k4, (cfg.dim,)) * 0.1,
    }


def encode(params: dict, desc):
    """Descriptor ``[..., D]`` -> unit-RMS feature ``[..., F]`` (no noise)."""
    x = jnp.concatenate([jnp.sqrt(jnp.maximum(desc[..., :SHARE_DIMS], 0.0)), desc[..., SHARE_DIMS:]], -1)
    hdn = jax.nn.relu(x @ params["w1"] + params["b1"])
    out = hdn @ params["w2"] + params["b2"]
    return out * jax.lax.rsqrt(jnp.mean(out * out, -1, keepdims=True) + 1e-12)


def _house_noise(cfg: FeatureConfig, seed, house, node):
    """Noise for the 36 views of (house, node): [..., 36, F]. Deterministic per (seed, house, node)."""
    base = jax.random.fold_in(jax.random.PRNGKey(seed), 0x5EED)

    def one(h, v):
        kh = jax.random.fold_in(base, h)
        offset = jax.random.normal(jax.random.fold_in(kh, 0x7FFFFFFF), (cfg.dim,))
        per_view = jax.random.normal(jax.random.fold_in(kh, v), (C.NUM_VIEWS, cfg.dim))
        return cfg.house_noise * offset + cfg.noise * per_view

    return jax.vmap(one)(house.reshape(-1), node.reshape(-1)).reshape(house.shape + (C.NUM_VIEWS, cfg.dim))


def _static(cfg: FeatureConfig) -> FeatureConfig:
    """The part of the config that shapes the compiled program (the seed is traced; table options are host-side)."""
    return dataclasses.replace(cfg, seed=0, dtype="float32", chunk=1)


# ----------------------------------------------------------------------------- jitted paths


@functools.partial(jax.jit, static_argnames=("cfg",))
def _descriptors(houses: "_Fields", house_idx, poses, cfg: FeatureConfig):
    s = houses.scene
    view = R.render_batch(s, house_idx, poses, cfg.render_config)
    return descriptor(view, jnp.asarray(houses.obj_class)[house_idx], s.obj_colour[house_idx])


def view_descriptors(houses: Houses, house_idx, poses, cfg: FeatureConfig = FeatureConfig()):
    """Descriptors of views at arbitrary poses: ``house_idx [B]``, ``poses [B, 5]`` -> ``[B, D]``."""
    return _descriptors(_fields_of(houses), jnp.asarray(house_idx, jnp.int32), jnp.asarray(poses, jnp.float32), _static(cfg))


def view_features(houses: Houses, house_idx, poses, cfg: FeatureConfig = FeatureConfig()):
    """Noise-free features of views at arbitrary continuous poses (e.g. the MJX robot's): ``[B, F]``
    float32. Jittable (``cfg`` static)."""
    return encode(encoder_params(cfg), view_descriptors(houses, house_idx, poses, cfg))


@functools.partial(jax.jit, static_argnames=("cfg",))
def _panorama_features(houses: "_Fields", house_idx, node, params, seed, cfg: FeatureConfig):
    s = houses.scene
    xyz = jnp.asarray(houses.vp_pos)[house_idx, node]
    poses = R.panorama_poses(xyz)  # [B, 36, 5]
    b = house_idx.shape[0]
    hh = jnp.repeat(house_idx, C.NUM_VIEWS)
    view = R.render_batch(s, hh, poses.reshape(b * C.NUM_VIEWS, 5), cfg.render_config)
    desc = descriptor(view, jnp.asarray(houses.obj_class)[hh], s.obj_colour[hh]).reshape(b, C.NUM_VIEWS, -1)
    feat = encode(params, desc)
    if cfg.noise > 0 or cfg.house_noise > 0:
        feat = feat + _house_noise(cfg, seed, house_idx, node)
    return feat


def panorama_features(houses: Houses, house_idx, node, cfg: FeatureConfig = FeatureConfig()):
    """The 36-view feature panorama of viewpoints ``(house_idx [B], node [B])``: ``[B, 36, F]`` float32,
    with the configured noise: the rows ``compute_features`` stores. Jittable (``cfg`` static)."""
    return _panorama_features(_fields_of(houses), jnp.asarray(house_idx, jnp.int32), jnp.asarray(node, jnp.int32),
                              encoder_params(cfg), cfg.seed, _static(cfg))


def compute_features(houses: Houses, cfg: FeatureConfig = FeatureConfig(), progress: bool = True) -> np.ndarray:
    """Precompute the feature table ``[H, V, 36, F]`` (dtype ``cfg.dtype``, float16 by default) for every
    viewpoint of every house; padded viewpoints are zero. Runs ``panorama_features`` over the real
    viewpoints in chunks of ``cfg.chunk`` (one compile per house shapes and static config)."""
    vp_mask = np.asarray(houses.vp_mask)
    n_h, n_v = vp_mask.shape
    out = np.zeros((n_h, n_v, C.NUM_VIEWS, cfg.dim), np.dtype(cfg.dtype))
    hv = np.argwhere(vp_mask).astype(np.int32)
    if len(hv) == 0:
        return out
    dev = jax.tree_util.tree_map(jnp.asarray, _fields_of(houses))
    params, static = encoder_params(cfg), _static(cfg)
    n = min(cfg.chunk, len(hv))
    starts = range(0, len(hv), n)
    it = starts
    if progress:

        it = tqdm(starts, desc="view features", unit="chunk", leave=False)
    pending = None
    for st in it:
        part = hv[st : st + n]
        pad = np.concatenate([part, np.repeat(part[-1:], n - len(part), 0)]) if len(part) < n else part
        res = _panorama_features(dev, jnp.asarray(pad[:, 0]), jnp.asarray(pad[:, 1]), params, cfg.seed, static)
        if pending is not None:  # async dispatch: copy the previous chunk out while this one runs
            _store(out, *pending)
        pending = (res, part)
    _store(out, *pending)
    return out


class _Fields(NamedTuple):
    """What feature computation reads of Houses: the render scene plus viewpoints and object classes."""

    scene: R.Scene
    vp_pos: jax.Array
    obj_class: jax.Array


def _fields_of(houses) -> _Fields:
    return _Fields(R.scene_of(houses), houses.vp_pos, houses.obj_class)


def _store(out, res, part):
    out[part[:, 0], part[:, 1]] = np.asarray(res)[: len(part)].astype(out.dtype)


# ----------------------------------------------------------------------------- pixels


def view_pose(houses: Houses, house_idx, node, view):
    """Pose ``[..., 5]`` of panorama view ``view`` (0..35, DESIGN 3.3 order) at viewpoint ``node``."""
    xyz = houses.vp_pos[house_idx, node]
    heading = (view % C.NUM_HEADINGS).astype(jnp.float32) * math.radians(C.HEADING_STEP)
    elev = (view // C.NUM_HEADINGS - 1).astype(jnp.float32) * math.radians(C.HEADING_STEP)
    return jnp.concatenate([xyz, heading[..., None], elev[..., None]], -1)


@functools.partial(jax.jit, static_argnames=("cfg",))
def pixels(houses: Houses, house_idx, node, view, cfg: R.RenderConfig = R.RenderConfig()):
    """Rendered RGB-D observations for a batch of (house, node, view): ``[B, h, w, 4]`` float32,
    channels (r, g, b) in [0, 1] and z-depth in metres (sky = ``cfg.far``). Jittable; the pose of each
    view is ``view_pose``. For continuous poses use ``render.render_batch``."""
    house_idx, node, view = (jnp.asarray(x, jnp.int32) for x in (house_idx, node, view))
    poses = view_pose(houses, house_idx, node, view)
    v = R.render_batch(R.scene_of(houses), house_idx, poses, cfg)
    return jnp.concatenate([v.rgb, v.depth[..., None]], -1)
