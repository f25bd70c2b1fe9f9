"""Rule-based instruction parser (tier 1, DESIGN 6): English text -> ordered sub-goals -> fixed-size slot arrays.

Host-side Python. ``parse(text)`` returns a ``Parse``: an ordered tuple of ``SubGoal`` (action, direction, landmark
colour + object class, room category, ordinal, the clause it came from) whose last element is always the stop clause's
sub-goal, plus the words outside the parser's lexicon (reported, never dropped silently). ``to_slots`` packs many
parses into padded ``[N, G]`` int32 arrays for jit.

How text becomes sub-goals:

1. Tokens (lower case, hyphens split: "u-turn" -> "u turn"); multi-word names are matched longest first against the
   lexicon (rooms, objects, colours, ordinals, door words): the template speaker's tables (``speaker.ROOM_WORDS`` ...)
   plus synonyms of real R2R text (lounge / family room / den, couch / loveseat, island -> counter, ...).
2. Clauses: sentences are cut at ``. ! ? ;``, then at commas, "then", "and"/"to" before a verb, "after that". A
   clause without a verb ("At the red chair, turn left", "..., past the sofa on your left") joins the next clause when
   it opens with a preposition, else the previous one.
3. A clause with a stop word (stop / wait / halt / stand ...) is a stop clause: its first landmark, first room, first
   ordinal and first side ("on your left") fill the stop sub-goal. Consecutive stop clauses merge; an earlier stop
   clause followed by more movement becomes a ``go`` to its target; text without any stop clause ends with a bare
   stop sub-goal (stop after the last sub-goal).
4. Any other clause is read left to right: a turn phrase ("turn left", "bear right" = slight, "make a left", "take the
   second right", "turn around", "go left") makes a ``turn`` sub-goal; every noun phrase makes one sub-goal whose action
   comes from the preposition or verb before it -- into / enter / to a room: ``enter``; through / down / along /
   across a room: ``go``; past / by / with / between / around: ``pass``; out of / exit / leave: ``exit``; to / towards
   / until you reach a landmark: ``go``; up / down the stairs: ``go`` with direction up / down. "at X" gives X to the
   clause's turn; "in ROOM" qualifies the previous sub-goal; a door phrase ("the second door on the left") is an
   ``enter`` (``exit`` after exit verbs) that takes the room of a following "into / to / of ROOM"; "on your left"
   gives its side to the previous sub-goal; "straight / forward / ahead" gives ``straight`` to the clause's first
   movement sub-goal (a bare "walk forward" is ``go straight``).

The conventions are the ones the hand-labelled test set ``tests/data/parser_r2r_style.txt`` is written in.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from typing import Sequence

import flax.struct as struct
import numpy as np

from vlnjax.env import constants as C
from vlnjax.env.language import speaker
from vlnjax.env.language.tokenizer import tokenize

ACTIONS = ("go", "turn", "enter", "exit", "pass", "stop")
DIRECTIONS = ("none", "left", "right", "slight left", "slight right", "around", "straight", "up", "down")
ACTION_INDEX = {a: i for i, a in enumerate(ACTIONS)}
DIRECTION_INDEX = {d: i for i, d in enumerate(DIRECTIONS)}
STOP_ACTION = ACTION_INDEX["stop"]
MAX_SUBGOALS = 8


@dataclasses.dataclass(frozen=True)
class SubGoal:
    action: str  # one of ACTIONS
    direction: str  # one of DIRECTIONS ("none" when absent)
    colour: int  # landmark colour index or -1
    obj: int  # landmark object class index or -1
    room: int  # room category index or -1
    ordinal: int  # "the second door" -> 2; 0 when absent
    text: str  # the clause it came from

    def __post_init__(self):
        if self.action not in ACTION_INDEX:
            raise ValueError(f"SubGoal.action must be one of {ACTIONS}, got {self.action!r}")
        if self.direction not in DIRECTION_INDEX:
            raise ValueError(f"SubGoal.direction must be one of {DIRECTIONS}, got {self.direction!r}")
        for name, n in (("colour", C.NUM_COLOURS), ("obj", C.NUM_OBJECT_CLASSES), ("room", C.NUM_ROOM_TYPES)):
            v = getattr(self, name)
            if not -1 <= v < n:
                raise ValueError(f"SubGoal.{name} must be -1 or an index < {n}, got {v}")

    def slots(self) -> tuple:
        """Everything but the text (what the gold test set compares)."""
        return (self.action, self.direction, self.colour, self.obj, self.room, self.ordinal)

    @property
    def has_landmark(self) -> bool:
        return self.obj >= 0 or self.colour >= 0


@dataclasses.dataclass(frozen=True)
class Parse:
    subgoals: tuple[SubGoal, ...]  # in instruction order; the last one is the stop clause's (action "stop")
    unknown_words: tuple[str, ...]  # words outside the parser's lexicon, in order of first appearance

    @property
    def stop(self) -> SubGoal:
        return self.subgoals[-1]

    @property
    def empty(self) -> bool:
        """Nothing but a bare stop: the navigator falls back to its no-sub-goal behaviour."""
        s = self.subgoals
        return len(s) == 1 and s[0].slots() == ("stop", "none", -1, -1, -1, 0)


# ----------------------------------------------------------------------------- lexicon

# Synonyms beyond the template speaker's (real R2R instructions use them); the speaker's tables are included below.
_ROOM_EXTRA = {
    "bathroom": ("bath room", "powder room", "half bath", "toilet room", "shower room"),
    "bedroom": ("bed room", "master bedroom", "guest bedroom", "guest room", "nursery", "bedrooms"),
    "dining room": ("dining hall", "dining space", "breakfast room"),
    "hallway": ("hallways", "passage", "passageway", "walkway", "landing area"),
    "kitchen": ("kitchenette",),
    "living room": ("living area", "family area", "tv room", "sitting room", "den", "great room", "living space"),
    "lobby": ("entry", "entrance hall", "entry hall", "front hall", "vestibule", "reception"),
    "office": ("library", "work room", "workroom"),
    "outdoors": ("backyard", "back yard", "porch", "deck", "balcony", "terrace", "courtyard", "lawn", "outdoors"),
    "stairs": ("stairwell", "stair", "staircases", "flight of stairs", "landing"),
    "other room": ("laundry room", "laundry", "closet", "storage room", "pantry", "garage", "gym", "game room",
                   "playroom", "spare bedroom"),
}
_OBJECT_EXTRA = {
    "chair": ("armchair", "stool", "recliner", "seat"),
    "table": ("coffee table", "dining table", "end table", "side table", "kitchen table", "nightstand",
              "night stand", "dinner table"),
    "sofa": ("loveseat", "love seat", "settee", "sectional"),
    "bed": ("beds",),
    "sink": ("basin", "washbasin", "wash basin", "bathroom sink", "kitchen sink"),
    "bathtub": ("bath tub", "jacuzzi"),
    "stove": ("cooker", "range"),
    "counter": ("countertop", "counter top", "kitchen island", "island", "bar"),
    "tv": ("tv screen", "flat screen", "screen"),
    "lamp": ("floor lamp", "lamps"),
    "plant": ("potted plant", "houseplant", "plants", "flowers", "tree"),
    "bookshelf": ("bookshelves", "book shelf", "shelf", "shelves", "bookcases"),
    "painting": ("artwork", "art", "portrait", "poster", "photo", "photograph", "framed picture", "paintings",
                 "pictures"),
    "piano": ("grand piano",),
    "rug": ("mat", "rugs", "area rug"),
    "cabinet": ("dresser", "wardrobe", "chest of drawers", "drawers", "armoire", "cabinets"),
    "mirror": ("mirrors",),
    "bench": ("benches",),
}
_COLOUR_EXTRA = {"brown": ("wooden", "wood", "tan"), "gray": ("silver",), "white": ("cream",)}
DOOR_WORDS = ("door", "doors", "doorway", "doorways", "entrance", "opening", "archway", "arch", "double doors",
              "glass door", "sliding door", "front door", "back door")
GENERIC_ROOM_WORDS = ("room", "rooms", "area")
ORDINALS = {"first": 1, "1st": 1, "second": 2, "2nd": 2, "third": 3, "3rd": 3, "fourth": 4, "4th": 4, "fifth": 5,
            "5th": 5}


def _plural(w: str) -> str:
    if w.endswith(("s", "x", "ch", "sh")):
        return w + "es"
    if w.endswith("y") and w[-2:-1] not in "aeiou":
        return w[:-1] + "ies"
    if w.endswith("f"):
        return w[:-1] + "ves"
    return w + "s"


def _tables():
    rooms = {t: tuple(speaker.ROOM_WORDS[t]) + _ROOM_EXTRA.get(t, ()) for t in C.ROOM_TYPES}
    objects = {}
    for c in C.OBJECT_CLASSES:
        forms = tuple(speaker.OBJECT_WORDS[c]) + _OBJECT_EXTRA.get(c, ())
        plurals = tuple(_plural(f) for f in forms if " " not in f and not f.endswith("s"))
        objects[c] = tuple(dict.fromkeys(forms + plurals))
    colours = {c: tuple(speaker.COLOUR_WORDS[c]) + _COLOUR_EXTRA.get(c, ()) for c in C.COLOURS}
    return rooms, objects, colours


ROOM_FORMS, OBJECT_FORMS, COLOUR_FORMS = _tables()

# phrase (tuple of tokens) -> (kind, value); matched longest first
_PHRASES: dict[tuple[str, ...], tuple[str, int]] = {}
for _t, _forms in ROOM_FORMS.items():
    for _f in _forms:
        _PHRASES[tuple(_f.split())] = ("room", C.ROOM_INDEX[_t])
for _c, _forms in OBJECT_FORMS.items():
    for _f in _forms:
        _PHRASES[tuple(_f.split())] = ("obj", C.OBJECT_INDEX[_c])
for _c, _forms in COLOUR_FORMS.items():
    for _f in _forms:
        _PHRASES[tuple(_f.split())] = ("colour", C.COLOUR_INDEX[_c])
for _f in DOOR_WORDS:
    _PHRASES[tuple(_f.split())] = ("door", 0)
for _f in GENERIC_ROOM_WORDS:
    _PHRASES.setdefault((_f,), ("generic", 0))
for _f, _n in ORDINALS.items():
    _PHRASES[(_f,)] = ("ord", _n)
_MAX_PHRASE = max(len(p) for p in _PHRASES)
_STAIRS = C.ROOM_INDEX["stairs"]
_OUTDOORS = C.ROOM_INDEX["outdoors"]

STOP_WORDS = ("stop", "stopping", "stops", "wait", "waiting", "waits", "halt", "halting", "pause", "stand",
              "standing", "remain")
_MOVE_VERBS = {
    "walk", "walking", "go", "going", "head", "heading", "proceed", "proceeding", "move", "moving", "continue",
    "continuing", "keep", "keeping", "step", "stepping", "travel", "navigate", "come", "get", "run", "cross", "crossing",
    "follow", "following", "take", "taking", "enter", "entering", "exit", "exiting", "leave", "leaving", "pass",
    "passing", "climb", "climbing", "descend", "descending", "approach", "approaching", "reach", "make", "turn",
    "turning", "bear", "veer", "hang", "swing", "stay", "traverse", "face", "facing", "see", "there's",
}
_TURN_VERBS = {"turn", "turning", "bear", "veer", "swing", "curve"}
_TAKE_VERBS = {"make", "take", "hang", "taking", "making"}
_GO_VERBS = {"go", "walk", "head", "move", "step", "going", "walking", "heading", "moving"}
_KEEP_VERBS = {"keep", "stay"}
_SLIGHT = {"slightly", "slight", "little", "bit", "gentle", "soft"}
_TURN_FILLER = {"a", "an", "the", "to", "your", "sharp", "hard", "quick", "immediate", "slight", "slightly", "little",
                "bit", "gentle", "soft", "90", "degree", "degrees", "around", "all", "way"}
_STRAIGHT = {"straight", "forward", "forwards", "ahead", "onward", "onwards"}
_DET = {"the", "a", "an", "this", "that", "another", "your", "these", "those", "two", "three", "both", "some", "each",
        "other", "next", "far", "near", "nearest", "closest", "open", "big", "large", "small", "long", "little",
        "tall", "round", "square", "double", "main", "same", "single"}
_LEADING_FRAGMENT = {"at", "in", "inside", "once", "when", "after", "upon", "with", "on", "from", "near", "by",
                     "past", "before", "as", "keeping", "passing", "going", "while"}
_CTX_WORDS = {
    # word -> context for the next noun phrase
    "into": "enter", "enter": "enter", "entering": "enter", "enters": "enter", "onto": "enter",
    "to": "to", "towards": "to", "toward": "to", "reach": "to", "reaching": "to", "approach": "to",
    "approaching": "to", "until": "to", "till": "to", "arrive": "to",
    "through": "go", "thru": "go", "down": "go", "along": "go", "across": "go", "via": "go", "throughout": "go",
    "cross": "go", "crossing": "go", "follow": "go", "following": "go", "traverse": "go", "take": "go", "up": "go",
    "past": "pass", "passing": "pass", "pass": "pass", "by": "pass", "alongside": "pass", "beside": "pass",
    "between": "pass", "with": "pass", "keeping": "pass", "see": "pass", "near": "pass", "around": "pass",
    "exit": "exit", "exiting": "exit", "leave": "exit", "leaving": "exit", "out": "exit", "from": "exit",
    "at": "at",
    "in": "qual", "inside": "qual", "within": "qual",
    "under": "ignore", "beneath": "ignore", "behind": "ignore", "above": "ignore", "below": "ignore",
    "beyond": "ignore", "opposite": "ignore",
}
_VERB_CTX_RESET = {"walk", "walking", "go", "going", "head", "heading", "proceed", "proceeding", "move", "moving",
                   "continue", "continuing", "step", "stepping", "travel", "come", "get", "run", "make", "stay",
                   "keep", "navigate"}
_EXIT_VERBS = {"exit", "exiting", "leave", "leaving"}
# verbs that are a movement on their own ("walk forward"; not "once you get there")
_BARE_GO = {"walk", "walking", "go", "going", "head", "heading", "proceed", "proceeding", "move", "moving", "continue",
            "continuing", "step", "stepping", "travel"}

# Words the parser knows without giving them a slot (so only words outside every list are reported as unknown).
_FUNCTION_WORDS = set("""
a an the to of on in into onto at by with from for through thru past towards toward until till up down along across
around over under between beside besides next near inside outside within behind front after before once when as soon
you your yourself you're you'll you've it its it's is are be will should there here this that these those which where
what and or then but so just right left slightly slight little bit sharp hard all way completely back straight forward
forwards ahead directly immediately last next other another one ones end top bottom middle center centre side corner
edge far close closest nearest few steps step again also now first very keep keeping going get got reach reached
reaching arrive arrived arrives approach approaching walk walking walks walked go goes going gone went head heading
proceed proceeding move moving continue continuing step stepping travel come coming run cross crossing follow
following take taking make making turn turning turns bear veer hang swing curve stay enter entering enters exit
exiting exits leave leaving leaves pass passing passes climb climbing climbs descend descending see will there's
that's can could would may might must need want let lets let's face facing traverse navigate stop stopping stops wait
waiting waits halt halting pause stand standing remain done finished destination goal arrive u 180 90 degree degrees
room rooms area door doors doorway doorways entrance opening archway arch double open big large small long tall
round square main same single two three four both some each any few several more less onward onwards hallway
via throughout alongside beyond opposite above below beneath away almost about long short quick immediate gentle soft
while also not don't do does is was were been being have has had outside upstairs downstairs hand handed side sides
front back glass sliding wall walls window windows floor floors ceiling stairs level levels leading leads lead
""".split())
_KNOWN = _FUNCTION_WORDS | {w for p in _PHRASES for w in p} | set(STOP_WORDS) | set(_MOVE_VERBS) | set(_CTX_WORDS)


def lexicon() -> dict[str, dict[str, int]]:
    """The landmark vocabulary: {"room" | "object" | "colour": {surface form: category index}} (every form parses)."""
    out: dict[str, dict[str, int]] = {"room": {}, "object": {}, "colour": {}}
    for p, (kind, v) in _PHRASES.items():
        key = {"room": "room", "obj": "object", "colour": "colour"}.get(kind)
        if key:
            out[key][" ".join(p)] = v
    return out


# ----------------------------------------------------------------------------- tokens -> units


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


# ----------------------------------------------------------------------------- clause -> sub-goals


@dataclasses.dataclass
class _SG:
    action: str
    direction: str = "none"
    colour: int = -1
    obj: int = -1
    room: int = -1
    ordinal: int = 0
    door: bool = False  # a door / generic-room phrase (may still take a room from "to / into / of ROOM")
    turn: bool = False

    def freeze(self, text: str) -> SubGoal:
        return SubGoal(self.action, self.direction, self.colour, self.obj, self.room, self.ordinal, text)


def _turn_at(c: list[_Unit], i: int) -> tuple[_SG | None, int]:
    """A turn phrase starting at c[i]: (turn sub-goal, next index) or (None, i)."""
    n = len(c)
    w = c[i].word if c[i].kind == "word" else None
    if w is None:
        return None, i
    if w in _TURN_VERBS or w in _TAKE_VERBS or w in _GO_VERBS or w in _KEEP_VERBS:
        j = i + 1
        slight = w in ("bear", "veer")
        ordinal = 0
        while j < n and ((c[j].kind == "word" and c[j].word in _TURN_FILLER and not (
                c[j].word == "around" and w in _TURN_VERBS)) or c[j].kind == "ord"):
            if c[j].kind == "ord":
                ordinal = c[j].value
            elif c[j].word in _SLIGHT:
                slight = True
            if w in _GO_VERBS and c[j].kind == "word" and c[j].word not in ("slightly", "a", "little", "bit", "to",
                                                                            "the", "your"):
                return None, i  # "go all the way", "walk the ...": not a turn
            j += 1
        if j < n and c[j].kind == "word":
            d = c[j].word
            if d in ("left", "right") and not (j + 1 < n and c[j + 1].word == "of"):
                if w in _TAKE_VERBS and j == i + 1:
                    return None, i
                k = j + 1
                if k < n and c[k].word in ("turn", "hand", "handed"):
                    k += 1
                if w in _KEEP_VERBS:
                    return _SG("go", direction=d), k
                return _SG("turn", direction=("slight " + d) if slight else d, ordinal=ordinal, turn=True), k
            if w in _TURN_VERBS or w in _TAKE_VERBS:
                if d in ("around", "back") or (d == "u" and j + 1 < n and c[j + 1].word == "turn"):
                    k = j + (2 if d == "u" else 1)
                    while k < n and c[k].word in ("all", "the", "way", "around", "completely", "turn"):
                        k += 1
                    return _SG("turn", direction="around", turn=True), k
            if d == "180" and (w in _TURN_VERBS or w in _TAKE_VERBS):
                k = j + 1
                while k < n and c[k].word in ("degree", "degrees", "turn"):
                    k += 1
                return _SG("turn", direction="around", turn=True), k
    return None, i


def _stop_clause(c: list[_Unit]) -> _SG:
    sg = _SG("stop")
    i, n = 0, len(c)
    got_lm = got_room = False
    while i < n:
        side, j = _side_at(c, i)
        if side is not None:
            if sg.direction == "none":
                sg.direction = side
            i = j
            continue
        if c[i].word == "outside" and not (i + 1 < n and (c[i + 1].word in _DET or c[i + 1].kind in (
                "room", "obj", "door", "generic", "colour", "ord"))):
            if not got_room:
                sg.room, got_room = _OUTDOORS, True
            i += 1
            continue
        np_, j = _read_np(c, i)
        if np_ is None:
            i += 1
            continue
        if np_.ordinal and not sg.ordinal:
            sg.ordinal = np_.ordinal
        if np_.kind in ("obj", "colour") and not got_lm:
            sg.colour, sg.obj, got_lm = np_.colour, np_.obj, True
        if np_.room >= 0 and not got_room:
            sg.room, got_room = np_.room, True
        i = j
    return sg


def _movement_clause(c: list[_Unit]) -> list[_SG]:
    subs: list[_SG] = []
    n = len(c)
    ctx: str | None = None
    verb_exit = any(u.word in _EXIT_VERBS for u in c)
    turn_idx: int | None = None
    has_turn = any(_turn_at(c, k)[0] is not None and _turn_at(c, k)[0].turn for k in range(n))
    pending_at: _NP | None = None
    pending_room: int = -1  # "in the kitchen, turn left"
    pending_side: str | None = None
    straight = False
    stairs_dir: str | None = None  # "up" / "down" right before a stairs phrase
    made_any = False
    verb_action: str | None = None

    def add(sg: _SG):
        nonlocal pending_side, pending_room, made_any
        if pending_side and sg.direction == "none" and not sg.turn:
            sg.direction, pending_side = pending_side, None
        if pending_room >= 0 and sg.room < 0:
            sg.room, pending_room = pending_room, -1
        # "step outside onto the patio": one transition
        if subs and subs[-1].action == sg.action and sg.room >= 0 and subs[-1].room == sg.room and not sg.obj >= 0 \
                and subs[-1].obj < 0:
            return
        subs.append(sg)
        made_any = True

    i = 0
    while i < n:
        u = c[i]
        w = u.word if u.kind == "word" else None
        sg, j = _turn_at(c, i)
        if sg is not None:
            if sg.turn:
                if pending_at is not None:
                    sg.colour, sg.obj, sg.room = pending_at.colour, pending_at.obj, pending_at.room
                    pending_at = None
                if pending_room >= 0:
                    sg.room, pending_room = pending_room, -1
                subs.append(sg)
                turn_idx = len(subs) - 1
                made_any = True
            else:
                add(sg)
            ctx = None
            i = j
            continue
        side, j = _side_at(c, i)
        if side is not None:
            tgt = next((s for s in reversed(subs) if not s.turn), None)
            if tgt is not None and tgt.direction == "none":
                tgt.direction = side
            elif tgt is None:
                pending_side = side
            i = j
            continue
        if w in _STRAIGHT:
            straight = True
            i += 1
            continue
        if w in ("upstairs", "downstairs"):
            add(_SG("go", direction="up" if w == "upstairs" else "down", room=_STAIRS))
            i += 1
            continue
        if w == "outside" and not (i + 1 < n and (c[i + 1].word in _DET or c[i + 1].kind in (
                "room", "obj", "door", "generic", "colour", "ord"))):
            add(_SG("enter", room=_OUTDOORS))
            i += 1
            continue
        if w in ("up", "down") and (i + 1 < n) and any(
                x.kind == "room" and x.value == _STAIRS for x in c[i + 1: i + 4]):
            stairs_dir = w
            ctx = "go"
            i += 1
            continue
        if w in ("climb", "climbing", "ascend"):
            stairs_dir, ctx = "up", "go"
            i += 1
            continue
        if w in ("descend", "descending"):
            stairs_dir, ctx = "down", "go"
            i += 1
            continue
        if w in ("up", "down") and subs and subs[-1].room == _STAIRS and subs[-1].direction == "none":
            subs[-1].direction = w  # "take the stairs up"
            i += 1
            continue
        if w == "end" and i + 1 < n and c[i + 1].word == "of":
            if ctx != "at":
                ctx = "go"
            i += 2
            continue
        if w in ("top", "bottom") and i + 1 < n and c[i + 1].word == "of":
            i += 2  # "at the top of the stairs": keeps the context
            continue
        if w == "in" and i + 2 < n and c[i + 1].word == "front" and c[i + 2].word == "of":
            ctx = "pass"
            i += 3
            continue
        if w == "next" and i + 1 < n and c[i + 1].word == "to":
            ctx = "pass"
            i += 2
            continue
        if w == "out" and i + 1 < n and c[i + 1].word == "of":
            ctx = "exit"
            i += 2
            continue
        if w in ("there", "you") and i + 1 < n and c[i + 1].word in ("is", "are", "will", "should", "'ll"):
            ctx = "pass"  # "there is a red chair on your left", "you will see ..."
            i += 1
            continue
        if w == "of" and subs and subs[-1].door and subs[-1].room < 0:
            ctx = "of"
            i += 1
            continue
        if w in ("leading", "to", "into") and subs and subs[-1].door and subs[-1].room < 0 \
                and subs[-1].action == "enter" and ctx != "to":
            ctx = "of"  # "the door to the kitchen" (an exit door's "to the patio" is a new enter)
            i += 1
            continue
        if w in _CTX_WORDS:
            new = _CTX_WORDS[w]
            if w == "out" and i + 1 < n and c[i + 1].word in ("into", "to", "onto"):
                i += 1  # "out into the hall": the next word decides
                continue
            if w in ("inside",) and not subs:
                new = "enter"
            if w == "at" and not has_turn:
                new = "go"
            if w in _EXIT_VERBS or w == "enter" or w == "pass":
                verb_action = new if new != "pass" else "pass"
            ctx = new
            i += 1
            continue
        if w in _VERB_CTX_RESET:
            if w in _BARE_GO:
                verb_action = verb_action or "go"
            ctx = None
            i += 1
            continue
        np_, j = _read_np(c, i)
        if np_ is None:
            i += 1
            continue
        i = j
        if np_.kind in ("obj", "colour"):
            if ctx == "at" and has_turn:
                if turn_idx is not None and subs[turn_idx].obj < 0 and subs[turn_idx].colour < 0:
                    subs[turn_idx].colour, subs[turn_idx].obj = np_.colour, np_.obj
                elif turn_idx is None:
                    pending_at = np_
                continue
            if ctx in ("qual", "ignore", "of"):
                continue
            action = "pass" if ctx in ("pass", "go") else "go"
            add(_SG(action, colour=np_.colour, obj=np_.obj, room=np_.room, ordinal=np_.ordinal))
            continue
        if np_.kind == "room":
            r = np_.room
            if ctx == "at" and has_turn:
                if turn_idx is not None and subs[turn_idx].room < 0:
                    subs[turn_idx].room = r
                elif turn_idx is None:
                    pending_at = _NP("room", room=r)
                continue
            if ctx == "ignore":
                continue
            if ctx == "of" and subs and subs[-1].door and subs[-1].room < 0:
                subs[-1].room = r
                continue
            if ctx == "qual":
                tgt = subs[-1] if subs else None
                if tgt is None:
                    pending_room = r
                elif tgt.room < 0:
                    tgt.room = r
                continue
            if stairs_dir and r == _STAIRS:
                add(_SG("go", direction=stairs_dir, room=r, ordinal=np_.ordinal))
                stairs_dir = None
                continue
            action = {"enter": "enter", "to": "enter", "go": "go", "pass": "pass", "exit": "exit", "at": "go"}.get(
                ctx or "", "enter")
            if action == "enter" and subs and subs[-1].door and subs[-1].action == "enter" and subs[-1].room < 0:
                subs[-1].room = r  # "through the door into the kitchen"
                continue
            add(_SG(action, room=r, ordinal=np_.ordinal))
            continue
        # door / generic room
        if subs and not subs[-1].turn and subs[-1].action in ("enter", "exit") and not subs[-1].door and ctx in (
                "go", "pass"):
            last = subs[-1]  # "leave the bedroom through the door on the left"
            last.ordinal = last.ordinal or np_.ordinal
            last.door = False
            continue
        if ctx == "at" and has_turn:
            continue  # "turn left at the door"
        action = "exit" if (ctx == "exit" or (verb_exit and ctx in (None, "go"))) else "enter"
        add(_SG(action, room=np_.room, ordinal=np_.ordinal, door=np_.room < 0))
    if pending_at is not None and turn_idx is None:
        if pending_at.kind == "room":
            add(_SG("go", room=pending_at.room))
        else:
            add(_SG("go", colour=pending_at.colour, obj=pending_at.obj))
    if pending_room >= 0 and subs:
        tgt = subs[-1]
        if tgt.room < 0:
            tgt.room = pending_room
    if not made_any and verb_action in ("exit", "enter", "pass") and not subs:
        subs.append(_SG(verb_action))
    if straight:
        tgt = next((s for s in subs if not s.turn), None)
        if tgt is None:
            subs.append(_SG("go", direction="straight"))
        elif tgt.direction == "none":
            tgt.direction = "straight"
    elif not subs and verb_action == "go":
        subs.append(_SG("go"))
    return subs


def parse(text: str) -> Parse:
    """Sub-goals of one instruction (see the module doc). Never raises on odd text; an empty or unparseable one gives
    a single bare stop sub-goal (``Parse.empty``)."""
    if not isinstance(text, str):
        raise TypeError(f"parse expects a str, got {type(text).__name__}")
    tokens = tokenize(text.replace("-", " "))
    unknown = tuple(dict.fromkeys(t for t in tokens if t[0].isalpha() and t not in _KNOWN))
    units = _units(tokens)
    items: list[tuple[bool, _SG, str]] = []  # (from a stop clause, sub-goal, clause text)
    for c in _clauses(units):
        txt = _text(c)
        if any(u.kind == "word" and u.word in STOP_WORDS for u in c):
            items.append((True, _stop_clause(c), txt))
        else:
            items.extend((False, sg, txt) for sg in _movement_clause(c))
    # the last run of stop clauses is the stop; earlier stops with a target become a "go" there
    last_move = max((k for k, (is_stop, _, _) in enumerate(items) if not is_stop), default=-1)
    moves: list[SubGoal] = []
    for is_stop, sg, txt in items[: last_move + 1]:
        if is_stop:
            if sg.obj < 0 and sg.colour < 0 and sg.room < 0:
                continue
            sg = dataclasses.replace(sg, action="go")
        moves.append(sg.freeze(txt))
    stops = [(sg, txt) for _, sg, txt in items[last_move + 1:]]
    if stops:
        final = _SG("stop")
        for sg, _ in stops:
            if final.obj < 0 and final.colour < 0 and (sg.obj >= 0 or sg.colour >= 0):
                final.colour, final.obj = sg.colour, sg.obj
            if final.room < 0:
                final.room = sg.room
            if final.direction == "none":
                final.direction = sg.direction
            if not final.ordinal:
                final.ordinal = sg.ordinal
        stop = final.freeze(" ".join(t for _, t in stops))
    else:
        stop = SubGoal("stop", "none", -1, -1, -1, 0, "")
    return Parse(tuple(moves) + (stop,), unknown)


# ----------------------------------------------------------------------------- slot arrays


@struct.dataclass
class Slots:
    """Fixed-size sub-goal arrays (NumPy on the host, device arrays after ``types.to_device``). G = max sub-goals."""

    action: np.ndarray  # [N, G] int32 index into ACTIONS (padding: stop)
    direction: np.ndarray  # [N, G] int32 index into DIRECTIONS
    colour: np.ndarray  # [N, G] int32 (-1 absent)
    obj: np.ndarray  # [N, G] int32 (-1 absent)
    room: np.ndarray  # [N, G] int32 (-1 absent)
    ordinal: np.ndarray  # [N, G] int32 (0 absent)
    mask: np.ndarray  # [N, G] bool real sub-goals
    num: np.ndarray  # [N] int32 number of real sub-goals (>= 1)

    @property
    def max_subgoals(self) -> int:
        return self.action.shape[-1]


def to_slots(parses: Sequence[Parse], max_subgoals: int = MAX_SUBGOALS, report: bool = True) -> Slots:
    """Pack parses into ``Slots`` ``[N, max_subgoals]``. A parse with more sub-goals keeps its first
    ``max_subgoals - 1`` and its stop (so the stop is always the last real one); truncations are reported once."""
    if max_subgoals < 1:
        raise ValueError(f"to_slots: max_subgoals must be >= 1, got {max_subgoals}")
    n, g = len(parses), max_subgoals
    out = {k: np.full((n, g), -1, np.int32) for k in ("colour", "obj", "room")}
    out["action"] = np.full((n, g), STOP_ACTION, np.int32)
    out["direction"] = np.zeros((n, g), np.int32)
    out["ordinal"] = np.zeros((n, g), np.int32)
    mask = np.zeros((n, g), bool)
    num = np.zeros(n, np.int32)
    truncated = 0
    for i, p in enumerate(parses):
        subs = list(p.subgoals) or [SubGoal("stop", "none", -1, -1, -1, 0, "")]
        if len(subs) > g:
            truncated += 1
            subs = subs[: g - 1] + [subs[-1]]
        for k, s in enumerate(subs):
            out["action"][i, k] = ACTION_INDEX[s.action]
            out["direction"][i, k] = DIRECTION_INDEX[s.direction]
            out["colour"][i, k], out["obj"][i, k], out["room"][i, k] = s.colour, s.obj, s.room
            out["ordinal"][i, k] = s.ordinal
        mask[i, : len(subs)] = True
        num[i] = len(subs)
    if truncated and report:
        print(f"vlnjax parser: {truncated} of {n} instructions had more than {g} sub-goals; kept the first {g - 1} "
              f"and the stop")
    return Slots(mask=mask, num=num, **out)


@dataclasses.dataclass
class ParseStats:
    """What parsing a set of instructions found: empty parses, truncations, unknown words (for reports)."""

    count: int
    empty: int  # parsed to nothing but a bare stop (the navigator's fallback applies)
    subgoals_mean: float
    over_max: int  # more sub-goals than the slot arrays hold
    unknown_words: Counter

    def message(self, name: str = "") -> str:
        where = f" ({name})" if name else ""
        top = ", ".join(f"{w!r} x{c}" for w, c in self.unknown_words.most_common(8))
        parts = [f"{self.count} instructions, {self.subgoals_mean:.2f} sub-goals each"]
        if self.empty:
            parts.append(f"{self.empty} parsed to no sub-goal (stop-only fallback)")
        if self.over_max:
            parts.append(f"{self.over_max} truncated")
        if self.unknown_words:
            parts.append(f"{sum(self.unknown_words.values())} unknown word occurrences ({len(self.unknown_words)} "
                         f"distinct{', e.g. ' + top if top else ''})")
        return f"vlnjax parser{where}: " + "; ".join(parts)


def parse_stats(parses: Sequence[Parse], max_subgoals: int = MAX_SUBGOALS) -> ParseStats:
    unk: Counter = Counter()
    for p in parses:
        unk.update(p.unknown_words)
    n = len(parses)
    return ParseStats(
        count=n,
        empty=sum(p.empty for p in parses),
        subgoals_mean=float(np.mean([len(p.subgoals) for p in parses])) if n else 0.0,
        over_max=sum(len(p.subgoals) > max_subgoals for p in parses),
        unknown_words=unk,
    )


# ----------------------------------------------------------------------------- hand-labelled gold sets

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
