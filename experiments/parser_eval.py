"""The tier-1 parser's scores on the hand-labelled sets, and its coverage of real instructions.

    python -m experiments.parser_eval                       # every set: dev, heldout, style
    python -m experiments.parser_eval --set heldout         # one set (dev | heldout | style | a gold FILE)
    python -m experiments.parser_eval --set dev --failures  # and each wrongly parsed instruction, gold vs parse
    python -m experiments.parser_eval --r2r R2R_val_unseen.json   # coverage of an R2R task file (no labels needed)
    python -m experiments.parser_eval --json docs/results_parser.json  # also write the numbers as JSON

Prints a Markdown table per set: exact-sequence accuracy, the stop sub-goal and sub-goal count exactly right, and
precision / recall / F1 (%) of each slot (action, direction, colour, object -- open-class heads count by their word --,
room, ordinal) and of the stop target's landmark. The sets (``tests/data``):

- ``dev``: ``parser_annotator_dev.txt``, instructions in the style of real R2R annotators (typos, run-ons, missing
  full stops, open-class landmarks), the set the parser was tuned on;
- ``heldout``: ``parser_annotator_heldout.txt``, the same style, written before any tuning on annotator text and not
  tuned on (its first score is in docs/results_modular.md);
- ``style``: ``parser_r2r_style.txt``, the older template-like set (its own dev / held-out sections).

All were written and labelled for this project by the parser's author, in the parser's conventions: they measure
coverage of phrasings, not agreement with independent annotators. ``--r2r`` reads an R2R task file (``instructions``
of each entry) and reports what tier 1 can use: the share of instructions without a located sub-goal, stop targets
that are open-class landmarks or absent, and the commonest open-class heads and unknown words.
"""

from __future__ import annotations

import math
import sys
import time
from collections import Counter
from pathlib import Path

from vlnjax import cli, fileio
from vlnjax.env import constants as C
from vlnjax.env.language import parser as P

DATA = Path(__file__).resolve().parent.parent / "tests" / "data"
SETS = {"dev": DATA / "parser_annotator_dev.txt", "heldout": DATA / "parser_annotator_heldout.txt",
        "style": DATA / "parser_r2r_style.txt"}


def load_set(name: str) -> dict[str, list]:
    """{row label: (text, gold) pairs} of a named set or a gold file (its sections become rows)."""
    path = SETS.get(name, Path(name))
    if not path.is_file():
        raise fileio.PathError(f"{name}: no such gold set or file (sets: {', '.join(SETS)})")
    sections = P.read_gold(path)
    label = name if name in SETS else path.name
    if len(sections) == 1:
        return {label: next(iter(sections.values()))}
    return {f"{label} / {k}": v for k, v in sections.items()}


def score_sets(names) -> dict[str, dict]:
    out = {}
    for name in names:
        out.update({k: P.score_gold(v) for k, v in load_set(name).items()})
    return out


def describe(sub: tuple) -> str:
    """A gold-format sub-goal ("pass c=white o=open:pillar")."""
    action, d, c, o, r, n, head = sub
    parts = [action]
    if d != "none":
        parts.append("d=" + d.replace(" ", "_"))
    if c >= 0:
        parts.append("c=" + C.COLOURS[c])
    if o == P.OPEN_OBJECT:
        parts.append("o=open:" + head)
    elif o >= 0:
        parts.append("o=" + C.OBJECT_CLASSES[o])
    if r >= 0:
        parts.append("r=" + C.ROOM_TYPES[r].replace(" ", "_"))
    if n:
        parts.append(f"n={n}")
    return " ".join(parts)


def failures_markdown(scores: dict[str, dict]) -> str:
    lines = []
    for name, s in scores.items():
        for text, gold, pred in s["failures"]:
            lines += [f"- [{name}] {text}", f"  - gold: `{' ; '.join(map(describe, gold))}`",
                      f"  - parse: `{' ; '.join(map(describe, pred))}`"]
    return "\n".join(lines) if lines else "(no failures)"


def read_instructions(path: str) -> list[str]:
    """The instructions of an R2R task file (a list of entries with an ``instructions`` list of strings)."""
    data = fileio.read_json(path, "R2R task file")
    if not isinstance(data, list):
        raise fileio.PathError(f"{path}: expected a list of task entries, got {type(data).__name__}")
    out = []
    for i, e in enumerate(data):
        ins = e.get("instructions") if isinstance(e, dict) else None
        if not isinstance(ins, list) or not all(isinstance(t, str) for t in ins):
            pid = e.get("path_id", "?") if isinstance(e, dict) else "?"
            raise fileio.PathError(f"{path}: entry {i} (path_id {pid}): field 'instructions' must be a list of "
                                   "strings")
        out += ins
    return out


def coverage(texts: list[str]) -> dict:
    """What tier 1 gets from real instructions (see the module doc)."""
    parses = [P.parse(t) for t in texts]
    n = max(len(parses), 1)
    located = sum(any(s.has_landmark or s.room >= 0 or s.action in ("enter", "exit") for s in p.subgoals)
                  for p in parses)
    st = P.parse_stats(parses)
    no_target = sum(not (p.stop.has_landmark or p.stop.room >= 0 or p.stop.open_landmark) for p in parses)
    return {"instructions": len(parses), "no_located_subgoal": 1 - located / n, "subgoals_mean": st.subgoals_mean,
            "stop_open_class_only": sum(p.stop.open_landmark and p.stop.room < 0 for p in parses) / n,
            "stop_without_target": no_target / n, "open_landmarks": st.open_landmarks,
            "unknown_words": st.unknown_words,
            "actions": Counter(s.action for p in parses for s in p.subgoals)}


def coverage_markdown(name: str, cov: dict) -> str:
    acts = ", ".join(f"{a} {c / cov['instructions']:.2f}" for a, c in sorted(cov["actions"].items()))
    top_open = ", ".join(f"{w} {c}" for w, c in cov["open_landmarks"].most_common(15))
    top_unk = ", ".join(f"{w} {c}" for w, c in cov["unknown_words"].most_common(15))
    return "\n".join([
        f"| {name} | value |", "|---|---|",
        f"| instructions | {cov['instructions']} |",
        f"| sub-goals per instruction | {cov['subgoals_mean']:.2f} |",
        f"| actions per instruction | {acts} |",
        f"| no located sub-goal (tier 1 follows direction cues only) | {100 * cov['no_located_subgoal']:.1f}% |",
        f"| stop target only an open-class landmark (tier 1: no target) | {100 * cov['stop_open_class_only']:.1f}% |",
        f"| stop without any landmark or room | {100 * cov['stop_without_target']:.1f}% |",
        f"| open-class landmarks ({sum(cov['open_landmarks'].values())}; commonest) | {top_open} |",
        f"| unknown words ({sum(cov['unknown_words'].values())}; commonest) | {top_unk} |"])


def parse_args(argv=None):
    p = cli.ArgumentParser(prog="python -m experiments.parser_eval", description=__doc__.split("\n\n")[0])
    p.add_argument("--set", dest="sets", action="append", metavar="NAME|FILE",
                   help=f"a gold set ({' | '.join(SETS)}) or gold file; repeatable (default: every set)")
    p.add_argument("--failures", action="store_true", help="list every wrongly parsed instruction")
    p.add_argument("--r2r", nargs="+", metavar="FILE", default=(), help="R2R task files: report coverage")
    p.add_argument("--json", type=cli.output_file, metavar="FILE", help="also write the scores / coverage as JSON")
    return p.parse_args(argv)


def _plain(x):
    """JSON-ready: NaN -> None, Counters -> their 30 commonest entries, tuples -> lists."""
    if isinstance(x, float):
        return None if math.isnan(x) else round(x, 4)
    if isinstance(x, Counter):
        return dict(x.most_common(30))
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return x


def run(args) -> int:
    names = args.sets or ([] if args.r2r else list(SETS))
    report = {"command": "python -m experiments.parser_eval " + " ".join(sys.argv[1:]),
              "date": time.strftime("%Y-%m-%d %H:%M"), "sets": {}, "r2r": {}}
    if names:
        scores = score_sets(names)
        print(P.gold_markdown(scores))
        if args.failures:
            print()
            print(failures_markdown(scores))
        report["sets"] = {k: _plain({kk: vv for kk, vv in v.items() if kk != "failures"} | {
            "failures": len(v["failures"])}) for k, v in scores.items()}
    for f in args.r2r:
        cov = coverage(read_instructions(f))
        print()
        print(coverage_markdown(Path(f).name, cov))
        report["r2r"][Path(f).name] = _plain(cov)
    if args.json:
        fileio.write_json(args.json, report, indent=1)
    return 0


def main(argv=None) -> int:
    return cli.run_main(lambda a: run(parse_args(a)), argv)


if __name__ == "__main__":
    raise SystemExit(main())
