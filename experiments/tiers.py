"""The three-tier comparison (DESIGN 2): modular (tier 1), learned (tier 2) and zero-shot (tier 3) on the same episodes.

    python -m experiments.tiers [dataset=small] [splits=val_seen,val_unseen] [clip=RUN_DIR] [clip_seeds=5] \\
        [tier2_run=WORKDIR] [results_json=docs/results.json] [results_benchmark=this] [out=docs/results_tiers.md] [batch=512] \\
        [stop_grid=...] [advance_grid=...] [clip_stop_grid=...] [clip_advance_grid=...]
    python -m experiments.tiers quick=1     # tiny smoke run (tiny dataset, symbolic encoder, small grids)

Every tier runs through the one evaluator (``vlnjax.train.evaluate``: greedy, per instruction, official metrics,
``GraphNavEnv`` panoramic with 15 steps) on the same val_seen / val_unseen rows of ``dataset``:

- tier 1: the modular navigator (``vlnjax.agents.modular``) with the ground-truth and classical detectors, knowledge
  "map" (pre-explored) and "visited" (what it has seen), run here; the learned-detector rows (5 trained detector
  seeds) are cited from ``docs/results_modular.json`` (same episodes, same evaluator) rather than retrained;
- tier 2: the learned agents' rows are cited from ``results_json`` (``experiments.results``, same episodes and
  evaluator, CPU scale, 5 seeds each); ``tier2_run`` (an ``experiments.train`` workdir) is also evaluated here, for
  its trajectories (the maps) and its wall-clock;
- tier 3: the zero-shot navigator (``vlnjax.agents.zero_shot``) with the parser as planner, (a) on the symbolic
  upper-bound encoder (ground-truth detector tables instead of pixels) and (b) with ``clip`` given, on the CLIP-style
  encoder of ``experiments.pretrain_clip`` (``clip_seeds`` pretraining seeds, one vmapped program). Its stop and
  advance thresholds are tuned on **val_seen only** (grid, best SR; for the CLIP encoder on seed 0 and applied to
  every seed), then val_seen and val_unseen are run with the chosen thresholds and with each ablation (no memory, no
  lookahead, no goal verification).

The report (``out`` and ``<out>.json``, a PNG map beside it) holds the metrics with spread over seeds, steps and
wall-clock per episode, the ablations, the ordering of the tiers against the seed tutorial's expectation, and the
top-down map of one val_unseen episode solved by every tier shown.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

from experiments import modular as Mod
from vlnjax.report import stats as report_stats
from experiments.report import cell, stats
from vlnjax import cli, fileio
from vlnjax.agents.modular import detectors as Det
from vlnjax.agents.modular import planner as PL
from vlnjax.agents.modular import policy as ModPol
from vlnjax.agents.zero_shot import navigator as N
from vlnjax.agents.zero_shot import planner as PLN
from vlnjax.agents.zero_shot import policy as Z
from vlnjax.env import constants as C
from vlnjax.env.language import speaker as speaker_lib
from vlnjax.env.perception import cnn_features as cnn_lib
from vlnjax.env.perception import features as feat_lib
from vlnjax.env.world import dataset as D
from vlnjax.report import maps as maps_lib
from vlnjax.train import data as data_lib
from vlnjax.train import evaluate as EV
from vlnjax.train import pretrain_clip as PC
from vlnjax.train import train as train_lib

COLS = Mod.COLS
EXPECTED = {"modular": (0.20, 0.30), "learned": (0.50, 0.70), "zero-shot": (0.40, 0.60)}  # seed tutorial, R2R SR
TIER2_ROWS = ("seq2seq", "follower", "smna", "smna_room_ht", "cma_panoramic")
ABLATIONS = {"full": {}, "no memory": {"memory": False}, "no lookahead": {"lookahead": 0.0},
             "no goal verification": {"verify": False}}


@dataclasses.dataclass(frozen=True)
class TiersConfig:
    dataset: str = "small"
    # the benchmark's options ("" = the dataset config's; appearance=v1 features=semantic speaker=v1: the earlier one)
    appearance: str = ""
    features: str = ""
    speaker: str = ""
    splits: tuple[str, ...] = ("val_seen", "val_unseen")
    clip: str = ""  # an experiments.pretrain_clip run folder; empty: tier 3 on the symbolic encoder only
    clip_seeds: int = 5
    tier2_run: str = ""  # an experiments.train workdir evaluated here (maps, wall-clock)
    tier2_note: str = ""  # where that run comes from (printed in the report)
    clip_note: str = ""  # which checkpoint of the clip run (printed in the report)
    note: str = ""  # a paragraph printed under the benchmark line (e.g. why a tier's rows are missing)
    results_json: str = "docs/results.json"
    # a results_json that records no dataset (written before experiments.results recorded one): "" takes it to hold
    # the earlier benchmark; "this" is the caller's statement that it was measured on this run's (said on the page)
    results_benchmark: str = ""
    modular_json: str = "docs/results_modular.json"
    out: str = "docs/results_tiers.md"
    # the page's earlier results are kept below the new tables: its "## Earlier results" section if it has one, else
    # (when a title is given here) the whole page it replaces, under "## Earlier results: <earlier>"
    earlier: str = ""
    batch: int = 512
    max_subgoals: int = 12  # as experiments.modular (its rows are the same numbers)
    stop_grid: tuple[float, ...] = (0.5, 0.6, 0.7)
    advance_grid: tuple[float, ...] = (0.4, 0.5)
    # the CLIP encoder's similarities have no fixed scale: its grids are quantiles of the best-view similarity of
    # every phrase at every val_seen viewpoint (seed 0), turned into thresholds
    clip_stop_quantiles: tuple[float, ...] = (0.9, 0.95, 0.98)
    clip_advance_quantiles: tuple[float, ...] = (0.85, 0.95)
    quick: bool = False

    def __post_init__(self):
        if self.dataset not in D.CONFIGS:
            raise ValueError(f"tiers: dataset={self.dataset!r} not in {tuple(D.CONFIGS)}")
        bad = [s for s in self.splits if s not in D.SPLITS]
        if bad:
            raise ValueError(f"tiers: splits={','.join(bad)} not in {D.SPLITS}")
        if "val_seen" not in self.splits:
            raise ValueError("tiers: splits must include val_seen (tier 3's thresholds are tuned on it)")
        if self.results_benchmark not in ("", "this"):
            raise ValueError(f"tiers: results_benchmark={self.results_benchmark!r} must be '' or 'this'")
        if self.clip_seeds < 1:
            raise ValueError(f"tiers: clip_seeds must be >= 1, got {self.clip_seeds}")
        for name, allowed in (("appearance", C.APPEARANCES), ("features", D.FEATURE_KINDS),
                              ("speaker", speaker_lib.VERSIONS)):
            v = getattr(self, name)
            if v and v not in allowed:
                raise ValueError(f"tiers: {name}={v!r} not in {tuple(allowed)} (or empty: the dataset config's)")

    def dataset_config(self) -> D.DatasetConfig:
        dc = D.with_speaker(D.get_config(self.dataset), self.speaker)
        return dataclasses.replace(dc, **{k: getattr(self, k) for k in ("appearance", "features") if getattr(self, k)})


def parse_overrides(argv) -> TiersConfig:
    """key=value arguments -> TiersConfig (tuples comma-separated; vlnjax.cli.dataclass_overrides)."""
    kw = cli.dataclass_overrides(TiersConfig, argv, "tiers", __doc__)
    if kw.get("quick"):
        kw = {"dataset": "tiny", "out": "runs/tiers_quick/results_tiers.md", "stop_grid": (0.5, 0.6),
              "advance_grid": (0.5,), "results_json": "", "modular_json": "",
              **{k: v for k, v in kw.items() if k != "quick"}, "quick": True}
    return TiersConfig(**kw)


# ----------------------------------------------------------------------------- helpers


def row(label: str, per_seed: list[dict], extra: str = "") -> str:
    cells = [cell(*stats([d.get(k) for d in per_seed]), rate) for k, _, rate in COLS]
    return f"| {label} | {len(per_seed)} | " + " | ".join(cells) + f" | {extra} |"


def head(extra: str = "wall-clock / episode") -> list[str]:
    return ["| navigator | seeds | " + " | ".join(c[1] for c in COLS) + f" | {extra} |",
            "|---|---:|" + "---:|" * (len(COLS) + 1)]


def sr(per_seed) -> tuple[float, float]:
    return stats([d["SR"] for d in per_seed])


def timed_eval(eval_fn, params, world, nd, arrays, split, batch, seeds):
    t = time.time()
    res = EV.evaluate_split(eval_fn, params, world, nd, arrays, split, batch, seeds)
    return res, (time.time() - t) / max(arrays.size, 1)


def stack(trees):
    return jax.tree_util.tree_map(lambda *x: jnp.stack(x), *trees)


@dataclasses.dataclass
class Encoder:
    name: str
    label: str
    views: np.ndarray  # [S, H, V, 36, D]
    text: object  # phrase keys [P] -> the phrase tables [S, P, D]
    stop_grid: tuple
    advance_grid: tuple
    quantiles: bool = False  # the grids are quantiles (sim_quantiles over val_seen houses), not thresholds


EARLIER_BENCHMARK = {"appearance": "v1", "features": "semantic", "speaker": "v1"}


def citable(record: dict | None, dcfg: D.DatasetConfig, source: str, stated: bool = False) -> tuple[bool, str]:
    """Whether rows cited from ``source`` were measured on this run's benchmark: its dataset record (``name``, ``key``,
    ...: ``dataset.record``) must carry this config's key; a file recording none predates the records and is taken
    to hold the earlier benchmark (appearance v1, semantic features, speaker v1), unless the caller ``stated`` it
    holds this run's (``results_benchmark=this``). Returns (ok, a sentence for the report)."""
    mine = Mod.dataset_record(dcfg)
    if stated and not (record and record.get("key")):
        return True, (f"`{source}`: records no dataset key; cited as measured on this benchmark on the caller's "
                      f"statement (results_benchmark=this), not checked here.")
    if record and record.get("key"):
        if record["key"] == mine["key"]:
            return True, f"`{source}`: measured on this benchmark (dataset key {mine['key']})."
        return False, (f"`{source}` not cited: measured on dataset key {record['key']} ({record.get('appearance')}, "
                       f"{record.get('features')}, speaker {record.get('speaker')}), this run's is {mine['key']}.")
    if all(mine[k] == v for k, v in EARLIER_BENCHMARK.items()):
        return True, f"`{source}`: records no dataset key; taken to hold the earlier benchmark, as this run."
    return False, (f"`{source}` not cited: it records no dataset key (rows of the earlier benchmark: appearance v1, "
                   f"semantic features, speaker v1), this run is appearance {mine['appearance']}, {mine['features']} "
                   f"features, speaker {mine['speaker']}.")


def clip_encoders(cfg: TiersConfig, houses, appearance: str, features=None) -> Encoder | None:
    """The CLIP-style encoder's seeds (views tables rendered once per seed, sub-goal phrases in caption wording).
    Its pretraining houses must look like the dataset's (``appearance``): an encoder pretrained on v1 houses, whose
    wall colours name the room, says nothing true about v2 houses."""
    if not cfg.clip:
        return None
    run = PC.run_config(cfg.clip)
    if run.appearance != appearance:
        raise ValueError(f"tiers: clip={cfg.clip} was pretrained on appearance {run.appearance!r} houses, dataset "
                         f"{cfg.dataset!r} renders {appearance!r} (pretrain one on its appearance: python -m "
                         f"experiments.pretrain_clip appearance={appearance} ...)")
    encs = [PC.load_encoder(cfg.clip, s) for s in range(cfg.clip_seeds)]
    views = clip_view_tables(encs, houses, features=features)

    return Encoder("clip", "CLIP-style encoder (pretrained on captions of non-VLN houses)", views,
                   lambda keys: np.stack([Z.text_table(lambda t, e=e: np.asarray(e.embed_text(t)), keys) for e in encs]),
                   cfg.clip_stop_quantiles, cfg.clip_advance_quantiles, quantiles=True)


def clip_view_tables(encs, houses, chunk: int = 1024, features=None) -> np.ndarray:
    """[S, H, V, 36, D] float16 view tables of S encoder seeds (``ClipEncoder.view_table``'s layout and poses), each
    view rendered once for all seeds (``features.pixels`` at the encoders' resolution) instead of once per seed.
    Encoders on the frozen view CNN (``image == "cnn"``) read the houses' ``cnn`` feature table (``features``: the
    dataset's, when it is that table; computed with the bundled CNN otherwise)."""
    if encs[0].image == "cnn":
        return PC.view_tables(encs, houses, features, progress=True).astype(np.float16)
    render = encs[0].render
    if any(e.render != render for e in encs):
        raise ValueError("tiers: the clip seeds were rendered at different resolutions")
    hv = np.argwhere(np.asarray(houses.vp_mask))
    hh, nn = (np.repeat(hv[:, i], C.NUM_VIEWS).astype(np.int32) for i in (0, 1))
    kk = np.tile(np.arange(C.NUM_VIEWS, dtype=np.int32), len(hv))
    dev = jax.tree_util.tree_map(jnp.asarray, houses)
    pix_fn = jax.jit(lambda h, n, k: feat_lib.pixels(dev, h, n, k, render))
    img_fn = jax.jit(jax.vmap(encs[0].image_fn(), in_axes=(0, None)))
    params = stack([e.params for e in encs])
    out = np.zeros((len(encs),) + np.asarray(houses.vp_mask).shape + (C.NUM_VIEWS, encs[0].dim), np.float16)
    n = len(hh)
    for st in tqdm(range(0, n, chunk), desc="clip view tables", unit="chunk"):
        sl = np.arange(st, st + chunk).clip(max=n - 1)
        z = np.asarray(img_fn(params, pix_fn(hh[sl], nn[sl], kk[sl])))[:, : min(chunk, n - st)]
        k = slice(st, st + z.shape[1])
        out[:, hh[k], nn[k], kk[k]] = z
    return out


def sim_quantiles(views, text, house_mask, vp_mask, qs) -> list[float]:
    """Quantiles ``qs`` of max-over-views similarity of every phrase [P, D] at every viewpoint of the houses in
    ``house_mask`` (one encoder seed: views [H, V, 36, D])."""
    v = np.asarray(views, np.float32)[house_mask][np.asarray(vp_mask)[house_mask]]  # [N, 36, D]
    best = np.einsum("nvd,pd->npv", v, np.asarray(text, np.float32)).max(-1)  # [N, P]
    return [round(float(x), 4) for x in np.quantile(best, qs)]


# ----------------------------------------------------------------------------- main


def study(cfg: TiersConfig) -> dict:
    t0 = time.time()
    out = Path(cfg.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    ds = D.build(cfg.dataset_config(), progress=True)
    houses = ds.houses
    nd = data_lib.from_synthetic(ds, features="none")
    world = ModPol.world_of(houses)
    tables = Det.build_tables(houses, name=cfg.dataset, progress=True)
    report = {"config": dataclasses.asdict(cfg), "dataset": Mod.dataset_record(ds.config), "data": nd.summary(),
              "cited": [], "tier1": {}, "tier2": {}, "tier3": {}, "tuning": {}}
    sds = {s: Mod.split_data(nd, s, cfg.max_subgoals) for s in cfg.splits}
    planner = PLN.ParserPlanner()
    plans = {s: PLN.plan_all(planner, sds[s].texts) for s in cfg.splits}
    keep = {}  # (tier label, split) -> (traj [M, T + 1], traj_len [M], SR [M]) of seed 0

    # tier 1 (run here: ground truth and classical detectors)
    for det in ("ground_truth", "classical"):
        for know in ("map", "visited"):
            pcfg = PL.PlannerConfig(knowledge=know)
            params = stack([ModPol.make_params(houses, tables[det])])
            fn = EV.make_eval_fn(ModPol.ModularPolicy(pcfg), ModPol.ENV, "greedy", learned=True)
            for s in cfg.splits:
                res, wall = timed_eval(fn, params, world, nd, sds[s].arrays, s, cfg.batch, (0,))
                key = f"modular, {Mod.DET_LABEL[det]}, {Mod.KNOW_LABEL[know]}"
                report["tier1"].setdefault(key, {})[s] = {"per_seed": res.per_seed, "wall_per_episode_s": wall}
                keep[(key, s)] = (res.traj[0], res.traj_len[0], res.per_episode["SR"][0])
                print(f"tier 1 {key} {s}: SR {100 * res.mean['SR']:.1f}%", flush=True)
    mj = {}
    if cfg.modular_json and Path(cfg.modular_json).exists():
        mj = fileio.read_json(cfg.modular_json, "modular results")["datasets"].get(cfg.dataset, {})
        ok, note = citable(mj.get("dataset"), ds.config, cfg.modular_json)
        report["cited"].append(note)
        mj = mj if ok else {}
    if mj:
        for know in ("map", "visited"):
            key = f"modular, {Mod.DET_LABEL['learned']}, {Mod.KNOW_LABEL[know]} (cited)"
            for s in cfg.splits:
                v = mj.get(s, {}).get(f"learned/{know}")
                if v:
                    report["tier1"].setdefault(key, {})[s] = {"per_seed": v["per_seed"], "wall_per_episode_s": None}

    # tier 2 (cited from the learned agents' study; one run evaluated here when given)
    if cfg.results_json and Path(cfg.results_json).exists():
        rj = fileio.read_json(cfg.results_json, "learned-agent results")
        if rj["meta"].get("dataset") != cfg.dataset:
            raise ValueError(f"tiers: {cfg.results_json} holds dataset {rj['meta'].get('dataset')!r}, not "
                             f"{cfg.dataset!r} (give results_json= for this dataset, or results_json= empty)")
        ok, note = citable(rj["meta"].get("dataset_record"), ds.config, cfg.results_json,
                           cfg.results_benchmark == "this")
        report["cited"].append(note)
        if not ok:
            rj = {"rows": {}}
        for name in TIER2_ROWS:
            r = rj["rows"].get(name)
            if not r:
                continue
            if r.get("dataset_record"):  # a row merged in from another study (--from-room-aux) records its own
                ok_row, note_row = citable(r["dataset_record"], ds.config, f"{cfg.results_json}: {name}")
                if not ok_row:
                    report["cited"].append(note_row)
                    continue
            for s in cfg.splits:
                sp = r["splits"].get(s)
                if not sp:
                    continue
                n = len(sp["SR"]["per_seed"])
                per_seed = [{k: sp[k]["per_seed"][i] for k in sp if isinstance(sp[k], dict)} for i in range(n)]
                report["tier2"].setdefault(f"{r['label']} (cited, {r['iterations']} it.)", {})[s] = {
                    "per_seed": per_seed, "wall_per_episode_s": None}
    if cfg.tier2_run:
        tcfg, tdata, fns, agent_cfg, state, _ = train_lib.load_run(cfg.tier2_run)
        policy, env = train_lib.policy_and_env(tcfg, fns, agent_cfg)
        fn = EV.make_eval_fn(policy, env, "greedy", learned=True)
        tworld = tdata.world(tcfg.blank_vision)
        its = int(np.asarray(state.step).reshape(-1)[0])
        label = f"{tcfg.name} ({tcfg.model}) checkpoint of {cfg.tier2_run} at {its} it., seeds " \
                f"{','.join(map(str, tcfg.seeds))}, evaluated here"
        for s in cfg.splits:
            res, wall = timed_eval(fn, state.params, tworld, tdata, tdata.arrays(s), s, cfg.batch, tcfg.seeds)
            report["tier2"].setdefault(label, {})[s] = {"per_seed": res.per_seed, "wall_per_episode_s": wall}
            keep[(label, s)] = (res.traj[0], res.traj_len[0], res.per_episode["SR"][0])
            print(f"tier 2 {label} {s}: SR {100 * res.mean['SR']:.1f}%", flush=True)

    # tier 3: one phrase table over every split's plans; every encoder seed in one vmapped program
    keys = Z.phrase_keys([p for s in cfg.splits for p in plans[s]])
    zarrays = {s: sds[s].arrays.replace(slots=Z.encode_plans(plans[s], keys, sds[s].episodes.house, cfg.max_subgoals))
               for s in cfg.splits}
    encoders = [Encoder("symbolic", "symbolic encoder (ground-truth detector tables: upper bound)",
                        Z.symbolic_views(tables["ground_truth"]).astype(np.float16)[None],
                        lambda k: Z.symbolic_table(k)[None], cfg.stop_grid, cfg.advance_grid)]
    same_cnn = ds.config.features == "cnn" and ds.config.cnn == cnn_lib.CnnConfig() and ds.features is not None
    ce = clip_encoders(cfg, houses, ds.config.appearance, ds.features if same_cnn else None)
    if ce is not None:
        encoders.append(ce)
    for enc in encoders:
        text = enc.text(keys)
        n_seeds = enc.views.shape[0]
        params = Z.make_params(houses, enc.views, text)
        params0 = jax.tree_util.tree_map(lambda x: x[:1], params)
        stops, advs = enc.stop_grid, enc.advance_grid
        if enc.quantiles:
            seen = np.isin(np.arange(houses.vp_mask.shape[0]), np.asarray(sds["val_seen"].episodes.house))
            stops = sim_quantiles(enc.views[0], text[0], seen, houses.vp_mask, enc.stop_grid)
            advs = sim_quantiles(enc.views[0], text[0], seen, houses.vp_mask, enc.advance_grid)
            report["tuning"].setdefault(enc.name, {})["quantiles"] = {"stop": dict(zip(enc.stop_grid, stops)),
                                                                     "advance": dict(zip(enc.advance_grid, advs))}
        grid = []  # thresholds tuned on val_seen, seed 0
        for st in stops:
            for adv in advs:
                ncfg = N.NavigatorConfig(stop_threshold=st, advance_threshold=adv)
                fn = EV.make_eval_fn(Z.ZeroShotPolicy(ncfg), Z.ENV, "greedy", learned=True)
                res = EV.evaluate_split(fn, params0, world, nd, zarrays["val_seen"], "val_seen", cfg.batch, (0,))
                grid.append({"stop_threshold": st, "advance_threshold": adv, "SR": res.mean["SR"],
                             "SPL": res.mean["SPL"]})
                print(f"tier 3 {enc.name} tune stop {st} advance {adv}: val_seen SR {100 * res.mean['SR']:.1f}%",
                      flush=True)
        best = max(grid, key=lambda g: (g["SR"], g["SPL"]))
        report["tuning"].setdefault(enc.name, {}).update({"grid": grid, "chosen": best})
        for abl, kw in ABLATIONS.items():
            ncfg = N.NavigatorConfig(stop_threshold=best["stop_threshold"],
                                     advance_threshold=best["advance_threshold"], **kw)
            fn = EV.make_eval_fn(Z.ZeroShotPolicy(ncfg), Z.ENV, "greedy", learned=True)
            label = f"zero-shot, {enc.label}" + ("" if abl == "full" else f", {abl}")
            for s in cfg.splits:
                res, wall = timed_eval(fn, params, world, nd, zarrays[s], s, cfg.batch, tuple(range(n_seeds)))
                report["tier3"].setdefault(label, {})[s] = {"per_seed": res.per_seed, "wall_per_episode_s": wall,
                                                            "ablation": abl, "encoder": enc.name,
                                                            "config": dataclasses.asdict(ncfg)}
                keep[(label, s)] = (res.traj[0], res.traj_len[0], res.per_episode["SR"][0])
                print(f"tier 3 {label} {s}: SR {100 * res.mean['SR']:.1f}%", flush=True)

    write_report(cfg, report, keep, nd, houses, sds, out, time.time() - t0)
    return report


def write_report(cfg, report, keep, nd, houses, sds, out: Path, wall_s: float):
    lines = ["# The three tiers on the same episodes", "",
             f"Device: {jax.default_backend()} ({jax.devices()[0].device_kind}); {time.strftime('%Y-%m-%d %H:%M')}. "
             f"Produced by `python -m experiments.tiers {' '.join(sys.argv[1:])}` on `{cfg.dataset}` "
             f"({', '.join(f'{s} {sds[s].arrays.size} instructions' for s in cfg.splits)}). Every row: the one "
             "evaluator (greedy, per instruction), panoramic actions, 15 steps, official metrics (SR: NE < 3 m); "
             "cells mean ± sample std over seeds (rates in %). Seeds: tier 1 nothing random (1), its learned detector "
             "5 detector seeds; tier 2 5 training seeds; tier 3 encoder pretraining seeds (the symbolic upper bound "
             "has none: 1).", ""]
    rec = report["dataset"]
    lines += [f"Benchmark: `{rec['name']}` with appearance {rec['appearance']}, `{rec['features']}` view features, "
              f"speaker {rec['speaker']} (dataset key {rec['key']}; {report['data']}).", ""]
    if cfg.note:
        lines += [cfg.note, ""]
    if report["cited"]:
        lines += ["Cited rows: " + " ".join(report["cited"]), ""]
    if cfg.tier2_run:
        lines += [f"Tier-2 run evaluated here: `{cfg.tier2_run}`. {cfg.tier2_note}", ""]
    if cfg.clip:
        lines += [f"CLIP-style encoder: `{cfg.clip}` ({cfg.clip_seeds} pretraining seeds). {cfg.clip_note}", ""]
    for s in cfg.splits:
        lines += [f"## {s}", ""] + head()
        for tier, name in (("tier1", "Tier 1"), ("tier2", "Tier 2"), ("tier3", "Tier 3")):
            for label, v in report[tier].items():
                if s in v:
                    w = v[s].get("wall_per_episode_s")
                    lines.append(row(f"{name}: {label}", v[s]["per_seed"], "-" if w is None else f"{1e3 * w:.1f} ms"))
        lines.append("")
    lines += ["Wall-clock per episode: the evaluator's time for the split divided by its instructions, on this "
              "machine (2 shared CPU cores), including the first call's compilation; cited rows were not timed here.",
              ""]
    # tuning
    lines += ["## Tier 3: thresholds tuned on val_seen only", ""]
    for name, t in report["tuning"].items():
        lines.append(f"`{name}` encoder, val_seen SR (%) by stop threshold x advance threshold (seed 0):")
        lines.append("")
        lines.append("| stop \\ advance | " + " | ".join(str(a) for a in sorted({g['advance_threshold']
                                                                                 for g in t["grid"]})) + " |")
        advs = sorted({g["advance_threshold"] for g in t["grid"]})
        lines.append("|---|" + "---:|" * len(advs))
        for st in sorted({g["stop_threshold"] for g in t["grid"]}):
            cells = [next(f"{100 * g['SR']:.1f}" for g in t["grid"] if g["stop_threshold"] == st and
                          g["advance_threshold"] == a) for a in advs]
            lines.append(f"| {st} | " + " | ".join(cells) + " |")
        c = t["chosen"]
        lines += ["", f"Chosen: stop {c['stop_threshold']}, advance {c['advance_threshold']}."]
        if "quantiles" in t:
            lines.append("The grid's thresholds are quantiles of the best-view similarity of every phrase at every "
                         "val_seen viewpoint (seed 0): stop " + ", ".join(
                             f"q{k} = {v}" for k, v in t["quantiles"]["stop"].items()) + "; advance " + ", ".join(
                             f"q{k} = {v}" for k, v in t["quantiles"]["advance"].items()) + ".")
        lines.append("")
    # ablations
    if "val_unseen" in cfg.splits:
        lines += ["## Tier 3 ablations (val_unseen SR, points vs the full navigator)", ""]
        for enc in sorted({v["val_unseen"]["encoder"] for v in report["tier3"].values() if "val_unseen" in v}):
            full = next(v for v in report["tier3"].values() if v.get("val_unseen", {}).get("encoder") == enc and
                        v["val_unseen"]["ablation"] == "full")
            m0, _ = sr(full["val_unseen"]["per_seed"])
            for label, v in report["tier3"].items():
                u = v.get("val_unseen")
                if not u or u["encoder"] != enc or u["ablation"] == "full":
                    continue
                m, sd = sr(u["per_seed"])
                per = [100 * (a["SR"] - b["SR"]) for a, b in zip(u["per_seed"], full["val_unseen"]["per_seed"])]
                lines.append(f"- `{enc}`, {u['ablation']}: SR {cell(m, sd, True)}% ({100 * (m - m0):+.1f} points; "
                             f"per seed {', '.join(f'{x:+.1f}' for x in per)}).")
        lines.append("")
        lines += ordering_lines(report)
        lines += map_lines(cfg, report, keep, nd, houses, sds, out)
    lines += [f"Wall-clock of the whole study: {wall_s:.0f} s.", ""]
    lines += earlier_section(out, cfg.earlier)
    fileio.write_text(out, "\n".join(lines), "tiers page")
    fileio.write_json(out.with_suffix(".json"), report, "tiers JSON", indent=1,
                      default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
    print(f"wrote {out}")


EARLIER = "## Earlier results"


def earlier_section(out: Path, title: str) -> list[str]:
    """The earlier results the page at ``out`` holds, to keep below the new tables: its own "## Earlier results"
    section (to the end of the page) if it has one; else, when ``title`` is given, the whole page, its title
    dropped and its sections one level down, under "## Earlier results: <title>"; else nothing."""
    if not out.exists():
        return []
    text = fileio.read_text(out, "tiers page")
    k = text.find("\n" + EARLIER)
    if k >= 0:
        return text[k + 1:].rstrip("\n").split("\n") + [""]
    if not title:
        return []
    body = [ln for ln in text.rstrip("\n").split("\n") if not ln.startswith("# ")]
    return [f"{EARLIER}: {title}", ""] + [("#" + ln) if ln.startswith("#") else ln for ln in body] + [""]


UNFAIR = ("pre-explored", "ground truth", "symbolic")


def fair(label: str) -> bool:
    """A row that perceives from pixels / features without a pre-explored map (see ordering_lines)."""
    return not any(u in label for u in UNFAIR)


def ordering_lines(report) -> list[str]:
    """Best val_unseen SR of each tier against the seed tutorial's expectation (on R2R)."""
    best, seed_srs = {}, {}
    for tier, name in (("tier1", "modular"), ("tier2", "learned"), ("tier3", "zero-shot")):
        cands = [(sr(v["val_unseen"]["per_seed"]), label) for label, v in report[tier].items()
                 if "val_unseen" in v and fair(label) and v["val_unseen"].get("ablation", "full") == "full"]
        if cands:
            best[name] = max(cands)
            seed_srs[name] = next(
                [d["SR"] for d in v["val_unseen"]["per_seed"]] for label, v in report[tier].items()
                if label == best[name][1])
    out = ["## Ordering of the tiers (val_unseen SR, best fair row of each)", "",
           "Fair rows: perception from pixels or features and no pre-explored map -- tier 1 with *visited only* "
           "knowledge and a real detector (not the pre-explored map, which knows every viewpoint's detections before "
           "the episode, nor the ground-truth detector), tier 3 with the CLIP-style encoder (not the symbolic one, "
           "which reads ground-truth semantics). The seed "
           "tutorial's expectation is for R2R: modular 20-30%, learned 50-70%, zero-shot 40-60% SR.", ""]
    for name, ((m, sd), label) in sorted(best.items(), key=lambda kv: -kv[1][0][0]):
        lo, hi = EXPECTED[name]
        where = "inside" if lo <= m <= hi else ("below" if m < lo else "above")
        out.append(f"- {name}: {cell(m, sd, True)}% ({label}) -- {where} the expected {100 * lo:.0f}-{100 * hi:.0f}%.")
    ranked = sorted(best, key=lambda n: -best[n][0][0])
    order, tests = ranked[0] if ranked else "", []
    for hi_name, lo_name in zip(ranked, ranked[1:]):  # adjacent tiers: ">" only when Welch's t says so
        test = report_stats.welch(seed_srs[hi_name], seed_srs[lo_name])
        order += (" > " if test["p"] < 0.05 else " ≈ ") + lo_name
        tests.append(f"{hi_name} - {lo_name} {report_stats.describe(test)}")
    out += ["", f"Measured order: {order} (> where Welch's t over seeds gives p < 0.05, ≈ a tie within the seed "
                f"spread); expected: learned > zero-shot > modular."]
    if tests:
        out.append("Tests: " + "; ".join(tests) + ".")
    if "zero-shot" not in best:
        out.append("Tier 3 has no fair row in this run (no CLIP-style encoder given: `clip=`), so it is not ranked.")
    ub = []
    for tier, name in (("tier1", "modular"), ("tier3", "zero-shot")):
        rows = [(sr(v["val_unseen"]["per_seed"]), label) for label, v in report[tier].items()
                if "val_unseen" in v and not fair(label) and v["val_unseen"].get("ablation", "full") == "full"]
        ub += [f"{name} {cell(m, sd, True)}% ({label})" for (m, sd), label in sorted(rows, reverse=True)]
    if ub:
        out.append("Upper bounds (perfect perception or a pre-explored map; not ranked): " + "; ".join(ub) + ".")
    return out + [""]


def map_lines(cfg, report, keep, nd, houses, sds, out: Path) -> list[str]:
    """One val_unseen episode solved by the best fair row of every tier: their paths on one top-down map."""
    s = "val_unseen"
    picks = []
    for tier in ("tier1", "tier2", "tier3"):
        labels = [lb for lb, v in report[tier].items() if (lb, s) in keep and fair(lb)
                  and report[tier][lb][s].get("ablation", "full") == "full"]
        if not labels:
            labels = [lb for lb in report[tier] if (lb, s) in keep]
        if labels:
            picks.append(max(labels, key=lambda lb: sr(report[tier][lb][s]["per_seed"])[0]))
    if not picks:
        return []
    solved = np.ones(sds[s].arrays.size, bool)
    for lb in picks:
        solved &= keep[(lb, s)][2] > 0.5
    if not solved.any():
        return ["No val_unseen episode is solved by every tier shown; no map.", ""]
    ep = sds[s].episodes
    lens = np.asarray(ep.path_len)
    i = int(np.nonzero(solved)[0][np.argmax(lens[solved])])  # the longest such reference path
    h = int(np.asarray(ep.house)[i])
    ref = np.asarray(ep.path[i])[: int(lens[i])]
    colours = ("tab:blue", "tab:orange", "tab:red")
    paths = [(ref, "tab:green", "reference")]
    for lb, col in zip(picks, colours):
        traj, tlen, _ = keep[(lb, s)]
        paths.append((traj[i, : int(tlen[i])], col, lb[:60]))
    fig = maps_lib.top_down_map(houses.index(h), path=paths, title=f"val_unseen, solved by all: {sds[s].texts[i][:80]}")
    png = out.with_name(f"{out.stem}_map.png")
    fileio.save_figure(fig, png, dpi=90)
    tiers = "; ".join(picks)
    return [f"## One val_unseen episode solved by all ({tiers})", "", f"\"{sds[s].texts[i]}\"", "",
            f"![map]({png.name})", "", "Reference path green; " + ", ".join(
                f"{c}: {lb}" for lb, c in zip(picks, colours)) + ".", ""]


def main(argv=None) -> int:
    return cli.run_main(lambda a: study(parse_overrides(a)), argv)


if __name__ == "__main__":
    raise SystemExit(main())
