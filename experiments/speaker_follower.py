"""The Speaker-Follower study: a neural speaker for data augmentation and pragmatic inference, and EnvDrop.

    python -m experiments.speaker_follower [--config follower] [--seeds 5] [--iterations N] [--speaker-iterations N]
        [--aug-paths 12000] [--schedule mixed|pretrain] [--envdrop 0.4] [--beam-width 8] [--lambdas 0,0.1,...]
        [--workdir runs/speaker_follower] [--out docs/results_speaker_follower.md] [--deadline SECONDS]
        [--speaker-set key=value ...] [key=value ...]
    python -m experiments.speaker_follower --quick        # tiny smoke run (tiny data, 2 seeds, a few iterations)

Rows (seeds 0..N-1 per trained follower, vmapped; cells mean ± sample std over seeds; Welch's t of each row against
the follower on SR and SPL):

* **follower**: ``--config`` (default ``follower``) trained on the train split, greedy decoding;
* **+ augmentation**: the same trained on train + ``--aug-paths`` augmented paths (new shortest paths in the train
  houses, as distributed as the train split's, described by the neural speaker, greedy;
  ``vlnjax.train.augment``), ``--schedule mixed`` (default: half of every batch augmented, EnvDrop-style) or
  ``pretrain`` (the Speaker-Follower's: the first half of the iterations on augmented data only, then the train
  split only);
* **+ pragmatic inference**: the follower's beam search (``--beam-width``), the finished routes reranked by
  ``lambda log P_speaker(instruction | route) + (1 - lambda) log P_follower(route | instruction)``
  (``vlnjax.train.pragmatic``); lambda chosen on val_seen (best mean SR) from ``--lambdas``, the same lambda on
  val_unseen; ``TL expl.`` is the length the search walks (R2R's beam-search convention); the lambda = 0 row (plain
  beam search) is reported beside it;
* **+ both**: augmentation + pragmatic inference;
* **+ environmental dropout**: as + augmentation, the augmented instructions generated, and followed, through a
  feature-channel dropout mask per instruction (``--envdrop`` rate; Tan et al. 2019).

One neural speaker (``--speaker-config``, default ``speaker``, seed 0, the followers' model sizes unless
``--speaker-set`` says otherwise) serves every row; its BLEU and statistics against the reference instructions are
on the page. Every stage is resumable: training runs resume from their checkpoints in ``workdir/<stage>``, the
augmented task files and every finished row are kept (``<out>.json`` is rewritten after each row), so rerunning the
same command continues where it stopped. ``--deadline S``: stop starting new work S seconds after the start (a
training run in progress checkpoints and stops), write what is done and exit 0; rerun to continue (e.g. one GPU
call at a time). Exit status 2 on bad input, 3 on NaN/Inf.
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
import numpy as np
from matplotlib.figure import Figure

from experiments import augment as augment_cli
from experiments import r2r_check
from experiments.report import cell, seed_numbers
from experiments.results import COLUMNS
from vlnjax import cli, fileio
from vlnjax.env import r2r
from vlnjax.report import stats as stats_lib
from vlnjax.train import augment, pragmatic
from vlnjax.train import configs
from vlnjax.train import evaluate as eval_lib
from vlnjax.train import neural_speaker as NS
from vlnjax.train import train as T

SPLITS = ("val_seen", "val_unseen")
LABELS = {"follower": "follower", "beam": "follower + beam search (λ = 0)", "aug": "+ augmentation",
          "pragmatic": "+ pragmatic inference", "both": "+ both (augmentation + pragmatic)",
          "envdrop": "+ environmental dropout"}
ORDER = ("follower", "aug", "beam", "pragmatic", "both", "envdrop")
LAMBDAS = tuple(round(0.05 * i, 2) for i in range(21))
QUICK = dict(seeds=2, iterations=6, speaker_iterations=6, aug_paths=24, beam_width=2, lambdas=(0.0, 0.5, 1.0))


class OutOfTime(Exception):
    """The deadline passed: the work done so far is saved; rerun to continue."""


# ----------------------------------------------------------------------------- configs


def study_configs(config="follower", speaker_config="speaker", seeds=5, iterations=None, speaker_iterations=None,
                  overrides=(), speaker_overrides=None, schedule="mixed", aug_files=None) -> dict:
    """{"follower", "aug", "envdrop", "speaker": TrainConfig}, validated before anything runs."""
    if schedule not in ("mixed", "pretrain"):
        raise configs.ConfigError(f"--schedule must be 'mixed' or 'pretrain', got {schedule!r}")
    ov = list(overrides) + ["seeds=" + ",".join(str(s) for s in range(seeds))]
    if iterations is not None:
        ov.append(f"iterations={iterations}")
    base = configs.get_config(config, ov)
    if base.model == "speaker":
        raise configs.ConfigError(f"--config {config}: the followers' config trains a navigation agent, not the "
                                  f"speaker")
    if base.action_space != "panoramic":
        raise configs.ConfigError(f"--config {config}: beam search and the speaker's routes need the panoramic action "
                                  f"space (model {base.model!r} is {base.action_space})")
    fix = [f"eval_every={base.iterations}"] if not base.eval_every or base.eval_every > base.iterations else []
    base = configs.apply_overrides(base, fix)
    sched = ["aug_ratio=0.5", "aug_pretrain=0"] if schedule == "mixed" else \
        ["aug_ratio=0", f"aug_pretrain={base.iterations // 2}"]
    files = aug_files or {"aug": "R2R_aug.json", "envdrop": "R2R_aug_envdrop.json"}
    out = {"follower": base}
    for tag in ("aug", "envdrop"):
        out[tag] = configs.apply_overrides(base, sched + [f"aug_tasks={files[tag]}", f"name={base.name}+{tag}"])
    data_ov = [f"dataset={base.dataset}", f"features={base.features}", f"max_steps={base.max_steps}"]
    if base.real_r2r:
        data_ov += [f"r2r_connectivity={base.r2r_connectivity}", "r2r_tasks=" + ",".join(base.r2r_tasks)]
        data_ov += [f"r2r_features={base.r2r_features}"] if base.r2r_features else []
    model_ov = [f"model.{k}={v}" for k, v in base.model_kwargs if k in ("hidden", "word_embed", "img_proj", "dropout")]
    sp = model_ov + data_ov + ["seeds=0"] + list(speaker_overrides or ())
    if speaker_iterations is not None:
        sp.append(f"iterations={speaker_iterations}")
    spk = configs.get_config(speaker_config, sp)
    if spk.model != "speaker":
        raise configs.ConfigError(f"--speaker-config {speaker_config}: not a neural speaker config "
                                  f"(model={spk.model!r})")
    out["speaker"] = configs.apply_overrides(spk, [f"eval_every={spk.iterations}"] if not spk.eval_every or
                                             spk.eval_every > spk.iterations else [])
    for c in out.values():
        T.check_config(c)
    return out


# ----------------------------------------------------------------------------- stages


def split_numbers(per_seed: list) -> dict:
    out = seed_numbers(per_seed)
    out["episodes"] = int(per_seed[0].get("episodes", 0))
    return out


def train_row(cfg, workdir: Path, data, deadline, progress) -> dict:
    t = time.time()
    res = T.train_and_evaluate(cfg, workdir, data=data, progress=progress, deadline=deadline)
    if res["interrupted"]:
        raise OutOfTime(f"training {cfg.name} stopped at iteration {res['iterations']} of {cfg.iterations}")
    evals = res["final_eval"] or T.evaluate_run(cfg, data, res["state"].params, SPLITS)
    return {"config": cfg.to_dict(), "iterations": int(res["iterations"]), "seeds": list(cfg.seeds),
            "workdir": str(workdir), "decode": "greedy", "wall_s": time.time() - t,
            "splits": {s: split_numbers(evals[s].per_seed) for s in SPLITS}}


def load_latest(workdir: Path, data):
    """(cfg, fns, agent_cfg, params [S]) of a run's latest checkpoint."""
    cfg, _, fns, agent_cfg, state, _ = T.load_run(workdir / "checkpoints" / "latest", data=data)
    return cfg, fns, agent_cfg, state.params


def pragmatic_rows(follower_dir: Path, data, speaker, beam_width: int, lambdas, batch_size: int = 32,
                   length_penalty: float = 0.5) -> dict:
    """{"beam": row at lambda = 0, "pragmatic": row at the lambda best on val_seen} of a trained follower."""
    t = time.time()
    cfg, fns, agent_cfg, params = load_latest(follower_dir, data)
    model, sparams = speaker
    policy, env = T.policy_and_env(cfg, fns, agent_cfg)
    world = T.make_world(cfg, data, agent_cfg)
    fn = pragmatic.make_candidates_fn(policy, env, model, beam_width, length_penalty)
    sweep, numbers = {}, {}
    for split in SPLITS:
        arrays = data.arrays(split, cfg.blank_language)
        cands = pragmatic.decode_candidates(fn, params, sparams, world, arrays, batch_size, cfg.seeds)
        known = data.split(split).goal_known
        for lam in lambdas:
            traj, traj_len, explored = pragmatic.rerank(cands, lam, world, data.split(split).episodes)
            per_seed, _ = eval_lib.score(data, split, traj, traj_len, world.houses)
            for d, e in zip(per_seed, explored):
                d["TL_explored"] = float(np.asarray(e, np.float64)[known].mean())
            numbers[(split, lam)] = per_seed
            sr = [d["SR"] for d in per_seed]
            sweep.setdefault(split, {})[str(lam)] = {"SR": float(np.mean(sr)),
                                                     "SPL": float(np.mean([d["SPL"] for d in per_seed]))}
    best = max(lambdas, key=lambda lam: (sweep["val_seen"][str(lam)]["SR"], sweep["val_seen"][str(lam)]["SPL"],
                                         -lam))
    wall = time.time() - t
    base = {"config": cfg.to_dict(), "iterations": cfg.iterations, "seeds": list(cfg.seeds),
            "workdir": str(follower_dir), "beam_width": beam_width, "length_penalty": length_penalty, "wall_s": wall}
    rows = {}
    for tag, lam in (("beam", 0.0), ("pragmatic", best)):
        how = f"beam {beam_width}, α {length_penalty:g}" + (f", pragmatic λ = {lam:g}" if tag == "pragmatic" else "")
        rows[tag] = dict(base, decode=how, lambda_=lam, splits={s: split_numbers(numbers[(s, lam)]) for s in SPLITS})
    rows["pragmatic"]["sweep"] = sweep
    return rows


def make_aug_files(speaker_dir: Path, outdir: Path, data, n: int, envdrop: float, seed: int, batch_size: int,
                   progress: bool) -> dict:
    """The two augmented task files (the same paths; greedy instructions, without / with environmental dropout)
    and their check against exported connectivity (``r2r_check --strict``)."""
    info = {}
    for tag, rate in (("aug", 0.0), ("envdrop", envdrop)):
        f = outdir / ("R2R_aug.json" if tag == "aug" else "R2R_aug_envdrop.json")
        info[tag] = augment_cli.generate(speaker_dir / "checkpoints" / "latest", n, f, envdrop=rate, seed=seed,
                                         data=data, batch_size=batch_size, progress=progress,
                                         connectivity=outdir / "connectivity" if data.source == "synthetic" else None)
        if data.source == "synthetic":
            args = ["--connectivity", str(outdir / "connectivity"), "--tasks", str(f), "--strict"]
            info[tag]["r2r_check_rc"] = r2r_check.main(args)
        info[tag]["path_lengths_are_geodesic"] = shortest_path_check(f, data)
    return info


def shortest_path_check(path, data) -> bool:
    """Every augmented path's summed edge lengths equal its start-goal geodesic (it is a shortest path)."""
    rows = augment.load_rows(path, data)
    ep = rows.episodes
    hs = data.houses
    ok = True
    for i in range(len(ep.house)):
        h, n = int(ep.house[i]), int(ep.path_len[i])
        nodes = np.asarray(ep.path[i])[:n]
        length = 0.0
        for a, b in zip(nodes[:-1], nodes[1:]):
            k = int(np.nonzero((np.asarray(hs.nbr[h, a]) == b) & np.asarray(hs.nbr_mask[h, a]))[0][0])
            length += float(hs.edge_len[h, a, k])
        ok &= abs(length - float(hs.dist[h, nodes[0], nodes[-1]])) < 1e-3
    return bool(ok)


def welch(rows: dict, base: str = "follower") -> dict:
    """{row: {split: {metric: Welch's t-test (``stats.welch``) of the row's seeds against the base row's}}} for SR
    and SPL; None where a side has fewer than 2 seeds."""
    out = {}
    for k, r in rows.items():
        if k == base or base not in rows:
            continue
        out[k] = {}
        for s in SPLITS:
            if s not in r["splits"]:
                continue
            out[k][s] = {}
            for m in ("SR", "SPL"):
                a, b = r["splits"][s][m]["per_seed"], rows[base]["splits"][s][m]["per_seed"]
                out[k][s][m] = stats_lib.welch(a, b) if min(len(a), len(b)) >= 2 else None
    return out


# ----------------------------------------------------------------------------- the study


def run_study(config="follower", speaker_config="speaker", seeds=5, iterations=None, speaker_iterations=None,
              overrides=(), speaker_overrides=None, schedule="mixed", aug_paths=12000, envdrop=0.4, beam_width=8,
              lambdas=LAMBDAS, workdir=None, out=None, deadline=None, quick=False, progress=True, note="",
              data=None, batch_size=256, pragmatic_batch=32, length_penalty=0.5) -> dict:
    t0 = time.time()
    stop_at = None if deadline is None else t0 + float(deadline)
    workdir = Path(workdir or ("runs/speaker_follower_quick" if quick else "runs/speaker_follower"))
    out = Path(out or (workdir / "results_speaker_follower.md" if quick else "docs/results_speaker_follower.md"))
    aug_dir = workdir / "aug_data"
    files = {"aug": str(aug_dir / "R2R_aug.json"), "envdrop": str(aug_dir / "R2R_aug_envdrop.json")}
    cfgs = study_configs(config, speaker_config, seeds, iterations, speaker_iterations, overrides, speaker_overrides,
                         schedule, files)
    fileio.check_output_file(out, "report")
    doc = {"meta": {}, "rows": {}, "speaker": None, "augment": None}
    if out.with_suffix(".json").exists():  # resume: keep the finished rows
        old = fileio.read_json(out.with_suffix(".json"), "study JSON")
        if isinstance(old, dict) and old.get("meta", {}).get("configs") == {k: c.to_dict() for k, c in cfgs.items()}:
            doc.update({k: old.get(k) for k in ("rows", "speaker", "augment")})
            doc["rows"] = doc["rows"] or {}
            print(f"speaker_follower: resuming {out.with_suffix('.json')} ({', '.join(doc['rows']) or 'no rows yet'})")
    data = data or T.build_data(cfgs["follower"], progress=progress)
    device = jax.devices()[0]
    doc["meta"] = dict(
        configs={k: c.to_dict() for k, c in cfgs.items()}, seeds=seeds, schedule=schedule, aug_paths=aug_paths,
        envdrop=envdrop, beam_width=beam_width, length_penalty=length_penalty, lambdas=list(lambdas),
        data=data.summary(), quick=quick, note=note,
        device=f"{device.platform} ({device.device_kind}, {jax.device_count()} device(s), {os.cpu_count()} CPU cores)",
        date=time.strftime("%Y-%m-%d %H:%M"), commit=_commit(), workdir=str(workdir),
        command=_command(sys.argv[1:]) if __name__ == "__main__" else "")
    timing = doc["meta"].setdefault("timing", {})

    def save():
        doc["meta"]["total_s"] = time.time() - t0
        write(doc, out)

    def check_time(what):
        if stop_at is not None and time.time() >= stop_at:
            raise OutOfTime(f"deadline reached before {what}")

    try:
        if "follower" not in doc["rows"]:
            check_time("the follower")
            doc["rows"]["follower"] = train_row(cfgs["follower"], workdir / "follower", data, stop_at, progress)
            save()
        speaker_dir = workdir / "speaker"
        if doc["speaker"] is None:
            check_time("the neural speaker")
            t = time.time()
            res = T.train_and_evaluate(cfgs["speaker"], speaker_dir, data=data, progress=progress, deadline=stop_at)
            if res["interrupted"]:
                raise OutOfTime(f"speaker training stopped at iteration {res['iterations']}")
            scfg, sfns, sacfg, sparams = load_latest(speaker_dir, data)
            senv, sworld = T.make_env(scfg, sacfg), T.make_world(scfg, data, sacfg)
            doc["speaker"] = {"report": NS.report(sfns.model, sparams, senv, sworld, data, SPLITS, batch_size),
                              "iterations": scfg.iterations, "config": scfg.to_dict(), "wall_s": time.time() - t}
            save()
        scfg, sfns, _, sparams = load_latest(speaker_dir, data)
        speaker = (sfns.model, jax.tree_util.tree_map(lambda x: x[0], sparams))

        def pragmatic_row(tag, src):
            if tag not in doc["rows"]:
                check_time(LABELS[tag])
                got = pragmatic_rows(workdir / src, data, speaker, beam_width, lambdas, pragmatic_batch,
                                     length_penalty)
                if tag == "pragmatic":
                    doc["rows"]["beam"] = got["beam"]
                else:
                    doc["rows"]["aug_beam"] = dict(got["beam"], label="+ augmentation + beam search (λ = 0)")
                doc["rows"][tag] = got["pragmatic"]
                save()

        def train_tag(tag):
            if tag not in doc["rows"]:
                check_time(LABELS[tag])
                doc["rows"][tag] = train_row(cfgs[tag], workdir / f"follower_{tag}", data, stop_at, progress)
                save()

        # the cheapest rows first (a deadline then cuts the costliest): pragmatic inference needs no more training
        pragmatic_row("pragmatic", "follower")
        if doc["augment"] is None or not all(Path(f).exists() for f in files.values()):
            check_time("the augmented paths")
            t = time.time()
            doc["augment"] = make_aug_files(speaker_dir, aug_dir, data, aug_paths, envdrop, 0, batch_size, progress)
            timing["augment_s"] = time.time() - t
            save()
        train_tag("aug")
        pragmatic_row("both", "follower_aug")
        train_tag("envdrop")
        doc["meta"]["complete"] = True
    except OutOfTime as e:
        doc["meta"]["complete"] = False
        doc["meta"]["stopped"] = str(e)
        print(f"speaker_follower: {e}; the finished rows are in {out.with_suffix('.json')}: rerun the same command to "
              f"continue")
    doc["welch"] = welch(doc["rows"])
    png = plot_lambda(doc, Path(f"{out.with_suffix('')}_lambda.png"))
    doc["meta"]["lambda_png"] = png.name if png else None
    save()
    return doc


def _command(argv) -> str:
    """The command line, without the --note paragraph (it is on the page already)."""
    out, skip = [], False
    for a in argv:
        if skip:
            skip = False
        elif a == "--note":
            skip = True
        elif not a.startswith("--note="):
            out.append(a)
    return " ".join(["python -m experiments.speaker_follower"] + out)


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=10,
                              cwd=Path(__file__).resolve().parents[1]).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


# ----------------------------------------------------------------------------- report


def plot_lambda(doc: dict, path: Path):
    """SR against lambda (val_seen / val_unseen) for the pragmatic rows; None before they exist."""
    rows = [(k, doc["rows"][k]) for k in ("pragmatic", "both") if k in doc["rows"]]
    if not rows:
        return None
    fig = Figure(figsize=(5.2, 3.6))
    ax = fig.subplots()
    for (k, r), colour in zip(rows, ("tab:blue", "tab:orange")):
        for split, ls in (("val_seen", "--"), ("val_unseen", "-")):
            sw = r["sweep"][split]
            keys = sorted(sw, key=float)
            ax.plot([float(x) for x in keys], [100 * sw[x]["SR"] for x in keys], ls=ls, color=colour, marker="o", ms=3,
                    label=f"{LABELS[k]}, {split}")
        ax.axvline(r["lambda_"], color=colour, lw=0.8, alpha=0.6)
    ax.set_xlabel("λ (weight of the speaker)")
    ax.set_ylabel("SR (%, mean over seeds)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fileio.save_figure(fig, path, "lambda figure", dpi=110)


def _label(k, r):
    return r.get("label") or LABELS.get(k, k)


def _keys(rows):
    known = ["follower", "aug", "beam", "pragmatic", "aug_beam", "both", "envdrop"]
    return [k for k in known if k in rows] + [k for k in rows if k not in known]


def markdown(doc: dict) -> str:
    meta, rows = doc["meta"], doc["rows"]
    fol = meta["configs"]["follower"]
    L = ["# Speaker-Follower: augmentation, pragmatic inference, environmental dropout", "",
         f"Benchmark: {meta['data']} (commit `{meta.get('commit') or '?'}`). Device: {meta['device']}; "
         f"{meta['date']}; wall-clock of this invocation {meta.get('total_s', 0):.0f} s.",
         f"Followers: `{fol['name']}` ({fol['model']}, {fol['model_kwargs'] or 'reference sizes'}), "
         f"{fol['iterations']} iterations at batch {fol['batch_size']}, lr {fol['lr']}, {fol['forcing']} forcing, "
         f"seeds {list(range(meta['seeds']))} trained together (vmapped). Cells: mean ± sample std over seeds; rates "
         f"in %. Augmentation: {meta['aug_paths']} paths, schedule `{meta['schedule']}` ("
         + ("half of every batch from the augmented paths, EnvDrop-style" if meta["schedule"] == "mixed" else
            "the first half of the iterations on augmented paths only, then the train split only (Speaker-Follower)")
         + f"); environmental dropout rate {meta['envdrop']}; beam width {meta['beam_width']}, length penalty α "
         f"{meta.get('length_penalty', 0)} (finished routes ranked by log P_F / n_actions^α, which is also the "
         f"follower's term of the reranking); λ from "
         f"{meta['lambdas']} chosen on val_seen (best mean SR).", ""]
    if meta.get("command"):
        L += [f"Command: `{meta['command']}`", ""]
    if meta.get("note"):
        L += [meta["note"], ""]
    if meta.get("quick"):
        L += ["> **Smoke run (`--quick`)**: tiny data, a few iterations: the numbers only show that the pipeline "
              "works.", ""]
    if not meta.get("complete", False):
        L += [f"> **Incomplete**: {meta.get('stopped', 'not finished')}; rerun the command to continue.", ""]
    cols = list(COLUMNS) + [("TL_explored", "TL expl. (m)", False)]
    for split in SPLITS:
        L += [f"## {split}", "", "| row | seeds | iterations | decoding | " + " | ".join(c[1] for c in cols) + " |",
              "|---|---:|---:|---|" + "---:|" * len(cols)]
        for k in _keys(rows):
            r = rows[k]
            d = r["splits"].get(split)
            if not d:
                continue
            cells = [cell(d[m]["mean"], d[m]["std"], rate) if m in d else "-" for m, _, rate in cols]
            L.append(f"| {_label(k, r)} | {len(r['seeds'])} | {r['iterations']} | {r['decode']} | "
                     + " | ".join(cells) + " |")
        L.append("")
    wt = doc.get("welch") or {}
    if wt:
        L += ["## Welch's t-test against the follower", "",
              "Difference of means (percentage points), Welch's t, its degrees of freedom and the two-sided p-value "
              "over the seeds.", "",
              "| row | split | ΔSR | t | dof | p | ΔSPL | t | dof | p |", "|---|---|" + "---:|" * 8]
        for k in _keys(rows):
            for split, m in wt.get(k, {}).items():
                c = []
                for name in ("SR", "SPL"):
                    w = m[name]
                    c += ["-"] * 4 if w is None else [f"{100 * w['diff']:+.1f}", f"{w['t']:.2f}", f"{w['dof']:.1f}",
                                                      f"{w['p']:.3f}"]
                L.append(f"| {_label(k, rows[k])} | {split} | " + " | ".join(c) + " |")
        L.append("")
    for k in ("pragmatic", "both"):
        if k in rows:
            sw = rows[k]["sweep"]
            lams = sorted(sw["val_seen"], key=float)
            L += [f"**λ sweep, {_label(k, rows[k])}** (SR %, mean over seeds; chosen λ = {rows[k]['lambda_']:g})", "",
                  "| λ | " + " | ".join(lams) + " |", "|---|" + "---:|" * len(lams)]
            for split in SPLITS:
                L.append(f"| {split} | " + " | ".join(f"{100 * sw[split][x]['SR']:.1f}" for x in lams) + " |")
            L.append("")
    if meta.get("lambda_png"):
        L += [f"![SR against λ]({meta['lambda_png']})", ""]
    L += speaker_section(doc.get("speaker"))
    L += augment_section(doc.get("augment"))
    L += ["## Runs", "", "| row | workdir | wall-clock (s) |", "|---|---|---:|"]
    for k in _keys(rows):
        L.append(f"| {_label(k, rows[k])} | `{rows[k].get('workdir', '-')}` | {rows[k].get('wall_s', 0):.0f} |")
    L += ["", f"All numbers, per seed: `{Path(meta.get('out', 'results_speaker_follower.json')).name}`.", ""]
    return "\n".join(L)


def speaker_section(sp) -> list:
    if not sp:
        return []
    cfg = sp["config"]
    L = ["## The neural speaker", "",
         f"`{cfg['name']}` ({dict(cfg['model_kwargs']) or 'reference sizes'}), {sp['iterations']} iterations at "
         f"batch {cfg['batch_size']}, seed {cfg['seeds'][0]}, greedy decoding. BLEU: corpus BLEU-4 of one instruction "
         "per path against all the path's reference instructions (the project's tokens: lower-cased words and "
         "punctuation, no smoothing); for the references, each path's first instruction against its other two (how "
         "much references agree). Words exclude punctuation; vocabulary = distinct words used; landmarks = object "
         "mentions (`speaker.parse`) per instruction, *visible* = an object of that class (and colour) is seen from a "
         "viewpoint of the path (32 x 32 renders of the 36 views), *in house* = exists anywhere in the house.", "",
         "| split | instructions | BLEU-1 | BLEU-2 | BLEU-3 | BLEU-4 | words | vocabulary | landmarks / instr. | "
         "visible (%) | in house (%) |", "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    keys = ("BLEU1", "BLEU2", "BLEU3", "BLEU4", "words_mean", "vocabulary", "landmarks_per_instruction",
            "share_visible", "share_in_house")
    fmt = {"vocabulary": "{:.0f}", "words_mean": "{:.1f}", "landmarks_per_instruction": "{:.2f}"}
    for split, r in sp["report"].items():
        neural = {k: v["mean"] for k, v in r["neural"].items()}
        for who, d in (("neural speaker", neural), ("references", r["reference"])):
            cells = []
            for k in keys:
                v = d.get(k)
                if v is None or not math.isfinite(v):
                    cells.append("-")
                elif k.startswith(("BLEU", "share")):
                    cells.append(f"{100 * v:.1f}")
                else:
                    cells.append(fmt[k].format(v))
            L.append(f"| {split} ({r['paths']} paths) | {who} | " + " | ".join(cells) + " |")
    ex = sp["report"].get("val_unseen", {}).get("examples", [])
    if ex:
        L += ["", "Examples (val_unseen):", ""]
        for e in ex:
            L += [f"- path {e['path_id']}: *neural speaker*: {e['neural']}  ", f"  *reference*: {e['references'][0]}"]
    L.append("")
    return L


def augment_section(aug) -> list:
    if not aug:
        return []
    a, t = aug["aug"]["paths"], aug["aug"]["train"]
    L = ["## Augmented paths", "",
         f"{a['paths']} new shortest paths in the train houses (start-goal pairs unused by train / val_seen): hops "
         f"{a['hops_mean']:.2f} ({a['hops_min']}-{a['hops_max']}; train {t['hops_mean']:.2f}), metres "
         f"{a['metres_mean']:.2f} ({a['metres_min']:.1f}-{a['metres_max']:.1f}; train {t['metres_mean']:.2f}); hop "
         f"shares {a['hop_share']} (train {t['hop_share']}).", ""]
    rate = aug["envdrop"]["envdrop"]
    for tag, title in (("aug", "greedy"), ("envdrop", f"greedy through environmental dropout {rate}")):
        ins = aug[tag]["instructions"]
        chk = aug[tag].get("r2r_check_rc")
        L.append(f"- `{Path(aug[tag]['file']).name}` ({title}): {ins['words_mean']:.1f} words per instruction "
                 f"({ins['words_min']}-{ins['words_max']}), vocabulary {ins['vocabulary']}; "
                 + (f"`r2r_check --strict` exit status {chk} (every id and edge valid, distances = geodesics); "
                    if chk is not None else "")
                 + f"every path a shortest path: {aug[tag]['path_lengths_are_geodesic']}. "
                   f"E.g. *{aug[tag]['examples'][0]}*")
    L.append("")
    return L


def write(doc: dict, out: Path) -> None:
    doc["meta"]["out"] = str(out.with_suffix(".json"))
    fileio.write_json(out.with_suffix(".json"), doc, "study JSON", newline=False, indent=1, default=float)
    fileio.write_text(out, markdown(doc), "report")


# ----------------------------------------------------------------------------- CLI


def _lambdas(text: str):
    try:
        vals = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers in [0, 1], got {text!r}") from None
    if not vals or not all(0.0 <= v <= 1.0 for v in vals):
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers in [0, 1], got {text!r}")
    return vals


def parse_args(argv=None):
    p = cli.ArgumentParser(prog="python -m experiments.speaker_follower", description=__doc__.split("\n\n")[0],
                           formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("--config", default="follower", help="the followers' named config (default follower)")
    p.add_argument("--speaker-config", default="speaker", help="the neural speaker's named config (default speaker)")
    p.add_argument("--seeds", type=cli.positive_int, default=None, help="seeds per follower (default 5; --quick 2)")
    p.add_argument("--iterations", type=cli.positive_int, default=None, help="follower iterations (default: config)")
    p.add_argument("--speaker-iterations", type=cli.positive_int, default=None,
                   help="speaker iterations (default: its config)")
    p.add_argument("--aug-paths", type=cli.positive_int, default=None, help="augmented paths (default 12000)")
    p.add_argument("--schedule", choices=("mixed", "pretrain"), default="mixed")
    p.add_argument("--envdrop", type=cli.number(0.0, 1.0, lo_open=True, hi_open=True), default=0.4,
                   help="environmental dropout rate (default 0.4)")
    p.add_argument("--beam-width", type=cli.positive_int, default=None, help="beam width (default 8; --quick 2)")
    p.add_argument("--lambdas", type=_lambdas, default=None, help="speaker weights to try (default 0, 0.05, ..., 1)")
    p.add_argument("--workdir", default=None, type=cli.output_dir)
    p.add_argument("--out", default=None, type=cli.output_file)
    p.add_argument("--deadline", type=cli.positive_float, default=None,
                   help="seconds: stop starting new work after this long, save, exit 0 (rerun to continue)")
    p.add_argument("--speaker-set", nargs="*", default=[], metavar="key=value", help="overrides of the speaker config")
    p.add_argument("overrides", nargs="*", metavar="key=value", help="overrides of the followers' config")
    p.add_argument("--batch-size", type=cli.positive_int, default=256, help="episodes per decoding batch")
    p.add_argument("--length-penalty", type=cli.nonneg_float, default=0.5,
                   help="beam search: rank finished routes by log P / n_actions ** this (default 0.5; 0 = summed)")
    p.add_argument("--pragmatic-batch", type=cli.positive_int, default=32,
                   help="episodes per beam-search + speaker-scoring batch (each holds beam-width routes' panoramas)")
    p.add_argument("--note", default="", help="a paragraph for the top of the report")
    p.add_argument("--quick", action="store_true", help="tiny smoke run")
    p.add_argument("--no-progress", action="store_true")
    return p.parse_intermixed_args(argv)


def main(argv=None) -> int:
    return cli.run_main(_main, argv)


def _main(argv) -> int:
    a = parse_args(argv)
    q = a.quick
    config = a.config + ("_tiny" if q and not a.config.endswith("_tiny") else "")
    speaker_config = a.speaker_config + ("_tiny" if q and not a.speaker_config.endswith("_tiny") else "")
    overrides = configs.cli_overrides(a.overrides)
    speaker_overrides = configs.cli_overrides(a.speaker_set, flag="--speaker-set")
    if q:
        speaker_overrides = ["model.decode_len=32"] + speaker_overrides
    run_study(config, speaker_config, a.seeds or (QUICK["seeds"] if q else 5),
              a.iterations or (QUICK["iterations"] if q else None),
              a.speaker_iterations or (QUICK["speaker_iterations"] if q else None), overrides, speaker_overrides,
              a.schedule, a.aug_paths or (QUICK["aug_paths"] if q else 12000), a.envdrop,
              a.beam_width or (QUICK["beam_width"] if q else 8), a.lambdas or (QUICK["lambdas"] if q else LAMBDAS),
              a.workdir, a.out, a.deadline, q, not a.no_progress, a.note, batch_size=a.batch_size,
              pragmatic_batch=a.pragmatic_batch, length_penalty=a.length_penalty)
    return 0


if __name__ == "__main__":
    sys.exit(main())
