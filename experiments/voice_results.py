"""The voice-to-action measurement (issue 27 item 5) -> docs/results_voice.md (+ .json).

    nice -n 10 python -m experiments.voice_results [dataset=small] [commands=200] [voices=en-us,en-gb-x-rp+f2] \\
        [speeds=140,190] [snrs=20,10] [lm_subset=40] [execute=20] [out=docs/results_voice.md]
    python -m experiments.voice_results quick=1      # tiny smoke run (tiny dataset, 8 commands, one voice)

1. Commands from ``val_unseen``: half route instructions (the speaker's instruction of an episode, intent
   ``follow``), half short goal commands written here from the episode's goal viewpoint -- "go to the kitchen"
   (its room) or "go to / find the red chair [in the kitchen]" (an object within 2 m of it, preferring one whose
   class and colour are unique in the house) -- in phrasings of which some are outside the recogniser's command
   corpus ("could you please head over to ..."). Each has its gold intent and target.
2. Each spoken by espeak-ng with every voice x speed, clean and with **babble** noise (4 other commands of the set,
   same voice and speed, random offsets, summed) at each SNR (utterance power over noise power, silences
   included).
3. PocketSphinx with the biased trigram LM (train instructions + command corpus) transcribes everything: WER per
   condition, the rate of commands under the confidence gate (``intent.MIN_CONFIDENCE``), seconds per command. On
   ``lm_subset`` commands (first voice, first speed, clean and the last SNR) the lexicon models are compared: the
   wheel's general English LM, the biased LM, a command-corpus-only LM, and the JSGF grammar (goal commands).
4. Intent accuracy (intent; intent + target slots) of ``intent.plan_command`` on the transcripts and on the original
   text (no confidence gate, so every command is executed).
5. Navigation: tier 1 (modular, ground-truth detector, pre-explored map: no training) on the same episodes from
   the transcribed vs the original text through the one rollout (batched; a plan's sub-tasks in order as one
   sub-goal sequence; a refused command stays at the start): SR / SPL / NE per condition (official metrics).
6. ``execute`` commands run end to end through the ``Executor`` (step by step with the monitor and the queue) for
   the seconds per command of execution.
"""

from __future__ import annotations

import dataclasses
import os
import platform
import random
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

from vlnjax import cli, fileio
from vlnjax.agents.modular import policy as ModPol
from vlnjax.env import metrics as GM
from vlnjax.env.language import parser as P
from vlnjax.env.world import dataset as D
from vlnjax.env.world import types
from vlnjax.train import data as data_lib
from vlnjax.voice import agents as AG
from vlnjax.voice import asr as ASR
from vlnjax.voice import audio as A
from vlnjax.voice import executor as EX
from vlnjax.voice import frontend as F
from vlnjax.voice import intent as I
from vlnjax.voice import lexicon as L


@dataclasses.dataclass(frozen=True)
class Config:
    dataset: str = "small"
    commands: int = 200
    voices: tuple[str, ...] = ("en-us", "en-gb-x-rp+f2")
    speeds: tuple[int, ...] = (140, 190)
    snrs: tuple[float, ...] = (20.0, 10.0)
    lm_subset: int = 40
    execute: int = 20
    seed: int = 0
    out: str = "docs/results_voice.md"
    quick: bool = False

    def __post_init__(self):
        if self.dataset not in D.CONFIGS:
            raise ValueError(f"voice_results: dataset={self.dataset!r} not in {sorted(D.CONFIGS)}")
        if self.commands < 2 or not self.voices or not self.speeds:
            raise ValueError("voice_results: commands must be >= 2 and voices / speeds non-empty")


def parse(argv) -> Config:
    kw = cli.dataclass_overrides(Config, argv, "voice_results")
    if kw.get("quick"):
        kw = {"dataset": "tiny", "commands": 8, "voices": ("en-us",), "speeds": (160,), "snrs": (10.0,),
              "lm_subset": 4, "execute": 2, "out": "runs/voice_quick/results_voice.md",
              **{k: v for k, v in kw.items() if k != "quick"}, "quick": True}
    return Config(**kw)


# ----------------------------------------------------------------------------- commands

GOAL_PHRASES = ("go to {}", "take me to {}", "navigate to {}", "head to {}", "please go to {}",
                "could you please head over to {}", "i want to go to {}")  # the last two: outside the corpus
FIND_PHRASES = ("find {}", "look for {}", "where is {}", "can you find {}", "i am looking for {}")


@dataclasses.dataclass
class Command:
    text: str
    intent: str  # gold
    target: I.Target | None  # gold (goal commands)
    row: int  # row of the val_unseen episode


def goal_target(houses, h: int, goal: int, rng: random.Random) -> I.Target:
    """A goal command's target at viewpoint ``goal``: an object within 2 m (unique class + colour preferred,
    with the room when the class repeats) or the room."""
    room = int(houses.vp_room[h, goal])
    rtype = int(houses.room_type[h, room])
    m = np.asarray(houses.obj_mask[h])
    d = np.linalg.norm(np.asarray(houses.obj_pos[h]) - np.asarray(houses.vp_pos[h, goal, :2]), axis=-1)
    cand = [o for o in np.nonzero(m & (d < 2.0))[0] if int(houses.obj_room[h, o]) == room]
    if cand and rng.random() < 0.6:
        cls, col = np.asarray(houses.obj_class[h]), np.asarray(houses.obj_colour[h])
        same = lambda o: int(((cls == cls[o]) & (col == col[o]) & m).sum())  # noqa: E731
        o = min(cand, key=lambda o: (same(o), d[o]))
        with_room = same(o) > 1 or rng.random() < 0.3
        return I.Target(room=rtype if with_room else -1, obj=int(cls[o]), colour=int(col[o]))
    return I.Target(room=rtype)


def make_commands(ds, nd, n: int, seed: int) -> list[Command]:
    sp = nd.split("val_unseen")
    eps = types.to_numpy(sp.episodes)
    _, _, texts, _ = sp.tasks.per_instruction()
    rng = random.Random(seed)
    rows = list(range(sp.size))
    rng.shuffle(rows)
    out = []
    for k, r in enumerate(rows[:n]):
        if k % 2 == 0:
            out.append(Command(texts[r], "follow", None, r))
            continue
        t = goal_target(nd.houses, int(eps.house[r]), int(eps.goal[r]), rng)
        find = t.obj >= 0 and rng.random() < 0.4
        phrase = rng.choice(FIND_PHRASES if find else GOAL_PHRASES)
        out.append(Command(phrase.format(t.words()), "find" if find else "navigate", t, r))
    return out


def gold_ok(c: Command, plan: I.Plan) -> tuple[bool, bool]:
    """(intent right, intent + slots right). Slots: the target of the (last) goal sub-task; a "find X in ROOM"
    plan's navigate-to-ROOM sub-task is part of the find intent."""
    if plan.intent != c.intent:
        return False, False
    if c.intent == "follow":
        return True, True
    return True, plan.subtasks[-1].target == c.target


# ----------------------------------------------------------------------------- navigation (batched)


def plan_subgoals(plan: I.Plan) -> tuple:
    """One sub-goal sequence for a plan: each sub-task's sub-goals in order, all but the last plan's stop turned
    into a "go" (walk there, then on); a refused / empty plan is a bare stop."""
    if not plan.ok or not plan.subtasks:
        return (P.SubGoal("stop", "none", -1, -1, -1, 0, ""),)
    out = []
    for i, st in enumerate(plan.subtasks):
        subs = list(st.subgoals)
        if i < len(plan.subtasks) - 1:
            subs = [dataclasses.replace(s, action="go") if s.action == "stop" else s for s in subs]
            subs = [s for s in subs if s.action != "go" or s.has_landmark or s.room >= 0 or s.direction != "none"]
        out.extend(subs)
    return tuple(out)


def navigate(agent, houses, episodes, plans, batch: int = 256) -> dict:
    """Tier-1 rollouts of every plan on its episode: per-episode official metrics {name: [N]}."""
    run = jax.jit(lambda ep, ins, key: ModPol.run_episodes(agent.policy, agent.params, agent.world, ep, ins, key))
    n = len(plans)
    per = []
    for s in range(0, n, batch):
        rows = np.arange(s, s + batch).clip(max=n - 1)
        ep = jax.tree_util.tree_map(jnp.asarray, types.take(episodes, rows))
        slots = P.to_slots([P.Parse(plan_subgoals(plans[i]), ()) for i in rows], P.MAX_SUBGOALS, report=False)
        ins = jax.tree_util.tree_map(jnp.asarray, slots)
        instr = ModPol.api.Instruction(tokens=jnp.zeros((len(rows), 1), jnp.int32),
                                       slots=ModPol.ParsedInstruction(ins, ep.house))
        traj, tlen = run(ep, instr, jax.random.PRNGKey(0))
        m = GM.batch_metrics(houses, ep, traj, tlen)
        m["final"] = jnp.take_along_axis(traj, (tlen - 1)[:, None], 1)[:, 0]
        per.append({k: np.asarray(v)[: min(batch, n - s)] for k, v in m.items()})
    return {k: np.concatenate([p[k] for p in per]) for k in per[0]}


def goal_reached(houses, cmds, episodes, nav) -> np.ndarray:
    """[N] ground-truth check of goal commands at the final viewpoint (``executor.reached``: in the room / within
    2 m of such an object); NaN for route instructions."""
    return np.asarray([EX.reached(houses, int(episodes.house[i]), int(nav["final"][i]), c.target)
                       if c.target is not None else np.nan for i, c in enumerate(cmds)], np.float64)


# ----------------------------------------------------------------------------- the study


def condition_name(voice, speed, snr) -> str:
    return f"{voice} / {speed} wpm / {'clean' if snr is None else f'{snr:g} dB'}"


def study(cfg: Config) -> dict:
    t_start = time.time()
    out = Path(cfg.out)
    fileio.make_dirs(out.parent)
    ds = D.build(cfg.dataset, progress=True)
    nd = data_lib.from_synthetic(ds, features="none")
    houses = nd.houses
    cmds = make_commands(ds, nd, cfg.commands, cfg.seed)
    sp = nd.split("val_unseen")
    episodes = types.take(types.to_numpy(sp.episodes), np.asarray([c.row for c in cmds]))
    rng = np.random.default_rng(cfg.seed)
    report = {"config": dataclasses.asdict(cfg), "commands": [dataclasses.asdict(c) | {"target": c.target.slots() if
                                                                                        c.target else None}
                                                               for c in cmds], "conditions": {}, "seconds": {}}
    model = F.lexicon_model(cfg.dataset, "lm")
    asr = ASR.PocketSphinxASR(model)
    agent = AG.tier1(houses, cfg.dataset, progress=True)
    # the original text: intents and navigation
    t = time.perf_counter()
    orig_plans = [I.plan_command(c.text) for c in cmds]
    report["seconds"]["plan per command (original)"] = (time.perf_counter() - t) / len(cmds)
    orig_nav = navigate(agent, houses, episodes, orig_plans)
    orig_nav["reached"] = goal_reached(houses, cmds, episodes, orig_nav)
    report["original"] = summarise(cmds, [c.text for c in cmds], orig_plans, orig_nav, [None] * len(cmds))
    # synthesis, noise, recognition
    for voice in cfg.voices:
        for speed in cfg.speeds:
            t = time.perf_counter()
            clean = [A.resample(*F.espeak(c.text, voice, speed)) for c in tqdm(cmds, desc=f"espeak {voice} "
                                                                                                   f"{speed}")]
            synth_s = (time.perf_counter() - t) / len(cmds)
            for snr in (None,) + tuple(cfg.snrs):
                name = condition_name(voice, speed, snr)
                audio = clean if snr is None else [
                    A.mix_noise(x, A.babble([y for j, y in enumerate(clean) if j != i], len(x), rng), snr)
                    for i, x in enumerate(clean)]
                hyps, confs, asr_s, plan_s, plans = [], [], [], [], []
                for x in tqdm(audio, desc=name):
                    t0 = time.perf_counter()
                    c0 = time.process_time()
                    text, conf = asr.transcribe(x, A.TARGET_RATE)
                    asr_s.append((time.perf_counter() - t0, time.process_time() - c0))
                    t1 = time.perf_counter()
                    plans.append(I.plan_command(text))  # no confidence gate: every command is executed
                    plan_s.append(time.perf_counter() - t1)
                    hyps.append(text)
                    confs.append(conf)
                nav = navigate(agent, houses, episodes, plans)
                nav["reached"] = goal_reached(houses, cmds, episodes, nav)
                row = summarise(cmds, hyps, plans, nav, confs)
                row.update(voice=voice, speed=speed, snr=snr, synth_s=synth_s,
                           asr_wall_s=float(np.mean([a for a, _ in asr_s])),
                           asr_cpu_s=float(np.mean([b for _, b in asr_s])), plan_s=float(np.mean(plan_s)),
                           audio_s=float(np.mean([len(x) / A.TARGET_RATE for x in audio])),
                           hyps=hyps, confidence=confs)
                report["conditions"][name] = row
                print(f"{name}: WER {100 * row['wer']:.1f}%, intent {100 * row['intent_acc']:.1f}%, SR "
                      f"{100 * row['nav']['SR']:.1f}% (original {100 * report['original']['nav']['SR']:.1f}%)",
                      flush=True)
                write_page(cfg, report, t_start)
    report["lm_compare"] = lm_compare(cfg, cmds)
    report["execution"] = execution_timing(cfg, cmds, episodes, agent, houses)
    report["seconds"]["total"] = time.time() - t_start
    write_page(cfg, report, t_start, final=True)
    return report


def summarise(cmds, hyps, plans, nav, confs) -> dict:
    refs = [c.text for c in cmds]
    ok = [gold_ok(c, p) for c, p in zip(cmds, plans)]
    kinds = {}
    for k in ("follow", "goal"):
        sel = [i for i, c in enumerate(cmds) if (c.intent == "follow") == (k == "follow")]
        kinds[k] = {"wer": L.corpus_wer([refs[i] for i in sel], [hyps[i] for i in sel]),
                    "intent_acc": float(np.mean([ok[i][0] for i in sel])),
                    "slot_acc": float(np.mean([ok[i][1] for i in sel])),
                    "SR": float(np.mean(nav["SR"][sel])), "SPL": float(np.mean(nav["SPL"][sel])),
                    "reached": float(np.nanmean(nav["reached"][sel])) if k == "goal" else None}
    low = [c is not None and c < I.MIN_CONFIDENCE for c in confs]
    return {"wer": L.corpus_wer(refs, hyps), "intent_acc": float(np.mean([a for a, _ in ok])),
            "slot_acc": float(np.mean([b for _, b in ok])), "refused": float(np.mean([not p.ok for p in plans])),
            "below_gate": float(np.mean(low)),
            "nav": {k: float(np.mean(v)) for k, v in nav.items() if k not in ("final", "reached")},
            "by_kind": kinds, "intents": [p.intent for p in plans]}


def lm_compare(cfg: Config, cmds) -> dict:
    """WER of the lexicon models on the first ``lm_subset`` commands (first voice / speed; clean and last SNR)."""
    sub = cmds[: cfg.lm_subset]
    voice, speed = cfg.voices[0], cfg.speeds[0]
    clean = [A.resample(*F.espeak(c.text, voice, speed)) for c in sub]
    rng = np.random.default_rng(cfg.seed + 1)
    snr = cfg.snrs[-1] if cfg.snrs else None
    noisy = [A.mix_noise(x, A.babble([y for j, y in enumerate(clean) if j != i], len(x), rng), snr)
             for i, x in enumerate(clean)] if snr is not None else None
    cmd_only = ASR.LexiconModel.build(ASR.lexicon_sentences([], I.command_corpus()), ASR.cache_dir(), "lm",
                                      name="command-corpus-only trigram LM")
    models = {"general": F.lexicon_model(cfg.dataset, "general"), "biased": F.lexicon_model(cfg.dataset, "lm"),
              "commands only": cmd_only, "jsgf": F.lexicon_model(cfg.dataset, "jsgf")}
    out = {"voice": voice, "speed": speed, "snr": snr, "n": len(sub), "models": {}}
    for name, m in models.items():
        eng = ASR.PocketSphinxASR(m)
        row = {"label": m.name}
        # the grammar cannot express route instructions: only goal commands are decoded under it (slow search)
        kinds = ("goal",) if name == "jsgf" else ("follow", "goal")
        for cond, audio in (("clean", clean), (f"{snr:g} dB" if snr else None, noisy)):
            if audio is None:
                continue
            t = time.process_time()
            for kind in kinds:
                sel = [i for i, c in enumerate(sub) if (c.intent == "follow") == (kind == "follow")]
                hyps = [eng.transcribe(audio[i], A.TARGET_RATE)[0] for i in tqdm(sel, desc=f"LM {name} {cond}")]
                row[f"{cond} {kind}"] = L.corpus_wer([sub[i].text for i in sel], hyps)
            cpu = (time.process_time() - t) / sum(1 for i, c in enumerate(sub) if c.intent != "follow" or
                                                   name != "jsgf")
            row[f"{cond} cpu_s"] = cpu
        out["models"][name] = row
    return out


def execution_timing(cfg: Config, cmds, episodes, agent, houses) -> dict:
    """Seconds per command of the step-by-step executor (graph, tier 1) on the first ``execute`` commands."""
    ex = EX.Executor(agent, houses)
    secs, steps = [], []
    for i, c in enumerate(cmds[: cfg.execute]):
        plan = I.plan_command(c.text)
        r = ex.run(plan, int(episodes.house[i]), int(episodes.start[i]), float(episodes.heading[i]))
        if i > 0:  # the first one compiles
            secs.append(r.seconds)
            steps.append(sum(s.steps for s in r.subtasks))
    return {"commands": len(secs), "seconds": float(np.mean(secs)) if secs else float("nan"),
            "steps": float(np.mean(steps)) if steps else float("nan")}


# ----------------------------------------------------------------------------- the page


def _device() -> str:
    return f"CPU ({platform.machine()}, {os.cpu_count()} cores, shared)"


def pct(x) -> str:
    return "-" if x is None or not np.isfinite(x) else f"{100 * x:.1f}"


def write_page(cfg: Config, report: dict, t_start: float, final: bool = False) -> None:
    out = Path(cfg.out)
    conds = report["conditions"]
    o = report["original"]
    n = len(report["commands"])
    lines = ["# Voice to action: speech recognition, intents, navigation from spoken commands", "",
             f"Produced by `nice -n 10 python -m experiments.voice_results {' '.join(sys.argv[1:])}` on {_device()}, "
             f"{time.strftime('%Y-%m-%d %H:%M')}. Dataset `{cfg.dataset}`, {n} val_unseen commands "
             f"({sum(c['intent'] == 'follow' for c in report['commands'])} route instructions of the template "
             f"speaker, the rest short goal commands written from the episode's goal: \"go to the kitchen\", \"find "
             f"the red chair in the kitchen\"; some phrasings are outside the recogniser's command corpus), spoken "
             f"by espeak-ng with voices {', '.join(f'`{v}`' for v in cfg.voices)} at "
             f"{' and '.join(map(str, cfg.speeds))} words/minute, clean and with **babble noise** (4 other "
             f"commands of the set in the same voice, summed, random offsets) at "
             f"{' and '.join(f'{s:g}' for s in cfg.snrs)} dB SNR.", "",
             "Recogniser: PocketSphinx 5 (the wheel's US-English acoustic model) with the biased trigram LM "
             "(the train split's instructions + the command corpus, `vlnjax.voice.frontend.lexicon_model`), "
             "language weight 10, top-16 Gaussians, dither. Planner: the rule-based intents on the tier-1 parser "
             "(`vlnjax.voice.intent`), no confidence gate (every command is executed). Navigation: tier 1 "
             "(modular, ground-truth detector, pre-explored map; no training) through the one rollout, 15 steps, "
             "official metrics (SR: NE < 3 m).", ""]
    if not final:
        lines += ["**Partial page: the run is still going.**", ""]
    lines += ["## Word error rate, intent accuracy and navigation per condition", "",
              "WER over all words (corpus-level, %); intent = the intent right, slots = intent and target right "
              "(%); SR / SPL of tier 1 from the transcript (%; against the episode's goal viewpoint, 3 m); goal reached = "
              "goal commands whose final viewpoint is in the named room / within 2 m of such an object (ground "
              "truth, %); gate = commands whose confidence (mean word "
              "posterior) is under the executor's 0.3 gate (%).", "",
              "| condition | WER | WER route | WER goal | intent | slots | SR | SPL | SR route | SR goal | "
              "goal reached | gate | audio s | ASR CPU s |",
              "|---|" + "---:|" * 13,
              f"| **original text** | - | - | - | {pct(o['intent_acc'])} | {pct(o['slot_acc'])} | "
              f"{pct(o['nav']['SR'])} | {pct(o['nav']['SPL'])} | {pct(o['by_kind']['follow']['SR'])} | "
              f"{pct(o['by_kind']['goal']['SR'])} | {pct(o['by_kind']['goal']['reached'])} | - | - | - |"]
    for name, r in conds.items():
        k = r["by_kind"]
        lines.append(f"| {name} | {pct(r['wer'])} | {pct(k['follow']['wer'])} | {pct(k['goal']['wer'])} | "
                     f"{pct(r['intent_acc'])} | {pct(r['slot_acc'])} | {pct(r['nav']['SR'])} | "
                     f"{pct(r['nav']['SPL'])} | {pct(k['follow']['SR'])} | {pct(k['goal']['SR'])} | "
                     f"{pct(k['goal']['reached'])} | {pct(r['below_gate'])} | {r['audio_s']:.1f} | {r['asr_cpu_s']:.2f} |")
    if conds:
        by_noise = {}
        for r in conds.values():
            by_noise.setdefault("clean" if r["snr"] is None else f"{r['snr']:g} dB", []).append(r)
        lines += ["", "Means over voices and speeds:", "", "| noise | WER | intent | slots | SR | SPL | "
                  "SR - SR(original) |", "|---|---:|---:|---:|---:|---:|---:|"]
        for k, rs in by_noise.items():
            m = lambda f: float(np.mean([f(r) for r in rs]))  # noqa: E731
            lines.append(f"| {k} | {pct(m(lambda r: r['wer']))} | {pct(m(lambda r: r['intent_acc']))} | "
                         f"{pct(m(lambda r: r['slot_acc']))} | {pct(m(lambda r: r['nav']['SR']))} | "
                         f"{pct(m(lambda r: r['nav']['SPL']))} | "
                         f"{100 * (m(lambda r: r['nav']['SR']) - o['nav']['SR']):+.1f} |")
    lm = report.get("lm_compare")
    if lm:
        conds_lm = [c for c in ("clean", f"{lm['snr']:g} dB" if lm["snr"] else None) if c]
        lines += ["", f"## Which lexicon bias helps (WER %, first {lm['n']} commands, `{lm['voice']}` at "
                      f"{lm['speed']} wpm)", "",
                  "| model | " + " | ".join(f"{c} route | {c} goal | {c} CPU s" for c in conds_lm) + " |",
                  "|---|" + "---:|" * (3 * len(conds_lm))]
        for name, row in lm["models"].items():
            cells = " | ".join(f"{pct(row.get(f'{c} follow'))} | {pct(row.get(f'{c} goal'))} | "
                               f"{row.get(f'{c} cpu_s', float('nan')):.2f}" for c in conds_lm)
            lines.append(f"| {row['label']} | {cells} |")
        lines += ["", "The JSGF grammar accepts only the command corpus: route instructions cannot be expressed "
                      "in it, so only the goal commands were decoded with it."]
    ex = report.get("execution")
    if ex:
        lines += ["", "## Seconds per command", ""]
        if conds:
            r0 = next(iter(conds.values()))
            lines.append(f"- ASR (PocketSphinx, biased LM): {np.mean([r['asr_wall_s'] for r in conds.values()]):.2f} "
                         f"s wall, {np.mean([r['asr_cpu_s'] for r in conds.values()]):.2f} s CPU per command "
                         f"(mean audio {np.mean([r['audio_s'] for r in conds.values()]):.1f} s); espeak-ng synthesis "
                         f"{r0['synth_s']:.2f} s.")
            lines.append(f"- Planning (intents + plan): {1000 * np.mean([r['plan_s'] for r in conds.values()]):.1f} "
                         "ms per command.")
        lines.append(f"- Execution (the step-by-step executor, graph, tier 1, one jitted call per decision): "
                     f"{ex['seconds']:.2f} s per command ({ex['steps']:.1f} decisions; {ex['commands']} commands, "
                     "after the first, which compiles).")
    lines += ["", "Notes: espeak-ng is a formant synthesiser, far from the recogniser's training speech; while the "
                  "recogniser was set up (on 10 val_unseen instructions, before this study's commands were drawn) the voice mattered more than anything (WER 3-60% across "
                  "espeak-ng's English voices and variants with the same LM); dither (espeak-ng writes digital "
                  "silence) and top-16 Gaussians lowered the default voice's WER from 34% to 11% there. The "
                  "goal commands' gold intent is `navigate` or `find` by the phrase the command was written with.",
              "", f"Wall-clock so far: {time.time() - t_start:.0f} s.", ""]
    fileio.write_text(out, "\n".join(lines), "voice results page")
    fileio.write_json(out.with_suffix(".json"), report, "voice results JSON", indent=1,
                      default=lambda x: x.tolist() if hasattr(x, "tolist") else str(x))


def _main(argv) -> int:
    study(parse(argv))
    return 0


def main(argv=None) -> int:
    return cli.run_main(_main, sys.argv[1:] if argv is None else argv)


if __name__ == "__main__":
    raise SystemExit(main())
