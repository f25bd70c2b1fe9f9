"""Tier 1, the modular navigator (parse -> detect -> plan): evaluation, error attribution, maps.

    python -m experiments.modular [datasets=small,r2r] [splits=val_seen,val_unseen] \\
        [detectors=ground_truth,classical,learned] [knowledge=map,visited] [seeds=5] [learned_steps=1500] \\
        [out=docs/results_modular.md] [maps=3] [miss_cost=15] [direction_bonus=2] [max_subgoals=12] [speaker=v1|v2]
    python -m experiments.modular quick=1      # tiny smoke run (tiny dataset, 2 seeds, 50 learned steps)

For every dataset: renders every viewpoint's panorama once and runs the ground-truth and classical detectors on it
(``detectors.build_tables``, cached under $VLNJAX_CACHE), trains the learned detector (``seeds`` seeds at once, train
houses only, labels from the ground-truth detector) and reports its precision / recall on val_unseen houses against
the ground truth (the classical one's too), parses every instruction (``parser.parse``; coverage: empty parses,
unknown words), then runs the navigator with each detector and each knowledge setting on every split: greedy, one
deterministic run for ground truth and classical (nothing is random), one run per seed for the learned detector,
scored with the official metrics (``vlnjax.env.metrics``; SR is NE < 3 m). Failures are attributed, in this order,
to the parser (no located sub-goal; stop clause without a target), the detector (the stop target is detected at no
viewpoint within 3 m of the goal; the agent stopped where the detector puts the target but >= 3 m from the goal),
or the planner (passed within 3 m of the goal but stopped elsewhere; other). The Markdown report (``out``, plus
``<out>.json`` and PNG maps beside it) also holds the parser's scores on the hand-labelled sets
(``experiments.parser_eval``: the sets in ``tests/data/``) and the rows for docs/results.md.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections import Counter
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from experiments import parser_eval
from experiments.report import cell, stats
from vlnjax import cli, fileio
from vlnjax.agents.modular import detectors as Det
from vlnjax.agents.modular import planner as PL
from vlnjax.agents.modular import policy as Pol
from vlnjax.env import constants as C
from vlnjax.env.language import parser as P
from vlnjax.env.world import dataset as D
from vlnjax.report import maps as maps_lib
from vlnjax.train import data as data_lib
from vlnjax.train import evaluate as EV

DET_LABEL = {"ground_truth": "ground truth (upper bound)", "classical": "classical (colour + depth)",
             "learned": "learned (view features)"}
KNOW_LABEL = {"map": "pre-explored map", "visited": "visited only"}
COLS = (("TL", "TL (m)", False), ("NE", "NE (m)", False), ("oracle_error", "OE (m)", False), ("SR", "SR (%)", True),
        ("OSR", "OSR (%)", True), ("SPL", "SPL (%)", True), ("nDTW", "nDTW (%)", True), ("SDTW", "SDTW (%)", True),
        ("CLS", "CLS (%)", True), ("steps", "steps", False))
CAUSES = ("parser: no located sub-goal", "parser: stop clause without target", "detector: target not found near goal",
          "detector: false target where it stopped", "planner: stopped at another true match",
          "planner: passed the goal, stopped elsewhere", "planner: other")


@dataclasses.dataclass(frozen=True)
class StudyConfig:
    datasets: tuple[str, ...] = ("small", "r2r")
    splits: tuple[str, ...] = ("val_seen", "val_unseen")
    detectors: tuple[str, ...] = ("ground_truth", "classical", "learned")
    knowledge: tuple[str, ...] = ("map", "visited")
    seeds: int = 5
    learned_steps: int = 1500
    out: str = "docs/results_modular.md"
    maps: int = 3
    miss_cost: float = 15.0
    direction_bonus: float = 2.0
    move_length: float = 1.5
    max_subgoals: int = 12
    batch: int = 512
    speaker: str = ""  # the datasets' speaker ("" = each config's; v1 / v2: dataset.with_speaker)
    # the learned detector's recipe (0 / -1: the one for the dataset's feature kind, LearnedConfig.for_features)
    learned_pos_weight: float = 0.0
    learned_standardise: int = -1
    quick: bool = False

    def __post_init__(self):
        for name, allowed in (("detectors", Det.DETECTORS), ("knowledge", ("map", "visited")),
                              ("splits", D.SPLITS), ("datasets", tuple(D.CONFIGS))):
            bad = [v for v in getattr(self, name) if v not in allowed]
            if bad:
                raise ValueError(f"modular: {name}={','.join(bad)} not in {allowed}")
        if self.seeds < 1:
            raise ValueError(f"modular: seeds must be >= 1, got {self.seeds}")


def parse_overrides(argv) -> StudyConfig:
    """key=value arguments -> StudyConfig (tuples comma-separated; vlnjax.cli.dataclass_overrides)."""
    kw = cli.dataclass_overrides(StudyConfig, argv, "modular", __doc__)
    if kw.get("quick"):
        kw = {"datasets": ("tiny",), "seeds": 2, "learned_steps": 50, "out": "runs/modular_quick/results_modular.md",
              **{k: v for k, v in kw.items() if k != "quick"}, "quick": True}
    return StudyConfig(**kw)


# ----------------------------------------------------------------------------- evaluation


@dataclasses.dataclass
class SplitData:
    name: str
    arrays: object  # data.SplitArrays with the parsed instructions as slots
    texts: list
    parses: list

    @property
    def episodes(self):
        return self.arrays.episodes


def split_data(nd, split: str, max_subgoals: int) -> SplitData:
    """A split's instruction-level rows (the evaluator's order) with their parses."""
    s = nd.split(split)
    _, _, texts, _ = s.tasks.per_instruction()
    parsed, parses = Pol.parse_instructions(texts, s.episodes.house, max_subgoals)
    return SplitData(split, nd.arrays(split).replace(slots=parsed), list(texts), parses)


def run_variant(policy, params, world, nd, sd: SplitData, batch: int) -> EV.EvalResult:
    """The one evaluator (greedy, per instruction); ``params`` has a leading seed axis (one per detector seed)."""
    eval_fn = EV.make_eval_fn(policy, Pol.ENV, "greedy", learned=True)
    s = jax.tree_util.tree_leaves(params)[0].shape[0]
    return EV.evaluate_split(eval_fn, params, world, nd, sd.arrays, sd.name, batch, seeds=tuple(range(s)))


def stop_probability(maps: Det.DetectionMaps, houses, sd: SplitData):
    """[M, V] the planner's waypoint likelihood of each instruction's stop sub-goal at every viewpoint."""
    near = np.asarray(maps.near, np.float32)
    room = np.asarray(maps.room, np.float32)
    h = np.asarray(sd.episodes.house)
    out = np.zeros((len(sd.parses), near.shape[1]), np.float32)
    for i, p in enumerate(sd.parses):
        st = p.stop
        km = np.asarray(Det.key_mask(st.obj, st.colour))
        pl = near[h[i]][:, km].max(-1) if km.any() else np.ones(near.shape[1], np.float32)
        pr = room[h[i], :, st.room] if st.room >= 0 else np.ones(near.shape[1], np.float32)
        out[i] = pl * pr
    return out


def attribute(sd: SplitData, houses, per_ep: dict, traj, tlen, p_stop, p_true) -> list[str | None]:
    """The cause of each failure (None for a success), the first that applies in the order of CAUSES: no located
    sub-goal; a stop clause without landmark or room (an open-class landmark, "the fireplace", counts as none: no
    detector knows it); the variant's detector puts the stop target (likelihood >= 0.5)
    at no viewpoint within 3 m of the goal; it stopped where its detector puts the target but the ground-truth
    detector does not; it stopped at a viewpoint that truly matches the target (ground truth) >= 3 m from the goal
    (a duplicate landmark or a wide match: the planner chose the wrong match); it passed within 3 m of the goal;
    anything else. ``p_stop`` / ``p_true`` [M, V]: stop-target likelihood under the variant's / ground-truth
    detector."""
    dist = np.asarray(houses.dist)
    ep = sd.episodes
    h, goal = np.asarray(ep.house), np.asarray(ep.goal)
    vm = np.asarray(houses.vp_mask)
    out = []
    for i, p in enumerate(sd.parses):
        if per_ep["SR"][i] > 0.5:
            out.append(None)
            continue
        located = [s for s in p.subgoals if s.has_landmark or s.room >= 0 or s.action in ("enter", "exit")]
        st = p.stop
        final = int(traj[i, int(tlen[i]) - 1])
        d_goal = dist[h[i], :, goal[i]]
        close = vm[h[i]] & (d_goal < C.SUCCESS_RADIUS)
        if not located:
            out.append(CAUSES[0])
        elif not (st.has_landmark or st.room >= 0):
            out.append(CAUSES[1])
        elif p_stop[i][close].max(initial=0.0) < 0.5:
            out.append(CAUSES[2])
        elif p_stop[i][final] >= 0.5 and p_true[i][final] < 0.5:
            out.append(CAUSES[3])
        elif p_true[i][final] >= 0.5:
            out.append(CAUSES[4])
        elif per_ep["OSR"][i] > 0.5:
            out.append(CAUSES[5])
        else:
            out.append(CAUSES[6])
    return out


# ----------------------------------------------------------------------------- report helpers


def metric_row(label: str, per_seed: list[dict], seeds: int) -> str:
    cells = []
    for key, _, rate in COLS:
        m, s = stats([d[key] for d in per_seed])
        cells.append(cell(m, s, rate))
    return f"| {label} | {seeds} | " + " | ".join(cells) + " |"


def table_head() -> list[str]:
    return ["| navigator | seeds | " + " | ".join(c[1] for c in COLS) + " |", "|---|---:|" + "---:|" * len(COLS)]


def draw_map(path, houses, h, sd: SplitData, i, traj, tlen, maps: Det.DetectionMaps, title):
    one = houses.index(h)
    near = np.asarray(maps.near[h], np.float32)
    room = np.asarray(maps.room[h], np.float32)
    markers = []
    palette = ("tab:blue", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "black")
    for g, s in enumerate(sd.parses[i].subgoals):
        km = np.asarray(Det.key_mask(s.obj, s.colour))
        if not km.any():
            continue
        p = near[:, km].max(-1) * (room[:, s.room] if s.room >= 0 else 1.0)
        nodes = np.nonzero(p >= 0.5)[0]
        name = " ".join(x for x in ((C.COLOURS[s.colour] if s.colour >= 0 else ""),
                                    (C.OBJECT_CLASSES[s.obj] if s.obj >= 0 else "")) if x)
        markers.append((nodes, palette[g % len(palette)], "^" if s.action == "stop" else "s",
                        f"detected: {name} ({s.action})"))
    ep = sd.episodes
    ref = np.asarray(ep.path[i])[: int(ep.path_len[i])]
    agent = traj[i, : int(tlen[i])]
    fig = maps_lib.top_down_map(one, path=[(ref, "tab:green", "reference"), (agent, "tab:red", "navigator")],
                                markers=markers, title=title)
    fileio.save_figure(fig, path, dpi=90)


SEQ2SEQ_SR, RANDOM_SR = 0.469, 0.098  # docs/results.md, small val_unseen (CPU scale)


def quality_lines(report: dict) -> list[str]:
    """The issue's quality bar against the measured val_unseen SR of every variant (from the study's JSON)."""
    out = ["## Quality bar (val_unseen SR)", "",
           f"Bar: the ground-truth-detector variant above the CPU-scale Seq2Seq ({100 * SEQ2SEQ_SR:.1f}%, "
           f"docs/results.md, `small`), the classical variant well above random ({100 * RANDOM_SR:.1f}%).", ""]
    for dname, dres in report["datasets"].items():
        for key, v in dres.get("val_unseen", {}).items():
            det, know = key.split("/")
            m, sd = stats([d["SR"] for d in v["per_seed"]])
            bar = {"ground_truth": (SEQ2SEQ_SR, "Seq2Seq"), "classical": (RANDOM_SR, "random")}.get(det)
            verdict = "" if bar is None else (f" -- {'above' if m > bar[0] else 'BELOW'} {bar[1]} "
                                              f"({100 * (m - bar[0]):+.1f} points)")
            top = sorted(v["causes"].items(), key=lambda kv: -kv[1])[:2]
            why = "; commonest failures: " + ", ".join(f"{c} ({n / len(v['per_seed']):.0f})" for c, n in top) if top \
                else ""
            out.append(f"- `{dname}`, {DET_LABEL[det]}, {KNOW_LABEL[know]}: SR {cell(m, sd, True)}%{verdict}{why}.")
    return out + [""]


def result_rows(report: dict) -> list[str]:
    """Rows in docs/results.md's format (agent | seeds | iterations | metrics), one table per dataset and split."""
    out = ["## Rows for docs/results.md", ""]
    for dname, dres in report["datasets"].items():
        for split in ("val_seen", "val_unseen"):
            if split not in dres:
                continue
            out += [f"`{dname}` {split}:", "", "| agent | seeds | iterations | " + " | ".join(c[1] for c in COLS) + " |",
                    "|---|---:|---:|" + "---:|" * len(COLS)]
            for key, v in dres[split].items():
                det, know = key.split("/")
                cells = " | ".join(cell(*stats([d[k] for d in v["per_seed"]]), rate) for k, _, rate in COLS)
                out.append(f"| Modular: {DET_LABEL[det]}, {KNOW_LABEL[know]} | {len(v['per_seed'])} | - | {cells} |")
            out.append("")
    return out


# ----------------------------------------------------------------------------- main


def learned_config(cfg: StudyConfig, features: str) -> Det.LearnedConfig:
    """The learned detector's recipe for a feature kind, with the study's overrides."""
    kw = {"steps": cfg.learned_steps, "seeds": tuple(range(cfg.seeds))}
    if cfg.learned_pos_weight > 0:
        kw["pos_weight"] = cfg.learned_pos_weight
    if cfg.learned_standardise >= 0:
        kw["standardise"] = bool(cfg.learned_standardise)
    return Det.LearnedConfig.for_features(features, **kw)


dataset_record = D.record  # what a cited row was measured on (key + benchmark options)


def study(cfg: StudyConfig) -> dict:
    t0 = time.time()
    out_path = Path(cfg.out)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    gold_scores = parser_eval.score_sets(list(parser_eval.SETS))
    report = {"config": dataclasses.asdict(cfg), "parser_gold": {k: {kk: vv for kk, vv in v.items() if kk != "failures"}
                                                                for k, v in gold_scores.items()}, "datasets": {}}
    lines = ["# Tier 1: the modular navigator (parse -> detect -> plan)", ""]
    lines += [
        f"Device: {jax.default_backend()} ({jax.devices()[0].device_kind}); {time.strftime('%Y-%m-%d %H:%M')}. "
        f"Produced by `python -m experiments.modular {' '.join(sys.argv[1:])}`.", "",
        "**What the navigator knows** (compare with the learned agents, which see only their current panorama): the "
        "viewpoint graph of the house as a map (geodesics `Houses.dist` / `next_hop`) and, with the *pre-explored map* "
        "setting, the detector's output at every viewpoint before the episode starts (a house mapped beforehand); with "
        "*visited only*, detections at the viewpoints it has stood on plus the landmarks its current panorama shows "
        "toward each neighbour (unvisited viewpoints count as a 50% match: frontier exploration). It never sees the "
        "goal, the reference path or navigation data; nothing is trained on navigation. Greedy (argmax of the "
        "planner's scores), panoramic actions, 15 steps, official metrics (SR: NE < 3 m).", "",
        "## Parser: the hand-labelled sets", "",
        "Instructions written for this project with gold slots (`tests/data/`, `python -m experiments.parser_eval`): "
        "*dev* and *heldout* in the style of real R2R annotators (typos, run-ons, open-class landmarks; the parser "
        "was tuned on *dev*, *heldout* was written before that and not tuned on), *style* the older template-like "
        "set. All were labelled by the parser's author in the parser's conventions, so these numbers measure coverage "
        "of the phrasings and conventions, not agreement with independent annotators. Exact = the whole sub-goal "
        "sequence; per-slot precision / recall / F1 over each instruction's multiset of slot values (%); stop "
        "landmark = the stop sub-goal's (colour, object).", "",
        P.gold_markdown(gold_scores), ""]
    for dname in cfg.datasets:
        ds = D.build(D.with_speaker(D.get_config(dname), cfg.speaker), progress=True)
        dres = {"dataset": dataset_record(ds.config)}
        houses = ds.houses
        nd = data_lib.from_synthetic(ds, features="none")
        world = Pol.world_of(houses)
        lines += [f"## Dataset `{dname}`", ""]
        tables = Det.build_tables(houses, name=dname, progress=True)
        maps = {"ground_truth": [tables["ground_truth"]], "classical": [tables["classical"]]}
        train_mask = (ds.house_split == "train")[:, None] & np.asarray(houses.vp_mask)
        unseen_mask = (ds.house_split == "val_unseen")[:, None] & np.asarray(houses.vp_mask)
        det_scores = {"classical": Det.detection_scores(tables["classical"], tables["ground_truth"], unseen_mask)}
        if "learned" in cfg.detectors:
            lc = learned_config(cfg, ds.config.features)
            tl0 = time.time()
            params, losses = Det.train_learned(ds.features, tables, houses, train_mask, lc)
            maps["learned"] = []
            per_seed_scores = []
            for s in range(cfg.seeds):
                p_s = jax.tree_util.tree_map(lambda x, s=s: x[s], params)
                tab = Det.learned_tables(p_s, ds.features, houses.vp_mask, lc)
                maps["learned"].append(tab)
                per_seed_scores.append(Det.detection_scores(tab, tables["ground_truth"], unseen_mask))
            det_scores["learned (seed 0)"] = per_seed_scores[0]
            dres["learned_detector"] = {"train_s": time.time() - tl0, "final_loss": losses[-1].tolist(),
                                        "per_seed": per_seed_scores}
            lines += [f"Learned detector on the `{ds.config.features}` view features: {lc.steps} steps x {lc.batch} "
                      f"viewpoints (36 views each), hidden {lc.hidden}, positives weighted {lc.pos_weight:g}, "
                      f"features {'standardised' if lc.standardise else 'as stored'}, {cfg.seeds} seeds trained "
                      f"together on the {int(train_mask.any(1).sum())} train "
                      f"houses ({time.time() - tl0:.0f} s); final loss per seed "
                      f"{', '.join(f'{x:.3f}' for x in losses[-1])}. Val_unseen near-key P / R over seeds: "
                      + ", ".join(f"{100 * d['near'][0]:.1f} / {100 * d['near'][1]:.1f}" for d in per_seed_scores)
                      + ".", ""]
        lines += ["### Detectors against the ground truth (val_unseen houses, every view, threshold 0.5)", "",
                  "key = (class, colour) visible in a view; class / colour = any colour / any class; near = key within "
                  "~2 m of the viewpoint (nearness >= 0.5); room = viewpoint room category.", "",
                  Det.scores_markdown(det_scores), ""]
        dres["detector_scores"] = det_scores
        for split in cfg.splits:
            sd = split_data(nd, split, cfg.max_subgoals)
            pst = P.parse_stats(sd.parses, cfg.max_subgoals)
            lines += [f"### `{dname}` {split}: {len(sd.parses)} instructions", "", pst.message(split) + ".", ""]
            lines += table_head()
            sres = {}
            attributions = {}
            p_true = stop_probability(tables["ground_truth"], houses, sd)
            for det in cfg.detectors:
                for know in cfg.knowledge:
                    pcfg = PL.PlannerConfig(knowledge=know, miss_cost=cfg.miss_cost,
                                            direction_bonus=cfg.direction_bonus, move_length=cfg.move_length)
                    policy = Pol.ModularPolicy(pcfg)
                    params = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *[Pol.make_params(houses, t)
                                                                                for t in maps[det]])
                    res = run_variant(policy, params, world, nd, sd, cfg.batch)
                    per_seed, causes_all, keep = res.per_seed, Counter(), None
                    for s, tab in enumerate(maps[det]):
                        traj, tlen = res.traj[s], res.traj_len[s]
                        per_ep = {k: v[s] for k, v in res.per_episode.items()}
                        causes = attribute(sd, houses, per_ep, traj, tlen, stop_probability(tab, houses, sd), p_true)
                        causes_all.update(c for c in causes if c)
                        if s == 0:
                            keep = (traj, tlen, per_ep, causes, tab)
                    label = f"modular, {DET_LABEL[det]}, {KNOW_LABEL[know]}"
                    lines.append(metric_row(label, per_seed, len(per_seed)))
                    sres[f"{det}/{know}"] = {"per_seed": per_seed, "causes": dict(causes_all)}
                    attributions[(det, know)] = (causes_all, len(per_seed), keep)
            lines += ["", f"Failures of `{dname}` {split} by cause (instructions; mean over seeds):", "",
                      "| navigator | failures | " + " | ".join(CAUSES) + " |", "|---|---:|" + "---:|" * len(CAUSES)]
            for (det, know), (cs, n_seeds, _) in attributions.items():
                tot = sum(cs.values()) / n_seeds
                lines.append(f"| {DET_LABEL[det]}, {KNOW_LABEL[know]} | {tot:.0f} | " + " | ".join(
                    f"{cs.get(c, 0) / n_seeds:.0f}" for c in CAUSES) + " |")
            lines.append("")
            dres[split] = sres
            # maps: the ground-truth pre-explored variant on val_unseen of the last dataset
            if split == "val_unseen" and cfg.maps and ("ground_truth", "map") in attributions:
                traj, tlen, per_ep, causes, tab = attributions[("ground_truth", "map")][2]
                picks = [int(np.nonzero(per_ep["SR"] > 0.5)[0][0])] if (per_ep["SR"] > 0.5).any() else []
                for c, _ in Counter(c for c in causes if c).most_common():  # the commonest causes, then more of them
                    picks.append(causes.index(c))
                fails = [j for j, c in enumerate(causes) if c]
                picks += [j for j in fails[1::7] if j not in picks]
                lines += [f"Top-down maps (`{dname}` val_unseen, ground-truth detector, pre-explored map): reference "
                          "path green, navigator red; squares / triangles: viewpoints where the detector puts each "
                          "sub-goal's landmark / the stop landmark (likelihood >= 0.5).", ""]
                for k, i in enumerate(picks[: cfg.maps]):
                    what = "success" if causes[i] is None else f"failure ({causes[i]})"
                    png = out_path.with_name(f"{out_path.stem}_{dname}_map{k + 1}.png")
                    draw_map(png, houses, int(np.asarray(sd.episodes.house)[i]), sd, i, traj, tlen, tab,
                             f"{what}: NE {per_ep['NE'][i]:.1f} m")
                    lines += [f"**{what}** -- \"{sd.texts[i]}\"", "", f"![{what}]({png.name})", ""]
        report["datasets"][dname] = dres
    lines += quality_lines(report)
    lines += result_rows(report)
    lines += ["", f"Wall-clock of the whole study: {time.time() - t0:.0f} s.", ""]
    fileio.write_text(out_path, "\n".join(lines), "results page")
    fileio.write_json(out_path.with_suffix(".json"), report, "results JSON", indent=1,
                      default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
    print(f"wrote {out_path} ({time.time() - t0:.0f} s)")
    return report


def main(argv=None) -> int:
    return cli.run_main(lambda a: study(parse_overrides(a)), argv)


if __name__ == "__main__":
    raise SystemExit(main())
