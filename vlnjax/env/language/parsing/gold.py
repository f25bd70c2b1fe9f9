"""Hand-labelled gold sets of the parser: reading them (format in ``tests/data/parser_r2r_style.txt``; open-class
landmarks as ``o=open:HEAD``), scoring parses against them (exact sequence, per-slot precision / recall / F1, the stop
target's landmark) and a Markdown table of the scores."""

from __future__ import annotations

from collections import Counter
from typing import Sequence

from vlnjax.env import constants as C
from vlnjax.env.language.parsing.fill import parse
from vlnjax.env.language.parsing.subgoals import ACTION_INDEX, ACTIONS, DIRECTION_INDEX, DIRECTIONS, OPEN_OBJECT

SLOT_NAMES = ("action", "direction", "colour", "obj", "room", "ordinal")
GOLD_FIELDS = SLOT_NAMES + ("landmark",)  # a gold sub-goal: SubGoal.labels()
_GOLD_KEYS = {"d": "direction", "c": "colour", "o": "obj", "r": "room", "n": "ordinal"}
_ABSENT = {"direction": "none", "colour": -1, "obj": -1, "room": -1, "ordinal": 0}


def _value(k: str, v: str):
    if k == "d":
        return DIRECTIONS[DIRECTION_INDEX[v]]
    if k == "n":
        return int(v)
    table = {"c": C.COLOUR_INDEX, "o": C.OBJECT_INDEX, "r": C.ROOM_INDEX}[k]
    return table[v]


def read_gold(path) -> dict[str, list[tuple[str, tuple[tuple, ...]]]]:
    """A gold file -> {section: [(text, gold sub-goals)]}, each sub-goal a ``GOLD_FIELDS`` tuple (as
    ``SubGoal.labels()``). Lines before any "## section" header are in section "all".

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
                s = dict(_ABSENT, action=words[0], landmark="")
                for kv in words[1:]:
                    k, _, v = kv.partition("=")
                    if k not in _GOLD_KEYS:
                        raise ValueError(f"{path}:{ln}: unknown slot {k!r} in {kv!r} (use {sorted(_GOLD_KEYS)})")
                    v = v.replace("_", " ")
                    if k == "o" and v.startswith("open:"):
                        head = v[len("open:"):]
                        if not head.isalpha() or head != head.lower():
                            raise ValueError(f"{path}:{ln}: bad open-class head {head!r} in {kv!r} (one lower-case "
                                             "word)")
                        s["obj"], s["landmark"] = OPEN_OBJECT, head
                        continue
                    try:
                        s[_GOLD_KEYS[k]] = _value(k, v)
                    except (KeyError, ValueError):
                        raise ValueError(f"{path}:{ln}: bad value {v!r} for slot {k!r}") from None
                subs.append(tuple(s[n] for n in GOLD_FIELDS))
            if subs[-1][0] != "stop" or any(x[0] == "stop" for x in subs[:-1]):
                raise ValueError(f"{path}:{ln}: the stop must be the last sub-goal and only there: {gold!r}")
            sections.setdefault(cur, []).append((text, tuple(subs)))
    return sections


def _obj_key(sub: tuple):
    """The object slot's value: the class index, or ("open", head) for an open-class landmark."""
    return ("open", sub[6]) if sub[3] == OPEN_OBJECT else sub[3]


def _stop_landmark(sub: tuple):
    """(colour, object) of a stop sub-goal, None when it names no landmark."""
    return None if sub[3] == -1 and sub[2] == -1 else (sub[2], _obj_key(sub))


def score_gold(pairs: Sequence[tuple[str, tuple[tuple, ...]]]) -> dict:
    """Exact-match rate (whole sub-goal sequence) and per-slot precision / recall / F1 over (text, gold) pairs.

    Per slot, each instruction contributes the multiset of its present values in sub-goal order (``action`` counts
    every sub-goal; the others their non-absent values; an open-class object is ("open", head), so "fireplace" is not
    "chandelier"); a predicted value is correct when the gold multiset has it. ``stop_landmark``: the stop sub-goal's
    landmark (colour, object), one per instruction that names one. Also the rate of exactly right stop sub-goals and
    of exactly right sub-goal counts. Gold tuples may omit the trailing landmark field. Returns floats and the
    failures (text, gold, predicted)."""
    tp, n_pred, n_gold = Counter(), Counter(), Counter()
    exact = stop_ok = count_ok = 0
    failures = []
    names = SLOT_NAMES + ("stop_landmark",)
    for text, gold in pairs:
        gold = tuple(tuple(g) + ("",) * (len(GOLD_FIELDS) - len(g)) for g in gold)
        pred = tuple(s.labels() for s in parse(text).subgoals)
        exact += pred == gold
        stop_ok += pred[-1] == gold[-1]
        count_ok += len(pred) == len(gold)
        if pred != gold:
            failures.append((text, gold, pred))
        for k, name in enumerate(SLOT_NAMES):
            def values(subs):
                if name == "obj":
                    return Counter(_obj_key(s) for s in subs if s[3] != -1)
                return Counter(s[k] for s in subs if name == "action" or s[k] != _ABSENT[name])
            pv, gv = values(pred), values(gold)
            tp[name] += sum((pv & gv).values())
            n_pred[name] += sum(pv.values())
            n_gold[name] += sum(gv.values())
        ps, gs = _stop_landmark(pred[-1]), _stop_landmark(gold[-1])
        n_pred["stop_landmark"] += ps is not None
        n_gold["stop_landmark"] += gs is not None
        tp["stop_landmark"] += ps is not None and ps == gs
    m = max(len(pairs), 1)
    prec = {n: tp[n] / n_pred[n] if n_pred[n] else float("nan") for n in names}
    rec = {n: tp[n] / n_gold[n] if n_gold[n] else float("nan") for n in names}
    f1 = {n: 2 * tp[n] / (n_pred[n] + n_gold[n]) if n_pred[n] + n_gold[n] else float("nan") for n in names}
    return {"instructions": len(pairs), "exact": exact / m, "stop": stop_ok / m, "count": count_ok / m,
            "precision": prec, "recall": rec, "f1": f1, "support": dict(n_gold), "failures": failures}


def gold_markdown(scores: dict[str, dict]) -> str:
    """A Markdown table of ``score_gold`` results per set (rows), P / R / F1 per slot in percent."""
    names = SLOT_NAMES + ("stop_landmark",)
    label = {"obj": "object", "stop_landmark": "stop landmark"}
    head = ("| set | instructions | exact | stop | count | " + " | ".join(f"{label.get(n, n)} P / R / F1" for n in names)
            + " |")
    lines = [head, "|---|---:|---:|---:|---:|" + "---:|" * len(names)]

    def pct(x):
        return "-" if x != x else f"{100 * x:.0f}"

    for name, s in scores.items():
        cells = " | ".join(f"{pct(s['precision'][n])} / {pct(s['recall'][n])} / {pct(s['f1'][n])}" for n in names)
        lines.append(f"| {name} | {s['instructions']} | {100 * s['exact']:.1f} | {100 * s['stop']:.1f} | "
                     f"{100 * s['count']:.1f} | {cells} |")
    return "\n".join(lines)
