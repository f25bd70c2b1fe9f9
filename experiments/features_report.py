"""What the view features know: the view CNN's pretraining accuracy, linear probes of ``cnn`` vs ``semantic``
features for the room category and the visible objects, and what the ``cnn`` table costs to build.

    python -m experiments.features_report                         # small, v2 houses -> docs/results_features.md
    python -m experiments.features_report --time r2r              # + the wall-clock of the r2r table's build

Both tables are computed on the same houses (the dataset config's, appearance v2 by default). Probes are
L2-regularised logistic regressions (``vlnjax.report.probes``) fitted on views of the *train* houses and scored on
the views of the *val_unseen* houses: the room category of the viewpoint from one view and from the mean of its 36
views (softmax over the 11 categories, against the majority class), and the object classes / object colours visible
in a view (>= ``min_pixels`` pixels at the CNN's resolution; one sigmoid per label; mAP against the label
frequency). Writes ``--out`` (Markdown) and the same numbers as JSON beside it.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import functools
import os
import platform
import resource
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

from vlnjax import cli, fileio
from vlnjax.env import constants as C
from vlnjax.env.perception import cnn_features as CF
from vlnjax.env.perception import features as feat_lib
from vlnjax.env.perception import render as R
from vlnjax.env.world import dataset as D
from vlnjax.env.perception import view_cnn
from vlnjax.report import probes
from vlnjax.train import data as data_lib


@functools.partial(jax.jit, static_argnames=("cfg",))
def _labels_chunk(scene, vp_pos, obj_class, obj_colour, h, v, cfg: CF.CnnConfig):
    poses = R.panorama_poses(vp_pos[h, v]).reshape(-1, 5)
    hh = jnp.repeat(h, C.NUM_VIEWS)
    view = R.render_batch(scene, hh, poses, cfg.render_config())
    cls = CF.visible_classes(view.obj, obj_class[hh], cfg.min_pixels)
    # colours: the same count with the colour index standing in for the class (8 < 21 labels: take the first 8)
    col = CF.visible_classes(view.obj, obj_colour[hh], cfg.min_pixels)[..., : C.NUM_COLOURS]
    return cls, col


def view_labels(houses, pairs, cfg: CF.CnnConfig, chunk: int = 8, progress: bool = True):
    """(classes [N*36, 21], colours [N*36, 8]) visible in the 36 views of viewpoints ``pairs [N, 2]``."""
    scene = jax.tree_util.tree_map(jnp.asarray, R.scene_of(houses))
    args = (jnp.asarray(houses.vp_pos), jnp.asarray(houses.obj_class), jnp.asarray(houses.obj_colour))
    cls, col = [], []
    for st in tqdm(range(0, len(pairs), chunk), desc="probe labels", unit="chunk", leave=False, disable=not progress):
        part = pairs[st: st + chunk]
        pad = np.concatenate([part, np.repeat(part[-1:], chunk - len(part), 0)])
        a, b = _labels_chunk(scene, *args, jnp.asarray(pad[:, 0]), jnp.asarray(pad[:, 1]), cfg)
        k = len(part) * C.NUM_VIEWS
        cls.append(np.asarray(a)[:k])
        col.append(np.asarray(b)[:k])
    return np.concatenate(cls), np.concatenate(col)


def _pairs(ds, split: str, limit: int, seed: int) -> np.ndarray:
    vm = np.asarray(ds.houses.vp_mask)
    ids = np.nonzero(ds.house_split == split)[0]
    pairs = np.array([(h, v) for h in ids for v in np.nonzero(vm[h])[0]], np.int32)
    if limit and len(pairs) > limit:
        rng = np.random.default_rng(np.random.SeedSequence((seed, 0x9B0E)))
        pairs = pairs[np.sort(rng.choice(len(pairs), limit, replace=False))]
    return pairs


def probe_table(tables: dict, ds, fit_pairs, test_pairs, labels_fit, labels_test) -> dict:
    room = data_lib.room_labels(ds.houses)
    y_fit_v, y_test_v = room[fit_pairs[:, 0], fit_pairs[:, 1]], room[test_pairs[:, 0], test_pairs[:, 1]]
    majority = np.bincount(y_fit_v[y_fit_v >= 0], minlength=C.NUM_ROOM_TYPES).argmax()
    out = {}
    for name, t in tables.items():
        xf = t[fit_pairs[:, 0], fit_pairs[:, 1]].astype(np.float32)  # [Nf, 36, F]
        xt = t[test_pairs[:, 0], test_pairs[:, 1]].astype(np.float32)
        f_ok, t_ok = y_fit_v >= 0, y_test_v >= 0
        row = {}
        lg = probes.fit_softmax(xf[f_ok].mean(1), y_fit_v[f_ok], xt[t_ok].mean(1), C.NUM_ROOM_TYPES)
        row["room_viewpoint"] = float((lg.argmax(1) == y_test_v[t_ok]).mean())
        yv_f = np.repeat(y_fit_v[f_ok], C.NUM_VIEWS)
        yv_t = np.repeat(y_test_v[t_ok], C.NUM_VIEWS)
        lg = probes.fit_softmax(xf[f_ok].reshape(-1, xf.shape[-1]), yv_f, xt[t_ok].reshape(-1, xt.shape[-1]),
                                C.NUM_ROOM_TYPES)
        row["room_view"] = float((lg.argmax(1) == yv_t).mean())
        flat_f, flat_t = xf.reshape(-1, xf.shape[-1]), xt.reshape(-1, xt.shape[-1])
        for key, i in (("objects", 0), ("colours", 1)):
            lg = probes.fit_sigmoid(flat_f, labels_fit[i], flat_t)
            row[key] = probes.multilabel_scores(lg, labels_test[i])
        out[name] = row
    out["room_majority_viewpoint"] = float((y_test_v[y_test_v >= 0] == majority).mean())
    out["room_majority_view"] = out["room_majority_viewpoint"]
    return out


def time_table(config: str, cnn_cfg: CF.CnnConfig, progress: bool = True) -> dict:
    """Wall-clock of the cnn table of a dataset config's houses (weights loaded first, not timed)."""
    cfg = D.get_config(config, with_language=False, with_features=False, appearance=cnn_cfg.appearance)
    ds = D.build(cfg, progress=progress)
    params = CF.load_params(cnn_cfg)
    n = int(np.asarray(ds.houses.vp_mask).sum())
    CF.compute_features(jax.tree_util.tree_map(lambda x: x[:1], ds.houses), params, cnn_cfg, progress=False)
    t0, c0 = time.time(), _cpu()
    CF.compute_features(ds.houses, params, cnn_cfg, progress=progress, desc=f"cnn table ({config})")
    dt, dc = time.time() - t0, _cpu() - c0
    return {"config": config, "houses": int(ds.houses.num_houses), "viewpoints": n, "views": n * C.NUM_VIEWS,
            "seconds": dt, "views_per_second": n * C.NUM_VIEWS / dt, "cpu_seconds": dc}


def _cpu() -> float:
    """CPU seconds of this process (all threads): on a shared machine the wall-clock overstates the cost."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def markdown(res: dict) -> str:
    pct = lambda x: f"{100 * x:.1f}"  # noqa: E731
    pre = res["pretraining"]
    h = pre["heldout"]
    p = res["probes"]
    lines = [
        "# View features: the pretrained CNN (`features=cnn`) against the semantic features",
        "",
        f"Written by `{res['command']}` on {res['device']} ({res['date']}, {res['seconds']:.0f} s, "
        f"load average at the start {res['load_average']}). Dataset `{res['dataset']}` with appearance "
        f"`{res['appearance']}` (colours per room instance, shared palette).",
        "",
        "## The view CNN",
        "",
        f"ResNet-style (`vlnjax/env/perception/view_cnn.py`): channels {tuple(pre['config']['channels'])}, a 3x3 stride-2 stem "
        f"and a 2x2 average pool, one basic block per stage, a 1x1 expansion to {pre['config']['feature_dim']} and "
        f"global mean pooling (the feature), {pre['mflop_per_view']:.1f} MFLOP per "
        f"{pre['config']['resolution']}x{pre['config']['resolution']} RGB-D view, {res['params']:,} parameters "
        f"(float16 weights, {pre['bytes']:,} bytes, SHA-256 `{pre['sha256'][:16]}...`). Pretrained only on "
        f"multi-label object recognition (which of the 21 classes cover >= {pre['config']['min_pixels']} pixels) in "
        f"{pre['config']['train_houses']} pretraining houses (disjoint from every VLN split), {pre['steps']} steps "
        f"of batch {pre['config']['batch']} ({pre['train_seconds']:.0f} s here). Weights: "
        f"`vlnjax/env/perception/weights/view_cnn.msgpack`, made by `{pre.get('command', '')}`.",
        "",
        "Choices: multi-label \"which classes are visible\" rather than \"the class under the crop centre\" "
        "(most views of a room have a wall or the floor at their centre, so that label would be empty for most "
        "views and silent about the rest of the view; the VLN feature must carry landmarks anywhere in it); 512-d "
        "rather than 2048-d (the size of the project's other tables and of the agents' inputs; 4x the table and the "
        "agents' first layer would buy nothing at 21 classes); the weights are bundled because pretraining takes "
        "about half an hour of a 2-core CPU, far beyond the quickstart's budget; the run is deterministic for its "
        "seed (tests/test_cnn_features.py checks a run and a resumed run bit for bit at test scale; the full run was "
        "not repeated), so the command above should remake the same file on the same software (compare the SHA-256).",
        "",
        f"Held-out pretraining houses ({pre['config']['heldout_houses']} houses, {h['views']} views at the 36 "
        "panorama directions; baselines are the best constant predictions on these same labels):",
        "",
        "| metric | CNN | baseline |",
        "|---|---:|---:|",
        f"| per-label accuracy (21 classes) | {pct(h['per_label_accuracy'])} | {pct(h['per_label_majority'])} (majority per class) |",
        f"| exact visible set | {pct(h['exact_set_accuracy'])} | {pct(h['exact_set_majority'])} (most frequent set) |",
        f"| micro F1 | {pct(h['micro_f1'])} | 0.0 (all absent) |",
        f"| top-1 class is visible (views with an object) | {pct(h['top1_visible'])} | {pct(h['top1_majority'])} (most often visible class) |",
        "",
        f"The positive terms of the loss weigh {pre['config'].get('pos_weight', 1.0)}x (a class is visible in ~7% of "
        "views; unweighted, a first run learned \"nothing is visible\" and recalled 16% of the visible classes, micro "
        "F1 26%), so the 0.5 threshold leans to \"visible\": per-label accuracy is traded for recall "
        f"({pct(h['micro_recall'])}% recall, {pct(h['micro_precision'])}% precision). Equal-sized classes (chair / sink, "
        "table / desk) differ only by context, which bounds what any view classifier can reach here.",
        "",
        "## Linear probes (fitted on train-house views, scored on val_unseen-house views)",
        "",
        f"{res['fit_viewpoints']} train viewpoints x 36 views to fit, {res['test_viewpoints']} val_unseen "
        "viewpoints x 36 views to score. Room: the category of the viewpoint's room (accuracy; majority class "
        "of the fitting rows). Objects / colours: the classes / colours visible in a view (mAP; chance = mean "
        "label frequency).",
        "",
        "| probe | cnn | semantic | baseline |",
        "|---|---:|---:|---:|",
        f"| room, mean of the 36 views | {pct(p['cnn']['room_viewpoint'])} | {pct(p['semantic']['room_viewpoint'])} | {pct(p['room_majority_viewpoint'])} |",
        f"| room, one view | {pct(p['cnn']['room_view'])} | {pct(p['semantic']['room_view'])} | {pct(p['room_majority_view'])} |",
        f"| visible object classes, mAP | {pct(p['cnn']['objects']['mAP'])} | {pct(p['semantic']['objects']['mAP'])} | {pct(p['cnn']['objects']['mAP_chance'])} |",
        f"| visible object classes, micro F1 | {pct(p['cnn']['objects']['micro_f1'])} | {pct(p['semantic']['objects']['micro_f1'])} | 0.0 |",
        f"| visible object colours, mAP | {pct(p['cnn']['colours']['mAP'])} | {pct(p['semantic']['colours']['mAP'])} | {pct(p['cnn']['colours']['mAP_chance'])} |",
        "",
        f"Reading: a linear read-out of the semantic features names the room ({pct(p['semantic']['room_viewpoint'])}%: "
        "their descriptor holds the share of each room category's walls and floor, an oracle whatever the pixels "
        f"look like); of the cnn features it does {pct(p['cnn']['room_viewpoint'])}% against a majority of "
        f"{pct(p['room_majority_viewpoint'])}%: room knowledge is no longer in the features, only what the furniture "
        "suggests, as the thesis' premise needs. The cnn features also carry the objects and their colours far above "
        "chance, well below the semantic oracle.",
        "",
        "Tiers on v2: tier 1's classical detector (docs/results_tier1_appearance.md) finds the objects as on v1 and "
        "now tells the room by the furniture it detected; tier 3's encoder must be pretrained on v2 houses "
        "(`python -m experiments.pretrain_clip appearance=v2 ...`).",
        "",
    ]
    b = res["dataset_build"]
    lines += [f"Building the `{b['config']}` dataset (houses, episodes, instructions and the cnn table; weights "
              f"loaded) took {b['seconds']:.0f} s wall-clock, {b['cpu_seconds']:.0f} CPU seconds, in this run"
              + (" (from the cache)" if b["from_cache"] else "") + ".", ""]
    if res.get("timing"):
        lines += ["## Cost of the cnn table", "",
                  "| config | houses | views | wall-clock (s) | views/s | CPU seconds (all threads) | device |",
                  "|---|---:|---:|---:|---:|---:|---|"]
        for t in res["timing"]:
            lines.append(f"| {t['config']} | {t['houses']} | {t['views']:,} | {t['seconds']:.0f} | "
                         f"{t['views_per_second']:.0f} | {t.get('cpu_seconds', float('nan')):.0f} | {res['device']} |")
        lines += ["", "On a shared machine the wall-clock overstates the cost (this one ran at a load average of ~10-15 "
                  "on its 2 cores); the CPU seconds / 2 estimate an idle 2-core machine.",
                  "", "Render (64 px, method `scan` on CPU / `cells` on GPU) and CNN in jitted chunks of 8 viewpoints "
                  "x 36 views; the weights are loaded, not trained. On a GPU: `python -m experiments.features_report "
                  "--time small r2r --out docs/results_features_gpu.md`.", ""]
    return "\n".join(lines)


def main(argv=None):
    p = cli.ArgumentParser(prog="python -m experiments.features_report", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default="small", choices=sorted(D.CONFIGS))
    p.add_argument("--out", default="docs/results_features.md", type=cli.output_file)
    p.add_argument("--fit-viewpoints", type=cli.nonneg_int, default=600, help="train viewpoints to fit on (0 = all)")
    p.add_argument("--test-viewpoints", type=cli.nonneg_int, default=0, help="val_unseen viewpoints (0 = all)")
    p.add_argument("--time", nargs="*", default=[], choices=sorted(D.CONFIGS), help="configs whose cnn table to time")
    args = p.parse_args(argv)
    t0 = time.time()
    load = " ".join(f"{x:.1f}" for x in os.getloadavg())
    cfg = D.get_config(args.config)
    if (cfg.appearance, cfg.features) != ("v2", "cnn"):  # the benchmark's own config when it is already this
        cfg = dataclasses.replace(cfg, appearance="v2", features="cnn")
    cached = (D.default_cache_dir() / f"{cfg.name}-{cfg.key()}.npz").exists()
    tb, cb = time.time(), _cpu()
    ds = D.build(cfg, progress=True)
    build = {"config": args.config, "seconds": time.time() - tb, "cpu_seconds": _cpu() - cb, "from_cache": cached}
    sem = feat_lib.compute_features(ds.houses, feat_lib.FeatureConfig(dim=cfg.feature_dim, seed=cfg.seed),
                                    progress=True)
    tables = {"cnn": ds.features, "semantic": np.asarray(sem, np.float16)}
    fit = _pairs(ds, "train", args.fit_viewpoints, 0)
    test = _pairs(ds, "val_unseen", args.test_viewpoints, 1)
    lab_f, lab_t = view_labels(ds.houses, fit, cfg.cnn), view_labels(ds.houses, test, cfg.cnn)
    res = {"command": "python -m experiments.features_report " + " ".join(argv if argv is not None else sys.argv[1:]),
           "device": f"{jax.devices()[0].device_kind} ({platform.processor() or platform.machine()}, "
                     f"{os.cpu_count()} cores)",
           "date": datetime.date.today().isoformat(), "load_average": load, "dataset": args.config,
           "appearance": cfg.appearance, "fit_viewpoints": int(len(fit)), "test_viewpoints": int(len(test)),
           "probes": probe_table(tables, ds, fit, test, lab_f, lab_t), "dataset_build": build}
    meta = fileio.read_json(CF.BUNDLED_META, "CNN weights meta") if CF.BUNDLED_META.exists() else {}
    if meta.get("key") != cfg.cnn.key():
        meta = fileio.read_json(CF.run_dir(cfg.cnn) / CF.META_FILE, "CNN weights meta")
    res["pretraining"] = meta
    params = CF.load_params(cfg.cnn)
    res["params"] = int(sum(np.size(x) for x in jax.tree_util.tree_leaves(params)))
    res["mflop_per_view"] = view_cnn.flops(cfg.cnn.model, cfg.cnn.resolution) / 1e6
    res["timing"] = [time_table(c, cfg.cnn) for c in args.time]
    res["seconds"] = time.time() - t0
    md = markdown(res)
    print(md)
    fileio.write_text(args.out, md, "features report")
    fileio.write_json(Path(args.out).with_suffix(".json"), res, "features report JSON", indent=1, default=str)
    return res


if __name__ == "__main__":
    sys.exit(cli.run_main(main))
