"""Vision-language pretraining of the recurrent transformer agent on the pretraining houses (disjoint from every VLN
split): masked language modelling, instruction-trajectory matching with hard negatives, single-step action prediction.

    python -m experiments.pretrain_vln [--workdir runs/pretrain_vln] [--out docs/results_pretrain_vln.md] [key=value ...]
    python -m experiments.pretrain_vln config=vlnbert dataset=small model.hidden=128 model.layers=2 steps=2000
    python -m experiments.pretrain_vln tiny=1 --workdir runs/pv_tiny --out runs/pv_tiny/results.md   # smoke run

Builds the pairs (``vlnjax.train.pretrain_vln.build_data``: sampled shortest paths of the pretraining houses, the
benchmark's speaker and vocabulary, three hard negatives per instruction), pretrains ``seeds`` agents at once
(vmapped; Orbax checkpoints in ``--workdir``; rerunning resumes), evaluates the held-out pairs every ``eval_every``
steps and writes ``--out`` (Markdown: the held-out matching accuracy per negative kind, MLM and SAP accuracy, against
chance and the untrained agents; the pretraining curves as a PNG beside it) and the same numbers as JSON. Overrides:
any ``VLNPretrainConfig`` field; other keys go to the fine-tuning ``TrainConfig`` (``config=`` names it). Fine-tune
with ``python -m experiments.train --config vlnbert init_from=<workdir> ...`` (the same model overrides).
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
from vlnjax.report import plots
from vlnjax.train import configs as configs_lib
from vlnjax.train import logger as logger_lib
from vlnjax.train import pretrain_vln as PV

# (result key path, title, chance key or None)
ROWS = ((("itm", "all"), "matching accuracy, all negatives (balanced)", None),
        (("itm", "shuffled"), "matching accuracy vs shuffled paths", None),
        (("itm", "shortened"), "matching accuracy vs shortened paths", None),
        (("itm", "other path"), "matching accuracy vs another path of the house", None),
        (("mlm",), "masked-word accuracy (top-1)", "mlm_chance"),
        (("sap",), "single-step action accuracy", "sap_chance"))
CURVES = (("train", "loss", "pretraining loss"), ("train", "mlm", "MLM CE"), ("train", "itm", "ITM BCE"),
          ("train", "sap", "SAP CE"), ("eval/heldout", "itm", "held-out matching acc. (%)"),
          ("eval/heldout", "sap", "held-out action acc. (%)"), ("eval/heldout", "mlm", "held-out MLM acc. (%)"))


def _get(r: dict, path):
    for k in path:
        r = r[k]
    return float(r)


def summarise(after: list[dict], before: list[dict]) -> list[dict]:
    rows = []
    for path, title, chance in ROWS:
        vals = [_get(r, path) for r in after]
        rows.append({"metric": title, "key": "/".join(path), "mean": float(np.mean(vals)),
                     "std": float(np.std(vals, ddof=1)) if len(vals) > 1 else 0.0, "per_seed": vals,
                     "untrained": float(np.mean([_get(r, path) for r in before])),
                     "chance": 0.5 if chance is None else float(np.mean([r[chance] for r in after]))})
    return rows


def markdown(run: PV.VLNPretrainConfig, rows, info) -> str:
    pct = lambda x: f"{100 * x:.1f}"  # noqa: E731
    tcfg = run.train_config()
    lines = [
        "# Vision-language pretraining of the recurrent transformer (held-out pretraining houses)", "",
        f"Written by `python -m experiments.pretrain_vln {' '.join(info['argv'])}` on {info['device']} "
        f"({info['date']}, {info['seconds']:.0f} s in this call). {run.seeds} agent seed(s) pretrained at once "
        f"(vmapped), {info['steps']} steps of batch {run.batch} (AdamW {run.lr:g}, warm-up {run.warmup}); model "
        f"`{tcfg.model}` {dict(tcfg.model_kwargs)}; benchmark `{tcfg.dataset}` (its house generator, speaker, "
        f"vocabulary and view features).", "",
        f"Pretraining houses: {run.train_houses} train + {run.heldout_houses} held-out (`env.world.pretraining`: "
        f"seeds disjoint from every VLN split's); {run.paths_per_house} / {run.heldout_paths_per_house} sampled "
        f"shortest paths per house with the speaker's instructions: {info['train_pairs']} training and "
        f"{info['heldout_pairs']} held-out instruction-path pairs ({info['unknown_words']} word tokens outside the "
        f"benchmark's vocabulary, encoded as <unk>). Tasks: MLM (15% of the words, BERT's 80/10/10), matching of the "
        f"instruction with its path against a hard negative (the path's viewpoints shuffled, the path shortened, or "
        f"another path of the house), single-step action prediction along the path.", "",
        "Matching accuracy is balanced per negative kind (a positive and a negative of that kind per instruction: "
        "chance 50%); MLM chance = always the most frequent masked word; action chance = a uniform choice of the "
        "valid actions. \"untrained\": the same agents at initialisation.", "",
        "| held-out metric (%) | pretrained: mean ± std over seeds | untrained | chance |", "|---|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['metric']} | {pct(r['mean'])} ± {pct(r['std'])} | {pct(r['untrained'])} | "
                     f"{pct(r['chance'])} |")
    above = [r["metric"] for r in rows if r["mean"] - 2 * r["std"] > r["chance"]]
    lines += ["", f"Above chance by more than two standard deviations over seeds: {', '.join(above) or 'none'}.", ""]
    if info.get("curves"):
        lines += [f"![pretraining curves]({info['curves']})", ""]
    return "\n".join(lines)


def run_study(run: PV.VLNPretrainConfig, workdir, out, progress: bool = True, argv=()) -> dict:
    """Pretrain (resuming) in ``workdir`` and write the results page ``out`` (+ JSON, + curves PNG)."""
    t0 = time.time()
    res = PV.train(run, workdir, progress=progress)
    rows = summarise(res["after"], res["before"])
    out = Path(out)
    png = plots.curve_panels({"pretraining": logger_lib.read_jsonl(Path(workdir) / "metrics.jsonl")}, CURVES,
                             out.with_name(out.stem + "_curves.png"), ncols=4)
    d = res["data"]
    info = {"device": f"{jax.default_backend()} ({platform.machine()}, {jax.device_count()} device(s))",
            "date": time.strftime("%Y-%m-%d"), "seconds": time.time() - t0, "steps": res["steps"],
            "train_pairs": int(d.train.tokens.shape[0]), "heldout_pairs": int(d.heldout.tokens.shape[0]),
            "unknown_words": int(d.unknown_words), "curves": png.name, "argv": list(argv),
            "resumed_from": res["resumed_from"], "workdir": str(workdir)}
    report = {"config": run.to_dict(), "info": info, "summary": rows, "per_seed": res["after"],
              "untrained": res["before"], "history": res["history"]}
    fileio.write_text(out, markdown(run, rows, info), "pretraining results page")
    fileio.write_json(out.with_suffix(".json"), report, "pretraining results", indent=1)
    print(f"wrote {out} and {out.with_suffix('.json')} ({info['seconds']:.0f} s); agents in {workdir}")
    return report


def _main(argv) -> int:
    p = cli.ArgumentParser(prog="python -m experiments.pretrain_vln", description=__doc__.split("\n\n")[0],
                           formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("--workdir", default="runs/pretrain_vln", type=cli.output_dir, help="run folder")
    p.add_argument("--out", default="docs/results_pretrain_vln.md", type=cli.output_file, help="results page")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("overrides", nargs="*", metavar="key=value",
                   help="VLNPretrainConfig fields (tiny=1: smoke scale); other keys: TrainConfig overrides")
    args = p.parse_args(argv)
    ov = configs_lib.cli_overrides(args.overrides)
    run = PV.apply_overrides(PV.VLNPretrainConfig(), ov)
    run_study(run, args.workdir, args.out, progress=not args.no_progress, argv=ov)
    return 0


def main(argv=None) -> int:
    return cli.run_main(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
