"""The room-classification study: does a room-classification auxiliary head help the Self-Monitoring agent?

    python -m experiments.room_aux --config smna --seeds 5 [--iterations N] [--workdir runs/room_aux] \\
        [--out docs/results_room_aux.md] [--set key=value ...] [--beam-width 4] [--progress-weight 0] \\
        [--threshold 0.1] [--maps 3]
    python -m experiments.room_aux --quick          # tiny smoke run (tiny config, 2 seeds, 4 iterations)

Trains the baseline SMNA (``--config``, its room head removed) and the three room-head variants (``model.room_head``
= ``ht``, ``img``, ``img+ht``; DESIGN 4: L = 0.5 L_action + 0.5 L_progress + 0.2 L_room), each with the same seeds
0..N-1 trained together (``jax.vmap`` over seeds, ``train_and_evaluate`` in ``workdir/<variant>/``; rerunning
resumes). Then every trained model is decoded with every decoder (greedy, beam search, progress inference;
``vlnjax.train.decode``) on val_seen and val_unseen, and the markdown report (``--out``) gets:

* per decoder, the table of the original study: NE, oracle error, steps, TL, SPL, SR, OSR on val seen / unseen,
  mean ± sample std over seeds, a gain row (variant mean - baseline mean) under each variant; beam search also
  reports ``TL expl.``, the length the search walks (the R2R convention that beam search visits every expanded
  viewpoint; see ``decode.beam``);
* the room-classification accuracy of each variant: per decision step of the greedy trajectories, over steps at
  real viewpoints of known room, against the majority-room rate of those steps;
* SR / SPL on instructions that mention a room by name vs those that do not, and on those whose stop clause names
  the goal's room vs not (``speaker.annotate`` / ``speaker.parse`` on the text);
* training curves across seeds (mean ± std bands: loss terms from ``metrics.jsonl``, val_unseen SR / SPL / room
  accuracy of the periodic greedy evaluations) and top-down maps (``maps.top_down_map``) of a few val_unseen
  episodes with the reference path, the baseline's path and the best room variant's path (seed 0, greedy), as PNGs
  beside the markdown; all numbers also as ``<out>.json``;
* the wall-clock of the whole study.

``--quick``: the config's ``_tiny`` variant, 2 seeds, 4 iterations, beam width 2, output under the workdir; it also
turns XLA's backend optimisation off (``--xla_backend_optimization_level=0``, unless XLA_FLAGS already sets it):
compilation dominates a smoke run and this cuts it ~3x. Exit status 2 on a bad config, 3 on NaN/Inf.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import jax
import numpy as np

from experiments.report import cell, seed_numbers, stats
from vlnjax import cli, fileio
from vlnjax.env.language import speaker
from vlnjax.env.world import dataset as D
from vlnjax.report import maps as maps_lib
from vlnjax.report import plots
from vlnjax.train import configs
from vlnjax.train import logger as logger_lib
from vlnjax.train import train as T

VARIANTS = (("baseline", None), ("ht", "ht"), ("img", "img"), ("img+ht", "img+ht"))
LABELS = {"baseline": "SMNA (baseline)", "ht": "+ room head (ht)", "img": "+ room head (img)",
          "img+ht": "+ room head (img+ht)"}
DECODERS = ("greedy", "beam", "progress")
DECODER_TITLES = {"greedy": "Greedy decoding", "beam": "Beam search", "progress": "Progress inference"}
SPLITS = ("val_seen", "val_unseen")
# (metric, column, rate, lower is better)
TABLE = (("NE", "NE (m)", False, True), ("oracle_error", "OE (m)", False, True), ("steps", "Steps", False, None),
         ("TL", "TL (m)", False, None), ("SPL", "SPL (%)", True, False), ("SR", "SR (%)", True, False),
         ("OSR", "OSR (%)", True, False))
CURVES = (("train", "loss", "total loss"), ("train", "action", "action CE"), ("train", "progress", "progress MSE"),
          ("train", "room", "room CE"), ("eval/val_unseen", "SR", "val_unseen SR"),
          ("eval/val_unseen", "SPL", "val_unseen SPL"), ("eval/val_unseen", "room_acc", "val_unseen room acc"))
COLOURS = {"baseline": "tab:red", "ht": "tab:orange", "img": "tab:purple", "img+ht": "tab:blue"}
QUICK = dict(seeds=2, iterations=4, beam_width=2)


def _tag(tag: str) -> str:
    return tag.replace("+", "_")


# ----------------------------------------------------------------------------- configs


def variant_configs(config: str, seeds: int, iterations: int | None = None, overrides=()) -> dict:
    """{variant: TrainConfig}: the base config without a room head, and with each room-head input."""

    if not isinstance(seeds, int) or seeds < 1:
        raise configs.ConfigError(f"--seeds must be a positive int, got {seeds!r}")
    ov = list(overrides) + ["seeds=" + ",".join(str(s) for s in range(seeds))]
    if iterations is not None:
        ov.append(f"iterations={iterations}")
    base = configs.get_config(config, ov)
    if base.model != "smna":
        raise configs.ConfigError(f"the room-classification study trains the Self-Monitoring agent: config {config!r} "
                                  f"has model={base.model!r} (use smna or one of its variants)")
    fix = []
    if not base.eval_every:
        fix.append(f"eval_every={base.iterations}")  # the final evaluation is needed
    if base.decode != "greedy":
        fix.append("decode=greedy")  # the periodic evaluations (curves) decode greedily
    out = {}
    for tag, head in VARIANTS:
        name = base.name.replace("_room_img_ht", "").replace("_room_img", "").replace("_room_ht", "")
        name = name if head is None else f"{name}+room_{_tag(tag)}"
        # no explicit room_head=none on a base without one: the baseline then has the named config's own model
        # kwargs, so its runs (e.g. experiments.results' smna job) resume / are reused here
        head_ov = [f"model.room_head={head or 'none'}"] if head or "room_head" in dict(base.model_kwargs) else []
        out[tag] = configs.apply_overrides(base, fix + head_ov + [f"name={name}"])
    return out


# ----------------------------------------------------------------------------- statistics


def gain_cell(diff, rate: bool, lower_better) -> str:
    if not math.isfinite(diff):
        return "-"
    s = f"{100 * diff:+.1f}" if rate else f"{diff:+.2f}"
    if lower_better is not None and abs(diff) > 0:
        better = diff < 0 if lower_better else diff > 0
        s += " ↑" if better else " ↓"
    return s


MENTIONS = (("names_room", "the instruction names a room"),
            ("final_names_goal_room", "the stop clause names the goal's room"))


def mention_flags(data, split: str) -> dict:
    """{flag: [M] bool per instruction row} from the text (``speaker.annotate``, i.e. ``speaker.parse``):
    ``names_room`` (mentions any room category) and ``final_names_goal_room`` (the final clause names the category
    of the goal viewpoint's room)."""


    s = data.split(split)
    ann = speaker.annotate(s.tasks.instructions, data.houses, s.tasks.episodes)
    k = np.array([int(str(iid).rsplit("_", 1)[-1]) for iid in s.instr_ids])
    rows = np.asarray(s.episode_index)
    k = np.minimum(k, ann["names_room"].shape[1] - 1)
    return {name: np.asarray(ann[name])[rows, k].astype(bool) for name, _ in MENTIONS}


def majority_rate(data, split: str, traj, traj_len) -> float:
    """Share of the most frequent room among the known-room viewpoints of trajectories [M, T + 1] (one seed)."""

    s = data.split(split)
    labels = np.asarray(data.room_label)
    seen = []
    for i in range(traj.shape[0]):
        nodes = traj[i, : int(traj_len[i])]
        seen.append(labels[int(s.episodes.house[i]), nodes])
    lab = np.concatenate(seen) if seen else np.zeros(0, int)
    lab = lab[lab >= 0]
    return float(np.bincount(lab).max() / lab.size) if lab.size else float("nan")


def logged_train_seconds(run_dir: Path) -> float:
    """Seconds spent in training iterations according to a run's metrics.jsonl (``ms_per_iteration`` x the
    iterations of each logged interval; evaluation and checkpoint time excluded), also across resumed runs."""

    total, prev = 0.0, 0
    for r in logger_lib.read_jsonl(run_dir / "metrics.jsonl"):
        if r.get("kind") == "train" and r.get("ms_per_iteration") is not None:
            total += r["ms_per_iteration"] * (r["iteration"] - prev) / 1000.0
            prev = r["iteration"]
    return total


# ----------------------------------------------------------------------------- the study


def run_study(config: str = "smna", seeds: int = 5, iterations: int | None = None, workdir=None, out=None,
              overrides=(), quick: bool = False, data=None, beam_width: int | None = None, progress_weight: float = 0.0,
              threshold: float = 0.1, maps: int = 3, progress: bool = True, note: str = "",
              length_penalty: float = 0.0) -> dict:
    """Train the four variants, evaluate every decoder, write the report; returns the numbers (also ``<out>.json``)."""


    t0 = time.time()
    if quick and not config.endswith("_tiny") and f"{config}_tiny" in configs.CONFIGS:
        config = f"{config}_tiny"
    beam_width = beam_width or (QUICK["beam_width"] if quick else 4)
    cfgs = variant_configs(config, seeds, iterations, overrides)
    base = cfgs["baseline"]
    workdir = Path(workdir or ("runs/room_aux_quick" if quick else "runs/room_aux"))
    out = Path(out or (workdir / "results_room_aux.md" if quick else "docs/results_room_aux.md"))
    out.parent.mkdir(parents=True, exist_ok=True)
    options = {"greedy": {}, "beam": {"beam_width": beam_width, "progress_weight": progress_weight,
                                      "length_penalty": length_penalty},
               "progress": {"threshold": threshold}}
    data = data or T.build_data(base, progress=progress)
    print(f"room_aux: {data.summary()}")
    timing = {"train_s": 0.0, "eval_s": 0.0}
    runs, results = {}, {}
    for tag, cfg in cfgs.items():
        print(f"room_aux: training {cfg.name} (seeds {list(cfg.seeds)}, {cfg.iterations} iterations)")
        t = time.time()
        run = T.train_and_evaluate(cfg, workdir / _tag(tag), data=data, progress=progress)
        timing["train_s"] += time.time() - t
        runs[tag] = run
        t = time.time()
        fns, agent_cfg = T.make_agent(cfg, data)
        results[tag] = {}
        for dec in DECODERS:
            final = run["final_eval"]
            if dec == "greedy" and final is not None and all(s in final for s in SPLITS):
                results[tag][dec] = {s: final[s] for s in SPLITS}  # the run's own final evaluation
            else:
                results[tag][dec] = T.evaluate_run(cfg, data, run["state"].params, SPLITS, decode=dec, fns=fns,
                                                      agent_cfg=agent_cfg, **options[dec])
        timing["eval_s"] += time.time() - t
    t = time.time()
    stem = out.with_suffix("")
    numbers = summarize(cfgs, data, results)
    curves_png = plot_curves(cfgs, workdir, Path(f"{stem}_curves.png"))
    map_info = draw_maps(data, results, numbers, stem, maps)
    timing["figures_s"] = time.time() - t
    timing["logged_train_s"] = {tag: logged_train_seconds(workdir / _tag(tag)) for tag in cfgs}
    timing["total_s"] = time.time() - t0
    device = jax.devices()[0]
    dcfg = T.dataset_config(base)
    meta = dict(config=config, seeds=list(base.seeds), iterations=base.iterations, dataset=data.summary(),
                dataset_record=D.record(dcfg) if dcfg is not None else None,
                model=dict(base.model_kwargs), batch_size=base.batch_size, forcing=base.forcing,
                weights=dict(action=base.weight_action, progress=base.weight_progress, room=base.weight_room),
                decoders=options, device=f"{device.platform} ({device.device_kind}, {jax.device_count()} device(s), "
                                         f"{os.cpu_count()} CPU cores)",
                date=time.strftime("%Y-%m-%d %H:%M"), timing=timing, workdir=str(workdir), quick=quick, note=note,
                xla_flags=os.environ.get("XLA_FLAGS", ""))
    fileio.write_text(out, markdown(meta, numbers, curves_png, map_info, out), "report")
    fileio.write_json(f"{stem}.json", {"meta": meta, "numbers": numbers, "maps": map_info}, "report JSON",
                      newline=False, indent=1,
                      default=lambda x: float(x) if isinstance(x, (np.floating, float)) else str(x))
    print(f"room_aux: wrote {out} ({timing['total_s']:.0f} s)")
    return {"meta": meta, "numbers": numbers, "maps": map_info, "out": out, "results": results, "runs": runs}


def summarize(cfgs, data, results) -> dict:
    """Per variant / decoder / split: per-seed metrics, mean, std; room accuracy; the room-mention split."""

    num = {"metrics": {}, "room": {}, "mention": {}}
    flags = {s: mention_flags(data, s) for s in SPLITS}
    known = {s: np.asarray(data.split(s).goal_known) for s in SPLITS}
    num["mention_counts"] = {
        s: {f: {"yes": int((flags[s][f] & known[s]).sum()), "no": int((~flags[s][f] & known[s]).sum())}
            for f, _ in MENTIONS} for s in SPLITS}
    for tag in cfgs:
        num["metrics"][tag], num["room"][tag], num["mention"][tag] = {}, {}, {}
        for dec, per_split in results[tag].items():
            num["metrics"][tag][dec] = {}
            for split, res in per_split.items():
                num["metrics"][tag][dec][split] = seed_numbers(res.per_seed)
        for split, res in results[tag]["greedy"].items():
            if "room_acc" in res.per_seed[0]:
                acc = [p["room_acc"] for p in res.per_seed]
                maj = [majority_rate(data, split, res.traj[s], res.traj_len[s]) for s in range(res.traj.shape[0])]
                num["room"][tag][split] = {"per_seed": acc, "mean": stats(acc)[0], "std": stats(acc)[1],
                                           "majority": stats(maj)[0]}
            d = {}
            for f, _ in MENTIONS:
                for group, sel in (("yes", flags[split][f] & known[split]), ("no", ~flags[split][f] & known[split])):
                    for m in ("SR", "SPL"):
                        v = res.per_episode[m][:, sel].mean(1) if sel.any() else np.full(res.traj.shape[0], np.nan)
                        d[f"{f}/{group}/{m}"] = {"per_seed": v.tolist(), "mean": stats(v)[0], "std": stats(v)[1]}
            num["mention"][tag][split] = d
    return num


# ----------------------------------------------------------------------------- figures


def plot_curves(cfgs, workdir: Path, path: Path) -> Path:
    """The CURVES panels, one line per variant (mean, min-max band over seeds)."""
    runs = {LABELS[tag]: logger_lib.read_jsonl(workdir / _tag(tag) / "metrics.jsonl") for tag in cfgs}
    colours = {LABELS[tag]: COLOURS[tag] for tag in cfgs}
    return plots.curve_panels(runs, CURVES, path, colours=colours, ncols=4)


def choose_episodes(base_sr, room_sr, base_traj, room_traj, houses, k: int) -> list[int]:
    """Up to k val_unseen rows: the room variant succeeds where the baseline fails, then paths that differ, then
    any; preferring different houses."""

    n = len(base_sr)
    differ = np.array([not np.array_equal(base_traj[i], room_traj[i]) for i in range(n)])
    groups = [np.nonzero((room_sr > 0) & (base_sr == 0))[0], np.nonzero((base_sr > 0) & (room_sr == 0))[0],
              np.nonzero(differ)[0], np.arange(n)]
    chosen, used_houses = [], set()
    for strict in (True, False):
        for g in groups:
            for i in g:
                if len(chosen) >= k:
                    return chosen
                if i in chosen or (strict and int(houses[i]) in used_houses):
                    continue
                chosen.append(int(i))
                used_houses.add(int(houses[i]))
    return chosen


def draw_maps(data, results, numbers, stem: Path, k: int) -> list[dict]:


    if k <= 0:
        return []
    split = "val_unseen"
    room_tags = [t for t in numbers["metrics"] if t != "baseline"]
    if not room_tags:
        return []
    best = max(room_tags, key=lambda t: numbers["metrics"][t]["greedy"][split]["SPL"]["mean"])
    rb, rr = results["baseline"]["greedy"][split], results[best]["greedy"][split]
    s = data.split(split)
    known = np.asarray(s.goal_known)
    rows = np.nonzero(known)[0]
    pick = choose_episodes(rb.per_episode["SR"][0][rows], rr.per_episode["SR"][0][rows], rb.traj[0][rows],
                           rr.traj[0][rows], np.asarray(s.episodes.house)[rows], k)
    out = []
    for j, i in enumerate(rows[pick]):
        h = int(s.episodes.house[i])
        ref = np.asarray(s.episodes.path[i])[: int(s.episodes.path_len[i])]
        bt = rb.traj[0, i, : int(rb.traj_len[0, i])]
        rt = rr.traj[0, i, : int(rr.traj_len[0, i])]
        fig = maps_lib.top_down_map(data.houses.index(h), path=[
            (ref, "tab:green", "reference"), (bt, COLOURS["baseline"], LABELS["baseline"]),
            (rt, COLOURS[best], LABELS[best])], title=f"{s.instr_ids[i]} ({data.scans.scans[h]})")
        path = Path(f"{stem}_map{j + 1}.png")
        fileio.save_figure(fig, path, "map", dpi=90)
        k_ = int(str(s.instr_ids[i]).rsplit("_", 1)[-1])
        texts = s.tasks.instructions[int(s.episode_index[i])]
        out.append(dict(png=str(path), instr_id=s.instr_ids[i], instruction=texts[min(k_, len(texts) - 1)],
                        variant=best, baseline_NE=float(rb.per_episode["NE"][0, i]),
                        variant_NE=float(rr.per_episode["NE"][0, i]), baseline_SR=float(rb.per_episode["SR"][0, i]),
                        variant_SR=float(rr.per_episode["SR"][0, i])))
    return out


# ----------------------------------------------------------------------------- markdown


def _rel(path, out: Path) -> str:
    try:
        return os.path.relpath(path, out.parent)
    except ValueError:
        return str(path)


def metric_table(numbers, dec: str) -> list[str]:
    cols = list(TABLE)
    if dec == "beam":
        cols.insert(4, ("TL_explored", "TL expl. (m)", False, None))
    head = ["Model"] + [f"{'seen' if s == 'val_seen' else 'unseen'} {c[1]}" for s in SPLITS for c in cols]
    lines = ["| " + " | ".join(head) + " |", "|---|" + "---:|" * (len(head) - 1)]
    met = numbers["metrics"]
    for tag in met:
        row = [LABELS[tag]]
        for s in SPLITS:
            for key, _, rate, _ in cols:
                d = met[tag][dec][s].get(key)
                row.append(cell(d["mean"], d["std"], rate) if d else "-")
        lines.append("| " + " | ".join(row) + " |")
        if tag != "baseline":
            g = ["  gain vs baseline"]
            for s in SPLITS:
                for key, _, rate, lower in cols:
                    a, b = met[tag][dec][s].get(key), met["baseline"][dec][s].get(key)
                    g.append(gain_cell(a["mean"] - b["mean"], rate, lower) if a and b else "-")
            lines.append("| *" + g[0].strip() + "* | " + " | ".join(g[1:]) + " |")
    return lines


def markdown(meta, numbers, curves_png, map_info, out: Path) -> str:
    t = meta["timing"]
    dec = meta["decoders"]
    L = [
        "# Room-classification auxiliary task for the Self-Monitoring agent",
        "",
        f"Generated by `python -m experiments.room_aux --config {meta['config']} --seeds {len(meta['seeds'])}"
        f"{' --quick' if meta['quick'] else ''}` on {meta['date']} ({meta['device']}).",
        f"**Wall-clock of the whole study: {t['total_s']:.0f} s** (training {t['train_s']:.0f} s, evaluation "
        f"{t['eval_s']:.0f} s, tables and figures {t['figures_s']:.0f} s; this invocation: runs resumed from their "
        f"checkpoints count only the remaining work). Training iterations per variant (from metrics.jsonl, also "
        f"across resumes): " + ", ".join(f"{LABELS[k]} {v:.0f} s" for k, v in t["logged_train_s"].items()) + ".",
        "",
        *([meta["note"], ""] if meta.get("note") else []),
        f"- Data: {meta['dataset']}.",
        f"- Model: SMNA (`{meta['config']}`, {meta['model'] or 'reference sizes'}), trained {meta['iterations']} "
        f"iterations, batch {meta['batch_size']}, {meta['forcing']} forcing, loss weights {meta['weights']} "
        f"(the room term only for the room-head variants). Seeds {meta['seeds']}, trained together (vmapped).",
        "- Variants: room head (two-layer MLP, 11 classes) on `ht` (action LSTM state), `img` (grounded visual "
        "feature), `img+ht` (both).",
        f"- Decoders: greedy; beam search (width {dec['beam']['beam_width']}, progress weight "
        f"{dec['beam']['progress_weight']}, length penalty {dec['beam'].get('length_penalty', 0.0)}; *TL expl.* = "
        f"the length the search walks, visiting every expanded viewpoint); progress inference (step back when the "
        f"progress estimate drops by more than "
        f"{dec['progress']['threshold']}).",
        "- Cells: mean ± sample std over seeds (final iteration). Rates in %. *gain*: variant mean - baseline mean "
        "(percentage points for rates); ↑ better, ↓ worse. OE = oracle error.",
    ]
    if meta["quick"]:
        L += ["", "> **Smoke run (`--quick`)**: tiny data, a few iterations: the numbers only show that the pipeline "
                  "works; they say nothing about the method."]
    for d in DECODERS:
        L += ["", f"## {DECODER_TITLES[d]}", ""] + metric_table(numbers, d)
    L += ["", "## Room-classification accuracy", "",
          "Per decision step of the greedy trajectories, over steps at viewpoints with a known room (chance "
          "reference: the share of the most frequent room among the visited viewpoints).", "",
          "| Model | " + " | ".join(f"{s} acc (%) | {s} majority (%)" for s in SPLITS) + " |",
          "|---|" + "---:|" * (2 * len(SPLITS))]
    for tag, r in numbers["room"].items():
        if r:
            L.append(f"| {LABELS[tag]} | " + " | ".join(
                f"{cell(r[s]['mean'], r[s]['std'], True)} | {100 * r[s]['majority']:.1f}" for s in SPLITS) + " |")
    mc = numbers["mention_counts"]
    L += ["", "## Instructions that mention a room vs not (greedy)", "",
          "Flags from the instruction text alone (`vlnjax.env.speaker.annotate`, i.e. `speaker.parse`). SR / SPL "
          "(%) of the episodes with the flag (*yes*) and without (*no*); n = episodes."]
    for f, title in MENTIONS:
        counts = "; ".join(f"{s}: yes {mc[s][f]['yes']}, no {mc[s][f]['no']}" for s in SPLITS)
        L += ["", f"**{title[0].upper() + title[1:]}** (n: {counts})", "",
              "| Model | " + " | ".join(f"{s} {g} {m}" for s in SPLITS for g in ("yes", "no") for m in ("SR", "SPL"))
              + " |", "|---|" + "---:|" * (4 * len(SPLITS))]
        for tag, per in numbers["mention"].items():
            L.append(f"| {LABELS[tag]} | " + " | ".join(
                cell(per[s][f"{f}/{g}/{m}"]["mean"], per[s][f"{f}/{g}/{m}"]["std"], True) for s in SPLITS
                for g in ("yes", "no") for m in ("SR", "SPL")) + " |")
    L += ["", "## Training curves", "", "Mean ± std over seeds (bands); val_unseen numbers from the periodic greedy "
          "evaluations during training.", "", f"![training curves]({_rel(curves_png, out)})"]
    if map_info:
        L += ["", "## Example trajectories (val_unseen, seed 0, greedy)", "",
              "Green: reference path; red: baseline; blue/purple/orange: the room variant with the best val_unseen "
              "greedy SPL. Circle = start, star = end."]
        for m in map_info:
            L += ["", f"**{m['instr_id']}** — *{m['instruction']}*  ",
                  f"baseline NE {m['baseline_NE']:.2f} m ({'success' if m['baseline_SR'] else 'fail'}), "
                  f"{LABELS[m['variant']]} NE {m['variant_NE']:.2f} m ({'success' if m['variant_SR'] else 'fail'})",
                  "", f"![{m['instr_id']}]({_rel(m['png'], out)})"]
    L += ["", f"Runs (checkpoints, metrics.jsonl, results files): `{meta['workdir']}`. All numbers, per seed: "
              f"`{out.with_suffix('.json').name}`.", ""]
    return "\n".join(L)


# ----------------------------------------------------------------------------- CLI


def parse_args(argv=None):
    p = cli.ArgumentParser(prog="python -m experiments.room_aux", description=__doc__.split("\n\n")[0],
                           formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("--config", default="smna", help="SMNA config (default smna; --quick uses its _tiny variant)")
    p.add_argument("--seeds", type=cli.positive_int, default=None,
                   help="seeds 0..N-1 per variant (default 5; --quick 2)")
    p.add_argument("--iterations", type=cli.positive_int, default=None,
                   help="training iterations (default: the config's)")
    p.add_argument("--workdir", default=None, type=cli.output_dir, help="runs folder (default runs/room_aux)")
    p.add_argument("--out", default=None, type=cli.output_file,
                   help="markdown report (default docs/results_room_aux.md; --quick: in the "
                        "workdir); PNGs and JSON beside it")
    p.add_argument("overrides", nargs="*", metavar="key=value", help="config overrides for every variant")
    p.add_argument("--set", nargs="*", default=[], help=argparse.SUPPRESS)  # deprecated spelling
    p.add_argument("--beam-width", type=cli.positive_int, default=None, help="beam search width (default 4; --quick 2)")
    p.add_argument("--progress-weight", type=cli.nonneg_float, default=0.0,
                   help="beam search: weight of the progress monitor")
    p.add_argument("--length-penalty", type=cli.nonneg_float, default=0.0,
                   help="beam search: rank finished paths by logprob / n_actions ** this (0 = summed logprob)")
    p.add_argument("--threshold", type=cli.nonneg_float, default=0.1,
                   help="progress inference: step back on a larger drop")
    p.add_argument("--maps", type=cli.nonneg_int, default=3, help="trajectory maps to draw (default 3)")
    p.add_argument("--quick", action="store_true", help="tiny smoke run: _tiny config, 2 seeds, 4 iterations")
    p.add_argument("--note", default="", help="a paragraph for the top of the report (e.g. the scale of the run)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    return p.parse_args(argv)


def main(argv=None) -> int:
    return cli.run_main(_main, argv)


def _main(argv) -> int:
    args = parse_args(argv)
    if args.quick and "jax" not in sys.modules and "xla_backend_optimization_level" not in os.environ.get(
            "XLA_FLAGS", ""):
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_backend_optimization_level=0").strip()
    seeds = args.seeds or (QUICK["seeds"] if args.quick else 5)
    iterations = args.iterations or (QUICK["iterations"] if args.quick else None)
    overrides = configs.cli_overrides(args.overrides, args.set)
    if args.quick and not any(o.startswith(("log_every=", "eval_every=")) for o in overrides):
        overrides += ["log_every=1", f"eval_every={max(iterations // 2, 1)}"]
    run_study(args.config, seeds, iterations, args.workdir, args.out, overrides, args.quick, beam_width=args.beam_width,
              progress_weight=args.progress_weight, length_penalty=args.length_penalty, threshold=args.threshold,
              maps=args.maps, progress=not args.no_progress, note=args.note)
    return 0


if __name__ == "__main__":
    sys.exit(main())
