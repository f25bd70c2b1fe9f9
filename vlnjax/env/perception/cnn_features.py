"""``features="cnn"``: view features from rendered pixels through the pretrained view CNN (the ImageNet analog).

Each of the 36 panorama views of a viewpoint is rendered at ``CnnConfig.resolution`` (64 x 64 RGB-D, 60 deg FOV)
and passed through ``view_cnn.ViewCNN``; the feature is its pooled penultimate layer (512-d: the size of the
project's other feature tables and of the agents' inputs; R2R's 2048-d ResNet-152 features would quadruple the
table and the agents' first layer for no gain at 21 object classes). ``compute_features`` builds the
``[H, V, 36, F]`` float16 table (padded viewpoints zero) in jitted, vmapped chunks of viewpoints under a progress bar.

The CNN is pretrained only on object recognition (``vlnjax.train.pretrain_cnn``: multi-label "which object classes
are visible", ``visible_classes``) in the pretraining houses (``env.world.pretraining``, disjoint from every VLN
split) with appearance v2. No room label, VLN house or instruction reaches it. ``load_params`` returns its
weights: the bundled ones (``weights/view_cnn.msgpack``, generated here by the command in ``weights/view_cnn.json``,
SHA-256 checked) when the config matches them, else a run cached under ``<cache>/cnn-<key>/``; the training layer
(``vlnjax.train.pretrain_cnn.ensure_weights``) pretrains and caches a missing one (minutes to hours on a CPU). Weights are stored and used in float16 (the table is float16).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from flax import serialization
from tqdm import tqdm

from vlnjax import fileio
from vlnjax.env import constants as C
from vlnjax.env.perception import render as R
from vlnjax.env.world.types import Houses
from vlnjax.env.perception import view_cnn

WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
BUNDLED = WEIGHTS_DIR / "view_cnn.msgpack"
BUNDLED_META = WEIGHTS_DIR / "view_cnn.json"
PARAMS_FILE = "params.msgpack"  # in a cached run folder, beside its Orbax checkpoints
META_FILE = "params.json"


@dataclasses.dataclass(frozen=True)
class CnnConfig:
    """The whole recipe of the view CNN: architecture, pretraining data and optimisation (every field is part of
    the key that names its weights). ``key=value`` overridable in ``experiments.pretrain_cnn``."""

    channels: tuple[int, ...] = (24, 48, 96, 192)
    feature_dim: int = 512
    resolution: int = 64
    appearance: str = "v2"
    house_seed: int = 0  # pretraining.PretrainConfig.seed
    train_houses: int = 48
    heldout_houses: int = 8
    min_pixels: int = 16  # a class is "visible" in a view when its objects cover at least this many pixels
    pos_weight: float = 4.0  # weight of the positive terms of the cross-entropy (a class is visible in ~7% of views)
    seed: int = 0
    steps: int = 2000
    batch: int = 64
    lr: float = 3e-3
    warmup: int = 100
    weight_decay: float = 1e-4
    log_every: int = 25
    checkpoint_every: int = 200
    eval_viewpoints: int = 240  # held-out viewpoints (x 36 views) scored after training

    def __post_init__(self):
        for k in ("feature_dim", "resolution", "train_houses", "heldout_houses", "min_pixels", "steps", "batch",
                  "log_every", "checkpoint_every", "eval_viewpoints"):
            if getattr(self, k) < 1:
                raise ValueError(f"CnnConfig.{k} must be >= 1, got {getattr(self, k)}")
        if self.resolution < 64:
            raise ValueError(f"CnnConfig.resolution must be >= 64 (objects are a few pixels at 24), got {self.resolution}")
        if self.appearance not in C.APPEARANCES:
            raise ValueError(f"CnnConfig.appearance must be one of {list(C.APPEARANCES)}, got {self.appearance!r}")
        if not self.lr > 0 or self.warmup < 0 or self.weight_decay < 0 or not self.pos_weight > 0:
            raise ValueError(f"CnnConfig: lr > 0, warmup >= 0, weight_decay >= 0, pos_weight > 0 (got {self.lr}, "
                             f"{self.warmup}, {self.weight_decay}, {self.pos_weight})")

    @property
    def model(self) -> view_cnn.ViewCNNConfig:
        return view_cnn.ViewCNNConfig(channels=tuple(self.channels), feature_dim=self.feature_dim)

    def render_config(self, method: str | None = None) -> R.RenderConfig:
        """The camera (R2R's 60 deg FOV). Method: exact either way; "scan" on CPU, "cells" on accelerators."""
        if method is None:
            method = "scan" if jax.default_backend() == "cpu" else "cells"
        return R.RenderConfig(height=self.resolution, width=self.resolution, vfov_deg=60.0, method=method)

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict, source: str = "cnn config") -> "CnnConfig":
        names = {f.name for f in dataclasses.fields(cls)}
        bad = sorted(set(d) - names)
        if bad:
            raise ValueError(f"{source}: unknown CnnConfig fields {bad}")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})

    def key(self) -> str:
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()[:16]


# ----------------------------------------------------------------------------- labels


def visible_classes(obj_pix, obj_class, min_pixels: int):
    """``[..., NUM_OBJECT_CLASSES]`` bool: object class c covers >= ``min_pixels`` pixels of the view.

    obj_pix ``[..., h, w]`` the renderer's object channel (-1 none); obj_class ``[..., O]`` the house's classes."""
    lead = obj_pix.shape[:-2]
    flat = obj_pix.reshape((-1, obj_pix.shape[-2] * obj_pix.shape[-1]))
    cls = jnp.broadcast_to(obj_class, lead + obj_class.shape[-1:]).reshape(flat.shape[0], -1)
    c = jnp.where(flat >= 0, jnp.take_along_axis(cls, jnp.maximum(flat, 0), -1), C.NUM_OBJECT_CLASSES)
    counts = jax.vmap(lambda x: jnp.zeros((C.NUM_OBJECT_CLASSES + 1,), jnp.int32).at[x].add(1))(c)
    return (counts[:, :-1] >= min_pixels).reshape(lead + (C.NUM_OBJECT_CLASSES,))


def rgbd(view: R.View):
    """A View -> ``[..., h, w, 4]`` float32 pixels (RGB, z-depth)."""
    return jnp.concatenate([view.rgb, view.depth[..., None]], -1)


# ----------------------------------------------------------------------------- weights


def to_float16(params):
    """The stored form of the weights (and so the model in use): every array rounded to float16."""
    return jax.tree_util.tree_map(lambda x: np.asarray(x, np.float16), params)


def save_params(path, params, cfg: CnnConfig, extra: dict | None = None) -> str:
    """Write ``params`` (rounded to float16) as msgpack and ``<path>.json`` with the config and the file's SHA-256
    (msgpack bytes are deterministic, so the same weights give the same hash). Returns the hash."""
    data = serialization.msgpack_serialize(jax.tree_util.tree_map(np.asarray, to_float16(params)))
    fileio.write_bytes(path, data, "CNN weights")
    digest = hashlib.sha256(data).hexdigest()
    meta = {"sha256": digest, "bytes": len(data), "config": cfg.to_dict(), "key": cfg.key(), **(extra or {})}
    fileio.write_json(Path(path).with_suffix(".json"), meta, "CNN weights meta", indent=1)
    return digest


def read_params(path):
    """(params as float32 arrays of the stored float16 values, meta) of a weights file; checks its SHA-256."""
    path = Path(path)
    meta = fileio.read_json(path.with_suffix(".json"), "CNN weights meta")
    data = fileio.require_file(path, "CNN weights").read_bytes()
    digest = hashlib.sha256(data).hexdigest()
    if digest != meta.get("sha256"):
        raise ValueError(f"{path}: SHA-256 {digest} differs from {meta.get('sha256')} in {path.with_suffix('.json')} "
                         f"(a damaged or replaced weights file; re-export it with experiments.pretrain_cnn)")
    params = serialization.msgpack_restore(data)
    return jax.tree_util.tree_map(lambda x: np.asarray(x, np.float32), params), meta


def run_dir(cfg: CnnConfig, cache_dir: Path | None = None) -> Path:
    return (cache_dir or fileio.default_cache_dir()) / f"cnn-{cfg.key()}"


def load_params(cfg: CnnConfig = CnnConfig(), cache_dir: Path | None = None):
    """The pretrained CNN's weights for ``cfg``: the bundled ones when the config matches them, else a run cached
    under ``run_dir``; neither is a ``FileNotFoundError`` saying how to make it (the environment never trains:
    ``vlnjax.train.pretrain_cnn.ensure_weights``, which the training data layer calls, pretrains a missing one)."""
    if BUNDLED.exists() and BUNDLED_META.exists():
        meta = fileio.read_json(BUNDLED_META, "CNN weights meta")
        if meta.get("key") == cfg.key():
            return read_params(BUNDLED)[0]
    d = run_dir(cfg, cache_dir)
    if (d / PARAMS_FILE).exists():
        return read_params(d / PARAMS_FILE)[0]
    raise FileNotFoundError(f"no pretrained view CNN for config key {cfg.key()} (bundled: {BUNDLED} is another "
                            f"config; cache: {d} has none): python -m experiments.pretrain_cnn --workdir {d} makes "
                            f"it (training runs and experiments.train do this themselves)")


# ----------------------------------------------------------------------------- the feature table


class _Fields(NamedTuple):
    scene: R.Scene
    vp_pos: jax.Array


@functools.partial(jax.jit, static_argnames=("model_cfg", "render_cfg"))
def _panorama_features(fields: _Fields, params, house_idx, node, model_cfg, render_cfg):
    poses = R.panorama_poses(fields.vp_pos[house_idx, node])  # [B, 36, 5]
    b = house_idx.shape[0]
    view = R.render_batch(fields.scene, jnp.repeat(house_idx, C.NUM_VIEWS), poses.reshape(b * C.NUM_VIEWS, 5),
                          render_cfg)
    feat = view_cnn.ViewCNN(model_cfg).apply({"params": params}, rgbd(view), method="features")
    return feat.reshape(b, C.NUM_VIEWS, -1)


def panorama_features(houses: Houses, params, house_idx, node, cfg: CnnConfig = CnnConfig()):
    """``[B, 36, F]`` float32 CNN features of viewpoints ``(house_idx [B], node [B])`` (jitted)."""
    fields = _Fields(R.scene_of(houses), jnp.asarray(houses.vp_pos))
    return _panorama_features(fields, params, jnp.asarray(house_idx, jnp.int32), jnp.asarray(node, jnp.int32),
                              cfg.model, cfg.render_config())


def compute_features(houses: Houses, params, cfg: CnnConfig = CnnConfig(), chunk: int = 8,
                     progress: bool = True, desc: str = "cnn view features") -> np.ndarray:
    """The ``[H, V, 36, F]`` float16 table of every real viewpoint (padded viewpoints zero), ``chunk`` viewpoints
    (x 36 views) per jitted call; one compile per house shapes."""
    vp_mask = np.asarray(houses.vp_mask)
    out = np.zeros(vp_mask.shape + (C.NUM_VIEWS, cfg.feature_dim), np.float16)
    hv = np.argwhere(vp_mask).astype(np.int32)
    if len(hv) == 0:
        return out
    fields = _Fields(jax.tree_util.tree_map(jnp.asarray, R.scene_of(houses)), jnp.asarray(houses.vp_pos))
    params = jax.tree_util.tree_map(jnp.asarray, params)
    n = min(chunk, len(hv))
    pending = None
    for st in tqdm(range(0, len(hv), n), desc=desc, unit="chunk", leave=False, disable=not progress):
        part = hv[st: st + n]
        pad = np.concatenate([part, np.repeat(part[-1:], n - len(part), 0)]) if len(part) < n else part
        res = _panorama_features(fields, params, jnp.asarray(pad[:, 0]), jnp.asarray(pad[:, 1]), cfg.model,
                                 cfg.render_config())
        if pending is not None:  # async dispatch: copy the previous chunk out while this one runs
            _store(out, *pending)
        pending = (res, part)
    _store(out, *pending)
    return out


@functools.partial(jax.jit, static_argnames=("model_cfg",))
def _pixel_features(params, pixels, model_cfg):
    return view_cnn.ViewCNN(model_cfg).apply({"params": params}, pixels.astype(jnp.float32), method="features")


def view_features(pixels, params, cfg: CnnConfig = CnnConfig(), chunk: int = 256, progress: bool = False,
                  desc: str = "cnn view features") -> np.ndarray:
    """``[N, F]`` float16 CNN features of rendered views ``pixels [N, h, w, 4]`` (RGB-D at ``cfg``'s render config),
    ``chunk`` views per jitted call (the last one padded: one compile)."""
    pixels = np.asarray(pixels)
    n = len(pixels)
    out = np.zeros((n, cfg.feature_dim), np.float16)
    m = min(chunk, max(n, 1))
    params = jax.tree_util.tree_map(jnp.asarray, params)
    for st in tqdm(range(0, n, m), desc=desc, unit="chunk", leave=False, disable=not progress):
        sl = np.arange(st, st + m).clip(max=n - 1)
        f = _pixel_features(params, jnp.asarray(pixels[sl]), cfg.model)
        out[st: st + m] = np.asarray(f)[: min(m, n - st)].astype(np.float16)
    return out


def _store(out, res, part):
    out[part[:, 0], part[:, 1]] = np.asarray(res)[: len(part)].astype(np.float16)


def table_for(houses: Houses, cfg: CnnConfig = CnnConfig(), cache_dir: Path | None = None, progress: bool = True,
              chunk: int = 8) -> np.ndarray:
    """``compute_features`` with the pretrained weights ``load_params(cfg)``."""
    return compute_features(houses, load_params(cfg, cache_dir), cfg, chunk, progress)
