"""Augmented training data (Speaker-Follower, Fried et al. 2018; EnvDrop, Tan et al. 2019).

    eps = sample_paths(data, n, rng)                          new shortest paths in the train houses
    texts, drop = label(speaker_run, data, eps, envdrop=0.4)  the neural speaker describes them
    write_aug("R2R_aug.json", data, eps, texts, drop)         an R2R task file (one instruction per path)
    python -m experiments.train --config follower aug_tasks=R2R_aug.json          trains on train + augmented

``sample_paths``: start-goal pairs of the train split's houses, not used by the train or val_seen splits, drawn so
that the joint distribution of (hops, distance in 1 m bins) and the share of each house follow the train split's;
the path is the geodesic shortest path (``graph.shortest_path``), the heading drawn from the train headings.

Environmental dropout (EnvDrop): one mask over the F feature channels per augmented instruction, the same for every
view of every viewpoint of its house: ``keep ~ Bernoulli(1 - rate)``, ``mask = keep / (1 - rate)``, from
``fold_in(PRNGKey(ENVDROP_KEY), seed)`` (``envdrop_mask``). The speaker describes the path through the masked
features (a "new environment"), and the follower trains on that entry through the same mask
(``FeatureDropPolicy``): the task file stores ``"feature_dropout": {"rate": r, "seed": s}`` per entry, so the mask
is recomputed wherever the file is read.

Training (``vlnjax.train.train``): ``train_arrays(cfg, data)`` appends the rows of ``cfg.aug_tasks`` to the train
split's (``AugArrays``, the train rows first); ``draw_batch`` draws iteration i's batch as a pure function of (seed,
i): during the first ``cfg.aug_pretrain`` iterations every row from the augmented data, then ``round(aug_ratio * B)``
augmented rows and the rest from the train split (each from its own epoch-wise permutation; with no aug rows drawn
the train rows are exactly those of a plain run).
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from pathlib import Path
from typing import Any

import flax.struct as struct
import jax
import jax.numpy as jnp
import numpy as np

from vlnjax import fileio
from vlnjax.env import api, r2r
from vlnjax.env.world import dataset as dataset_lib
from vlnjax.env.world import graph
from vlnjax.env.world.types import Episodes, take, to_numpy
from vlnjax.train import configs as configs_lib
from vlnjax.train import data as data_lib

ENVDROP_KEY = 25
FIELD = "feature_dropout"
DIST_BIN = 1.0  # metres: the distance bins of the matched (hops, distance) distribution


# ----------------------------------------------------------------------------- sampling paths


def _pairs_used(*episodes) -> set:
    return {(int(h), int(a), int(b)) for ep in episodes for h, a, b in zip(ep.house, ep.start, ep.goal)}


def sample_paths(data: data_lib.NavData, n: int, rng: np.random.Generator, first_path_id: int | None = None,
                 exclude_splits=("train", "val_seen")) -> Episodes:
    """``n`` new shortest-path episodes in the houses of the train split (see the module docstring)."""
    if not isinstance(n, int) or n < 1:
        raise ValueError(f"sample_paths: n must be a positive int, got {n!r}")
    tr = to_numpy(data.split("train").tasks.episodes)
    hs = to_numpy(data.houses)
    hops_tr = np.asarray(tr.path_len) - 1
    key_tr = list(zip(hops_tr.tolist(), np.floor(np.asarray(tr.distance) / DIST_BIN).astype(int).tolist()))
    p_key = {k: c / len(key_tr) for k, c in Counter(key_tr).items()}
    exclude = _pairs_used(*(to_numpy(data.split(s).tasks.episodes) for s in exclude_splits if s in data.splits))
    houses, counts = np.unique(np.asarray(tr.house), return_counts=True)
    quota = np.floor(n * counts / counts.sum()).astype(int)
    quota[np.argsort(-(n * counts / counts.sum() - quota), kind="stable")[: n - quota.sum()]] += 1
    width = int(np.asarray(tr.path).shape[1])
    rows = []
    for h, q in zip(houses.tolist(), quota.tolist()):
        if q == 0:
            continue
        d, nh = hs.dist[h], hs.next_hop[h]
        hops = dataset_lib.hop_counts(nh)
        real = hs.vp_mask[h]
        a_idx, b_idx = np.nonzero(real[:, None] & real[None, :] & (hops > 0) & (hops < width))
        keys = list(zip(hops[a_idx, b_idx].tolist(), np.floor(d[a_idx, b_idx] / DIST_BIN).astype(int).tolist()))
        ok = np.array([k in p_key and (h, int(a), int(b)) not in exclude for k, a, b in zip(keys, a_idx, b_idx)],
                      bool)
        if ok.sum() < q:
            raise ValueError(f"sample_paths: house {data.scans.scans[h]} has {int(ok.sum())} unused start-goal pairs "
                             f"with a (hops, distance) of the train split, {q} wanted; ask for fewer paths")
        sel = np.nonzero(ok)[0]
        per_key = Counter(keys[i] for i in sel)
        w = np.array([p_key[keys[i]] / per_key[keys[i]] for i in sel])
        for i in rng.choice(sel, size=q, replace=False, p=w / w.sum()):
            a, b = int(a_idx[i]), int(b_idx[i])
            rows.append((h, a, b, graph.shortest_path(nh, a, b), float(d[a, b])))
    rows = [rows[i] for i in rng.permutation(len(rows))]
    path = np.zeros((len(rows), width), np.int32)
    for i, r in enumerate(rows):
        path[i, : len(r[3])] = r[3]
        path[i, len(r[3]):] = r[2]
    if first_path_id is None:
        first_path_id = 1 + max(int(np.asarray(s.tasks.episodes.path_id).max()) for s in data.splits.values())
    return Episodes(
        house=np.array([r[0] for r in rows], np.int32), start=np.array([r[1] for r in rows], np.int32),
        goal=np.array([r[2] for r in rows], np.int32), path=path,
        path_len=np.array([len(r[3]) for r in rows], np.int32),
        heading=rng.choice(np.asarray(tr.heading, np.float32), len(rows)).astype(np.float32),
        distance=np.array([r[4] for r in rows], np.float32),
        path_id=np.arange(first_path_id, first_path_id + len(rows), dtype=np.int32))


def path_stats(episodes: Episodes) -> dict:
    """Hops and metres of episodes (mean, min, max) and the hop histogram."""
    hops = np.asarray(episodes.path_len) - 1
    dist = np.asarray(episodes.distance, np.float64)
    return {"paths": int(len(hops)), "hops_mean": float(hops.mean()), "hops_min": int(hops.min()),
            "hops_max": int(hops.max()), "metres_mean": float(dist.mean()), "metres_min": float(dist.min()),
            "metres_max": float(dist.max()),
            "hop_share": {int(k): float(v) / len(hops) for k, v in sorted(Counter(hops.tolist()).items())}}


# ----------------------------------------------------------------------------- environmental dropout


def envdrop_mask(seed, rate, dim: int):
    """[M, dim] float32 channel masks of seeds [M] int and rates [M] float (seed < 0: all ones). Jittable."""
    seed, rate = jnp.asarray(seed, jnp.int32), jnp.asarray(rate, jnp.float32)

    def one(s, r):
        keep = jax.random.bernoulli(jax.random.fold_in(jax.random.PRNGKey(ENVDROP_KEY), s), 1.0 - r, (dim,))
        return jnp.where(s >= 0, keep.astype(jnp.float32) / jnp.maximum(1.0 - r, 1e-6), 1.0)

    return jax.vmap(one)(seed, rate)


def mask_observation(obs: api.Observation, mask) -> api.Observation:
    """``obs`` with every visual feature field multiplied by ``mask [B, F]`` (None: unchanged)."""
    if mask is None:
        return obs
    out = {}
    for name, lead in (("cand_feat", 1), ("pano_feat", 1), ("view_feat", 0)):
        x = getattr(obs, name)
        if x is not None:
            m = mask.reshape(mask.shape[:1] + (1,) * lead + mask.shape[1:])
            out[name] = (x * m.astype(x.dtype)).astype(x.dtype)
    return obs.replace(**out)


@dataclasses.dataclass(frozen=True)
class FeatureDropPolicy:
    """Wraps a policy so that it sees every observation through ``instruction.feature_mask`` (per episode)."""

    inner: Any

    @property
    def privileged(self) -> bool:
        return self.inner.privileged

    def init(self, params, key, instruction, obs):
        m = instruction.feature_mask
        ctx, carry = self.inner.init(params, key, instruction, mask_observation(obs, m))
        return (ctx, m), carry

    def act(self, params, context, carry, obs, key):
        ctx, m = context
        return self.inner.act(params, ctx, carry, mask_observation(obs, m), key)

    def commit(self, params, context, carry, obs, action):
        ctx, m = context
        return self.inner.commit(params, ctx, carry, mask_observation(obs, m), action)


def wrap_policy(cfg, policy):
    """The training policy of a config: ``FeatureDropPolicy(policy)`` when it trains on augmented data."""
    return FeatureDropPolicy(policy) if cfg.aug_tasks else policy


# ----------------------------------------------------------------------------- labelling and files


def label(model, params, env, world, data: data_lib.NavData, episodes: Episodes, *, envdrop: float = 0.0,
          sample: bool = False, temperature: float = 1.0, seed: int = 0, batch_size: int = 256, progress=None):
    """The neural speaker's instructions for ``episodes`` (one per path; ``params`` of one speaker, leading seed
    axis of 1) and the per-path ``feature_dropout`` dicts (None without environmental dropout)."""
    from vlnjax.train import neural_speaker  # the speaker's walk and decoding

    if not 0.0 <= envdrop < 1.0:
        raise ValueError(f"environmental dropout rate must be in [0, 1), got {envdrop!r}")
    n = int(np.asarray(episodes.house).shape[0])
    drop, fmask = None, None
    if envdrop > 0:
        if data.features is None:
            raise ValueError("environmental dropout masks visual feature channels; these data have no visual features")
        seeds = np.random.default_rng(np.random.SeedSequence((seed, 25))).integers(0, 2**31 - 1, n).astype(np.int32)
        drop = [{"rate": float(envdrop), "seed": int(s)} for s in seeds]
        fmask = np.asarray(envdrop_mask(seeds, np.full(n, envdrop, np.float32), data.feature_dim))
    texts = neural_speaker.describe(model, params, env, world, episodes, data.vocab, batch_size, seeds=(seed,),
                                    sample=sample, temperature=temperature, feature_mask=fmask, progress=progress)[0]
    return texts, drop


def write_aug(path, data: data_lib.NavData, episodes: Episodes, texts, feature_dropout=None) -> list:
    """An R2R task file of augmented paths, one instruction each (``feature_dropout`` dicts per entry or None)."""
    extra = None if feature_dropout is None else [{FIELD: d} for d in feature_dropout]
    return r2r.write_tasks(path, episodes, data.scans, [[t] for t in texts], extra=extra)


@dataclasses.dataclass
class AugRows:
    """The instruction-level rows of one augmented task file (host)."""

    file: str
    episodes: Episodes  # [N]
    tokens: np.ndarray  # [N, L]
    feature_seed: np.ndarray  # [N] int32, -1 = no mask
    feature_rate: np.ndarray  # [N] float32


def load_rows(path, data: data_lib.NavData) -> AugRows:
    """Read an augmented task file against the data's houses and vocabulary: every scan / viewpoint id and path
    edge is checked (``r2r.load_tasks``), paths need a goal, ``feature_dropout`` fields are validated."""
    path = Path(path)
    tasks = r2r.load_tasks(path, data.houses, data.scans, split=f"aug:{path.name}")
    if not np.asarray(tasks.goal_known).all():
        i = int(np.argmin(np.asarray(tasks.goal_known)))
        raise r2r.R2RFormatError(f"{path}: entry {i} (path_id {tasks.path_ids[i]}): an augmented path needs its whole "
                                 f"'path' (start to goal) and 'distance' to train on")
    raw = fileio.read_json(path, "augmented task file", error=r2r.R2RFormatError)
    seeds, rates = [], []
    for i, item in enumerate(raw):
        d = item.get(FIELD)
        if d is None:
            s, r = -1, 0.0
        else:
            where = f"{path}: entry {i} (path_id {item.get('path_id')}): field {FIELD!r}"
            if not isinstance(d, dict) or not isinstance(d.get("seed"), int) or isinstance(d.get("seed"), bool) \
                    or not 0 <= d["seed"] < 2**31 or not isinstance(d.get("rate"), (int, float)) \
                    or not 0.0 <= float(d["rate"]) < 1.0:
                raise r2r.R2RFormatError(f"{where}: expected {{\"rate\": number in [0, 1), \"seed\": int in "
                                         f"[0, 2^31)}}, got {d!r}")
            s, r = int(d["seed"]), float(d["rate"])
        seeds += [s] * len(item["instructions"])
        rates += [r] * len(item["instructions"])
    if any(s >= 0 for s in seeds) and data.features is None:
        raise r2r.R2RFormatError(f"{path}: entries with {FIELD!r} mask visual feature channels, but these data have no "
                                 f"visual features")
    eps, _, texts, _ = tasks.per_instruction()
    tokens, _ = data.vocab.encode(texts, name=str(path))
    return AugRows(str(path), eps, tokens, np.asarray(seeds, np.int32), np.asarray(rates, np.float32))


@struct.dataclass
class AugArrays(data_lib.SplitArrays):
    """The train split's rows followed by the augmented rows (device); ``num_base`` (static) train rows first."""

    feature_seed: Any = None  # [M] int32, -1 = no mask (every train row)
    feature_rate: Any = None  # [M] float32
    num_base: int = struct.field(pytree_node=False, default=0)
    has_dropout: bool = struct.field(pytree_node=False, default=False)


def _pad_path(ep: Episodes, width: int) -> Episodes:
    p = np.asarray(ep.path)
    if p.shape[1] < width:
        p = np.concatenate([p, np.repeat(p[:, -1:], width - p.shape[1], 1)], 1)
    return ep.replace(path=p.astype(np.int32))


def train_arrays(cfg, data: data_lib.NavData):
    """What a config trains on: the train split's rows, plus the rows of ``cfg.aug_tasks`` (``AugArrays``)."""
    base = data.arrays(cfg.train_split, cfg.blank_language)
    if not cfg.aug_tasks:
        return base
    rows = [load_rows(f, data) for f in cfg.aug_tasks]
    n_aug = sum(len(r.tokens) for r in rows)
    aug_batch = int(round(cfg.aug_ratio * cfg.batch_size))
    if cfg.aug_pretrain and n_aug < cfg.batch_size or n_aug < aug_batch:
        raise configs_lib.ConfigError(f"aug_tasks {list(cfg.aug_tasks)} hold {n_aug} instructions, fewer than a batch "
                                      f"needs (batch_size={cfg.batch_size}, aug_ratio={cfg.aug_ratio})")
    host = data.split(cfg.train_split)
    eps = [to_numpy(host.episodes)] + [r.episodes for r in rows]
    width = max(int(np.asarray(e.path).shape[1]) for e in eps)
    eps = [_pad_path(e, width) for e in eps]
    ep = jax.tree_util.tree_map(lambda *xs: np.concatenate(xs, 0), *eps)
    aug_tok = np.concatenate([r.tokens for r in rows])
    if cfg.blank_language:
        aug_tok = data_lib.blank_tokens(aug_tok)
    # one token width: the train rows' (data.token_len) or, if longer, the augmented rows' longest rounded up to 8
    longest = int((aug_tok != 0).sum(1).max(initial=0))
    width = min(data.max_len, max(int(base.tokens.shape[1]), -(-longest // 8) * 8))
    base_tok = np.asarray(data.split(cfg.train_split).tokens)
    base_tok = data_lib.blank_tokens(base_tok) if cfg.blank_language else base_tok
    tokens = np.concatenate([base_tok[:, :width], aug_tok[:, :width]], 0)
    m0 = base.size
    seed = np.concatenate([np.full(m0, -1, np.int32)] + [r.feature_seed for r in rows])
    rate = np.concatenate([np.zeros(m0, np.float32)] + [r.feature_rate for r in rows])
    known = np.ones(len(tokens), bool)
    return AugArrays(episodes=jax.tree_util.tree_map(jnp.asarray, ep), tokens=jnp.asarray(tokens, jnp.int32),
                     goal_known=jnp.asarray(known), feature_seed=jnp.asarray(seed), feature_rate=jnp.asarray(rate),
                     num_base=m0, has_dropout=bool((seed >= 0).any()))


def draw_batch(cfg, key, it, arrays: AugArrays, feature_dim: int):
    """Iteration ``it``'s (episodes [B], instruction) from an ``AugArrays`` (see the module docstring)."""
    b, n0 = cfg.batch_size, arrays.num_base
    na = arrays.size - n0
    n_aug = int(round(cfg.aug_ratio * b))
    it = jnp.asarray(it, jnp.int32)
    j = jnp.maximum(it - cfg.aug_pretrain, 0)
    parts = []
    if b - n_aug > 0:
        parts.append(data_lib.batch_indices(jax.random.fold_in(key, 1), j, n0, b - n_aug))
    if n_aug > 0:
        parts.append(n0 + data_lib.batch_indices(jax.random.fold_in(key, 3), j, na, n_aug))
    idx = jnp.concatenate(parts)
    if cfg.aug_pretrain:
        pre = n0 + data_lib.batch_indices(jax.random.fold_in(key, 4), it, na, b)
        idx = jnp.where(it < cfg.aug_pretrain, pre, idx)
    ep, tok = take(arrays.episodes, idx), arrays.tokens[idx]
    mask = envdrop_mask(arrays.feature_seed[idx], arrays.feature_rate[idx], feature_dim) if arrays.has_dropout \
        else None
    return ep, api.Instruction(tokens=tok, feature_mask=mask)
