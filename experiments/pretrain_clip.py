"""Pretrain the tier-3 CLIP-style dual encoder on (view, caption) pairs of houses outside every VLN split.

    python -m experiments.pretrain_clip [--workdir runs/clip] [--out docs/results_clip.md] [key=value ...]
    python -m experiments.pretrain_clip tiny=1 --out runs/clip_tiny/results_clip.md   # smoke run

Steps: generate the pretraining houses (train + held-out parts; seeds checked against every named VLN benchmark,
floor plans checked against the houses of ``small`` and ``r2r``), render their views and caption them from the
semantic channel, train ``seeds`` encoders at once (vmapped; Orbax checkpoints in ``--workdir``), and report the
zero-shot metrics on the held-out houses against chance and against the same encoders before training: text->view
and view->text top-1 / top-5 retrieval, zero-shot room and object classification. Writes ``--out`` (markdown) and
the same numbers as JSON beside it. Overrides: any ``ClipRunConfig`` field (``vlnjax/train/pretrain_clip.py``).
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import jax
import numpy as np

from vlnjax import cli, fileio
from vlnjax.env.world import dataset as D
from vlnjax.env.world import pretraining as pre_lib
from vlnjax.train import configs as configs_lib
from vlnjax.train import pretrain_clip as PC

METRICS = (("text_to_view", "top1", "text -> view top-1"), ("text_to_view", "top5", "text -> view top-5"),
           ("view_to_text", "top1", "view -> text top-1"), ("view_to_text", "top5", "view -> text top-5"),
           ("room", "accuracy", "zero-shot room classification"),
           ("object", "accuracy", "zero-shot object classification (a visible class)"),
           ("object", "accuracy_ensemble", "zero-shot object classification, prompts averaged over the 8 colours"))
CHANCE = {"top1": "chance_top1", "top5": "chance_top5", "accuracy": "chance_uniform",
          "accuracy_ensemble": "chance_uniform"}


def _stat(xs):
    xs = np.asarray(xs, np.float64)
    return float(xs.mean()), float(xs.std(ddof=1)) if len(xs) > 1 else 0.0


def summarise(per_seed: list[dict], before: list[dict]) -> list[dict]:
    rows = []
    for group, key, title in METRICS:
        m, s = _stat([r[group][key] for r in per_seed])
        b, _ = _stat([r[group][key] for r in before])
        row = {"metric": title, "mean": m, "std": s, "untrained": b,
               "chance": float(np.mean([r[group][CHANCE[key]] for r in per_seed]))}
        if group in ("room", "object"):
            row["majority"] = float(np.mean([r[group]["chance_majority"] for r in per_seed]))
        rows.append(row)
    return rows


def markdown(run, rows, info) -> str:
    pct = lambda x: f"{100 * x:.1f}"  # noqa: E731
    lines = [
        "# Tier 3: the contrastively pretrained view-text encoder (zero-shot, held-out pretraining houses)",
        "",
        f"Written by `python -m experiments.pretrain_clip` on {info['device']} ({info['date']}, "
        f"{info['seconds']:.0f} s). {run.seeds} encoder seed(s) trained at once (vmapped), {info['steps_trained']} "
        f"steps of batch {run.batch} (of {run.steps} planned); " + (
            f"views rendered at {run.resolution}x{run.resolution} RGB-D." if run.image == "pixels" else
            f"image side: the frozen view CNN's {run.model(1, 1).image_input}-d feature of each view (rendered at its "
            f"{run.render.height}x{run.render.width} RGB-D camera, `features=cnn`) through a trained MLP (LiT-style)."),
        "",
        f"Pretraining houses: {run.train_houses} train + {run.heldout_houses} held-out, generated from seeds "
        f"`(PRETRAIN_TAG, {run.house_seed}, part, i)`; their generator states differ from every house of every named "
        f"VLN benchmark ({', '.join(D.CONFIGS)}), and their floor plans from all {info['vln_houses_checked']} houses "
        f"of {', '.join(info['content_checked'])} (checked in this run). Train pairs: {info['train_views']} views x "
        f"{info['variants']} captions; evaluation: {info['eval_views']} views of the held-out houses "
        f"({info['eval_contents']} distinct contents on average), canonical captions.",
        "",
        "A retrieval hit is a retrieved item with the query's content: the same canonical caption (the dominant "
        f"room and the {run.max_objects} largest visible objects with colour and position); chance is the same hit rate under a "
        "uniformly random ranking. Room classification: argmax over the 11 prompts \"the <room>\" on views whose "
        "walls / floor show a room; object classification: argmax over the 21 prompts \"a <object>\" on views "
        "showing an object, correct if that class is visible. \"untrained\": the same encoders at initialisation "
        "(a control: no signal without training).",
        "",
        "| metric (%) | trained: mean ± std over seeds | untrained | chance | always the most frequent class |",
        "|---|---:|---:|---:|---:|",
    ]
    for r in rows:
        maj = pct(r["majority"]) if "majority" in r else "-"
        lines.append(f"| {r['metric']} | {pct(r['mean'])} ± {pct(r['std'])} | {pct(r['untrained'])} | "
                     f"{pct(r['chance'])} | {maj} |")
    beats = [r["metric"] for r in rows if r["mean"] - 2 * r["std"] > max(r["chance"], r.get("majority", 0.0))]
    fails = [r["metric"] for r in rows if r["metric"] not in beats]
    lines += ["", "Reading (computed): above both chance and the most-frequent-class baseline by more than two "
              f"standard deviations over seeds: {', '.join(beats) or 'none'}."
              + (f" Not clearly above them: {', '.join(fails)}." if fails else "")]
    if "final_loss" in info:
        lines += ["", f"Final InfoNCE loss (mean over seeds, last {run.log_every} steps): {info['final_loss']:.3f} "
              f"(first {run.log_every} steps: {info['first_loss']:.3f}; log B = {np.log(run.batch):.3f} is the "
              f"loss of uniform logits, an encoder that cannot tell a batch's pairs apart)."]
        if "loss_from" in info:
            lines[-1] += (f" Loss and training time ({info['train_seconds']:.0f} s in all) from the training run's "
                          f"report; this page's metrics re-evaluated from its checkpoint (--eval-only).")
    lines.append("")
    return "\n".join(lines)


def run_study(run: PC.ClipRunConfig, workdir, out, progress: bool = True, content_check=("small", "r2r"),
              eval_only: bool = False) -> dict:
    """Train (or, ``eval_only``, restore the newest checkpoint of ``workdir``) and write the results page."""
    t0 = time.time()
    trained = None
    if eval_only:
        run, mcfg, vocab, state, meta = PC.restore_run(workdir)
        trained = int(meta["iteration"])
    ph = pre_lib.build(run.pretrain, progress=progress)
    n_checked = pre_lib.check_disjoint_generated(ph.houses, [D.get_config(n) for n in content_check], progress)
    if not eval_only:
        vocab = run.vocab()
        pairs, _ = PC.render_pairs(ph.houses, ph.ids("train"), run, vocab, seed=run.seed, progress=progress)
        mcfg = run.model(len(vocab), vocab.max_len)
    ev, ev_facts = PC.render_pairs(ph.houses, ph.ids("heldout"), run, vocab, seed=run.seed + 1, progress=progress)
    init, _ = PC.make_fns(mcfg, run, ev)
    state0 = init(PC.seed_keys(run))
    before = [PC.evaluate(mcfg, PC.seed_params(state0, s), ev, ev_facts, vocab, run.eval_views, seed=s)
              for s in range(run.seeds)]
    losses = None
    if not eval_only:
        mcfg, state, losses = PC.train(run, pairs, workdir=workdir, progress=progress, vocab=vocab)
        trained = run.steps
    per_seed = [PC.evaluate(mcfg, PC.seed_params(state, s), ev, ev_facts, vocab, run.eval_views, seed=s)
                for s in range(run.seeds)]
    rows = summarise(per_seed, before)
    n_train = len(PC.sample_views(ph.houses, ph.ids("train"), run.views_per_viewpoint, run.seed)[0])
    info = {"device": f"{jax.default_backend()} ({platform.machine()}, {jax.device_count()} device(s))",
            "date": time.strftime("%Y-%m-%d"), "seconds": time.time() - t0, "vln_houses_checked": n_checked,
            "content_checked": list(content_check), "train_views": n_train, "variants": run.captions.variants,
            "eval_views": per_seed[0]["views"], "steps_trained": trained,
            "eval_contents": float(np.mean([r["distinct_contents"] for r in per_seed]))}
    if losses is not None:
        info["final_loss"] = float(losses[:, -run.log_every:].mean())
        info["first_loss"] = float(losses[:, :run.log_every].mean())
    report = {"config": run.to_dict(), "info": info, "summary": rows, "per_seed": per_seed, "untrained": before}
    out = Path(out)
    if losses is not None:
        report["loss_curve_mean"] = losses.mean(0)[:: max(1, run.log_every // 5)].tolist()
    elif out.with_suffix(".json").exists():  # eval-only: keep the training numbers of this run's earlier report
        old = fileio.read_json(out.with_suffix(".json"), "earlier clip results")
        if old.get("config") == run.to_dict() and "final_loss" in old.get("info", {}):
            info["final_loss"], info["first_loss"] = old["info"]["final_loss"], old["info"]["first_loss"]
            info["train_seconds"] = old["info"].get("train_seconds", old["info"]["seconds"])
            info["loss_from"] = "the training run's report"
            report["loss_curve_mean"] = old.get("loss_curve_mean")
    fileio.write_text(out, markdown(run, rows, info), "clip results page")
    fileio.write_json(out.with_suffix(".json"), report, "clip results", indent=1)
    print(f"wrote {out} and {out.with_suffix('.json')} ({info['seconds']:.0f} s); encoders in {workdir}")
    return report


def _main(argv) -> int:
    p = cli.ArgumentParser(prog="python -m experiments.pretrain_clip", description=__doc__.split("\n\n")[0],
                           formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("--workdir", default="runs/clip", type=cli.output_dir, help="run folder (default runs/clip)")
    p.add_argument("--out", default="docs/results_clip.md", type=cli.output_file, help="results page")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--eval-only", action="store_true",
                   help="evaluate the newest checkpoint of --workdir (its own config; overrides ignored)")
    p.add_argument("overrides", nargs="*", metavar="key=value", help="ClipRunConfig overrides (tiny=1: smoke scale)")
    args = p.parse_args(argv)
    run = PC.apply_overrides(PC.ClipRunConfig(), configs_lib.cli_overrides(args.overrides))
    run_study(run, args.workdir, args.out, progress=not args.no_progress, eval_only=args.eval_only)
    return 0


def main(argv=None) -> int:
    return cli.run_main(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
