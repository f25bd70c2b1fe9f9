"""Synthetic R2R-like benchmarks: named configs, seen/unseen splits, episodes, statistics, disk cache.

Splits follow R2R: ``train`` and ``val_seen`` episodes live in the training houses (val_seen uses
start-goal pairs not in train), ``val_unseen`` and ``test`` in held-out houses. The reference path
of an episode is the geodesic shortest path. Everything is deterministic for ``config.seed``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
import zipfile
from pathlib import Path

import numpy as np
from tqdm import tqdm

from vlnjax import fileio
from vlnjax.fileio import default_cache_dir  # noqa: F401  (dataset.default_cache_dir)
from vlnjax.env import constants as C
from vlnjax.env.language import lexicon as language
from vlnjax.env.language import speaker as speaker_lib
from vlnjax.env.language import tokenizer as tok_lib
from vlnjax.env.perception import cnn_features as cnn_lib
from vlnjax.env.perception import features as feat_lib
from vlnjax.env.world import graph
from vlnjax.env.world import house as house_lib
from vlnjax.env.world.types import Episodes, Houses

SPLITS = ("train", "val_seen", "val_unseen", "test")
FEATURE_KINDS = ("semantic", "cnn")
CACHE_VERSION = "2"  # bump when generation changes so stale caches are not reused


@dataclasses.dataclass(frozen=True)
class DatasetConfig:
    name: str = "custom"
    seed: int = 0
    train_houses: int = 20
    unseen_houses: int = 5  # val_unseen
    test_houses: int = 5
    train_episodes: int = 2000  # paths; R2R has 3 instructions per path
    val_seen_episodes: int = 200
    val_unseen_episodes: int = 300
    test_episodes: int = 300
    min_hops: int = 4
    max_hops: int = 7
    min_dist: float = 5.0
    max_dist: float = 20.0
    length_tilt: float = 0.22  # per metre; sampling weight exp(-tilt * distance)
    house: house_lib.HouseConfig = house_lib.HouseConfig()
    appearance: str = "v1"  # "v1": walls coloured by room category (every earlier result); "v2": see world.appearance
    speaker: speaker_lib.SpeakerConfig = speaker_lib.SpeakerConfig()
    with_language: bool = True  # generate instructions (template speaker) and tokens
    with_features: bool = True  # precompute the [H, V, 36, F] view-feature table (perception)
    feature_dim: int = 512
    # the table's kind: "semantic" (a frozen random MLP of what the view shows, incl. the room category of its
    # walls; every earlier result) or "cnn" (rendered pixels through the view CNN pretrained on objects only)
    features: str = "semantic"
    cnn: cnn_lib.CnnConfig = cnn_lib.CnnConfig()  # the view CNN's recipe (part of the key only for features="cnn")

    def __post_init__(self):
        if self.appearance not in C.APPEARANCES:
            raise ValueError(f"DatasetConfig.appearance must be one of {list(C.APPEARANCES)}, got {self.appearance!r}")
        if self.features not in FEATURE_KINDS:
            raise ValueError(f"DatasetConfig.features must be one of {list(FEATURE_KINDS)}, got {self.features!r}")
        if self.features == "cnn" and self.feature_dim != self.cnn.feature_dim:
            raise ValueError(f"DatasetConfig.feature_dim={self.feature_dim} but the view CNN's features are "
                             f"{self.cnn.feature_dim}-d (cnn.feature_dim)")

    def key(self) -> str:
        d = dataclasses.asdict(self)
        if self.features != "cnn":
            d.pop("cnn")  # the CNN's recipe does not touch a semantic table (and old keys stay)
        blob = json.dumps(d, sort_keys=True, default=str) + CACHE_VERSION
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


CONFIGS = {
    "tiny": DatasetConfig(
        name="tiny", train_houses=3, unseen_houses=2, test_houses=1,
        train_episodes=48, val_seen_episodes=16, val_unseen_episodes=16, test_episodes=8,
    ),
    # The benchmarks: rooms known by their contents (appearance v2), view features from pixels through the view CNN
    # pretrained on objects only, and the grammar speaker (R2R-sized language); appearance="v1" / features="semantic"
    # / speaker=v1 (``with_speaker``) give back every earlier result. tiny keeps v1 (cheap; the tests' stored values).
    "small": DatasetConfig(name="small", appearance="v2", features="cnn", speaker=speaker_lib.SpeakerConfig(version="v2")),
    # R2R: 61 train / 11 val_unseen / 18 test scans; 14,025 / 1,020 / 2,349 / 4,173 instructions (x3 per path).
    "r2r": DatasetConfig(
        name="r2r", train_houses=61, unseen_houses=11, test_houses=18,
        train_episodes=4675, val_seen_episodes=340, val_unseen_episodes=783, test_episodes=1391,
        appearance="v2", features="cnn", speaker=speaker_lib.SpeakerConfig(version="v2"),
    ),
    "large": DatasetConfig(
        name="large", train_houses=1000, unseen_houses=50, test_houses=50,
        train_episodes=60000, val_seen_episodes=2000, val_unseen_episodes=3000, test_episodes=3000,
    ),
}


def get_config(name: str, **overrides) -> DatasetConfig:
    if name not in CONFIGS:
        raise ValueError(f"unknown dataset config {name!r}; choose one of {sorted(CONFIGS)}")
    return dataclasses.replace(CONFIGS[name], **overrides)


def record(cfg: DatasetConfig) -> dict:
    """What a result was measured on: the config's cache key and its benchmark options (a study citing another's
    rows compares the key with its own dataset's: ``experiments.tiers.citable``)."""
    return {"name": cfg.name, "key": cfg.key(), "appearance": cfg.appearance, "features": cfg.features,
            "speaker": cfg.speaker.version}


def with_speaker(cfg: DatasetConfig, version: str = "", noise: float = 0.0) -> DatasetConfig:
    """``cfg`` with its speaker's ``version`` ("v1" / "v2"; "" keeps the config's) and annotator-error rate
    ``noise`` (both ``noise_side`` and ``noise_landmark``; v2 only). Both are part of the cache key."""
    sp = cfg.speaker
    if version:
        if version not in speaker_lib.VERSIONS:
            raise ValueError(f"speaker={version!r} is not one of {list(speaker_lib.VERSIONS)}")
        sp = dataclasses.replace(sp, version=version)
    if noise:
        if sp.version != "v2":
            raise ValueError(f"speaker_noise={noise} needs the v2 speaker; dataset {cfg.name!r} speaks {sp.version}")
        sp = dataclasses.replace(sp, noise_side=noise, noise_landmark=noise)
    return dataclasses.replace(cfg, speaker=sp)


@dataclasses.dataclass
class Dataset:
    """Host-side container. ``houses`` stacks every house; ``house_split[h]`` says which split owns it."""

    config: DatasetConfig
    houses: Houses  # NumPy leaves
    house_split: np.ndarray  # [H] str: train / val_unseen / test
    splits: dict[str, Episodes]  # NumPy leaves
    instructions: dict[str, list[list[str]]] | None = None  # split -> N paths x 3 instructions
    tokens: dict[str, np.ndarray] | None = None  # split -> [N, 3, max_len] int32 (0 = <pad>)
    lengths: dict[str, np.ndarray] | None = None  # split -> [N, 3] int32
    vocab: tok_lib.Vocab | None = None  # built on train instructions only
    features: np.ndarray | None = None  # [H, V, 36, F] float16 view features (None: not computed)

    def split(self, name: str) -> Episodes:
        if name not in self.splits:
            raise KeyError(f"unknown split {name!r}; have {sorted(self.splits)}")
        return self.splits[name]

    def stats(self) -> dict:
        return dataset_stats(self.houses, self.splits)


# ----------------------------------------------------------------------------- episodes


def hop_counts(next_hop: np.ndarray) -> np.ndarray:
    """[V, V] number of edges on the next-hop (geodesic) path; -1 where unreachable."""
    v = next_hop.shape[0]
    tgt = np.broadcast_to(np.arange(v)[None, :], (v, v))
    cur = np.broadcast_to(np.arange(v)[:, None], (v, v)).copy()
    hops = np.zeros((v, v), np.int32)
    reach = next_hop >= 0
    for _ in range(v):
        moving = (cur != tgt) & reach
        if not moving.any():
            break
        cur = np.where(moving, next_hop[cur, tgt], cur)
        hops += moving
    return np.where(reach, hops, -1)


def sample_episodes(houses: Houses, house_ids: np.ndarray, n: int, rng: np.random.Generator,
                    cfg: DatasetConfig, exclude: set | None = None, first_path_id: int = 0) -> Episodes:
    """n episodes spread evenly over ``house_ids``; start-goal pairs unique and not in ``exclude``."""
    exclude = set() if exclude is None else exclude
    per_house = np.full(len(house_ids), n // len(house_ids))
    per_house[: n % len(house_ids)] += 1
    max_len = cfg.max_hops + 1
    rows = []
    for h, count in zip(house_ids, per_house):
        nh = houses.next_hop[h]
        d = houses.dist[h]
        hops = hop_counts(nh)
        ok = (hops >= cfg.min_hops) & (hops <= cfg.max_hops) & (d >= cfg.min_dist) & (d <= cfg.max_dist)
        ok &= houses.vp_mask[h][:, None] & houses.vp_mask[h][None, :]
        pairs = [(int(a), int(b)) for a, b in zip(*np.nonzero(ok)) if (int(h), int(a), int(b)) not in exclude]
        if len(pairs) < count:
            raise RuntimeError(f"house {h}: only {len(pairs)} start-goal pairs satisfy the hop/distance limits, need {count}")
        # Longer pairs are more numerous; tilt toward short ones so the mean lands near R2R's ~10 m.
        w = np.exp(-cfg.length_tilt * np.array([d[a, b] for a, b in pairs]))
        pick = rng.choice(len(pairs), size=count, replace=False, p=w / w.sum())
        for i in pick:
            a, b = pairs[i]
            rows.append((int(h), a, b, graph.shortest_path(nh, a, b), float(d[a, b])))
    order = rng.permutation(len(rows))
    rows = [rows[i] for i in order]
    path = np.zeros((len(rows), max_len), np.int32)
    for i, r in enumerate(rows):
        path[i, : len(r[3])] = r[3]
        path[i, len(r[3]):] = r[2]
    return Episodes(
        house=np.array([r[0] for r in rows], np.int32),
        start=np.array([r[1] for r in rows], np.int32),
        goal=np.array([r[2] for r in rows], np.int32),
        path=path,
        path_len=np.array([len(r[3]) for r in rows], np.int32),
        # On the 30-degree lattice, so low-level turns reach every edge (see house._prune_unreachable).
        heading=(rng.integers(0, 12, len(rows)) * (np.pi / 6)).astype(np.float32),
        distance=np.array([r[4] for r in rows], np.float32),
        path_id=np.arange(first_path_id, first_path_id + len(rows), dtype=np.int32),
    )


# ----------------------------------------------------------------------------- build / cache


HOUSE_SPLIT_CODE = {"train": 0, "val_unseen": 1, "test": 2}  # second element of a house's generator seed


def house_seeds(cfg: DatasetConfig) -> list[tuple[str, tuple[int, int, int]]]:
    """(owning split, generator seed) of every house of ``cfg``, in stacking order: seed ``(cfg.seed, code, i)``
    with ``code = HOUSE_SPLIT_CODE[split]`` (the pretraining split checks its seeds against these)."""
    counts = {"train": cfg.train_houses, "val_unseen": cfg.unseen_houses, "test": cfg.test_houses}
    return [(s, (cfg.seed, HOUSE_SPLIT_CODE[s], i)) for s, c in counts.items() for i in range(c)]


def _generate(cfg: DatasetConfig, progress: bool = False) -> Dataset:
    raws, owner = [], []
    it = house_seeds(cfg)
    if progress:

        it = tqdm(it, desc=f"houses ({cfg.name})", unit="house", leave=False)
    for s, seed in it:
        raws.append(house_lib.generate_house(seed, cfg.house, cfg.appearance))
        owner.append(s)
    houses = house_lib.pad_houses(raws)
    owner = np.array(owner)
    rng = np.random.default_rng(np.random.SeedSequence((cfg.seed, 99)))
    train_ids = np.nonzero(owner == "train")[0]
    splits = {}
    splits["train"] = sample_episodes(houses, train_ids, cfg.train_episodes, rng, cfg, first_path_id=0)
    used = {(int(h), int(a), int(b)) for h, a, b in zip(splits["train"].house, splits["train"].start, splits["train"].goal)}
    pid = cfg.train_episodes
    splits["val_seen"] = sample_episodes(houses, train_ids, cfg.val_seen_episodes, rng, cfg, exclude=used, first_path_id=pid)
    pid += cfg.val_seen_episodes
    splits["val_unseen"] = sample_episodes(houses, np.nonzero(owner == "val_unseen")[0], cfg.val_unseen_episodes, rng, cfg, first_path_id=pid)
    pid += cfg.val_unseen_episodes
    splits["test"] = sample_episodes(houses, np.nonzero(owner == "test")[0], cfg.test_episodes, rng, cfg, first_path_id=pid)
    ds = Dataset(config=cfg, houses=houses, house_split=owner, splits=splits)
    if cfg.with_language:

        lang = language.attach_language(ds, cfg.speaker)
        ds.instructions, ds.tokens, ds.lengths, ds.vocab = lang.instructions, lang.tokens, lang.lengths, lang.vocab
    if cfg.with_features:
        ds.features = _features(houses, cfg, progress)
    return ds


def _features(houses: Houses, cfg: DatasetConfig, progress: bool) -> np.ndarray:
    if cfg.features == "cnn":
        return cnn_lib.table_for(houses, cfg.cnn, progress=progress)
    fcfg = feat_lib.FeatureConfig(dim=cfg.feature_dim, seed=cfg.seed)
    return np.asarray(feat_lib.compute_features(houses, fcfg, progress=progress), np.float16)


def _save(ds: Dataset, path: Path) -> None:
    arrays = {f"houses.{k}": np.asarray(getattr(ds.houses, k)) for k in Houses.__dataclass_fields__}
    for s, ep in ds.splits.items():
        arrays.update({f"{s}.{k}": np.asarray(getattr(ep, k)) for k in Episodes.__dataclass_fields__})
    arrays["house_split"] = ds.house_split.astype("U16")
    if ds.tokens is not None:
        for sp in ds.tokens:
            arrays[f"tokens.{sp}"] = ds.tokens[sp]
            arrays[f"lengths.{sp}"] = ds.lengths[sp]
        arrays["instructions"] = np.array(json.dumps(ds.instructions))
        arrays["vocab"] = np.array(json.dumps(ds.vocab.to_json()))
    if ds.features is not None:
        arrays["features"] = ds.features
    fileio.save_npz(path, arrays, "dataset cache")  # atomic: an interrupted write never leaves a half cache


def _load(cfg: DatasetConfig, path: Path) -> Dataset:
    with np.load(path) as z:
        houses = Houses(**{k: z[f"houses.{k}"] for k in Houses.__dataclass_fields__})
        splits = {s: Episodes(**{k: z[f"{s}.{k}"] for k in Episodes.__dataclass_fields__}) for s in SPLITS}
        owner = z["house_split"]
        ds = Dataset(config=cfg, houses=houses, house_split=owner, splits=splits)
        if "vocab" in z:
            ds.tokens = {s: z[f"tokens.{s}"] for s in SPLITS}
            ds.lengths = {s: z[f"lengths.{s}"] for s in SPLITS}
            ds.instructions = json.loads(str(z["instructions"]))
            ds.vocab = tok_lib.Vocab.from_json(json.loads(str(z["vocab"])), source=str(path))
        if "features" in z:
            ds.features = z["features"]
    return ds


def build(cfg: DatasetConfig | str, cache: bool = True, cache_dir: Path | None = None, progress: bool = False) -> Dataset:
    """Build (or load from the on-disk cache keyed by the config) a synthetic benchmark."""
    if isinstance(cfg, str):
        cfg = get_config(cfg)
    if not cache:
        return _generate(cfg, progress)
    path = (cache_dir or default_cache_dir()) / f"{cfg.name}-{cfg.key()}.npz"
    if path.exists():
        try:
            return _load(cfg, path)
        except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as e:  # corrupt or stale: rebuild
            print(f"warning: unreadable dataset cache {path} ({e}): rebuilding it", file=sys.stderr)
    ds = _generate(cfg, progress)
    _save(ds, path)
    return ds


# ----------------------------------------------------------------------------- statistics


def dataset_stats(houses: Houses, splits: dict[str, Episodes]) -> dict:
    """Graph and episode statistics, the numbers to compare with real R2R."""
    vp_mask = np.asarray(houses.vp_mask)
    nbr_mask = np.asarray(houses.nbr_mask)
    nv = vp_mask.sum(1)
    deg = nbr_mask.sum(-1)[vp_mask]
    elen = np.asarray(houses.edge_len)[nbr_mask]
    rooms = np.asarray(houses.room_mask).sum(1)
    out = {
        "houses": int(len(nv)),
        "rooms_per_house": float(rooms.mean()),
        "viewpoints_per_house": float(nv.mean()),
        "max_viewpoints": int(nv.max()),
        "mean_degree": float(deg.mean()),
        "mean_edge_m": float(elen.mean()) if elen.size else 0.0,
        "objects_per_house": float(np.asarray(houses.obj_mask).sum(1).mean()),
        "splits": {},
    }
    for name, ep in splits.items():
        hops = np.asarray(ep.path_len) - 1
        dist = np.asarray(ep.distance)
        out["splits"][name] = {
            "houses": int(len(np.unique(np.asarray(ep.house)))),
            "episodes": int(len(hops)),
            "hops_mean": float(hops.mean()),
            "hops_min": int(hops.min()),
            "hops_max": int(hops.max()),
            "metres_mean": float(dist.mean()),
            "metres_min": float(dist.min()),
            "metres_max": float(dist.max()),
        }
    return out


def stats_markdown(stats: dict) -> str:
    lines = [
        f"houses {stats['houses']}, rooms/house {stats['rooms_per_house']:.1f}, viewpoints/house "
        f"{stats['viewpoints_per_house']:.1f} (max {stats['max_viewpoints']}), mean degree {stats['mean_degree']:.2f}, "
        f"mean edge {stats['mean_edge_m']:.2f} m, objects/house {stats['objects_per_house']:.1f}",
        "",
        "| split | houses | paths | hops mean (min-max) | metres mean (min-max) |",
        "|---|---:|---:|---|---|",
    ]
    for name, s in stats["splits"].items():
        lines.append(
            f"| {name} | {s['houses']} | {s['episodes']} | {s['hops_mean']:.2f} ({s['hops_min']}-{s['hops_max']}) | "
            f"{s['metres_mean']:.2f} ({s['metres_min']:.1f}-{s['metres_max']:.1f}) |"
        )
    return "\n".join(lines)
