"""Pretraining of the view CNN (``features="cnn"``) on object recognition only, its held-out evaluation and export.

Task: multi-label "which object classes are visible" (``cnn_features.visible_classes``: a class counts when its
objects cover >= ``min_pixels`` pixels of the view), sigmoid cross-entropy over the 21 classes with the positive
terms weighted ``pos_weight``. Chosen over "the
class of the object under the crop centre" because most R2R-style views have a wall or floor at their centre (that
label would be empty for most views and says nothing about the rest of the view), while every view has a
well-defined set of visible classes, which is also what the VLN feature must carry (landmarks anywhere in the view).

Data, rendered on the fly inside the jitted step (no image store): each step draws ``batch`` (viewpoint, heading,
elevation) of the *train* part of the pretraining houses (``env.world.pretraining``, disjoint from every VLN split;
appearance ``cfg.appearance``), the viewpoint uniformly over real viewpoints, the heading uniformly in [0, 2 pi), the
elevation one of the panorama's -30 / 0 / +30 deg, renders them at ``cfg.resolution`` px RGB-D and labels them from
the semantic channel. No room label, VLN house or instruction is read. AdamW with warm-up + cosine decay,
a jitted step, ``log_every`` of them per tick of a tqdm bar; deterministic for ``cfg.seed`` (and across a
resume). The whole state is checkpointed with Orbax (``train.checkpoint``) every ``checkpoint_every`` steps; rerunning
resumes from the newest good checkpoint. At the end the held-out houses are scored (``evaluate``) and the weights
exported (float16 msgpack + JSON with the SHA-256, the config and the metrics).
"""

from __future__ import annotations

import functools
import math
import time
from pathlib import Path
from typing import Any, NamedTuple

import flax.struct as struct
import jax
import jax.numpy as jnp
import numpy as np
import optax
from tqdm import tqdm

from vlnjax import fileio
from vlnjax.env import constants as C
from vlnjax.env.perception import cnn_features as CF
from vlnjax.env.perception import render as R
from vlnjax.env.world import pretraining as pre_lib
from vlnjax.env.perception import view_cnn
from vlnjax.train import checkpoint as ckpt_lib
from vlnjax.train.pretrain_clip import make_optimizer  # AdamW, warm-up + cosine decay (reads lr, warmup, steps, ...)

RUN_FILE = "cnn_run.json"


class Data(NamedTuple):
    """What a step reads: the houses' render scene, viewpoints and object classes, and the (house, node) pairs to
    draw from."""

    scene: R.Scene
    vp_pos: jax.Array  # [H, V, 3]
    obj_class: jax.Array  # [H, O]
    pair_house: jax.Array  # [P]
    pair_node: jax.Array  # [P]


@struct.dataclass
class TrainState:
    params: Any
    opt_state: Any
    key: jax.Array
    step: jax.Array


def pretraining_houses(cfg: CF.CnnConfig, progress: bool = False) -> pre_lib.PretrainHouses:
    return pre_lib.build(pre_lib.PretrainConfig(seed=cfg.house_seed, train_houses=cfg.train_houses,
                                                heldout_houses=cfg.heldout_houses, appearance=cfg.appearance),
                         progress=progress)


def make_data(ph: pre_lib.PretrainHouses, part: str) -> Data:
    hs = ph.houses
    ids = ph.ids(part)
    vm = np.asarray(hs.vp_mask)
    pairs = np.array([(h, v) for h in ids for v in np.nonzero(vm[h])[0]], np.int32)
    return Data(jax.tree_util.tree_map(jnp.asarray, R.scene_of(hs)), jnp.asarray(hs.vp_pos),
                jnp.asarray(hs.obj_class), jnp.asarray(pairs[:, 0]), jnp.asarray(pairs[:, 1]))


def sample_batch(cfg: CF.CnnConfig, data: Data, key):
    """(pixels [B, h, w, 4], labels [B, 21] bool) of ``cfg.batch`` random views of ``data`` (jittable)."""
    k1, k2, k3 = jax.random.split(key, 3)
    i = jax.random.randint(k1, (cfg.batch,), 0, data.pair_house.shape[0])
    h, v = data.pair_house[i], data.pair_node[i]
    heading = jax.random.uniform(k2, (cfg.batch,), maxval=2 * math.pi)
    elev = (jax.random.randint(k3, (cfg.batch,), 0, C.NUM_ELEVATIONS) - 1).astype(jnp.float32) * math.radians(
        C.HEADING_STEP)
    poses = jnp.concatenate([data.vp_pos[h, v], heading[:, None], elev[:, None]], -1)
    view = R.render_batch(data.scene, h, poses, cfg.render_config())
    return CF.rgbd(view), CF.visible_classes(view.obj, data.obj_class[h], cfg.min_pixels)


def loss_fn(model, params, pixels, labels, pos_weight: float = 1.0):
    """Sigmoid cross-entropy over the 21 classes, the positive terms weighted ``pos_weight`` (visible classes are
    rare: unweighted, the network learns "nothing is visible" first and recalls little)."""
    _, logits = model.apply({"params": params}, pixels)
    y = labels.astype(jnp.float32)
    return (pos_weight * y * jax.nn.softplus(-logits) + (1.0 - y) * jax.nn.softplus(logits)).mean()


@functools.lru_cache(maxsize=4)
def make_fns(cfg: CF.CnnConfig):
    """(init(key) -> TrainState, step(state, data) -> (state, loss)), both jitted (``step`` donates the state). The
    loop over steps stays in Python: XLA:CPU runs this step ~8x slower inside a ``lax.scan`` (measured here).
    Cached per config, so every caller shares one compile."""
    model = view_cnn.ViewCNN(cfg.model)
    tx = make_optimizer(cfg)

    def init(key):
        k_init, k_run = jax.random.split(key)
        params = model.init(k_init, jnp.zeros((1, cfg.resolution, cfg.resolution, 4), jnp.float32))["params"]
        return TrainState(params, tx.init(params), k_run, jnp.zeros((), jnp.int32))

    def step(state: TrainState, data: Data):
        key, kb = jax.random.split(state.key)
        pixels, labels = sample_batch(cfg, data, kb)
        loss, grads = jax.value_and_grad(lambda p: loss_fn(model, p, pixels, labels, cfg.pos_weight))(state.params)
        updates, opt_state = tx.update(grads, state.opt_state, state.params)
        return TrainState(optax.apply_updates(state.params, updates), opt_state, key, state.step + 1), loss

    return jax.jit(init), jax.jit(step, donate_argnums=0)


def train(cfg: CF.CnnConfig, data: Data, workdir=None, progress: bool = True, log=print, until: int | None = None):
    """Train (resuming from ``workdir``'s newest good checkpoint). ``until``: stop after that many steps (a multiple
    of ``log_every``; an interruption, as far as the schedule is concerned). Returns (TrainState, losses run)."""
    init, step = make_fns(cfg)
    state = init(jax.random.PRNGKey(cfg.seed))
    ck = ckpt_lib.Checkpoints(workdir) if workdir is not None else None
    start = 0
    if ck is not None and ck.steps("latest"):
        state, meta = ck.restore_latest_good("latest", state)
        start = int(meta["iteration"])
        log(f"resuming the view CNN from step {start} ({workdir})")
    n_chunks = math.ceil(cfg.steps / cfg.log_every)
    stop = n_chunks if until is None else min(n_chunks, until // cfg.log_every)
    losses = []
    bar = tqdm(range(start // cfg.log_every, stop), desc="pretrain view CNN", unit="chunk", disable=not progress,
               initial=start // cfg.log_every, total=n_chunks)
    for c in bar:
        chunk = []
        for _ in range(cfg.log_every):
            state, loss = step(state, data)
            chunk.append(loss)
        loss = np.asarray(jnp.stack(chunk))
        if not np.all(np.isfinite(loss)):
            raise FloatingPointError(f"pretrain_cnn: non-finite loss in steps {c * cfg.log_every}.."
                                     f"{(c + 1) * cfg.log_every}")
        losses.append(loss)
        bar.set_postfix(loss=f"{loss[-1]:.4f}")
        done = (c + 1) * cfg.log_every
        if ck is not None and (done % cfg.checkpoint_every < cfg.log_every or c == n_chunks - 1):
            ck.save("latest", state, {"iteration": done, "loss": float(loss[-1])})
    if ck is not None:
        ck.close()
    return state, (np.concatenate(losses) if losses else np.zeros(0, np.float32))


# ----------------------------------------------------------------------------- evaluation


def eval_views(ph: pre_lib.PretrainHouses, n_viewpoints: int, seed: int = 0):
    """(house, node) of ``n_viewpoints`` real viewpoints of the held-out part, drawn without replacement."""
    vm = np.asarray(ph.houses.vp_mask)
    pairs = np.array([(h, v) for h in ph.ids("heldout") for v in np.nonzero(vm[h])[0]], np.int32)
    rng = np.random.default_rng(np.random.SeedSequence((seed, 0xC44)))
    return pairs[np.sort(rng.choice(len(pairs), min(n_viewpoints, len(pairs)), replace=False))]


@functools.partial(jax.jit, static_argnames=("cfg",))
def _logits_chunk(params, data: Data, h, v, cfg: CF.CnnConfig):
    poses = R.panorama_poses(data.vp_pos[h, v]).reshape(-1, 5)
    hh = jnp.repeat(h, C.NUM_VIEWS)
    view = R.render_batch(data.scene, hh, poses, cfg.render_config())
    _, logits = view_cnn.ViewCNN(cfg.model).apply({"params": params}, CF.rgbd(view))
    return logits, CF.visible_classes(view.obj, data.obj_class[hh], cfg.min_pixels)


def predict(params, data: Data, pairs: np.ndarray, cfg: CF.CnnConfig, chunk: int = 8, progress: bool = False):
    """(logits [N*36, 21], labels [N*36, 21]) of the 36 panorama views of viewpoints ``pairs [N, 2]``."""
    outs, labs = [], []
    for st in tqdm(range(0, len(pairs), chunk), desc="evaluate view CNN", unit="chunk", leave=False,
                   disable=not progress):
        part = pairs[st: st + chunk]
        pad = np.concatenate([part, np.repeat(part[-1:], chunk - len(part), 0)])
        lg, lb = _logits_chunk(params, data, jnp.asarray(pad[:, 0]), jnp.asarray(pad[:, 1]), cfg)
        k = len(part) * C.NUM_VIEWS
        outs.append(np.asarray(lg)[:k])
        labs.append(np.asarray(lb)[:k])
    return np.concatenate(outs), np.concatenate(labs)


def scores(logits: np.ndarray, labels: np.ndarray) -> dict:
    """Multi-label metrics at threshold 0.5 with their constant baselines (from the evaluated labels themselves,
    so the baselines are optimistic): per-label accuracy vs the best constant per class, exact-set accuracy vs the
    most frequent label set, micro precision / recall / F1, and top-1 (the most confident class is visible, on views
    showing an object) vs always naming the most often visible class."""
    pred = logits > 0.0
    y = labels.astype(bool)
    freq = y.mean(0)
    per_label = float((pred == y).mean())
    per_label_base = float(np.maximum(freq, 1 - freq).mean())
    sets, counts = np.unique(y, axis=0, return_counts=True)
    exact = float((pred == y).all(1).mean())
    exact_base = float(counts.max() / len(y))
    tp = float((pred & y).sum())
    prec, rec = tp / max(float(pred.sum()), 1.0), tp / max(float(y.sum()), 1.0)
    has = y.any(1)
    top1 = float(y[has, logits[has].argmax(1)].mean()) if has.any() else float("nan")
    top1_base = float(y[has].mean(0).max()) if has.any() else float("nan")
    return {"views": int(len(y)), "views_with_object": int(has.sum()), "per_label_accuracy": per_label,
            "per_label_majority": per_label_base, "exact_set_accuracy": exact, "exact_set_majority": exact_base,
            "micro_precision": prec, "micro_recall": rec, "micro_f1": 2 * prec * rec / max(prec + rec, 1e-12),
            "top1_visible": top1, "top1_majority": top1_base,
            "per_class_recall": {C.OBJECT_CLASSES[c]: float((pred[:, c] & y[:, c]).sum() / max(y[:, c].sum(), 1))
                                 for c in range(C.NUM_OBJECT_CLASSES)}}


# ----------------------------------------------------------------------------- the whole run


def run(cfg: CF.CnnConfig, workdir, progress: bool = True, log=print) -> dict:
    """Pretrain (or resume) into ``workdir``, evaluate on the held-out pretraining houses, export
    ``workdir/params.msgpack`` (+ .json). Returns the export's meta."""
    workdir = fileio.make_dirs(workdir, "view CNN run folder")
    run_file = Path(workdir) / RUN_FILE
    if run_file.exists():
        saved = CF.CnnConfig.from_dict(fileio.read_json(run_file, "view CNN run config")["config"], str(run_file))
        if saved != cfg:
            raise ValueError(f"{workdir} holds a view CNN run of another config (key {saved.key()} vs {cfg.key()}); "
                             f"use another --workdir")
    fileio.write_json(run_file, {"config": cfg.to_dict(), "key": cfg.key()}, "view CNN run config", indent=1)
    t0 = time.time()
    ph = pretraining_houses(cfg, progress)
    state, losses = train(cfg, make_data(ph, "train"), workdir, progress, log)
    t_train = time.time() - t0
    pairs = eval_views(ph, cfg.eval_viewpoints, cfg.seed)
    params = jax.tree_util.tree_map(np.asarray, CF.to_float16(state.params))
    logits, labels = predict(jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), params),
                             make_data(ph, "heldout"), pairs, cfg, progress=progress)
    metrics = scores(logits, labels)
    extra = {"heldout": metrics, "train_seconds": t_train, "steps": int(cfg.steps),
             "loss_first": float(losses[0]) if len(losses) else None,
             "loss_last": float(losses[-1]) if len(losses) else None,
             "mflop_per_view": view_cnn.flops(cfg.model, cfg.resolution) / 1e6, "device": jax.devices()[0].device_kind,
             "jax": jax.__version__}
    CF.save_params(Path(workdir) / CF.PARAMS_FILE, state.params, cfg, extra)
    fileio.save_npz(Path(workdir) / "losses.npz", {"losses": losses}, "loss curve")
    return fileio.read_json(Path(workdir) / CF.META_FILE, "CNN weights meta")


def ensure_weights(cfg: CF.CnnConfig, cache_dir: Path | None = None, progress: bool = True) -> None:
    """Make sure ``CF.load_params(cfg, cache_dir)`` finds weights: pretrain (or resume) the run into ``CF.run_dir``
    when neither the bundled weights nor a cached run match ``cfg``."""
    try:
        CF.load_params(cfg, cache_dir)
        return
    except FileNotFoundError:
        pass
    d = CF.run_dir(cfg, cache_dir)
    print(f"vlnjax: pretraining the view CNN (config key {cfg.key()}) into {d}; it is cached there afterwards")
    run(cfg, d, progress=progress)
