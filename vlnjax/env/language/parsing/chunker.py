"""Chunking: tokens -> lexicon units (multi-word names matched longest first) -> clauses (cut at punctuation, "then",
"and" before a verb, a new verb after a finished phrase in a run-on sentence, ...; verb-less fragments joined to a
neighbour) -> noun phrases (determiners, colour, modifiers, head; an unknown head after a determiner is an open-class
landmark) and side phrases inside a clause."""

from __future__ import annotations

import dataclasses

from vlnjax.env import constants as C
from vlnjax.env.language.parsing import speaker_words as W
from vlnjax.env.language.parsing.lexicon import (_DET, _KNOWN, _LEADING_FRAGMENT, _MAX_PHRASE, _MOVE_VERBS, _PHRASES,
                                                 _STAIRS, ADJECTIVES, NON_LANDMARK_NOUNS, OPEN_HEAD_OF, QUANTITY_WORDS,
                                                 RUN_ON_VERBS, STOP_WORDS)

_OTHER_ROOM = C.ROOM_INDEX["other room"]


@dataclasses.dataclass
class _Unit:
    kind: str  # room obj colour door generic ord open word punct
    value: int
    word: str  # the surface form (joined tokens)
    head: str = ""  # open: the head noun (singular)


_STEP_WORDS = {"step", "steps", "stairstep", "stairsteps"}
_STEP_SKIP = {"the", "a", "few", "couple", "of", "set", "sets", "flight", "flights", "small", "short", "little",
              "last", "final", "remaining", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten"}
_STEP_VERBS = {"up", "down", "climb", "climbing", "ascend", "ascending", "descend", "descending"}


_OBJ_TRAILERS = frozenset(tuple(p.split()) for p in W.OBJECT_TRAILERS)
_ROOM_TRAILERS = frozenset(tuple(p.split()) for p in W.ROOM_TRAILERS)
_MAX_TRAILER = max(len(p) for p in _OBJ_TRAILERS | _ROOM_TRAILERS)
# appearance v2's wall palette as the speaker says it ("off white"), for "with pale blue walls" / "painted sage"
_WALL_COLOURS = tuple(tuple(w.replace("-", " ").split()) for w in C.WALL_COLOURS)


def _trailer(tokens: list[str], i: int, kind: str) -> int:
    """Length of the trailer at tokens[i] after a unit of this kind (object / open: a detail, a painting's subject,
    a placement; room: its look or features; see ``speaker_words``), 0 when none."""
    table = _ROOM_TRAILERS if kind == "room" else _OBJ_TRAILERS
    for n in range(min(_MAX_TRAILER, len(tokens) - i), 1, -1):
        if tuple(tokens[i: i + n]) in table:
            return n
    if kind == "room":
        for form in W.WALL_FORMS:
            k = form.index("{c}")
            pre, suf = form[:k], form[k + 1:]
            if tuple(tokens[i: i + k]) != pre:
                continue
            for col in _WALL_COLOURS:
                j = i + k + len(col)
                if tuple(tokens[i + k: j]) == col and tuple(tokens[j: j + len(suf)]) == suf:
                    return j + len(suf) - i
    return 0


def _units(tokens: list[str]) -> list[_Unit]:
    out, i = [], 0
    while i < len(tokens):
        for n in range(min(_MAX_PHRASE, len(tokens) - i), 0, -1):
            key = tuple(tokens[i: i + n])
            if key in _PHRASES:
                kind, v = _PHRASES[key]
                u = _Unit(kind, v, " ".join(key), OPEN_HEAD_OF.get(key, "") if kind == "open" else "")
                i += n
                if kind in ("obj", "open", "room"):  # "the table with a vase on it": one landmark, the table
                    m = _trailer(tokens, i, kind)
                    u.word, i = " ".join([u.word] + tokens[i: i + m]), i + m
                out.append(u)
                break
        else:
            t = tokens[i]
            out.append(_Unit("punct" if not t[0].isalnum() else "word", 0, t))
            i += 1
    for k, u in enumerate(out):  # "up three steps", "the third step", "the bottom step": stairs
        if u.kind == "word" and u.word in _STEP_WORDS:
            j = k - 1
            while j >= 0 and out[j].kind == "word" and (out[j].word in _STEP_SKIP or out[j].word.isdigit()):
                j -= 1
            prev = out[j] if j >= 0 else None
            nxt = out[k + 1] if k + 1 < len(out) else None
            if prev is not None and (prev.word in _STEP_VERBS or prev.kind == "ord" or prev.word in (
                    "top", "bottom")) or (nxt is not None and nxt.word in ("up", "down") and (
                    u.word.endswith("s") or (prev is not None and prev.word in ("the", "a")))):  # not "step down"
                out[k] = _Unit("room", _STAIRS, u.word)
    return out


def _is_verb(u: _Unit) -> bool:
    return u.kind == "word" and (u.word in _MOVE_VERBS or u.word in STOP_WORDS)


_PHRASE_END = {"left", "right", "around", "straight", "ahead", "forward", "forwards", "up", "down", "there", "here",
               "it", "them", "back", "inside", "outside", "upstairs", "downstairs", "top", "bottom", "end", "again",
               "way", "out", "in", "side", "over", "through", "past", "steps", "step"}
_NO_CUT_BEFORE = {"you", "to", "and", "or", "will", "'ll", "should", "can", "then", "please", "must", "not", "don't",
                  "that", "which", "who", "would", "could", "but", "and", "as", "i", "we", "a", "the", "an", "your"}


def _run_on(units: list[_Unit], i: int) -> bool:
    """Whether units[i] opens a new clause of a run-on sentence: a clause verb right after a finished phrase (a noun,
    a direction, "there"), not after "you" / "to" / a determiner ("the walk in closet", "the head of the table")."""
    u = units[i]
    if i == 0 or u.kind != "word" or u.word not in RUN_ON_VERBS:
        return False
    p = units[i - 1]
    if p.kind == "punct" or p.word in _NO_CUT_BEFORE:
        return False
    if u.word == "turn" and p.word in ("left", "right", "u") and any(
            x.word in ("make", "take", "making", "taking", "a") for x in units[max(0, i - 4): i - 1]):
        return False  # "make a left turn"
    return p.kind in ("room", "obj", "door", "generic", "open", "colour") or p.word in _PHRASE_END or (
        p.kind == "word" and p.word.isalpha() and p.word not in _KNOWN)


_SENTENCE_END = {".", "!", "?", ";"}


def _text(units: list[_Unit]) -> str:
    return " ".join(u.word for u in units if u.kind != "punct" or u.word not in ",")


# ----------------------------------------------------------------------------- clauses


def _clauses(units: list[_Unit]) -> list[list[_Unit]]:
    """Cut into clauses (see module doc), then join verb-less fragments to a neighbour."""
    raw: list[list[_Unit]] = [[]]
    ends: set[int] = set()  # raw clauses that end a sentence (. ! ? ;)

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
            if u.word in _SENTENCE_END and raw[-1]:
                ends.add(len(raw) - 1)
            cut()
            i += 1
            continue
        if w in ("finally", "lastly") and nxt is not None and _is_verb(nxt):
            cut()  # "go into the kitchen and finally stop by the sink"
            i += 1
            continue
        if w == "then" and not (i and units[i - 1].word in ("will", "'ll", "should", "you", "is", "are")):
            cut()  # (not "you will then be in the kitchen")
            i += 1
            continue
        if w in ("and", "but") and nxt is not None and (_is_verb(nxt) or nxt.word == "then"):
            cut()
            i += 1
            continue
        if _run_on(units, i):
            cut()  # "turn right walk towards the window": a new clause without "and" or a full stop
        if w == "after" and nxt is not None and nxt.word == "that":
            cut()
            i += 2
            continue
        if w == "to" and nxt is not None and nxt.kind == "word" and nxt.word in _MOVE_VERBS and nxt.word not in (
                "face", "see", "take", "reach", "get") and not (i and units[i - 1].word in (
                "continue", "continuing", "keep", "proceed", "want", "need")):
            cut()  # "turn left to walk past the ..."
            i += 1
            continue
        raw[-1].append(u)
        i += 1
    keep = [k for k, c in enumerate(raw) if c]
    clauses = [raw[k] for k in keep]
    sentence_end = [k in ends for k in keep]
    # fragments without a verb
    out: list[list[_Unit]] = []
    pending: list[_Unit] = []
    for k, c in enumerate(clauses):
        has_verb = any(_is_verb(u) for u in c) or any(
            u.word in ("upstairs", "downstairs", "outside", "is", "are", "be", "has", "have", "contains")
            for u in c)  # a copula: a description
        if has_verb:
            out.append(pending + c)
            pending = []
        elif c[0].kind == "word" and c[0].word in _LEADING_FRAGMENT and k + 1 < len(clauses) and not (
                sentence_end[k] and out):  # (the last fragment of a sentence belongs to that sentence)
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
    kind: str  # obj open room door generic colour
    colour: int = -1
    obj: int = -1
    room: int = -1
    ordinal: int = 0
    head: str = ""  # open: the head noun


def singular(w: str) -> str:
    """'pillars' -> 'pillar', 'bushes' -> 'bush', 'galleries' -> 'gallery' (for open-class heads)."""
    if len(w) > 4 and w.endswith("ies"):
        return w[:-3] + "y"
    if len(w) > 4 and w.endswith(("ches", "shes", "xes", "sses")):
        return w[:-2]
    if len(w) > 3 and w.endswith("s") and not w.endswith(("ss", "us", "is")):
        return w[:-1]
    return w


_COLOUR_SUFFIX = {"colored", "coloured", "toned", "hued", "colour", "color"}


def _colour_follows(c: list[_Unit], j: int) -> bool:
    """Whether a colour comes after the run of attributes starting at c[j] ("the antique red chair")."""
    while j < len(c) and (c[j].kind == "adj" or (c[j].kind == "word" and (c[j].word in ADJECTIVES
                                                                          or c[j].word in _DET))):
        j += 1
    return j < len(c) and c[j].kind == "colour"


def _is_unknown(u: _Unit) -> bool:
    return u.kind == "word" and u.word.isalpha() and u.word not in _KNOWN


def _read_np(c: list[_Unit], i: int) -> tuple[_NP | None, int]:
    """A noun phrase starting at c[i]: determiners / numbers / "a set of", ordinal, colour, then a run of modifiers
    (unknown words, open-class nouns, object nouns) and the head, the run's last noun: an object class ("the bar
    stools" -> chair, "the china cabinet" -> cabinet), a room ("the kitchen counter" -> counter in the kitchen; "the
    massage room" -> other room), a door, or an open-class landmark (an open-class noun, or any unknown word when a
    determiner or colour came first: "the fireplace", "the two white urns"). Returns (np or None, next index)."""
    j, n = i, len(c)
    ordinal, colour = 0, -1
    start = j
    while j < n:
        u = c[j]
        if u.kind == "word" and (u.word in _DET or u.word.isdigit()):
            j += 1
        elif u.kind == "word" and u.word in QUANTITY_WORDS and j + 1 < n and c[j + 1].word == "of":
            j += 2  # "a set of stairs", "a row of chairs"
        elif u.kind == "ord":
            ordinal = ordinal or u.value
            j += 1
        elif u.kind == "colour":
            colour = u.value if colour < 0 else colour
            j += 1
            if j < n and c[j].word in ("and", "or") and j + 1 < n and c[j + 1].kind == "colour":
                j += 2  # "red and white chair": the first colour
            if j < n and c[j].word in _COLOUR_SUFFIX:
                j += 1  # "the green colored table"
        elif (u.kind == "adj" or (u.kind == "word" and u.word in ADJECTIVES)) and _colour_follows(c, j):
            j += 1  # "the antique red chair": attributes before the colour
        elif u.word == "of" and j > start and c[j - 1].word in ("one",):
            j += 1
        else:
            break
    det = j > i
    # modifiers and head: the last noun of the run is the head
    k, last = j, None  # last: index of the last noun (obj / open / unknown) of the run
    while k < n:
        u = c[k]
        if (u.kind == "adj" or (u.kind == "word" and u.word in ADJECTIVES)) and (last is None or c[last].kind != "obj"):
            k += 1  # a modifier, never the head
        elif u.kind in ("obj", "open") or (_is_unknown(u) and (last is None or c[last].kind != "obj")):
            last = k  # (after an object noun only nouns: "the bed facing ..." keeps the bed)
            k += 1
        elif u.kind == "colour" and last is not None and last == k - 1 and _is_unknown(c[last]):
            colour = u.value if colour < 0 else colour  # "the dark brown table"
            k += 1
        else:
            break
    if k > j and k < n and c[k].kind == "word" and c[k].word in NON_LANDMARK_NOUNS and (
            last is None or c[last].kind != "obj"):
        return None, k + 1  # "the circled tile", "the dark wood floor": a surface, not a landmark
    if k < n and c[k].kind in ("room", "door", "generic") and (last is None or c[last].kind != "obj"):
        u = c[k]  # a room / door after modifiers: "the spiral staircase", "the massage room", "the glass doors"
        if u.kind == "generic" and last is not None and u.word in ("room", "rooms"):
            return _NP("room", room=_OTHER_ROOM, ordinal=ordinal), k + 1
        if u.kind == "room":
            return _room_np(c, k, colour, ordinal)
        return _NP(u.kind, ordinal=ordinal), k + 1
    if last is not None:
        u = c[last]
        if u.kind == "obj":
            return _NP("obj", colour=colour, obj=u.value, ordinal=ordinal), last + 1
        if u.kind == "open" or det:
            head = u.head if u.kind == "open" else singular(u.word)
            return _NP("open", colour=colour, head=head, ordinal=ordinal), last + 1
    if j < n:
        u = c[j]
        if u.kind == "room":
            return _room_np(c, j, colour, ordinal)
        if u.kind in ("door", "generic"):
            return _NP(u.kind, ordinal=ordinal), j + 1
        if u.kind == "word" and u.word == "one" and (colour >= 0 or ordinal):
            return _NP("colour" if colour >= 0 else "generic", colour=colour, ordinal=ordinal), j + 1
        if u.kind == "word" and u.word in NON_LANDMARK_NOUNS and det:
            return None, j + 1  # "the second floor", "the wooden floor": not a landmark
    if colour >= 0 and j > i:
        return _NP("colour", colour=colour, ordinal=ordinal), j
    if ordinal and j > i and not (j < n and c[j].word in ("left", "right")):
        return _NP("generic", ordinal=ordinal), j
    return None, i


def _room_np(c: list[_Unit], k: int, colour: int, ordinal: int) -> tuple[_NP, int]:
    """The room at c[k] and what follows it: "the kitchen table" (an object in that room), "the bedroom door", "the
    bedroom window" (open class), "the kitchen area" (the room)."""
    n, r = len(c), c[k].value
    m = k + 1
    while m < n and (c[m].kind in ("obj", "open") or _is_unknown(c[m])) and m + 1 < n and (
            c[m + 1].kind in ("obj", "open")):
        m += 1  # "the kitchen bar stools": the last noun
    if m < n and c[m].kind == "obj":
        return _NP("obj", colour=colour, obj=c[m].value, room=r, ordinal=ordinal), m + 1
    if m < n and c[m].kind == "open":
        return _NP("open", colour=colour, head=c[m].head, room=r, ordinal=ordinal), m + 1
    if k + 1 < n and c[k + 1].kind == "door":
        return _NP("door", colour=colour, room=r, ordinal=ordinal), k + 2
    if k + 1 < n and c[k + 1].kind == "generic" and c[k + 1].word in ("area", "room", "space"):
        return _NP("room", room=r, ordinal=ordinal), k + 2
    return _NP("room", room=r, ordinal=ordinal), k + 1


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
