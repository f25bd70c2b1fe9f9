"""Reading mentions back from any instruction's text with v2's lexicon (its reverse index).

``mentions(text)`` finds object phrases (every noun and kind of ``objects``, singular and plural), room phrases
(every room name and kind of ``lexicon``; not the bare "room"), colour phrases ("light green") and door words,
longest phrase first, so "dining room table" is a table and "light blue" a colour, not a lamp.
``landmark_count(text)`` counts the object, room and door mentions: a speaker-independent measure of how many
landmarks an instruction names (it works on real R2R text too, where it misses the objects the lexicon lacks).
"""

from __future__ import annotations

import functools
import re

from vlnjax.env import constants as C
from vlnjax.env.language.speaker import lexicon as L
from vlnjax.env.language.speaker import objects as O

_WORD = re.compile(r"[a-z]+")


@functools.lru_cache(maxsize=1)
def index() -> tuple[dict, int]:
    """(token tuple -> (kind, value), longest phrase in tokens); kind in obj / room / colour / door / look."""
    idx: dict = {}
    for w in L.DOOR_WORDS + ("doors", "doorways", "entrances", "openings", "archways"):
        idx[tuple(w.split())] = ("door", 0)
    for word, col in L.COLOUR_OF_WORD.items():
        idx[(word,)] = ("colour", C.COLOUR_INDEX[col])
    for col, forms in L.COLOUR_NAMES.items():
        for f in forms:
            idx[tuple(f.split())] = ("colour", C.COLOUR_INDEX[col])
    rooms = [(f, name) for name, forms in L.ROOM_NAMES.items() for f in forms if f != "room"]
    rooms += [(k, name) for name, kinds in L.ROOM_KINDS.items() for k, _ in kinds if k]
    rooms += [(f, "bedroom") for f in L.MASTER_BEDROOM]
    for f, name in rooms:
        idx.setdefault(tuple(f.split()), ("room", C.ROOM_INDEX[name]))
    for c in getattr(C, "WALL_COLOURS", ()):  # appearance v2 walls ("lavender walls" is no plant)
        for form in L.WALL_FORMS:
            idx[tuple(_WORD.findall(form.format(c=c.replace("-", " "))))] = ("look", 0)
    for form in L.FLOOR_FORMS.values():
        idx[tuple(_WORD.findall(form))] = ("look", 0)
    for p, c in O.PHRASE_CLASS.items():
        idx[tuple(p.split())] = ("obj", c)
        idx.setdefault(tuple(L.plural(p).split()), ("obj", c))  # "between the two settee benches"
    return idx, max(len(k) for k in idx)


def mentions(text: str) -> list[tuple[tuple[str, int], int]]:
    """[((kind, value), token position)] in reading order (lower-cased alphabetic tokens)."""
    idx, longest = index()
    tok = _WORD.findall(text.lower())
    out, i = [], 0
    while i < len(tok):
        for n in range(min(longest, len(tok) - i), 0, -1):
            hit = idx.get(tuple(tok[i: i + n]))
            if hit:
                out.append((hit, i))
                i += n
                break
        else:
            i += 1
    return out


def landmark_count(text: str) -> int:
    """Object, room and door mentions in ``text``."""
    return sum(1 for (kind, _), _ in mentions(text) if kind in ("obj", "room", "door"))
