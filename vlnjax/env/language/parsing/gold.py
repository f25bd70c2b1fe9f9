"""Hand-labelled gold sets of the parser: reading them (format in ``tests/data/parser_r2r_style.txt``), scoring a
parse against them (exact sequence, per-slot precision / recall) and a Markdown table of the scores."""

from __future__ import annotations

from collections import Counter
from typing import Sequence

from vlnjax.env import constants as C
from vlnjax.env.language.parsing.fill import parse
from vlnjax.env.language.parsing.subgoals import ACTION_INDEX, ACTIONS, DIRECTION_INDEX, DIRECTIONS

SLOT_NAMES = ("action", "direction", "colour", "obj", "room", "ordinal")
_GOLD_KEYS = {"d": "direction", "c": "colour", "o": "obj", "r": "room", "n": "ordinal"}


def read_gold(path) -> dict[str, list[tuple[str, tuple[tuple, ...]]]]:
    """A gold file (format in ``tests/data/parser_r2r_style.txt``) -> {section: [(text, gold slot tuples)]}.

    Bad lines raise ``ValueError`` naming the file, line and field."""
    sections: dict[str, list] = {}
    cur = "all"
    with open(path, encoding="utf-8") as f:
        for ln, line in enumerate(f, 1):
            line = line.rstrip("\n")
            if line.startswith("## "):
                cur = line[3:].strip()
                continue
            if not line.strip() or line.startswith("#"):
                continue
            if line.count("\t") != 1:
                raise ValueError(f"{path}:{ln}: expected '<instruction>\\t<sub-goals>', got {line!r}")
            text, gold = line.split("\t")
            subs = []
            for part in gold.split(";"):
                words = part.split()
                if not words or words[0] not in ACTION_INDEX:
                    raise ValueError(f"{path}:{ln}: sub-goal {part.strip()!r} must start with one of {ACTIONS}")
                s = {"action": words[0], "direction": "none", "colour": -1, "obj": -1, "room": -1, "ordinal": 0}
                for kv in words[1:]:
                    k, _, v = kv.partition("=")
                    if k not in _GOLD_KEYS:
                        raise ValueError(f"{path}:{ln}: unknown slot {k!r} in {kv!r} (use {sorted(_GOLD_KEYS)})")
                    v = v.replace("_", " ")
                    try:
                        s[_GOLD_KEYS[k]] = {"d": lambda x: DIRECTIONS[DIRECTION_INDEX[x]], "c": C.COLOUR_INDEX.get,
                                            "o": C.OBJECT_INDEX.get, "r": C.ROOM_INDEX.get, "n": int}[k](v)
                    except (KeyError, ValueError):
                        s[_GOLD_KEYS[k]] = None
                    if s[_GOLD_KEYS[k]] is None:
                        raise ValueError(f"{path}:{ln}: bad value {v!r} for slot {k!r}")
                subs.append(tuple(s[n] for n in SLOT_NAMES))
            if subs[-1][0] != "stop" or any(x[0] == "stop" for x in subs[:-1]):
                raise ValueError(f"{path}:{ln}: the stop must be the last sub-goal and only there: {gold!r}")
            sections.setdefault(cur, []).append((text, tuple(subs)))
    return sections


def score_gold(pairs: Sequence[tuple[str, tuple[tuple, ...]]]) -> dict:
    """Exact-match rate (whole sub-goal sequence) and per-slot precision / recall over (text, gold) pairs.

    Per slot, each instruction contributes the multiset of its present values in sub-goal order (``action`` counts
    every sub-goal; the others their non-absent values); a predicted value is correct when the gold multiset has it.
    Also the rate of correct stop sub-goals and of exactly right sub-goal counts. Returns floats and the failures."""
    tp = Counter()
    n_pred = Counter()
    n_gold = Counter()
    exact = stop_ok = count_ok = 0
    failures = []
    absent = {"direction": "none", "colour": -1, "obj": -1, "room": -1, "ordinal": 0}
    for text, gold in pairs:
        pred = tuple(s.slots() for s in parse(text).subgoals)
        exact += pred == gold
        stop_ok += pred[-1] == gold[-1]
        count_ok += len(pred) == len(gold)
        if pred != gold:
            failures.append((text, gold, pred))
        for k, name in enumerate(SLOT_NAMES):
            pv = Counter(s[k] for s in pred if name == "action" or s[k] != absent[name])
            gv = Counter(s[k] for s in gold if name == "action" or s[k] != absent[name])
            tp[name] += sum((pv & gv).values())
            n_pred[name] += sum(pv.values())
            n_gold[name] += sum(gv.values())
    m = max(len(pairs), 1)
    out = {"instructions": len(pairs), "exact": exact / m, "stop": stop_ok / m, "count": count_ok / m,
           "precision": {n: tp[n] / n_pred[n] if n_pred[n] else float("nan") for n in SLOT_NAMES},
           "recall": {n: tp[n] / n_gold[n] if n_gold[n] else float("nan") for n in SLOT_NAMES},
           "failures": failures}
    return out


def gold_markdown(scores: dict[str, dict]) -> str:
    """A Markdown table of ``score_gold`` results per section (dev / held-out)."""
    head = "| set | instructions | exact | stop | " + " | ".join(f"{n} P / R" for n in SLOT_NAMES) + " |"
    lines = [head, "|---|---:|---:|---:|" + "---:|" * len(SLOT_NAMES)]
    for name, s in scores.items():
        cells = " | ".join(f"{100 * s['precision'][n]:.0f} / {100 * s['recall'][n]:.0f}" for n in SLOT_NAMES)
        lines.append(f"| {name} | {s['instructions']} | {100 * s['exact']:.1f} | {100 * s['stop']:.1f} | {cells} |")
    return "\n".join(lines)
