"""The results table of the learned agents on one benchmark, with the unimodal ablations (docs/results.md).

    python -m experiments.results [--dataset r2r] [--seeds 5] [--iterations N] [--only seq2seq,follower,...] \\
        [--set key=value ...] [--workdir runs/results] [--out docs/results.md] [--merge FILE.json ...] \\
        [--from-room-aux docs/results_room_aux.json]

Trains every job below (each a named config of ``experiments.train`` with the seeds 0..N-1 trained together by
``jax.vmap``, ``train_and_evaluate`` in ``workdir/<job>``; rerunning resumes), evaluates the random baseline (N seeds)
and the shortest-path oracle, and writes a Markdown report: per split the official metrics, mean ± sample std over
seeds, greedy decoding; the grounding check of Thomason et al. 2019 (the same agent trained with the instruction
blanked and with the visual features blanked) and whether the benchmark is too easy (best val_unseen SR > 0.9, or
the no-language agent within 5 SR points of the full agent). Every job's numbers are also in ``<out>.json``, written
after each job, so a run cut short keeps the jobs it finished; ``--merge`` adds the jobs of earlier JSON files (e.g.
from several GPU calls), ``--from-room-aux`` takes the SMNA baseline and room-head (ht) rows from the room
classification study (``experiments.room_aux``, its greedy decoding), so the two studies need not train them twice.
``--only`` restricts the jobs trained here (``--only none``: baselines and merged rows only).

Shared overrides (``--set``) default to ``forcing=mixed lr=1e-3``: pure student forcing at lr 1e-4 did not learn to
stop within the iteration budgets of a single GPU call (see the quickstart); every job gets the same ones.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import jax

from experiments.report import cell, seed_numbers
from vlnjax import cli, fileio
from vlnjax.agents import baselines
from vlnjax.env.world import dataset as D
from vlnjax.report import plots, stats, tables
from vlnjax.train import configs
from vlnjax.train import evaluate as eval_lib
from vlnjax.train import logger as logger_lib
from vlnjax.train import train as T

# (job, named config, extra overrides, label)
JOBS = (
    ("seq2seq", "seq2seq", (), "Seq2Seq + attention (panoramic)"),
    ("follower", "follower", (), "Speaker-Follower follower"),
    ("smna", "smna", (), "Self-Monitoring (SMNA)"),
    ("smna_room_ht", "smna_room_ht", (), "SMNA + room head (ht)"),
    ("cma_panoramic", "cma_panoramic", (), "CMA (panoramic)"),
    ("no_language", "smna_room_ht", ("blank_language=true",), "SMNA + room (ht), instruction blanked"),
    ("no_vision", "smna_room_ht", ("blank_vision=true",), "SMNA + room (ht), vision blanked"),
)
FULL, NO_LANG, NO_VIS = "smna_room_ht", "no_language", "no_vision"
ROOM_AUX_ROWS = {"baseline": "smna", "ht": "smna_room_ht"}
DEFAULT_SET = ()  # the named configs carry the recipe (lr 1e-3, mixed forcing)
SPLITS = ("val_seen", "val_unseen")
COLUMNS = tables.RESULT_COLUMNS
TOO_EASY_SR = 0.9
LANGUAGE_GAP = 0.05


def split_numbers(per_seed: list) -> dict:
    """[S] metric dicts -> {metric: {per_seed, mean, std}} plus ``episodes``."""
    out = seed_numbers(per_seed)
    out["episodes"] = int(per_seed[0].get("episodes", 0))
    return out


def job_configs(dataset: str, seeds: int, iterations=None, shared=DEFAULT_SET, only=None) -> list:
    """[(job, TrainConfig, label)] of the selected jobs, all validated before anything trains."""

    if not isinstance(seeds, int) or seeds < 1:
        raise configs.ConfigError(f"--seeds must be a positive int, got {seeds!r}")
    names = [j[0] for j in JOBS]
    for o in only or ():
        if o not in names:
            raise configs.ConfigError(f"--only: unknown job {o!r}; jobs: {', '.join(names)}")
    out = []
    for job, config, extra, label in JOBS:
        if only is not None and job not in only:
            continue
        ov = [f"dataset={dataset}", *shared, *extra, "seeds=" + ",".join(str(s) for s in range(seeds)),
              f"name={config}@{job}"]
        if iterations is not None:
            ov.append(f"iterations={iterations}")
        cfg = configs.get_config(config, ov)
        if not cfg.eval_every or cfg.eval_every > cfg.iterations:
            cfg = configs.apply_overrides(cfg, [f"eval_every={cfg.iterations}"])
        out.append((job, cfg, label))
    return out


def baseline_rows(data, seeds: int) -> dict:
    """The random baseline (``seeds`` seeds) and the shortest-path oracle on each split, per instruction, through
    the one evaluator (as the agents)."""
    rows = {}
    for name, n in (("random", seeds), ("shortest-path oracle", 1)):
        label, policy, env = baselines.BASELINES[name]
        row = {"job": name, "label": label, "config": None, "iterations": 0, "wall_s": 0.0, "splits": {},
               "seeds": list(range(n))}
        for split in SPLITS:
            res = eval_lib.evaluate(policy, None, env, data, split, seeds=tuple(range(n)))
            row["splits"][split] = split_numbers(res.per_seed)
        rows[name] = row
    return rows


def from_room_aux(path) -> dict:
    """SMNA baseline / room-head (ht) rows out of a room_aux JSON (greedy decoding)."""
    doc = fileio.read_json(path, "room_aux JSON (--from-room-aux)")
    if not isinstance(doc, dict) or not {"meta", "numbers"} <= set(doc):
        raise ValueError(f"{path}: not a room_aux JSON (expected an object with 'meta' and 'numbers', as "
                         f"python -m experiments.room_aux writes)")
    meta, rows = doc["meta"], {}
    labels = {j: lab for j, _, _, lab in JOBS}
    for tag, job in ROOM_AUX_ROWS.items():
        per = doc["numbers"]["metrics"].get(tag, {}).get("greedy")
        if per:
            rows[job] = {"job": job, "label": labels[job], "config": f"room_aux {meta['config']} ({tag})",
                         "iterations": meta["iterations"], "wall_s": None, "source": str(path),
                         "splits": {s: dict(v) for s, v in per.items()}, "seeds": meta["seeds"],
                         "dataset_record": meta.get("dataset_record")}
            if meta.get("workdir"):  # room_aux trains each variant in workdir/<tag>: its curves join the plot
                rows[job]["workdir"] = str(Path(meta["workdir"]) / tag)
    return rows


def run(dataset="r2r", seeds=5, iterations=None, shared=DEFAULT_SET, only=None, workdir=None, out=None, merge=(),
        room_aux=None, progress=True, note: str = "") -> dict:


    t0 = time.time()
    jobs = job_configs(dataset, seeds, iterations, shared, only)
    workdir = Path(workdir or "runs/results")
    out = Path(out or "docs/results.md")
    out.parent.mkdir(parents=True, exist_ok=True)
    doc = {"meta": {}, "rows": {}}
    for f in merge:
        got = fileio.read_json(f, "results JSON (--merge)")
        if not isinstance(got, dict) or not isinstance(got.get("rows"), dict):
            raise ValueError(f"{f}: not a results JSON (expected an object with 'rows', as "
                             f"python -m experiments.results writes)")
        doc["rows"].update(got["rows"])
    if room_aux:
        doc["rows"].update(from_room_aux(room_aux))
    device = jax.devices()[0]
    # the data every row was measured on: the first job's, or (no job trained here) the shared overrides' (which
    # name the real R2R files when they are given)
    first = jobs[0][1] if jobs else configs.get_config("smna", [f"dataset={dataset}", *shared])
    if first.real_r2r:  # the R2R files, not the synthetic dataset the named configs carry
        dataset = first.dataset
    doc["meta"] = dict(dataset=dataset, seeds=seeds, shared=list(shared), date=time.strftime("%Y-%m-%d %H:%M"),
                       device=f"{device.platform} ({device.device_kind}, {os.cpu_count()} CPU cores)",
                       merged=[str(f) for f in merge], room_aux=str(room_aux) if room_aux else None, note=note)
    data = T.build_data(first, progress=progress)
    doc["meta"]["data"] = data.summary()
    dcfg = T.dataset_config(first)  # what the rows were measured on (a citing study compares its key)
    doc["meta"]["dataset_record"] = D.record(dcfg) if dcfg is not None else None
    doc["rows"].update(baseline_rows(data, seeds))
    write(doc, out)
    for i, (job, cfg, label) in enumerate(jobs):
        print(f"[results {i + 1}/{len(jobs)}] {job}: {cfg.model} seeds {list(cfg.seeds)}, {cfg.iterations} iterations")
        t = time.time()
        res = T.train_and_evaluate(cfg, workdir / job, data=data, progress=progress)
        evals = res["final_eval"] or T.evaluate_run(cfg, data, res["state"].params, SPLITS)
        doc["rows"][job] = {
            "job": job, "label": label, "config": cfg.to_dict(), "iterations": int(res["iterations"]),
            "wall_s": time.time() - t, "seeds": list(cfg.seeds), "workdir": str(workdir / job),
            "splits": {s: split_numbers(evals[s].per_seed) for s in SPLITS if s in evals}}
        doc["meta"]["total_s"] = time.time() - t0
        write(doc, out)
        sr = doc["rows"][job]["splits"].get("val_unseen", {}).get("SR", {})
        print(f"[results] {job}: val_unseen SR {cell(sr.get('mean'), sr.get('std'), True)} in {time.time() - t:.0f} s")
    png = plot_curves(doc["rows"], Path(f"{out.with_suffix('')}_curves.png"))
    if png is not None:
        doc["meta"]["curves"] = png.name
        write(doc, out)
    return doc


def plot_curves(rows: dict, path: Path):
    """val_unseen SR and SPL of the periodic evaluations against iteration, one line per trained job (seed mean,
    min-max band over seeds), from each job's metrics.jsonl; None when no job has one here."""
    runs = {rows[k]["label"]: Path(rows[k]["workdir"]) / "metrics.jsonl" for k in order(rows) if rows[k].get("workdir")}
    runs = {lab: logger_lib.read_jsonl(f) for lab, f in runs.items() if f.exists()}
    if not runs:
        return None
    panels = [("eval/val_unseen", k, f"val_unseen {k} (%, mean, min-max over seeds)") for k in ("SR", "SPL")]
    return plots.curve_panels(runs, panels, path, ncols=2)


def order(rows: dict) -> list[str]:
    known = ["random", *[j[0] for j in JOBS], "shortest-path oracle"]
    return [k for k in known if k in rows] + [k for k in rows if k not in known]


def grounding(rows: dict) -> list[str]:
    """The Thomason et al. check and the too-easy flags, as report lines (facts from the numbers only)."""
    def sr(job, split="val_unseen"):
        d = rows.get(job, {}).get("splits", {}).get(split, {}).get("SR")
        return (d["mean"], d["std"]) if d else (float("nan"), float("nan"))

    lines = ["## Does the benchmark measure language grounding?", ""]
    full, nol, nov, rnd = sr(FULL), sr(NO_LANG), sr(NO_VIS), sr("random")
    if not all(math.isfinite(x[0]) for x in (full, nol, nov)):
        return lines + ["Not all of the full / no-language / no-vision runs are in this report.", ""]
    lines += [f"val_unseen SR: full agent {cell(*full, True)}, instruction blanked {cell(*nol, True)}, vision blanked "
              f"{cell(*nov, True)}, random {cell(*rnd, True)}.", ""]
    learned = [j for j, _, _, _ in JOBS if j in rows and j not in (NO_LANG, NO_VIS)]
    best = max(learned, key=lambda j: sr(j)[0])
    gap = full[0] - nol[0]
    lines.append(f"- Language: the full agent beats the no-language agent by {100 * gap:.1f} SR points "
                 f"({'more' if gap > LANGUAGE_GAP else 'not more'} than the {100 * LANGUAGE_GAP:.0f}-point threshold).")
    lines.append(f"- Vision: the full agent beats the no-vision agent by {100 * (full[0] - nov[0]):.1f} SR points.")
    lines.append(f"- Ceiling: the best learned agent ({rows[best]['label']}) reaches val_unseen SR "
                 f"{100 * sr(best)[0]:.1f}% ({'above' if sr(best)[0] > TOO_EASY_SR else 'below'} the "
                 f"{100 * TOO_EASY_SR:.0f}% too-easy threshold).")
    if full[0] - rnd[0] <= LANGUAGE_GAP:
        verdict = ("inconclusive: the full agent is not clearly above the random baseline, so it has not learned "
                   "enough for the ablations to say anything")
    elif gap <= LANGUAGE_GAP or sr(best)[0] > TOO_EASY_SR:
        verdict = "too easy or leaks the goal: an agent does well without what the instruction says"
    else:
        verdict = "the benchmark needs the instruction (and the agents learn from it)"
    lines += ["", f"**Verdict: {verdict}.**", ""]
    return lines


ALPHA = 0.05  # significance level of the findings' Welch tests
FAR_BELOW = 0.10  # "far below the full agent": at least this many SR points and significant


def _per_seed(rows: dict, job: str, split: str = "val_unseen"):
    d = rows.get(job, {}).get("splits", {}).get(split, {}).get("SR")
    return None if not d or len(d.get("per_seed") or []) < 2 else d["per_seed"]


def _compare(rows, a, b):
    """(welch test of SR a - b, 'a' and 'b' labels) or None when either side lacks >= 2 seeds."""
    xa, xb = _per_seed(rows, a), _per_seed(rows, b)
    if xa is None or xb is None:
        return None
    return stats.welch(xa, xb)


def findings(rows: dict, tiers: dict | None = None) -> list[str]:
    """The literature's findings checked on this table (val_unseen SR, Welch's t over seeds), each stated as holds /
    does not hold / not significant, with its numbers. ``tiers``: {"learned": [...], "zero-shot": [...], "modular":
    [...]} per-seed SRs of experiments.tiers on the same episodes, for the tier ordering."""
    lines = ["## The literature's findings on this benchmark", "",
             f"val_unseen SR, Welch's t-test over seeds (two-sided, significant at p < {ALPHA}).", ""]

    def verdict(test, want_positive=True):
        if test is None:
            return "not tested (a row with >= 2 seeds is missing)"
        good = test["diff"] > 0 if want_positive else test["diff"] < 0
        if test["p"] < ALPHA:
            return ("**holds**" if good else "**does not hold** (significantly the other way)") + \
                f": {stats.describe(test)}"
        return f"**not significant** (a tie at this seed count): {stats.describe(test)}"

    lines.append("- The room head improves SMNA (the thesis; SMNA + room head (ht) vs SMNA): "
                 + verdict(_compare(rows, "smna_room_ht", "smna")))
    lines.append("- SMNA >= Seq2Seq (Ma et al. 2019): " + verdict(_compare(rows, "smna", "seq2seq")))
    for job, what in ((NO_LANG, "instruction"), (NO_VIS, "vision")):
        test = _compare(rows, FULL, job)
        if test is None:
            lines.append(f"- The {what}-blanked agent far below the full agent: not tested (rows missing)")
            continue
        far = test["p"] < ALPHA and test["diff"] >= FAR_BELOW
        lines.append(f"- The {what}-blanked agent far below the full agent (>= {100 * FAR_BELOW:.0f} points): "
                     f"{'**holds**' if far else '**does not hold**'}: full - blanked {stats.describe(test)}")
    test = _compare(rows, NO_VIS, "random")
    lines.append("- The vision-blanked agent above random: " + verdict(test))
    if tiers:
        order = ("learned", "zero-shot", "modular")
        if all(len(tiers.get(k) or []) >= 2 for k in order):
            t1 = stats.welch(tiers["learned"], tiers["zero-shot"])
            t2 = stats.welch(tiers["zero-shot"], tiers["modular"])
            both = all(t["p"] < ALPHA and t["diff"] > 0 for t in (t1, t2))
            lines.append(f"- learned > zero-shot > modular (the seed tutorial): {'**holds**' if both else '**does not hold**'}: "
                         f"learned - zero-shot {stats.describe(t1)}; zero-shot - modular {stats.describe(t2)}")
        else:
            lines.append("- learned > zero-shot > modular: not tested (tier rows with >= 2 seeds missing)")
    return lines + [""]


def n_seeds(row: dict):
    """How many seeds a row's numbers are over (rows merged from other runs may differ from this run's)."""
    s = row.get("seeds")
    return len(s) if isinstance(s, (list, tuple)) else s


def markdown(doc: dict) -> str:
    meta, rows = doc["meta"], doc["rows"]
    keys = order(rows)
    counts = {n_seeds(rows[k]) for k in keys if rows[k].get("config") is not None}
    per = (f"{meta['seeds']} seed(s) per learned agent" if counts <= {meta["seeds"]}
           else "Seeds per learned agent as in the `seeds` column")
    title = "real R2R files" if meta["dataset"] == configs.REAL_R2R else "the synthetic benchmark"
    L = [f"# Results on {title}", "",
         f"Dataset `{meta['dataset']}`: {meta.get('data', '')}. {per}, trained "
         f"together (vmapped); shared overrides `{' '.join(meta['shared'])}`; greedy decoding; cells are mean ± sample "
         f"std over seeds (rates in %). Device: {meta['device']}; {meta['date']}.", ""]
    if meta.get("note"):
        L += [meta["note"], ""]
    for split in SPLITS:
        L += [f"## {split}", "", "| agent | seeds | iterations | " + " | ".join(c[1] for c in COLUMNS) + " |",
              "|---|---:|---:|" + "---:|" * len(COLUMNS)]
        for k in keys:
            r = rows[k]
            d = r["splits"].get(split)
            if not d:
                continue
            cells = [cell(d[m]["mean"], d[m]["std"], rate) if m in d else "-" for m, _, rate in COLUMNS]
            L.append(f"| {r['label']} | {n_seeds(r) or '-'} | {r['iterations'] or '-'} | " + " | ".join(cells) + " |")
        L.append("")
    if meta.get("curves"):
        L += [f"![val_unseen SR / SPL during training]({meta['curves']})", ""]
    L += findings(rows, meta.get("tiers"))
    L += grounding(rows)
    L += ["## Runs", "", "| agent | config | iterations | wall-clock (s) | source |", "|---|---|---:|---:|---|"]
    for k in keys:
        r = rows[k]
        cfg = r["config"]
        name = cfg.get("name") if isinstance(cfg, dict) else (cfg or "-")
        wall = f"{r['wall_s']:.0f}" if r.get("wall_s") else "-"
        L.append(f"| {r['label']} | `{name}` | {r['iterations'] or '-'} | {wall} | {r.get('source', 'this run')} |")
    L.append("")
    return "\n".join(L)


def write(doc: dict, out: Path) -> None:
    fileio.write_json(out.with_suffix(".json"), doc, "results JSON", newline=False, indent=1, default=float)
    fileio.write_text(out, markdown(doc), "results report")


def parse_args(argv=None):
    p = cli.ArgumentParser(prog="python -m experiments.results", description=__doc__.split("\n\n")[0],
                           formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("--dataset", default="r2r")
    p.add_argument("--seeds", type=cli.positive_int, default=5)
    p.add_argument("--iterations", type=cli.positive_int, default=None,
                   help="training iterations per job (default: the config's)")
    p.add_argument("--only", default=None, help="comma-separated jobs to train here ('none': no training)")
    p.add_argument("overrides", nargs="*", metavar="key=value", help="config overrides for every job")
    p.add_argument("--set", nargs="*", default=[], help=argparse.SUPPRESS)  # deprecated spelling
    p.add_argument("--workdir", default="runs/results", type=cli.output_dir)
    p.add_argument("--out", default="docs/results.md", type=cli.output_file)
    p.add_argument("--merge", nargs="*", default=[], help="results JSON files whose rows to include")
    p.add_argument("--from-room-aux", default=None, help="a room_aux JSON: take its SMNA baseline and ht rows")
    p.add_argument("--note", default="", help="a paragraph for the top of the report (e.g. the scale of the run)")
    p.add_argument("--no-progress", action="store_true")
    return p.parse_args(argv)


def main(argv=None) -> int:
    return cli.run_main(_main, argv)


def _main(argv) -> int:
    args = parse_args(argv)
    only = None if args.only is None else ([] if args.only == "none" else args.only.split(","))
    shared = tuple(configs.cli_overrides(args.overrides, args.set))
    doc = run(args.dataset, args.seeds, args.iterations, shared, only, args.workdir, args.out,
              args.merge, args.from_room_aux, progress=not args.no_progress, note=args.note)
    print(markdown(doc))
    return 0


if __name__ == "__main__":
    sys.exit(main())
