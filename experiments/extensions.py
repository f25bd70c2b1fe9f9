"""The tutorial's extensions study (docs/results_extensions.md): a recurrent cross-modal transformer from scratch vs
after vision-language pretraining, SMNA with each AuxRN auxiliary task alone and all four, Seq2Seq with student
forcing vs DAgger.

    python -m experiments.extensions [--scale cpu|reference] [--seeds 5] [--iterations N] [--pretrain-steps N] \\
        [--workdir runs/extensions] [--out docs/results_extensions.md] [--deadline SECONDS] [--only job,job] \\
        [--note TEXT] [--pretrain-set key=value ...] [key=value ...]
    python -m experiments.extensions --quick          # tiny smoke run (tiny configs, 2 seeds, 4 iterations)

Every row trains its seeds 0..N-1 together (vmapped; ``train_and_evaluate`` in ``workdir/<job>``) and is scored by the
one evaluator (greedy decoding, val_seen / val_unseen, the columns of docs/results.md); the pretrained transformer
starts from ``workdir/pretrain`` (``vlnjax.train.pretrain_vln``, run first by this study with the same model).
Resumable per row: a finished row (same config) is kept from ``<out>.json``, an unfinished one resumes from its
checkpoints, the pretraining too; every row is written to the page and JSON as soon as it is done. ``--deadline S``:
stop (checkpointing) once S seconds have passed and write what is done; rerun the same command to continue.

Scales: ``cpu`` (docs/results.md's: the ``small`` benchmark, hidden 128 for the LSTM agents, a 2-layer hidden-128
transformer, 1,000 iterations at batch 64) and ``reference`` (``r2r``, the configs' own sizes: hidden 512 LSTMs, the
768 / 4-layer / 12-head transformer; ``--iterations`` to fit a budget). Welch's t (unequal variances, two-sided)
compares every row with its group's baseline over seeds; the learning curves of the pretrained and the scratch
transformer share one figure. Trailing ``key=value`` overrides go to every row.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import jax

from experiments import pretrain_vln as pv_report
from experiments.report import cell
from experiments.results import baseline_rows, split_numbers
from vlnjax import cli, fileio
from vlnjax.report import plots, stats, tables
from vlnjax.train import configs
from vlnjax.train import logger as logger_lib
from vlnjax.train import pretrain_vln as PV
from vlnjax.train import train as T

SPLITS = ("val_seen", "val_unseen")
AUX_WEIGHT = 0.2  # every AuxRN term (the project's auxiliary-head weight, as the room head's)
LSTM = ("model.hidden=128", "model.word_embed=64", "model.img_proj=128", "model.room_hidden=64")
# the CPU-scale transformer: a 128-wide, 2 + 2-layer one costs ~9x an SMNA iteration on 2 cores (~10 s vs 1.2 s at
# 5 seeds x batch 64); this one ~2x
SMALL_TRANSFORMER = ("model.hidden=64", "model.layers=1", "model.text_layers=1", "model.heads=2")
SCALES = {
    "cpu": dict(dataset="small", iterations=1000, lstm=LSTM, transformer=SMALL_TRANSFORMER, suffix="", curves=5,
                pretrain=dict(steps=1000, batch=64, train_houses=24, heldout_houses=6, paths_per_house=60,
                              heldout_paths_per_house=20, log_every=25, eval_every=100, checkpoint_every=100)),
    "reference": dict(dataset="r2r", iterations=20000, lstm=(), transformer=(), suffix="", curves=10,
                      pretrain=dict(steps=10000, batch=64, train_houses=61, heldout_houses=11, paths_per_house=80,
                                    heldout_paths_per_house=30, log_every=100, eval_every=1000,
                                    checkpoint_every=500)),
    "quick": dict(dataset="tiny", iterations=4, lstm=(), transformer=(), suffix="_tiny", curves=2,
                  pretrain=dict(PV.TINY)),
}
# (job, group, named config, model kind, extra overrides, label)
W = AUX_WEIGHT
JOBS = (
    ("vlnbert", "transformer", "vlnbert", "transformer", (), "transformer, from scratch"),
    ("vlnbert_pretrained", "transformer", "vlnbert", "transformer", ("init_from=<pretrain>",),
     "transformer, pretrained (MLM + ITM + SAP)"),
    ("smna", "auxrn", "smna", "lstm", (), "SMNA"),
    ("smna_retell", "auxrn", "smna", "lstm", (f"weight_retell={W}",), "SMNA + trajectory retelling"),
    ("smna_aux_progress", "auxrn", "smna", "lstm", (f"weight_aux_progress={W}",), "SMNA + progress estimation"),
    ("smna_angle", "auxrn", "smna", "lstm", (f"weight_angle={W}",), "SMNA + angle prediction"),
    ("smna_match", "auxrn", "smna", "lstm", (f"weight_match={W}",), "SMNA + cross-modal matching"),
    ("smna_auxrn", "auxrn", "smna", "lstm", (f"weight_retell={W}", f"weight_aux_progress={W}", f"weight_angle={W}",
                                             f"weight_match={W}"), "SMNA + all four AuxRN tasks"),
    ("seq2seq_student", "dagger", "seq2seq", "lstm", ("forcing=student",), "Seq2Seq, student forcing"),
    ("seq2seq_dagger", "dagger", "seq2seq", "lstm", ("forcing=dagger",), "Seq2Seq, DAgger"),
)
GROUPS = {"transformer": ("Recurrent cross-modal transformer: vision-language pretraining vs from scratch", "vlnbert"),
          "auxrn": ("SMNA with AuxRN's auxiliary reasoning tasks", "smna"),
          "dagger": ("Seq2Seq: student forcing vs DAgger", "seq2seq_student")}
WELCH_METRICS = ("SR", "SPL", "nDTW")
PRETRAIN_JOB = "pretrain"


# ----------------------------------------------------------------------------- configs


def job_configs(scale: str, seeds: int, iterations=None, shared=(), only=None, workdir="runs/extensions") -> list:
    """[(job, group, TrainConfig, label)] of the selected rows, all validated before anything trains."""
    sc = SCALES[scale]
    names = [j[0] for j in JOBS]
    for o in only or ():
        if o not in names:
            raise configs.ConfigError(f"--only: unknown job {o!r}; jobs: {', '.join(names)}")
    its = iterations or sc["iterations"]
    out = []
    for job, group, config, kind, extra, label in JOBS:
        if only is not None and job not in only:
            continue
        extra = [e.replace("<pretrain>", str(Path(workdir) / PRETRAIN_JOB)) for e in extra]
        curves = group == "transformer"
        ov = [f"dataset={sc['dataset']}", *sc[kind], *extra, *shared, f"iterations={its}",
              "seeds=" + ",".join(str(s) for s in range(seeds)), f"name={config}@{job}",
              f"eval_every={max(its // sc['curves'], 1) if curves else its}", f"checkpoint_every={max(its // 10, 1)}"]
        cfg = configs.get_config(config + sc["suffix"], ov)
        if cfg.forcing == "dagger":  # ten rounds over the run; the buffer keeps every collected trajectory
            cfg = configs.apply_overrides(cfg, [f"dagger_round={max(its // 10, 1)}",
                                                f"dagger_capacity={cfg.iterations * cfg.batch_size}"])
        out.append((job, group, cfg, label))
    return out


def pretrain_config(scale: str, seeds: int, shared=(), steps=None, pretrain_set=()) -> PV.VLNPretrainConfig:
    """The pretraining run of the transformer rows: the same model and benchmark. ``pretrain_set``: ``key=value``
    overrides of the pretraining run itself (e.g. fewer houses), applied after the scale's."""
    sc = SCALES[scale]
    kw = dict(sc["pretrain"])
    if steps is not None:
        kw["steps"] = steps
    ov = [f"{k}={v}" for k, v in kw.items()] + [f"seeds={seeds}", f"config=vlnbert{sc['suffix']}",
                                                f"dataset={sc['dataset']}", *sc["transformer"]]
    model_shared = [s for s in shared if s.startswith("model.")]  # the model must match the fine-tuned one
    return PV.apply_overrides(PV.VLNPretrainConfig(name="pretrain_vln@extensions"), ov + model_shared +
                              list(pretrain_set))


# ----------------------------------------------------------------------------- statistics


def welch_rows(rows: dict, split: str = "val_unseen") -> list[dict]:
    out = []
    for group, (_, base) in GROUPS.items():
        if base not in rows:
            continue
        for job, g, *_ in JOBS:
            if g != group or job == base or job not in rows:
                continue
            r = {"group": group, "job": job, "label": rows[job]["label"], "baseline": rows[base]["label"]}
            for m in WELCH_METRICS:
                a = rows[job]["splits"][split][m]["per_seed"]
                b = rows[base]["splits"][split][m]["per_seed"]
                r[m] = stats.welch(a, b)
            out.append(r)
    return out


# ----------------------------------------------------------------------------- report


def _git_head() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              cwd=Path(__file__).resolve().parents[1], timeout=10).stdout.strip() or "?"
    except (OSError, subprocess.SubprocessError):
        return "?"


def markdown(doc: dict) -> str:
    meta, rows = doc["meta"], doc["rows"]
    L = ["# The tutorial's extensions: a pretrained cross-modal transformer, AuxRN's auxiliary tasks, DAgger", "",
         f"Written by `{meta['command']}` on {meta['device']}, {meta['date']} (code at commit {meta['commit']}). "
         f"Benchmark `{meta['dataset']}`: {meta.get('data', '')}. {meta['seeds']} seeds per learned row (0..N-1, "
         f"trained together, vmapped); greedy decoding through the one evaluator; cells are mean ± sample std over "
         f"seeds (rates in %). Scale `{meta['scale']}`: {meta['scale_text']}", ""]
    if meta.get("note"):
        L += [meta["note"], ""]
    missing = [j for j, *_ in JOBS if j in meta.get("jobs", []) and j not in rows]
    if missing:
        L += [f"**Incomplete:** not yet trained: {', '.join(missing)} (rerun the same command to continue).", ""]
    for group, (title, base) in GROUPS.items():
        jobs = [j for j, g, *_ in JOBS if g == group and j in rows]
        if not jobs:
            continue
        L += [f"## {title}", ""]
        for split in SPLITS:
            L += [f"{split}:", "", tables.agent_table([(rows[j]["label"], len(rows[j]["seeds"]), rows[j]["iterations"],
                                                         rows[j]["splits"][split]) for j in jobs]), ""]
        w = [r for r in doc.get("welch", []) if r["group"] == group]
        if w:
            L += [f"Welch's t-test against {rows[base]['label']} (val_unseen, over seeds; difference of means in "
                  f"points):", "", "| agent | " + " | ".join(f"{m} diff | t | p" for m in WELCH_METRICS) + " |",
                  "|---|" + "---:|---:|---:|" * len(WELCH_METRICS)]
            for r in w:
                cells = []
                for m in WELCH_METRICS:
                    x = r[m]
                    cells += [f"{100 * x['diff']:+.1f}", f"{x['t']:.2f}" if math.isfinite(x['t']) else "-",
                              f"{x['p']:.3f}" if math.isfinite(x['p']) else "-"]
                L.append(f"| {r['label']} | " + " | ".join(cells) + " |")
            L.append("")
        if group == "transformer":
            L += pretrain_section(doc)
    base_rows = [k for k in ("random", "shortest-path oracle") if k in rows]
    if base_rows:
        L += ["## Reference rows", ""]
        for split in SPLITS:
            L += [f"{split}:", "", tables.agent_table([(rows[k]["label"], len(rows[k]["seeds"]), None,
                                                         rows[k]["splits"][split]) for k in base_rows]), ""]
    L += design_notes(meta)
    L += ["## Runs", "", "| row | config | iterations | wall-clock (s) |", "|---|---|---:|---:|"]
    for j, *_ in JOBS:
        if j in rows:
            r = rows[j]
            L.append(f"| {r['label']} | `{r['config']['name']}` | {r['iterations']} | {r['wall_s']:.0f} |")
    if doc.get("pretraining"):
        p = doc["pretraining"]
        L.append(f"| pretraining ({p['steps']} steps) | `{p['config']['name']}` | - | {p.get('wall_s', 0):.0f} |")
    L.append("")
    return "\n".join(L)


def pretrain_section(doc: dict) -> list[str]:
    p, meta = doc.get("pretraining"), doc["meta"]
    if not p:
        return []
    run = PV.VLNPretrainConfig.from_dict(p["config"])
    L = ["### The pretraining", "",
         f"{run.seeds} agents pretrained at once on {run.train_houses} pretraining houses ({p['train_pairs']} "
         f"instruction-path pairs from the benchmark's speaker on sampled shortest paths; houses disjoint from every "
         f"VLN split), {p['steps']} steps of batch {run.batch}: MLM + instruction-trajectory matching (hard negatives: "
         f"the path's viewpoints shuffled, the path shortened, another path of the house) + single-step action "
         f"prediction. Held-out: {run.heldout_houses} other pretraining houses, {p['heldout_pairs']} pairs.", "",
         "| held-out metric (%) | pretrained: mean ± std over seeds | untrained | chance |", "|---|---:|---:|---:|"]
    for r in p["summary"]:
        L.append(f"| {r['metric']} | {100 * r['mean']:.1f} ± {100 * r['std']:.1f} | {100 * r['untrained']:.1f} | "
                 f"{100 * r['chance']:.1f} |")
    above = [r["metric"] for r in p["summary"] if r["mean"] - 2 * r["std"] > r["chance"]]
    L += ["", f"Above chance by more than two standard deviations over seeds: {', '.join(above) or 'none'}.", ""]
    if meta.get("pretrain_curves"):
        L += [f"![pretraining curves]({meta['pretrain_curves']})", ""]
    if meta.get("curves"):
        L += ["Fine-tuning, pretrained vs from scratch (train loss and the periodic greedy evaluations; seed mean "
              "and min-max band):", "", f"![learning curves, pretrained vs scratch]({meta['curves']})", ""]
    return L


def design_notes(meta: dict) -> list[str]:
    return ["## What the rows are", "",
            "- **Transformer** (`vlnjax.models.vlnbert`, after Hong et al. 2021): the instruction encoded once by a "
            "transformer with a [CLS] token that becomes the initial state; each step the state token and the "
            "candidate views (feature + angle, + a STOP token) go through cross-modal layers (self-attention among "
            "them, cross-attention to the fixed words); the logits are the state's attention over the candidates, "
            "the updated state token is the recurrent carry. Pretrained: the same weights after "
            "`vlnjax.train.pretrain_vln` (the pretraining heads are dropped).",
            f"- **AuxRN** (Zhu et al. 2020; `vlnjax.train.losses`' AuxRN terms on SMNA's action-LSTM state): each term "
            f"at weight {AUX_WEIGHT}; trajectory retelling (an LSTM speaker decodes the instruction from the states), "
            "progress estimation (BCE to the share of the reference path's actions done), angle prediction (MSE to the "
            "teacher candidate's sin/cos heading and elevation), cross-modal matching (BCE: the trajectory with its "
            "instruction vs with the next episode's). SMNA's own progress monitor and loss weights are unchanged.",
            "- **DAgger** (Ross et al. 2011; `vlnjax.train.dagger`): each iteration collects a batch with the "
            "beta-mixture of teacher and learner (beta = 1 in round 0, halved every round, ten rounds over the run), "
            "appends every visited trajectory with the teacher's action at each step to an on-device buffer that "
            "keeps all of them, and trains on a batch drawn from the whole aggregate. A stored state is the episode "
            "prefix (instruction + executed actions), and training re-rolls the agent's recurrence along the stored "
            "actions with the current weights (stored hidden states would be stale after each update). Student "
            "forcing: the current rollout's samples only, labelled by the teacher.", ""]


def write(doc: dict, out: Path) -> None:
    fileio.write_json(out.with_suffix(".json"), doc, "extensions results JSON", newline=False, indent=1, default=float)
    fileio.write_text(out, markdown(doc), "extensions results page")


# ----------------------------------------------------------------------------- the run


def plot_transformer(rows: dict, workdir: Path, path: Path):
    runs = {rows[j]["label"]: logger_lib.read_jsonl(workdir / j / "metrics.jsonl")
            for j in ("vlnbert", "vlnbert_pretrained") if j in rows and (workdir / j / "metrics.jsonl").exists()}
    if not runs:
        return None
    evals = ("eval/val_seen", "eval/val_unseen")
    panels = [("train", "loss", "train loss"), ("train", "action", "action CE"), (evals, "SR", "SR (%)"),
              (evals, "SPL", "SPL (%)")]
    return plots.curve_panels(runs, panels, path, ncols=4)


def run_pretraining(doc, scale, seeds, shared, steps, workdir: Path, out: Path, deadline, progress,
                    pretrain_set=()) -> bool:
    """Train (or resume) the pretraining job; records its summary in ``doc``. False when the deadline stopped it."""
    run = pretrain_config(scale, seeds, shared, steps, pretrain_set)
    p = doc.get("pretraining")
    if p and p.get("config") == run.to_dict() and p.get("steps") == run.steps:
        return True
    t = time.time()
    res = PV.train(run, workdir / PRETRAIN_JOB, progress=progress, deadline=deadline)
    if res["interrupted"]:
        return False
    summary = pv_report.summarise(res["after"], res["before"])
    png = plots.curve_panels({"pretraining": logger_lib.read_jsonl(workdir / PRETRAIN_JOB / "metrics.jsonl")},
                             pv_report.CURVES, Path(f"{out.with_suffix('')}_pretraining.png"), ncols=4)
    doc["meta"]["pretrain_curves"] = png.name
    d = res["data"]
    doc["pretraining"] = {"config": run.to_dict(), "steps": res["steps"], "summary": summary,
                          "per_seed": res["after"], "untrained": res["before"], "wall_s": time.time() - t,
                          "train_pairs": int(d.train.tokens.shape[0]), "heldout_pairs": int(d.heldout.tokens.shape[0]),
                          "unknown_words": int(d.unknown_words), "workdir": str(workdir / PRETRAIN_JOB)}
    return True


SCALE_TEXT = {
    "cpu": "the CPU scale of docs/results.md: `small`, hidden 128 for the LSTM agents (word embedding 64, image "
           "projection 128), a small transformer (hidden 64, one text and one cross-modal layer, 2 heads), batch 64, "
           "the named configs' learning rates, mixed forcing where a row does not say otherwise.",
    "reference": "the reference sizes: `r2r`, the configs' own model sizes (hidden 512 LSTMs, a 768-wide transformer "
                 "with 4 text and 4 cross-modal layers, 12 heads), batch 64.",
    "quick": "a smoke run of the tiny configs; the numbers mean nothing.",
}


def run(scale="cpu", seeds=5, iterations=None, shared=(), only=None, workdir=None, out=None, deadline=None,
        pretrain_steps=None, note="", progress=True, command="", pretrain_set=()) -> dict:
    t0 = time.time()
    stop_at = None if deadline is None else t0 + deadline
    workdir = Path(workdir or "runs/extensions")
    out = Path(out or "docs/results_extensions.md")
    jobs = job_configs(scale, seeds, iterations, shared, only, workdir)
    if not jobs:
        raise configs.ConfigError("--only selected no row")
    if any(cfg.init_from for *_, cfg, _ in jobs):  # validate the pretraining run's overrides before anything trains
        pretrain_config(scale, seeds, shared, pretrain_steps, pretrain_set)
    device = jax.devices()[0]
    meta = dict(scale=scale, seeds=seeds, iterations=jobs[0][2].iterations, shared=list(shared),
                dataset=SCALES[scale]["dataset"], scale_text=SCALE_TEXT[scale], note=note, command=command,
                date=time.strftime("%Y-%m-%d %H:%M"), commit=_git_head(),
                device=f"{device.platform} ({device.device_kind}, {os.cpu_count()} CPU cores)",
                jobs=[j for j, *_ in jobs])
    doc = {"meta": meta, "rows": {}}
    if out.with_suffix(".json").exists():  # resume: keep the rows (and pretraining) of the same study
        old = fileio.read_json(out.with_suffix(".json"), "extensions results JSON")
        same = {k: old.get("meta", {}).get(k) for k in ("scale", "seeds", "iterations", "shared")} == \
            {k: meta[k] for k in ("scale", "seeds", "iterations", "shared")}
        if same:
            doc["rows"], doc["pretraining"] = old.get("rows", {}), old.get("pretraining")
            for k in ("pretrain_curves", "curves", "data"):
                if k in old["meta"]:
                    meta[k] = old["meta"][k]
    data = T.build_data(jobs[0][2], progress=progress)
    meta["data"] = data.summary()
    if "random" not in doc["rows"]:
        doc["rows"].update(baseline_rows(data, seeds))
    write(doc, out)
    for i, (job, group, cfg, label) in enumerate(jobs):
        r = doc["rows"].get(job)
        if r and r.get("config") == cfg.to_dict() and r.get("iterations") == cfg.iterations:
            continue
        if stop_at is not None and time.time() >= stop_at:
            break
        if cfg.init_from and not run_pretraining(doc, scale, seeds, shared, pretrain_steps, workdir, out, stop_at,
                                                 progress, pretrain_set):
            break
        write(doc, out)
        print(f"[extensions {i + 1}/{len(jobs)}] {job}: {cfg.model} seeds {list(cfg.seeds)}, {cfg.iterations} it.")
        t = time.time()
        res = T.train_and_evaluate(cfg, workdir / job, data=data, progress=progress, deadline=stop_at)
        if res["interrupted"]:
            print(f"[extensions] deadline: {job} stopped at iteration {res['iterations']} (checkpointed); rerun to "
                  f"continue")
            break
        evals = res["final_eval"] or T.evaluate_run(cfg, data, res["state"].params, SPLITS)
        doc["rows"][job] = {"job": job, "group": group, "label": label, "config": cfg.to_dict(),
                            "iterations": int(res["iterations"]), "wall_s": time.time() - t,
                            "seeds": list(cfg.seeds), "workdir": str(workdir / job),
                            "splits": {s: split_numbers(evals[s].per_seed) for s in SPLITS}}
        doc["welch"] = welch_rows(doc["rows"])
        png = plot_transformer(doc["rows"], workdir, Path(f"{out.with_suffix('')}_curves.png"))
        if png is not None:
            meta["curves"] = png.name
        meta["total_s"] = meta.get("total_s", 0.0) + time.time() - t
        write(doc, out)
        sr = doc["rows"][job]["splits"]["val_unseen"]["SR"]
        print(f"[extensions] {job}: val_unseen SR {cell(sr['mean'], sr['std'], True)} in {time.time() - t:.0f} s")
    doc["welch"] = welch_rows(doc["rows"])
    write(doc, out)
    return doc


def _main(argv) -> int:
    p = cli.ArgumentParser(prog="python -m experiments.extensions", description=__doc__.split("\n\n")[0],
                           formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("--scale", choices=("cpu", "reference"), default="cpu")
    p.add_argument("--seeds", type=cli.positive_int, default=5)
    p.add_argument("--iterations", type=cli.positive_int, default=None, help="iterations per row (default: scale's)")
    p.add_argument("--pretrain-steps", type=cli.positive_int, default=None, help="pretraining steps (default: scale's)")
    p.add_argument("--workdir", default=None, type=cli.output_dir, help="run folder (default runs/extensions)")
    p.add_argument("--out", default=None, type=cli.output_file, help="page (default docs/results_extensions.md)")
    p.add_argument("--deadline", type=cli.positive_float, default=None,
                   help="seconds: stop (checkpointing) after this long; rerun to continue")
    p.add_argument("--only", default=None, help="comma-separated rows to train")
    p.add_argument("--note", default="", help="a paragraph for the top of the page (e.g. the scale of the run)")
    p.add_argument("--pretrain-set", action="append", default=[], metavar="key=value",
                   help="override of the pretraining run (vlnjax.train.pretrain_vln.VLNPretrainConfig), e.g. "
                        "train_houses=8; repeatable")
    p.add_argument("--quick", action="store_true", help="tiny smoke run (2 seeds, 4 iterations, under the workdir)")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("overrides", nargs="*", metavar="key=value", help="config overrides for every row")
    args = p.parse_args(argv)
    only = None if args.only is None else args.only.split(",")
    shared = tuple(configs.cli_overrides(args.overrides))
    command = "python -m experiments.extensions " + " ".join(argv)
    if args.quick:
        wd = Path(args.workdir or "runs/extensions_quick")
        run("quick", 2, args.iterations, shared, only, wd, args.out or wd / "results_extensions.md", args.deadline,
            args.pretrain_steps, args.note, not args.no_progress, command, args.pretrain_set)
        return 0
    run(args.scale, args.seeds, args.iterations, shared, only, args.workdir, args.out, args.deadline,
        args.pretrain_steps, args.note, not args.no_progress, command, args.pretrain_set)
    return 0


def main(argv=None) -> int:
    return cli.run_main(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
