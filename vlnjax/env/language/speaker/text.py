"""The v1 lexicon (room / object / colour surface forms, shared with the tier-1 parser and the captions), word
counting as R2R counts words, and reading mentions back from any instruction's text (``parse`` / ``annotate``).

The tables below are v1's and frozen (v1 speaks from them; the parser and captions read them). v2's much larger
lexicon is ``speaker.lexicon``.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np

from vlnjax.env import constants as C
from vlnjax.env.language.tokenizer import tokenize

# Surface forms per room category; the first is canonical. Used both to speak and to parse.
ROOM_WORDS: dict[str, tuple[str, ...]] = {
    "bathroom": ("bathroom", "restroom", "washroom"),
    "bedroom": ("bedroom",),
    "dining room": ("dining room", "dining area"),
    "hallway": ("hallway", "hall", "corridor"),
    "kitchen": ("kitchen",),
    "living room": ("living room", "lounge", "family room"),
    "lobby": ("lobby", "foyer", "entryway"),
    "office": ("office", "study"),
    "outdoors": ("patio", "garden", "yard"),
    "stairs": ("stairs", "staircase", "stairway"),
    "other room": ("spare room", "utility room"),
}
# Extra single words that name a room category (not used with an article).
ROOM_EXTRA = {"outside": "outdoors"}

OBJECT_WORDS: dict[str, tuple[str, ...]] = {c: (c,) for c in C.OBJECT_CLASSES}
OBJECT_WORDS.update({
    "sofa": ("sofa", "couch"),
    "bathtub": ("bathtub", "tub"),
    "fridge": ("fridge", "refrigerator"),
    "stove": ("stove", "oven"),
    "tv": ("tv", "television"),
    "bookshelf": ("bookshelf", "bookcase"),
    "painting": ("painting", "picture"),
    "rug": ("rug", "carpet"),
    "cabinet": ("cabinet", "cupboard"),
})
COLOUR_WORDS: dict[str, tuple[str, ...]] = {c: (c,) for c in C.COLOURS}
COLOUR_WORDS["gray"] = ("gray", "grey")

STOP_WORDS = ("stop", "wait", "halt")
_CONTRACT = ("into", "down", "through", "past", "towards", "toward", "out", "across")
MOVE_VERBS = ("walk", "go", "head", "proceed", "move")

# parse tables: tuple of tokens -> category index
_ROOM_PHRASES: dict[tuple[str, ...], int] = {}
for _t, _forms in ROOM_WORDS.items():
    for _f in _forms:
        _ROOM_PHRASES[tuple(_f.split())] = C.ROOM_INDEX[_t]
for _w, _t in ROOM_EXTRA.items():
    _ROOM_PHRASES[(_w,)] = C.ROOM_INDEX[_t]
_OBJECT_WORD = {f: C.OBJECT_INDEX[c] for c, forms in OBJECT_WORDS.items() for f in forms}
_COLOUR_WORD = {f: C.COLOUR_INDEX[c] for c, forms in COLOUR_WORDS.items() for f in forms}

_WORD_RE = re.compile(r"[A-Za-z0-9]+(?:'[A-Za-z]+)?")


def word_count(text: str) -> int:
    """Words as R2R counts them (punctuation excluded)."""
    return len(_WORD_RE.findall(text))


tokens = tokenize  # the tokenizer's word and punctuation split (one definition, in tokenizer.py)


@dataclasses.dataclass
class Parsed:
    """Mentions found in an instruction's text (token positions into ``tokens(text)``)."""

    tokens: list[str]
    rooms: list[tuple[int, int]]  # (room category, token position)
    objects: list[tuple[int, int, int]]  # (object class, colour or -1, token position of the noun)
    final_start: int  # first token of the final (stop) clause

    def final_rooms(self) -> list[int]:
        return [r for r, p in self.rooms if p >= self.final_start]


def parse(text: str) -> Parsed:
    """Room names, (coloured) object mentions and the start of the final clause in ``text``."""
    tok = tokens(text)
    rooms, objs = [], []
    i = 0
    while i < len(tok):
        two = tuple(tok[i: i + 2])
        if len(two) == 2 and two in _ROOM_PHRASES:
            rooms.append((_ROOM_PHRASES[two], i))
            i += 2
            continue
        if (tok[i],) in _ROOM_PHRASES:
            rooms.append((_ROOM_PHRASES[(tok[i],)], i))
        elif tok[i] in _OBJECT_WORD:
            col = _COLOUR_WORD.get(tok[i - 1], -1) if i > 0 else -1
            objs.append((_OBJECT_WORD[tok[i]], col, i))
        i += 1
    final = 0
    for i in range(len(tok) - 1, -1, -1):
        if tok[i] in STOP_WORDS:
            final = i
            break
    else:
        for i in range(len(tok) - 2, -1, -1):
            if tok[i] == ".":
                final = i + 1
                break
    return Parsed(tok, rooms, objs, final)


def annotate(instructions, houses, episodes) -> dict[str, np.ndarray]:
    """Per-instruction flags computed from the text alone plus the episode, arrays [N, k] bool:

    - ``names_room``: mentions any room category by name;
    - ``names_landmark``: mentions a coloured object ("the red chair");
    - ``final_names_goal_room``: the final clause (from the last stop/wait/halt) names the
      category of the goal viewpoint's room;
    - ``words``: [N, k] int word counts.
    Works for any English instruction (e.g. real R2R ones; rooms unknown there give False).
    """
    n = len(instructions)
    k = max((len(x) for x in instructions), default=0)
    out = {key: np.zeros((n, k), bool) for key in ("names_room", "names_landmark", "final_names_goal_room")}
    out["words"] = np.zeros((n, k), np.int32)
    vp_room = np.asarray(houses.vp_room)
    room_type = np.asarray(houses.room_type)
    for i, instrs in enumerate(instructions):
        h, g = int(episodes.house[i]), int(episodes.goal[i])
        gr = int(vp_room[h, g])
        gtype = int(room_type[h, gr]) if gr >= 0 else -1
        for j, text in enumerate(instrs):
            p = parse(text)
            out["names_room"][i, j] = bool(p.rooms)
            out["names_landmark"][i, j] = any(c >= 0 for _, c, _ in p.objects)
            out["final_names_goal_room"][i, j] = gtype >= 0 and gtype in p.final_rooms()
            out["words"][i, j] = word_count(text)
    return out

