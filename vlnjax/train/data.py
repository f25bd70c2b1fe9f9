"""``NavData``: everything training and evaluation need, from a synthetic dataset or real R2R files.

Host side (NumPy) until ``tables()`` / ``arrays(split)`` put it on the device:

    houses       Houses [H, ...]                     navigation graphs (+ floor plans when synthetic)
    features     [H, V, 36, F] float or None         per-viewpoint panorama features; None = no visual
                                                     features (candidates carry only angle features)
    room_label   [H, V] int32                        room category (constants.ROOM_TYPES) of each
                                                     viewpoint, -1 where unknown (real scans, padding)
    vocab        tokenizer.Vocab                     built on the train instructions only
    scans        r2r.R2RScans                        scan / viewpoint names (synthetic: ``synthNNNNN``,
                                                     ``synthNNNNN_vpMMM``, as ``r2r.export_connectivity``)
    splits[s]    SplitData                           one row per *instruction* (R2R: 3 per path)

``SplitData`` holds the instruction-level ``episodes [M]`` and ``tokens [M, 80]`` (the device copies are cut to
``token_len``, the longest instruction rounded up to 8), their ``instr_ids``
(``f"{path_id}_{k}"``), ``episode_index [M]`` into the path-level ``tasks.episodes [N]``, ``goal_known [M]``
and the path-level ``r2r.R2RTasks`` that ``r2r.score_results`` scores a results file against. So a
trajectory batch turns into a leaderboard file with ``r2r.trajectories_to_results(data.houses, data.scans,
split.episodes, split.instr_ids, traj, traj_len)`` and is scored exactly as ``experiments.r2r_eval`` does.

In the device copies (``arrays``), episodes with an unknown goal (the real test split) get ``goal = start``
and ``distance = 0`` so that every gather stays in range; ``goal_known`` masks them out of metrics.
With no visual features the device table is a single constant-zero channel ``[H, V, 36, 1]`` so every
model's input layers have an input (it carries no information); ``data.features`` stays None.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Optional, Sequence

import flax.struct as struct
import jax
import jax.numpy as jnp
import numpy as np

from vlnjax.env import r2r
from vlnjax.env.api import World
from vlnjax.env.graph_nav import observations
from vlnjax.env.language import lexicon as language
from vlnjax.env.language import speaker
from vlnjax.env.language import tokenizer as tok_lib
from vlnjax.env.perception import features as feat_lib
from vlnjax.env.world import dataset as dataset_lib
from vlnjax.env.world.types import Episodes, Houses, to_numpy

FEATURE_MODES = ("auto", "none", "random", "semantic", "cnn")  # semantic / cnn: the dataset's table of that kind
RANDOM_FEATURE_DIM = 512


# ----------------------------------------------------------------------------- device pytrees


@struct.dataclass
class SplitArrays:
    """One split's instruction-level rows on the device."""

    episodes: Episodes  # [M] (unknown goals replaced by the start)
    tokens: jax.Array  # [M, L] int32
    goal_known: jax.Array  # [M] bool
    slots: Optional[Any] = None  # [M, ...] parsed instructions (api.Instruction.slots) for parse-based navigators

    @property
    def size(self) -> int:
        return self.tokens.shape[0]


def batch_indices(key, iteration, num_rows: int, batch_size: int):
    """Rows of iteration ``iteration``: consecutive slices of per-epoch permutations (pure in (key, iteration))."""
    it = jnp.asarray(iteration, jnp.int32)
    start = it * batch_size
    g = start + jnp.arange(batch_size, dtype=jnp.int32)
    e0 = start // num_rows
    p0 = jax.random.permutation(jax.random.fold_in(key, e0), num_rows)
    p1 = jax.random.permutation(jax.random.fold_in(key, e0 + 1), num_rows)
    return jnp.where(g // num_rows == e0, p0[g % num_rows], p1[g % num_rows]).astype(jnp.int32)


# ----------------------------------------------------------------------------- host containers


@dataclasses.dataclass
class SplitData:
    name: str
    episodes: Episodes  # [M] NumPy, one row per instruction (goal -1 where unknown)
    tokens: np.ndarray  # [M, L] int32
    instr_ids: list[str]  # [M]
    episode_index: np.ndarray  # [M] row of tasks.episodes
    goal_known: np.ndarray  # [M] bool
    tasks: r2r.R2RTasks  # path-level, for r2r.score_results

    @property
    def size(self) -> int:
        return len(self.instr_ids)


@dataclasses.dataclass
class NavData:
    name: str
    source: str  # "synthetic" | "r2r"
    houses: Houses
    features: Optional[np.ndarray]
    room_label: np.ndarray
    vocab: tok_lib.Vocab
    scans: r2r.R2RScans
    splits: dict[str, SplitData]

    @property
    def feature_dim(self) -> int:
        """F of the visual features (0 without visual features)."""
        return 0 if self.features is None else int(self.features.shape[-1])

    @property
    def max_len(self) -> int:
        """The tokenizer's padded length L (80): the models' ``cfg.max_len``."""
        return int(next(iter(self.splits.values())).tokens.shape[1])

    @property
    def token_len(self) -> int:
        """The device token width: the longest instruction of any split rounded up to a multiple of 8 (at most
        ``max_len``). ``arrays`` cuts the all-padding columns beyond it, so the encoder's scan and every word
        attention run over fewer positions; padding is masked everywhere, so results are unchanged (speed only)."""
        longest = max(int((s.tokens != 0).sum(1).max(initial=0)) for s in self.splits.values())
        return min(self.max_len, max(8, -(-longest // 8) * 8))

    def split(self, name: str) -> SplitData:
        if name not in self.splits:
            raise KeyError(f"NavData {self.name!r}: unknown split {name!r}; have {sorted(self.splits)}")
        return self.splits[name]

    def world(self, blank_vision: bool = False, candidate_table: bool = False, pixels=None) -> World:
        """The device tables (``api.World``). ``blank_vision``: visual features (and rendered pixels) zeroed; the
        angle features are computed by the env, kept. ``candidate_table``: also the candidate-major [H, V, K, F]
        copy of the features (faster candidate observations; same values). ``pixels``: a RenderConfig: the
        [H, V, 36, h, w, 4] table of rendered views for pixels mode (needs floor plans: synthetic houses)."""
        hs = jax.tree_util.tree_map(jnp.asarray, self.houses)
        if self.features is None:
            feats = np.zeros(np.asarray(hs.vp_mask).shape + (36, 1), np.float16)
        elif blank_vision:
            feats = np.zeros_like(self.features)
        else:
            feats = self.features
        feats = jnp.asarray(feats)
        cand = jax.jit(observations.candidate_table)(hs, feats) if candidate_table else None
        pix = None
        if pixels is not None:
            if self.source != "synthetic":
                raise ValueError(f"NavData {self.name!r}: pixels mode renders the floor plans of synthetic houses; "
                                 f"{self.source} data have none (use features mode)")
            pix = observations.pixel_table(hs, pixels)
            pix = jnp.zeros_like(pix) if blank_vision else pix
        return World(houses=hs, features=feats, room_label=jnp.asarray(self.room_label, jnp.int32),
                     cand_features=cand, pixels=pix)

    def arrays(self, split: str, blank_language: bool = False, trim: bool = True) -> SplitArrays:
        """Device rows of a split. ``blank_language``: every instruction becomes the single token ``<unk>``.
        ``trim``: tokens cut to ``token_len`` (False: the full ``max_len``, e.g. to time the untrimmed program)."""
        s = self.split(split)
        ep = s.episodes
        known = s.goal_known
        ep = ep.replace(
            goal=np.where(known, ep.goal, ep.start).astype(np.int32),
            distance=np.where(known, np.nan_to_num(ep.distance), 0.0).astype(np.float32),
        )
        tokens = blank_tokens(s.tokens) if blank_language else s.tokens
        tokens = np.asarray(tokens)[:, : self.token_len if trim else self.max_len]
        return SplitArrays(episodes=jax.tree_util.tree_map(jnp.asarray, ep), tokens=jnp.asarray(tokens, jnp.int32),
                           goal_known=jnp.asarray(known))

    def summary(self) -> str:
        sp = ", ".join(f"{k} {v.size}" for k, v in self.splits.items())
        return (f"{self.name} ({self.source}): {len(self.scans.scans)} houses, vocab {len(self.vocab)}, "
                f"features {'none (angle-only)' if self.features is None else self.features.shape[-1]}; "
                f"instructions: {sp}")


def blank_tokens(tokens: np.ndarray) -> np.ndarray:
    """The language ablation (Thomason et al. 2019): each instruction is the one token ``<unk>``."""
    out = np.zeros_like(np.asarray(tokens))
    out[:, 0] = tok_lib.UNK_ID
    return out


def room_labels(houses: Houses) -> np.ndarray:
    """[H, V] room category of each viewpoint (room_type of vp_room); -1 where unknown or padded."""
    hs = to_numpy(houses)
    vr = np.asarray(hs.vp_room)
    h = np.arange(vr.shape[0])[:, None]
    safe = np.clip(vr, 0, hs.room_type.shape[1] - 1)
    ok = (vr >= 0) & np.asarray(hs.vp_mask) & np.asarray(hs.room_mask)[h, safe]
    return np.where(ok, np.asarray(hs.room_type)[h, safe], -1).astype(np.int32)




def _split_data(tasks: r2r.R2RTasks, tokens: np.ndarray) -> SplitData:
    eps, ids, _, rows = tasks.per_instruction()
    if tokens.shape[0] != len(ids):
        raise ValueError(f"split {tasks.split!r}: {tokens.shape[0]} token rows for {len(ids)} instructions")
    return SplitData(name=tasks.split, episodes=eps, tokens=np.asarray(tokens, np.int32), instr_ids=ids,
                     episode_index=np.asarray(rows, np.int64), goal_known=np.asarray(tasks.goal_known)[rows],
                     tasks=tasks)


# ----------------------------------------------------------------------------- synthetic


def synthetic_scans(houses: Houses) -> r2r.R2RScans:
    """Names of a synthetic stack, as ``r2r.export_connectivity(houses, dir)`` writes them."""
    nreal = np.asarray(houses.vp_mask).sum(1)
    names = [f"synth{h:05d}" for h in range(len(nreal))]
    return r2r.R2RScans.build(names, [[f"{names[h]}_vp{v:03d}" for v in range(nreal[h])] for h in range(len(nreal))])


def _check_features(feats, houses: Houses, where: str) -> np.ndarray:
    feats = np.asarray(feats)
    want = np.asarray(houses.vp_mask).shape + (36,)
    if feats.ndim != 4 or feats.shape[:3] != want:
        raise ValueError(f"{where}: features must be [H, V, 36, F] = {list(want)} + [F], got shape {list(feats.shape)}")
    if not np.issubdtype(feats.dtype, np.floating):
        raise ValueError(f"{where}: features must be a float array, got dtype {feats.dtype}")
    return feats


def random_features(houses: Houses, dim: int = RANDOM_FEATURE_DIM, seed: int = 0) -> np.ndarray:
    """[H, V, 36, dim] float16 noise: the right shape for benchmarks, no information about the scene."""
    rng = np.random.default_rng(seed)
    shape = np.asarray(houses.vp_mask).shape + (36, dim)
    return rng.standard_normal(shape, np.float32).astype(np.float16)


def _synthetic_features(ds, mode):
    if not isinstance(mode, str):
        return _check_features(mode, ds.houses, "from_synthetic")
    if mode not in FEATURE_MODES:
        raise ValueError(f"from_synthetic: features must be one of {FEATURE_MODES} or an array, got {mode!r}")
    if mode == "none":
        return None
    if mode == "random":
        return random_features(ds.houses)
    have = getattr(ds.config, "features", "semantic")
    if mode in dataset_lib.FEATURE_KINDS and mode != have:
        raise ValueError(f"from_synthetic: features={mode!r} but dataset {ds.config.name!r} was built with "
                         f"features={have!r} (build it with build_dataset(name, {mode!r}))")
    if have == "cnn" and getattr(ds, "features", None) is None:
        raise ValueError(f"from_synthetic: dataset {ds.config.name!r} has features='cnn' but no table (built with "
                         f"with_features=False)")
    if getattr(ds, "features", None) is not None:
        return _check_features(ds.features, ds.houses, f"dataset {ds.config.name!r}.features")
    fcfg = feat_lib.FeatureConfig(dim=getattr(ds.config, "feature_dim", RANDOM_FEATURE_DIM), seed=ds.config.seed)
    feats = np.asarray(feat_lib.compute_features(ds.houses, fcfg, progress=False), np.float16)
    return _check_features(feats, ds.houses, "features.compute_features")


def dataset_config(name: str, features: str = "auto", speaker: str = "", speaker_noise: float = 0.0,
                   **overrides) -> dataset_lib.DatasetConfig:
    """The DatasetConfig ``build_dataset`` builds for these arguments (its key names the benchmark)."""
    if features in dataset_lib.FEATURE_KINDS:
        overrides.setdefault("features", features)
    cfg = dataset_lib.with_speaker(dataset_lib.get_config(name, **overrides), speaker, speaker_noise)
    if "with_features" not in overrides:
        cfg = dataclasses.replace(cfg, with_features=features in ("auto",) + dataset_lib.FEATURE_KINDS)
    return cfg


def build_dataset(name: str, features: str = "auto", progress: bool = False, speaker: str = "",
                  speaker_noise: float = 0.0, **overrides):
    """``dataset.build`` of a named synthetic config. With ``features="auto"`` the view-feature table of the
    config's kind is computed by the dataset (``with_features``, so it is cached with it); "semantic" / "cnn" the
    same with that kind; otherwise ("none", "random") it is not computed at all. ``speaker`` / ``speaker_noise``:
    ``dataset.with_speaker`` ("" keeps the config's speaker); ``overrides``: DatasetConfig fields (e.g.
    ``appearance="v1"``)."""
    cfg = dataset_config(name, features, speaker, speaker_noise, **overrides)
    if cfg.with_features and cfg.features == "cnn":
        from vlnjax.train import pretrain_cnn  # (its imports are heavy; needed only here)

        pretrain_cnn.ensure_weights(cfg.cnn, progress=progress)  # a non-bundled CNN recipe: pretrained once, cached
    return dataset_lib.build(cfg, progress=progress)


def from_synthetic(ds, features="auto", speaker_cfg=None, report: bool = False) -> NavData:
    """NavData of a ``vlnjax.env.dataset.Dataset`` (or a dataset config name).

    ``features``: "auto" (``ds.features``, else ``vlnjax.env.perception.features.compute_features``), "none" (no visual features), "random" (noise, benchmarks only) or an ``[H, V, 36, F]`` array.
    Instructions / vocabulary / tokens: ``ds.instructions`` / ``ds.vocab`` / ``ds.tokens`` when the dataset
    has them, else generated here by ``vlnjax.env.language.attach_language`` (the dataset config's speaker unless
    ``speaker_cfg`` is given, + tokenizer).
    """
    if isinstance(ds, str):
        ds = build_dataset(ds, features if isinstance(features, str) else "none")
    houses = to_numpy(ds.houses)
    if all(getattr(ds, f, None) is not None for f in ("instructions", "vocab", "tokens")):
        instructions, vocab, tokens = ds.instructions, ds.vocab, ds.tokens
    else:

        cfg = speaker_cfg or getattr(ds.config, "speaker", None) or speaker.SpeakerConfig()  # the dataset's speaker
        lang = language.attach_language(ds, cfg, report=report)
        instructions, vocab, tokens = lang.instructions, lang.vocab, lang.tokens
    scans = synthetic_scans(houses)
    splits = {}
    for s, ep in ds.splits.items():
        ep = to_numpy(ep)
        n = ep.house.shape[0]
        ins = instructions[s]
        tok = np.asarray(tokens[s])
        if tok.ndim != 3 or tok.shape[0] != n:
            raise ValueError(f"dataset {ds.config.name!r}: tokens[{s!r}] must be [N={n}, k, L], got {list(tok.shape)}")
        k = tok.shape[1]
        pids = [int(p) for p in ep.path_id]
        tasks = r2r.R2RTasks(
            episodes=ep,
            instr_ids=[[f"{p}_{j}" for j in range(k)] for p in pids],
            instructions=[list(x) for x in ins],
            scans=[scans.scans[int(h)] for h in ep.house],
            path_ids=pids,
            goal_known=np.ones(n, bool),
            split=s,
            file=f"<synthetic {ds.config.name}/{s}>",
        )
        splits[s] = _split_data(tasks, tok.reshape(n * k, tok.shape[2]))
    return NavData(name=ds.config.name, source="synthetic", houses=houses,
                   features=_synthetic_features(ds, features), room_label=room_labels(houses), vocab=vocab,
                   scans=scans, splits=splits)


# ----------------------------------------------------------------------------- real R2R


def from_r2r(connectivity_dir, task_files: Sequence, features_tsv=None, *, vocab: tok_lib.Vocab | None = None,
             features: str = "auto", only_used_scans: bool = False, fill_missing_distance: bool = False,
             min_count: int = 1, report: bool = True, allow_asymmetric: bool = False) -> NavData:
    """NavData of real R2R files via ``vlnjax.env.r2r`` (connectivity folder + ``R2R_<split>.json`` files).

    The vocabulary is built on the ``train`` task file (``R2R_train.json``) unless ``vocab`` is given (e.g. the
    one saved with a checkpoint). ``features_tsv``: a features TSV (``[36, D]`` per viewpoint); without it the
    candidates carry only angle/geometry features. ``features="random"`` replaces the table by noise (benchmarks).
    ``allow_asymmetric``: accept one-sided ``unobstructed`` entries (``r2r.read_connectivity_file``).
    """
    if isinstance(task_files, (str, bytes)) or not task_files:
        raise ValueError(f"from_r2r: task_files must be a non-empty list of R2R_<split>.json paths, got {task_files!r}")
    houses, scans, tasks = r2r.load_r2r(connectivity_dir, list(task_files), only_used_scans=only_used_scans,
                                        fill_missing_distance=fill_missing_distance,
                                        allow_asymmetric=allow_asymmetric)
    houses = to_numpy(houses)
    by_split = {t.split: t for t in tasks}
    if len(by_split) != len(tasks):
        raise ValueError(f"from_r2r: two task files have the same split name: {[t.split for t in tasks]}")
    if vocab is None:
        if "train" not in by_split:
            raise ValueError(
                f"from_r2r: no train split among the task files ({', '.join(str(f) for f in task_files)}): the "
                "vocabulary is built on R2R_train.json (or pass vocab=, e.g. the one saved with a checkpoint)")
        vocab = tok_lib.build_vocab(by_split["train"].instructions, min_count=min_count)
    splits = {}
    for t in tasks:
        _, ids, texts, _ = t.per_instruction()
        tok, _ = vocab.encode(texts, name=t.split, report=report)
        splits[t.split] = _split_data(t, tok)
    if features not in ("auto", "none", "random"):
        raise ValueError(f"from_r2r: features must be one of ['auto', 'none', 'random'] (real scans have no floor "
                         f"plans to render), got {features!r}")
    feats = None
    if features == "random":
        feats = random_features(houses)
    elif features == "auto" and features_tsv:
        v_pad = np.asarray(houses.vp_mask).shape[1]
        feats, _ = r2r.read_features_tsv(features_tsv, scans, max_viewpoints=v_pad, dtype=np.float16)
    return NavData(name=f"r2r:{connectivity_dir}", source="r2r", houses=houses, features=feats,
                   room_label=room_labels(houses), vocab=vocab, scans=scans, splits=splits)
