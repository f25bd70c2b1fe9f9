"""Chunking: tokens -> lexicon units (multi-word names matched longest first) -> clauses (cut at punctuation, "then",
"and" before a verb, ...; verb-less fragments joined to a neighbour) -> noun phrases and side phrases inside a clause."""

from __future__ import annotations

import dataclasses

from vlnjax.env.language.parsing.lexicon import (_DET, _LEADING_FRAGMENT, _MAX_PHRASE, _MOVE_VERBS, _PHRASES,
                                                 STOP_WORDS)


@dataclasses.dataclass
class _Unit:
    kind: str  # room obj colour door generic ord word punct
    value: int
    word: str  # the surface form (joined tokens)


def _units(tokens: list[str]) -> list[_Unit]:
    out, i = [], 0
    while i < len(tokens):
        for n in range(min(_MAX_PHRASE, len(tokens) - i), 0, -1):
            key = tuple(tokens[i: i + n])
            if key in _PHRASES:
                kind, v = _PHRASES[key]
                out.append(_Unit(kind, v, " ".join(key)))
                i += n
                break
        else:
            t = tokens[i]
            out.append(_Unit("punct" if not t[0].isalnum() else "word", 0, t))
            i += 1
    return out


def _is_verb(u: _Unit) -> bool:
    return u.kind == "word" and (u.word in _MOVE_VERBS or u.word in STOP_WORDS)


def _text(units: list[_Unit]) -> str:
    return " ".join(u.word for u in units if u.kind != "punct" or u.word not in ",")


# ----------------------------------------------------------------------------- clauses


def _clauses(units: list[_Unit]) -> list[list[_Unit]]:
    """Cut into clauses (see module doc), then join verb-less fragments to a neighbour."""
    raw: list[list[_Unit]] = [[]]

    def cut():
        if raw[-1]:
            raw.append([])

    n = len(units)
    i = 0
    while i < n:
        u = units[i]
        w = u.word if u.kind == "word" else None
        nxt = units[i + 1] if i + 1 < n else None
        if u.kind == "punct":
            cut()
            i += 1
            continue
        if w == "then":
            cut()
            i += 1
            continue
        if w == "and" and nxt is not None and (_is_verb(nxt) or nxt.word == "then"):
            cut()
            i += 1
            continue
        if w == "after" and nxt is not None and nxt.word == "that":
            cut()
            i += 2
            continue
        if w == "to" and nxt is not None and nxt.kind == "word" and nxt.word in _MOVE_VERBS and nxt.word not in (
                "face", "see", "take", "reach", "get"):
            cut()  # "turn left to walk past the ..."
            i += 1
            continue
        raw[-1].append(u)
        i += 1
    clauses = [c for c in raw if c]
    # fragments without a verb
    out: list[list[_Unit]] = []
    pending: list[_Unit] = []
    for k, c in enumerate(clauses):
        has_verb = any(_is_verb(u) for u in c) or any(u.word in ("upstairs", "downstairs", "outside") for u in c)
        if has_verb:
            out.append(pending + c)
            pending = []
        elif c[0].kind == "word" and c[0].word in _LEADING_FRAGMENT and k + 1 < len(clauses):
            pending = pending + c
        elif out:
            out[-1] = out[-1] + pending + c
            pending = []
        else:
            pending = pending + c
    if pending:
        if out:
            out[-1] = out[-1] + pending
        else:
            out.append(pending)
    return out


# ----------------------------------------------------------------------------- noun phrases


@dataclasses.dataclass
class _NP:
    kind: str  # obj room door generic colour
    colour: int = -1
    obj: int = -1
    room: int = -1
    ordinal: int = 0


def _read_np(c: list[_Unit], i: int) -> tuple[_NP | None, int]:
    """A noun phrase starting at c[i] (determiners, ordinal, colour, head noun). Returns (np or None, next index)."""
    j, n = i, len(c)
    ordinal, colour = 0, -1
    start = j
    while j < n:
        u = c[j]
        if u.kind == "word" and u.word in _DET:
            j += 1
        elif u.kind == "ord":
            ordinal = ordinal or u.value
            j += 1
        elif u.kind == "colour":
            colour = u.value if colour < 0 else colour
            j += 1
            if j < n and c[j].word in ("and", "or") and j + 1 < n and c[j + 1].kind == "colour":
                j += 2  # "red and white chair": the first colour
        elif u.word == "of" and j > start and c[j - 1].word in ("one",):
            j += 1
        else:
            break
    if j < n:
        u = c[j]
        if u.kind == "obj":
            return _NP("obj", colour=colour, obj=u.value, ordinal=ordinal), j + 1
        if u.kind == "room":
            if j + 1 < n and c[j + 1].kind in ("obj", "door"):  # "the kitchen table", "the bedroom door"
                v = c[j + 1]
                return _NP(v.kind, colour=colour, obj=v.value if v.kind == "obj" else -1, room=u.value,
                           ordinal=ordinal), j + 2
            return _NP("room", room=u.value, ordinal=ordinal), j + 1
        if u.kind in ("door", "generic"):
            return _NP(u.kind, ordinal=ordinal), j + 1
        if u.kind == "word" and u.word == "one" and (colour >= 0 or ordinal):
            return _NP("colour" if colour >= 0 else "generic", colour=colour, ordinal=ordinal), j + 1
    if colour >= 0 and j > i:
        return _NP("colour", colour=colour, ordinal=ordinal), j
    if ordinal and j > i and not (j < n and c[j].word in ("left", "right")):
        return _NP("generic", ordinal=ordinal), j
    return None, i


def _side_at(c: list[_Unit], i: int) -> tuple[str | None, int]:
    """'on your left' / 'on the right' / 'to your left' / 'to the left of' / 'on the left hand side' at c[i]."""
    n = len(c)
    if i + 2 < n + 0 and c[i].word in ("on", "to") and i + 2 <= n - 1 and c[i + 1].word in ("your", "the", "my"):
        w = c[i + 2].word
        if w in ("left", "right"):
            j = i + 3
            while j < n and c[j].word in ("hand", "handed", "side"):
                j += 1
            return w, j
    return None, i
