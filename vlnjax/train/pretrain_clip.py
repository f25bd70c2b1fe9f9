"""Contrastive pretraining of the tier-3 dual encoder, its zero-shot evaluation, checkpoints and embedding tables.

Data (``render_pairs``): views of the pretraining houses (``env.world.pretraining``, disjoint from every VLN
split) rendered at ``resolution`` px from viewpoints at the 36 panorama directions (``views_per_viewpoint`` of them
drawn per viewpoint), with ``CaptionConfig.variants`` captions each (``env.language.captions``), their canonical
caption and a content id (equal ids = equal facts).

Training (``train``): S seeds at once, ``vmap``ped; each step draws a batch of (view, one of its captions) pairs
on the device, the symmetric InfoNCE loss with same-content pairs as positives, AdamW with warm-up + cosine decay;
``log_every`` steps per jitted ``lax.scan`` call under a tqdm bar. The whole state (params, optimizer, keys, with
the seed axis) is checkpointed through ``train.checkpoint.Checkpoints`` (Orbax); the model and run config and the
caption vocabulary go beside it as JSON.

Evaluation (``evaluate``): on held-out pretraining houses, text->view and view->text top-1 / top-5 retrieval (a hit
is a retrieved item with the query's content), zero-shot room and object classification from prompts, each with
its chance level.

Use (``ClipEncoder``, ``load_encoder``): ``view_table`` embeds every view of a VLN World's houses into
``[H, V, 36, D]`` (unit norm; padded viewpoints zero), ``embed_text`` / ``embed_tokens`` embed strings / caption
token arrays, ``translate`` maps a dataset vocabulary's token ids to the encoder's.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import math
import types
import typing
from pathlib import Path
from typing import Any, Sequence

import flax.struct as struct
import jax
import jax.numpy as jnp
import numpy as np
import optax
from tqdm import tqdm

from vlnjax import fileio
from vlnjax.env import constants as C
from vlnjax.env.language import captions as cap_lib
from vlnjax.env.language import tokenizer as tok_lib
from vlnjax.env.perception import cnn_features as cnn_lib
from vlnjax.env.perception import features as feat_lib
from vlnjax.env.perception import render as R
from vlnjax.env.world import pretraining as pre_lib
from vlnjax.env.world.types import Houses
from vlnjax.models import clip as clip_lib
from vlnjax.train import checkpoint as ckpt_lib
from vlnjax.train import configs as configs_lib

RUN_FILE = "clip_run.json"
IMAGE_INPUTS = ("pixels", "cnn")
VOCAB_FILE = "vocab.json"


class RunConfigJSON:
    """``to_dict`` / ``from_dict`` of a frozen dataclass of run settings (tuples as JSON lists; unknown fields are a
    ConfigError naming them). The pretraining run configs (this one, ``pretrain_vln``'s) share it."""

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict, source: str = ""):
        names = {f.name for f in dataclasses.fields(cls)}
        bad = sorted(set(d) - names)
        if bad:
            raise configs_lib.ConfigError(f"{source or cls.__name__}: unknown fields {bad}")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


@dataclasses.dataclass(frozen=True)
class ClipRunConfig(RunConfigJSON):
    """Everything a pretraining run depends on (``key=value`` overridable; see ``apply_overrides``)."""

    name: str = "clip"
    seeds: int = 3  # encoders trained at once (vmapped); seed s uses PRNGKey(seed + s)
    seed: int = 0
    house_seed: int = 0  # PretrainConfig.seed
    appearance: str = "v1"  # of the pretraining houses (world.appearance): match the benchmark's ("v2" for r2r / small)
    # the image side's input: "pixels" (RGB-D at ``resolution`` through a conv tower trained here) or "cnn" (the frozen
    # view CNN's 512-d feature of the view at its own 64 x 64 render, ``features="cnn"``: a locked backbone, LiT)
    image: str = "pixels"
    train_houses: int = 16
    heldout_houses: int = 4
    resolution: int = 24
    views_per_viewpoint: int = 8
    steps: int = 1500
    batch: int = 64
    lr: float = 1e-3
    warmup: int = 100
    weight_decay: float = 1e-4
    log_every: int = 50
    checkpoint_every: int = 500
    eval_views: int = 1000
    max_objects: int = 2  # CaptionConfig.max_objects (captions stay within max_len tokens)
    max_len: int = 24  # caption tokens incl. <eos>
    # model (ClipConfig fields)
    embed_dim: int = 64
    cnn_channels: tuple[int, ...] = (16, 32, 64)
    image_hidden: int = 128
    text_dim: int = 64
    text_layers: int = 1
    text_heads: int = 2

    def __post_init__(self):
        for k in ("seeds", "train_houses", "heldout_houses", "resolution", "views_per_viewpoint", "steps", "batch",
                  "log_every", "checkpoint_every", "eval_views", "max_objects", "max_len"):
            if getattr(self, k) < 1:
                raise configs_lib.ConfigError(f"ClipRunConfig.{k} must be >= 1, got {getattr(self, k)}")
        if self.views_per_viewpoint > C.NUM_VIEWS:
            raise configs_lib.ConfigError(f"ClipRunConfig.views_per_viewpoint must be <= {C.NUM_VIEWS}, got "
                                          f"{self.views_per_viewpoint}")
        if self.image not in IMAGE_INPUTS:
            raise configs_lib.ConfigError(f"ClipRunConfig.image must be one of {list(IMAGE_INPUTS)}, got {self.image!r}")
        if not self.lr > 0 or self.warmup < 0 or self.weight_decay < 0:
            raise configs_lib.ConfigError(f"ClipRunConfig: lr > 0, warmup >= 0, weight_decay >= 0 (got {self.lr}, "
                                          f"{self.warmup}, {self.weight_decay})")

    def model(self, vocab_size: int, max_len: int) -> clip_lib.ClipConfig:
        return clip_lib.ClipConfig(vocab_size=vocab_size, max_len=max_len, embed_dim=self.embed_dim,
                                   cnn_channels=tuple(self.cnn_channels),
                                   cnn_strides=(2,) * len(self.cnn_channels), image_hidden=self.image_hidden,
                                   text_dim=self.text_dim, text_layers=self.text_layers, text_heads=self.text_heads,
                                   image_input=cnn_lib.CnnConfig().feature_dim if self.image == "cnn" else 0)

    @property
    def pretrain(self) -> pre_lib.PretrainConfig:
        return pre_lib.PretrainConfig(seed=self.house_seed, train_houses=self.train_houses,
                                      heldout_houses=self.heldout_houses, appearance=self.appearance)

    @property
    def captions(self) -> cap_lib.CaptionConfig:
        return cap_lib.CaptionConfig(max_objects=self.max_objects)

    def vocab(self) -> tok_lib.Vocab:
        return cap_lib.caption_vocab(self.max_len)

    @property
    def render(self) -> R.RenderConfig:
        """The views' camera: ``resolution`` square for the pixel tower, the view CNN's own for ``image="cnn"``."""
        if self.image == "cnn":
            return cnn_lib.CnnConfig().render_config()
        return R.RenderConfig(height=self.resolution, width=self.resolution)


TINY = dict(seeds=2, train_houses=2, heldout_houses=1, resolution=16, views_per_viewpoint=4, steps=40, batch=32,
            log_every=10, checkpoint_every=40, eval_views=64, embed_dim=32, cnn_channels=(8, 16), image_hidden=32,
            text_dim=32, text_layers=1, text_heads=2, warmup=5, lr=3e-3, max_len=16, max_objects=1)


def apply_overrides(cfg: ClipRunConfig, overrides: Sequence[str]) -> ClipRunConfig:
    """``key=value`` strings -> a new config (``tiny=1`` first applies the tiny test scale). Errors name the key."""
    hints = typing.get_type_hints(ClipRunConfig)
    kw = {}
    for ov in overrides:
        if "=" not in ov:
            raise configs_lib.ConfigError(f"override {ov!r}: expected key=value (e.g. steps=500)")
        k, v = (s.strip() for s in ov.split("=", 1))
        if k == "tiny":
            if configs_lib.parse_value(v, bool, f"override {ov}"):
                cfg = dataclasses.replace(cfg, **TINY)
            continue
        if k not in hints:
            raise configs_lib.ConfigError(f"override {ov!r}: ClipRunConfig has no field {k!r} (fields: "
                                          f"{', '.join(sorted(hints))}, tiny)")
        kw[k] = configs_lib.parse_value(v, hints[k], f"override {ov}")
    return dataclasses.replace(cfg, **kw)


# ----------------------------------------------------------------------------- data


@struct.dataclass
class Pairs:
    """Rendered views and their captions. N views, K caption variants, L tokens."""

    pixels: jax.Array  # [N, h, w, 4] float16 RGB-D, or [N, F] float16 view CNN features (ClipRunConfig.image "cnn")
    tokens: jax.Array  # [N, K, L] int32 caption variants (caption vocabulary)
    canonical: jax.Array  # [N, L] int32 the canonical caption
    content: jax.Array  # [N] int32 content id (equal facts <=> equal id)
    house: jax.Array  # [N] int32
    node: jax.Array  # [N] int32
    view: jax.Array  # [N] int32


@functools.partial(jax.jit, static_argnames=("cfg",))
def _render_chunk(scene, vp_pos, house, node, view, cfg):
    poses = feat_lib.view_pose(types.SimpleNamespace(vp_pos=vp_pos), house, node, view)  # the one field it reads
    return R.render_batch(scene, house, poses, cfg)


def render_views(houses: Houses, house, node, view, cfg: R.RenderConfig, chunk: int = 1024,
                 progress: bool = False) -> R.View:
    """Views (house, node, view index) ``[N]`` -> View with NumPy leaves ``[N, h, w]`` (one compile: the last
    chunk is padded)."""
    scene = R.scene_of(houses)
    vp = jnp.asarray(houses.vp_pos)
    n = len(house)
    m = min(chunk, n)
    starts = range(0, n, m)
    out = []
    for st in tqdm(starts, desc="render views", unit="chunk", leave=False, disable=not progress):
        sl = np.arange(st, st + m).clip(max=n - 1)
        v = _render_chunk(scene, vp, jnp.asarray(house[sl]), jnp.asarray(node[sl]), jnp.asarray(view[sl]), cfg)
        out.append(jax.tree_util.tree_map(lambda x: np.asarray(x)[: min(m, n - st)], v))
    return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs), *out)


def sample_views(houses: Houses, ids, per_viewpoint: int, seed: int):
    """(house, node, view) of ``per_viewpoint`` distinct random panorama views at every real viewpoint of houses
    ``ids``. Deterministic for ``seed``."""
    rng = np.random.default_rng(np.random.SeedSequence((seed, 0xC11B)))
    vp_mask = np.asarray(houses.vp_mask)
    rows = []
    for h in ids:
        for v in np.nonzero(vp_mask[h])[0]:
            for k in np.sort(rng.choice(C.NUM_VIEWS, per_viewpoint, replace=False)):
                rows.append((h, v, k))
    a = np.array(rows, np.int32).reshape(-1, 3)
    return a[:, 0], a[:, 1], a[:, 2]


def _cnn_views(houses: Houses, house, node, view, run: ClipRunConfig, progress: bool, chunk: int = 1024):
    """(facts, [N, F] float16 view CNN features) of views rendered at the CNN's camera, chunk by chunk (a 64 x 64
    View of every pair at once would not fit)."""
    cnn_cfg = cnn_lib.CnnConfig()
    params = cnn_lib.load_params(cnn_cfg)  # the default recipe: the bundled weights
    facts, feats = [], []
    for st in tqdm(range(0, len(house), chunk), desc="render + cnn", unit="chunk", leave=False, disable=not progress):
        sl = slice(st, st + chunk)
        v = render_views(houses, house[sl], node[sl], view[sl], run.render, chunk=chunk)
        facts += cap_lib.view_facts(v, np.asarray(houses.obj_class)[house[sl]],
                                    np.asarray(houses.obj_colour)[house[sl]], run.captions)
        feats.append(cnn_lib.view_features(np.concatenate([v.rgb, v.depth[..., None]], -1), params, cnn_cfg))
    return facts, np.concatenate(feats)


def render_pairs(houses: Houses, ids, run: ClipRunConfig, vocab: tok_lib.Vocab, seed: int, progress: bool = False):
    """(Pairs with NumPy leaves, facts list) for houses ``ids``; captions deterministic for ``seed``. ``pixels``
    holds the image side's input: RGB-D pixels, or the view CNN's features (``run.image == "cnn"``)."""
    cap_cfg = run.captions
    house, node, view = sample_views(houses, ids, run.views_per_viewpoint, seed)
    if run.image == "cnn":
        facts, image = _cnn_views(houses, house, node, view, run, progress)
    else:
        v = render_views(houses, house, node, view, run.render, progress=progress)
        facts = cap_lib.view_facts(v, np.asarray(houses.obj_class)[house], np.asarray(houses.obj_colour)[house],
                                   cap_cfg)
        image = np.concatenate([v.rgb, v.depth[..., None]], -1).astype(np.float16)
    texts = cap_lib.captions(facts, seed, cap_cfg)
    toks, _ = vocab.encode([t for row in texts for t in row], name="captions")
    canon_text = [cap_lib.canonical_caption(f, cap_cfg) for f in facts]
    canon, _ = vocab.encode(canon_text, name="canonical captions")
    ids_of: dict = {}  # content id: equal canonical captions <=> equal id (what retrieval counts as a hit)
    content = np.array([ids_of.setdefault(t, len(ids_of)) for t in canon_text], np.int32)
    pairs = Pairs(pixels=image, tokens=toks.reshape(len(facts), cap_cfg.variants, -1), canonical=canon,
                  content=content, house=house, node=node, view=view)
    return pairs, facts


# ----------------------------------------------------------------------------- training


@struct.dataclass
class TrainState:
    params: Any
    opt_state: Any
    key: jax.Array
    step: jax.Array


def make_optimizer(run: ClipRunConfig) -> optax.GradientTransformation:
    sched = optax.warmup_cosine_decay_schedule(0.0, run.lr, max(run.warmup, 1), max(run.steps, run.warmup + 1),
                                               end_value=run.lr * 0.05)
    return optax.chain(optax.clip_by_global_norm(1.0), optax.adamw(sched, weight_decay=run.weight_decay))


def make_fns(mcfg: clip_lib.ClipConfig, run: ClipRunConfig, example: Pairs):
    """(init(keys [S]) -> TrainState [S], chunk(states [S], pairs) -> (states, losses [S, log_every])), jitted and
    vmapped over seeds. Cached per (configs, image / token shapes): every caller gets the same jitted functions, so
    they compile once per shape."""
    return _make_fns(mcfg, run, tuple(example.pixels.shape[1:]), int(example.tokens.shape[-1]))


@functools.lru_cache(maxsize=8)
def _make_fns(mcfg: clip_lib.ClipConfig, run: ClipRunConfig, image_shape: tuple, max_len: int):
    model = clip_lib.DualEncoder(mcfg)
    tx = make_optimizer(run)

    def init(key):
        k_init, k_run = jax.random.split(key)
        params = model.init(k_init, jnp.zeros((2,) + image_shape, jnp.float32), jnp.ones((2, max_len), jnp.int32))
        params = params["params"]
        return TrainState(params, tx.init(params), k_run, jnp.zeros((), jnp.int32))

    def loss_fn(params, pixels, tokens, same):
        zi, zt, scale = model.apply({"params": params}, pixels, tokens)
        return clip_lib.info_nce(zi, zt, scale, same)

    def step(state: TrainState, pairs: Pairs):
        key, kb, kv = jax.random.split(state.key, 3)
        n, k = pairs.tokens.shape[:2]
        idx = jax.random.randint(kb, (run.batch,), 0, n)
        var = jax.random.randint(kv, (run.batch,), 0, k)
        c = pairs.content[idx]
        loss, grads = jax.value_and_grad(loss_fn)(state.params, pairs.pixels[idx], pairs.tokens[idx, var],
                                                  c[:, None] == c[None, :])
        updates, opt_state = tx.update(grads, state.opt_state, state.params)
        params = optax.apply_updates(state.params, updates)
        return TrainState(params, opt_state, key, state.step + 1), loss

    def chunk_one(state, pairs):
        return jax.lax.scan(lambda s, _: step(s, pairs), state, None, length=run.log_every)

    chunk = jax.jit(jax.vmap(chunk_one, in_axes=(0, None)))
    return jax.jit(jax.vmap(init)), chunk


def seed_keys(run: ClipRunConfig) -> jax.Array:
    return jnp.stack([jax.random.PRNGKey(run.seed + s) for s in range(run.seeds)])


def train(run: ClipRunConfig, pairs: Pairs, workdir=None, progress: bool = True, vocab=None, log=print):
    """Train ``run.seeds`` encoders on ``pairs``. Returns (ClipConfig, TrainState stacked over seeds, loss curve
    [S, steps] NumPy). With ``workdir``: checkpoints every ``checkpoint_every`` steps and at the end, and writes the
    run config and vocabulary beside them."""
    n_vocab = len(vocab) if vocab is not None else int(np.max(pairs.tokens)) + 1
    mcfg = run.model(n_vocab, int(pairs.tokens.shape[-1]))
    init, chunk = make_fns(mcfg, run, pairs)
    dev = jax.tree_util.tree_map(jnp.asarray, pairs)
    state = init(seed_keys(run))
    ck = None
    if workdir is not None:
        workdir = fileio.make_dirs(workdir, "clip run folder")
        fileio.write_json(Path(workdir) / RUN_FILE, {"run": run.to_dict(), "model": mcfg.to_dict()},
                          "clip run config", indent=1)
        if vocab is not None:
            vocab.save(Path(workdir) / VOCAB_FILE)
        ck = ckpt_lib.Checkpoints(workdir)
    losses = []
    n_chunks = math.ceil(run.steps / run.log_every)
    bar = tqdm(range(n_chunks), desc=f"pretrain {run.name} ({run.seeds} seeds)", unit="chunk", disable=not progress)
    for c in bar:
        state, loss = chunk(state, dev)
        loss = np.asarray(loss)
        if not np.all(np.isfinite(loss)):
            raise FloatingPointError(f"pretrain_clip: non-finite InfoNCE loss at chunk {c} (steps "
                                     f"{c * run.log_every}..{(c + 1) * run.log_every})")
        losses.append(loss)
        bar.set_postfix(loss=f"{loss[:, -1].mean():.3f}")
        done = (c + 1) * run.log_every
        if ck is not None and (done % run.checkpoint_every < run.log_every or c == n_chunks - 1):
            ck.save("latest", state, {"iteration": done, "loss": float(loss[:, -1].mean())})
    if ck is not None:
        ck.close()
    return mcfg, state, np.concatenate(losses, 1)


def seed_params(state: TrainState, s: int):
    return jax.tree_util.tree_map(lambda x: x[s], state.params)


# ----------------------------------------------------------------------------- evaluation


def _apply(mcfg):
    model = clip_lib.DualEncoder(mcfg)
    img = jax.jit(lambda p, x: model.apply({"params": p}, x, method="encode_image"))
    txt = jax.jit(lambda p, t: model.apply({"params": p}, t, method="encode_text"))
    return img, txt


def _chunked(fn, params, x, chunk: int = 512):
    n = x.shape[0]
    m = min(chunk, n)
    out = []
    for st in range(0, n, m):
        sl = np.arange(st, st + m).clip(max=n - 1)
        out.append(np.asarray(fn(params, jnp.asarray(x[sl])))[: min(m, n - st)])
    return np.concatenate(out)


def topk_hits(sim, match, ks=(1, 5)):
    """sim [Q, N] scores, match [Q, N] bool (correct items): {k: mean over queries of 'a correct item is among the
    top k'} and the same for uniform random ranking (chance: 1 - C(N - m, k) / C(N, k), m = correct items)."""
    order = np.argsort(-sim, 1, kind="stable")
    ranked = np.take_along_axis(match, order, 1)
    n = sim.shape[1]
    m = match.sum(1)
    out, chance = {}, {}
    for k in ks:
        out[k] = float(ranked[:, :k].any(1).mean())
        p_miss = np.ones(len(m))
        for j in range(k):
            p_miss *= np.clip((n - m - j) / (n - j), 0.0, 1.0)
        chance[k] = float((1.0 - p_miss).mean())
    return out, chance


def evaluate(mcfg, params, pairs: Pairs, facts, vocab, limit: int | None = None, seed: int = 0) -> dict:
    """Zero-shot metrics of one encoder on ``pairs`` (held-out houses): retrieval and classification, with
    chance levels. ``limit``: evaluate on that many views drawn at random (deterministic for ``seed``)."""
    n = len(facts)
    sel = np.arange(n)
    if limit is not None and limit < n:
        sel = np.sort(np.random.default_rng(seed).choice(n, limit, replace=False))
    img, txt = _apply(mcfg)
    zi = _chunked(img, params, np.asarray(pairs.pixels)[sel])
    zt = _chunked(txt, params, np.asarray(pairs.canonical)[sel])
    content = np.asarray(pairs.content)[sel]
    match = content[:, None] == content[None, :]
    sim = zt @ zi.T  # [text, view]
    t2v, t2v_c = topk_hits(sim, match)
    v2t, v2t_c = topk_hits(sim.T, match.T)
    out = {"views": int(len(sel)), "distinct_contents": int(len(np.unique(content))),
           "text_to_view": {"top1": t2v[1], "top5": t2v[5], "chance_top1": t2v_c[1], "chance_top5": t2v_c[5]},
           "view_to_text": {"top1": v2t[1], "top5": v2t[5], "chance_top1": v2t_c[1], "chance_top5": v2t_c[5]}}
    prompts = cap_lib.all_prompts()
    fs = [facts[i] for i in sel]
    # rooms: views whose facts name a room
    pt, _ = vocab.encode(prompts["room"], report=False)
    pr = np.asarray(txt(params, jnp.asarray(pt)))
    has = np.array([f.room >= 0 for f in fs])
    truth = np.array([f.room for f in fs])[has]
    pred = np.argmax(zi[has] @ pr.T, 1)
    freq = np.bincount(truth, minlength=C.NUM_ROOM_TYPES) / max(len(truth), 1)
    out["room"] = {"views": int(has.sum()), "accuracy": float((pred == truth).mean()) if has.any() else float("nan"),
                   "chance_uniform": 1.0 / C.NUM_ROOM_TYPES, "chance_majority": float(freq.max())}
    # objects: views showing at least one object; correct if the predicted class is visible
    po, _ = vocab.encode(prompts["object"], report=False)
    pe = np.asarray(txt(params, jnp.asarray(po)))
    has = np.array([len(f.objects) > 0 for f in fs])
    vis = [{o.cls for o in f.objects} for f, h in zip(fs, has) if h]
    pred = np.argmax(zi[has] @ pe.T, 1)
    counts = np.zeros(C.NUM_OBJECT_CLASSES)
    for s_ in vis:
        for c_ in s_:
            counts[c_] += 1
    best_const = counts.max() / max(len(vis), 1)  # always guessing the most often visible class
    # prompt ensemble (CLIP's recipe): a class's prompt embedding is the normalised mean over "a <colour> <class>"
    ens_text = [cap_lib.phrase(obj=o, colour=c) for o in range(C.NUM_OBJECT_CLASSES) for c in range(C.NUM_COLOURS)]
    pt_e, _ = vocab.encode(ens_text, report=False)
    pe_e = np.asarray(txt(params, jnp.asarray(pt_e))).reshape(C.NUM_OBJECT_CLASSES, C.NUM_COLOURS, -1).mean(1)
    pe_e = pe_e / np.linalg.norm(pe_e, axis=-1, keepdims=True)
    pred_e = np.argmax(zi[has] @ pe_e.T, 1)
    out["object"] = {"views": int(has.sum()),
                     "accuracy": float(np.mean([p in s_ for p, s_ in zip(pred, vis)])) if vis else float("nan"),
                     "accuracy_ensemble": float(np.mean([p in s_ for p, s_ in zip(pred_e, vis)])) if vis else
                     float("nan"),
                     "chance_uniform": float(np.mean([len(s_) / C.NUM_OBJECT_CLASSES for s_ in vis])) if vis else 0.0,
                     "chance_majority": float(best_const)}
    return out


# ----------------------------------------------------------------------------- the trained encoder in use


@dataclasses.dataclass(frozen=True)
class ClipEncoder:
    """One trained encoder: config, parameters (one seed) and the caption vocabulary its text side reads."""

    cfg: clip_lib.ClipConfig
    params: Any
    vocab: tok_lib.Vocab
    render: R.RenderConfig
    image: str = "pixels"  # ClipRunConfig.image: what ``image_fn`` reads (pixels, or view CNN features)

    @property
    def dim(self) -> int:
        return self.cfg.embed_dim

    def image_fn(self):
        """Jittable ``f(params, pixels [..., h, w, 4]) -> [..., D]`` (unit norm); with ``image == "cnn"`` it reads
        view CNN features ``[..., F]`` instead of pixels."""
        model = clip_lib.DualEncoder(self.cfg)
        return lambda p, x: model.apply({"params": p}, x, method="encode_image")

    def text_fn(self):
        """Jittable ``f(params, tokens [..., L]) -> [..., D]`` (caption-vocabulary tokens, 0 = padding)."""
        model = clip_lib.DualEncoder(self.cfg)
        return lambda p, t: model.apply({"params": p}, t, method="encode_text")

    def tokens(self, texts: Sequence[str]) -> np.ndarray:
        """Strings -> caption-vocabulary tokens ``[N, L]`` (unknown words -> <unk>, reported once)."""
        return self.vocab.encode(list(texts), name="clip text", report=False)[0]

    def embed_text(self, texts: Sequence[str]) -> jax.Array:
        """Strings -> ``[N, D]`` unit-norm embeddings."""
        return jax.jit(self.text_fn())(self.params, jnp.asarray(self.tokens(texts)))

    def embed_tokens(self, tokens) -> jax.Array:
        """Caption-vocabulary tokens ``[..., L]`` -> ``[..., D]``. Jittable (call it inside your jit)."""
        return self.text_fn()(self.params, tokens)

    def translate(self, src: tok_lib.Vocab) -> np.ndarray:
        """``[len(src)]`` int32: the encoder's id of each word of vocabulary ``src`` (<unk> where it has none;
        <pad>, <eos> kept). Gather a dataset's instruction tokens through it, then cut to ``cfg.max_len``."""
        return np.array([self.vocab.index.get(w, tok_lib.UNK_ID) for w in src.words], np.int32)

    def view_table(self, houses: Houses, pixels=None, chunk: int = 1024, progress: bool = False) -> np.ndarray:
        """``[H, V, 36, D]`` float32 unit-norm embeddings of every panorama view of every viewpoint (padded
        viewpoints zero). ``pixels``: a ``World.pixels`` table ``[H, V, 36, h, w, 4]`` to reuse (rendered at
        ``self.render`` otherwise); for ``image == "cnn"`` encoders, the ``features="cnn"`` table ``[H, V, 36, F]``
        of these houses (computed with the bundled view CNN otherwise)."""
        return view_tables([self], houses, pixels, chunk, progress)[0]


def view_tables(encoders: Sequence[ClipEncoder], houses: Houses, pixels=None, chunk: int = 1024,
                progress: bool = False) -> np.ndarray:
    """``[S, H, V, 36, D]``: ``ClipEncoder.view_table`` of several encoders (e.g. every seed of a run), rendering each
    view once. The encoders must share one render config (and image input)."""
    if not encoders:
        raise ValueError("view_tables: no encoders")
    cfgs = {(e.render, e.image) for e in encoders}
    if len(cfgs) != 1:
        raise ValueError(f"view_tables: the encoders were trained at different render configs / image inputs "
                         f"{sorted(map(str, cfgs))}")
    if encoders[0].image == "cnn":
        return _feature_view_tables(encoders, houses, pixels, chunk, progress)
    render = encoders[0].render
    vm = np.asarray(houses.vp_mask)
    hv = np.argwhere(vm)
    hh = np.repeat(hv[:, 0], C.NUM_VIEWS).astype(np.int32)
    nn = np.repeat(hv[:, 1], C.NUM_VIEWS).astype(np.int32)
    kk = np.tile(np.arange(C.NUM_VIEWS, dtype=np.int32), len(hv))
    fns = [jax.jit(e.image_fn()) for e in encoders]
    scene, vp = R.scene_of(houses), jnp.asarray(houses.vp_pos)
    out = np.zeros((len(encoders),) + vm.shape + (C.NUM_VIEWS, encoders[0].dim), np.float32)
    n = len(hh)
    m = min(chunk, max(n, 1))
    for st in tqdm(range(0, n, m), desc="clip view table", unit="chunk", leave=False, disable=not progress):
        sl = np.arange(st, st + m).clip(max=n - 1)
        if pixels is not None:
            pix = jnp.asarray(pixels)[hh[sl], nn[sl], kk[sl]]
        else:
            v = _render_chunk(scene, vp, jnp.asarray(hh[sl]), jnp.asarray(nn[sl]), jnp.asarray(kk[sl]), render)
            pix = jnp.concatenate([v.rgb, v.depth[..., None]], -1)
        k = slice(st, min(st + m, n))
        for i, (e, f) in enumerate(zip(encoders, fns)):
            out[i, hh[k], nn[k], kk[k]] = np.asarray(f(e.params, pix))[: k.stop - k.start]
    return out


def _feature_view_tables(encoders, houses: Houses, features, chunk: int, progress: bool) -> np.ndarray:
    """``view_tables`` of encoders reading view CNN features: ``features`` [H, V, 36, F] (the houses' ``cnn`` table;
    computed with the bundled CNN when None) through each encoder's image side."""
    if features is None:
        features = cnn_lib.table_for(houses, progress=progress)
    features = np.asarray(features)
    vm = np.asarray(houses.vp_mask)
    if features.shape[:3] != vm.shape + (C.NUM_VIEWS,):
        raise ValueError(f"view_tables: a features table {features.shape} does not match the houses {vm.shape}")
    flat = features.reshape(-1, features.shape[-1])
    fns = [jax.jit(e.image_fn()) for e in encoders]
    out = np.zeros((len(encoders), flat.shape[0], encoders[0].dim), np.float32)
    for i, (e, f) in enumerate(zip(encoders, fns)):
        out[i] = _chunked(f, e.params, flat, chunk)
    out = out.reshape((len(encoders),) + vm.shape + (C.NUM_VIEWS, -1))
    out[:, ~vm] = 0.0  # padded viewpoints: zero, as the pixel path leaves them
    return out


def run_config(workdir) -> ClipRunConfig:
    """The run config of a pretraining run folder (its ``clip_run.json``), without restoring a checkpoint."""
    path = Path(workdir) / RUN_FILE
    meta = fileio.read_json(path, "clip run config", error=ckpt_lib.CheckpointError)
    return ClipRunConfig.from_dict(meta["run"], str(path))


def restore_run(workdir):
    """(run config, model config, vocabulary, TrainState with the seed axis, checkpoint meta) of a run folder's
    newest verified checkpoint."""
    workdir = Path(workdir)
    meta = fileio.read_json(workdir / RUN_FILE, "clip run config", error=ckpt_lib.CheckpointError)
    run = ClipRunConfig.from_dict(meta["run"], str(workdir / RUN_FILE))
    mcfg = clip_lib.ClipConfig.from_dict(meta["model"], str(workdir / RUN_FILE))
    vocab = ckpt_lib.load_vocab(workdir)
    example = Pairs(pixels=np.zeros((2, run.resolution, run.resolution, 4), np.float16),
                    tokens=np.zeros((2, 1, mcfg.max_len), np.int32), canonical=None, content=None, house=None,
                    node=None, view=None)
    init, _ = make_fns(mcfg, run, example)
    state, meta = ckpt_lib.Checkpoints(workdir).restore("latest", jax.eval_shape(init, seed_keys(run)))
    return run, mcfg, vocab, state, meta


def load_encoders(workdir) -> list[ClipEncoder]:
    """Every seed's encoder of a pretraining run folder (its newest verified checkpoint), in seed order."""
    run, mcfg, vocab, state, _ = restore_run(workdir)
    return [ClipEncoder(mcfg, seed_params(state, s), vocab, run.render, run.image) for s in range(run.seeds)]


def load_encoder(workdir, seed_index: int = 0) -> ClipEncoder:
    """The encoder of seed ``seed_index`` from a pretraining run folder (its newest verified checkpoint)."""
    run, mcfg, vocab, state, _ = restore_run(workdir)
    if not 0 <= seed_index < run.seeds:
        raise ValueError(f"{workdir}: seed_index {seed_index} out of range (the run trained {run.seeds} seeds)")
    return ClipEncoder(mcfg, seed_params(state, seed_index), vocab, run.render, run.image)


def cached_view_tables(workdir, houses: Houses, tag: str, progress: bool = True) -> np.ndarray:
    """``view_tables(load_encoders(workdir), houses)`` stored under ``workdir/tables/<tag>-<hash>-step<it>.npz``
    (float16; the hash covers the houses' viewpoints and floor plans, the step the checkpoint), so a run's tables
    for a dataset are rendered and embedded once. Returns float32 ``[S, H, V, 36, D]``."""
    run, mcfg, vocab, state, meta = restore_run(workdir)
    fp = pre_lib.house_fingerprints(houses)
    key = hashlib.sha256(("|".join(fp) + str(np.asarray(houses.vp_mask).shape)).encode()).hexdigest()[:12]
    path = Path(workdir) / "tables" / f"{tag}-{key}-step{int(meta['iteration'])}.npz"
    if path.exists():
        with np.load(path) as z:
            return z["tables"].astype(np.float32)
    encs = [ClipEncoder(mcfg, seed_params(state, s), vocab, run.render, run.image) for s in range(run.seeds)]
    tables = view_tables(encs, houses, progress=progress).astype(np.float16)
    fileio.save_npz(path, {"tables": tables}, "clip view tables")
    return tables.astype(np.float32)  # the stored values: a cache hit returns the same array
