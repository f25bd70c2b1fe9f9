"""The v2 grammar speaker's words as the tier-1 parser reads them, taken from the speaker's own tables
(``speaker.lexicon``, ``speaker.objects``: one mapping, not a copy), so every name the benchmark's annotator gives a
room, an object kind, a colour shade or a doorway parses to the category it stands for:

- ``ROOMS`` (room category -> names: ``ROOM_NAMES``, the per-instance ``ROOM_KINDS``, ``MASTER_BEDROOM``),
  ``OBJECTS`` (class -> the generic nouns and kinds of ``objects.PHRASE_CLASS`` with their plurals: "sleeper sofa",
  "book rack", "bar stools"), ``COLOURS`` (category -> ``COLOUR_NAMES`` shades: "navy", "olive green") and ``DOORS``.
  A kind made of a room name and an object noun that the speaker draws only in that room ("kitchen table", "garden
  bench", "office chair") is left out: the chunker reads it as that object in that room, which is true.
- ``ATTRIBUTES``: modifier phrases that never head a noun phrase (materials, styles, opinions, sizes, a room's
  flooring and feel: "wrought iron", "mid century", "spacious"; comparatives "larger", "smallest").
- ``TRAILERS``: phrases the speaker puts after an object noun (its detail "with a vase on it", a painting's subject
  "of a lighthouse", its place "against the wall") or a room noun (its look "with pale blue walls", "with a marble
  floor", features "with a high ceiling"). The chunker folds them into the noun before, so the nouns inside them
  ("flowers", "vase", "walls") are not read as landmarks of the route.
- ``MOVE_HEADS``: the first words of the speaker's motion verbs ("saunter", "stride", "duck into"), with their -ing
  forms and past participles ("after traveling down ...", "once you have crossed ...").

Where a phrase is also one of the parser's own R2R synonyms with another meaning ("nightstand" is a table there, a
cabinet here; "library", "mudroom", "light", "ottoman"), the speaker's meaning wins: it is the benchmark's annotator.
"""

from __future__ import annotations

from vlnjax.env import constants as C
from vlnjax.env.language.speaker import lexicon as SL
from vlnjax.env.language.speaker import objects as SO

_SKIP_ROOM_NAMES = {"room", "outside"}  # "room" is a generic word; "outside" is read as a place by the slot filler


def _rooms() -> dict[str, tuple[str, ...]]:
    out = {}
    for t in C.ROOM_TYPES:
        names = list(SL.ROOM_NAMES[t]) + [k for k, _ in SL.ROOM_KINDS.get(t, ()) if k]
        if t == "bedroom":
            names += list(SL.MASTER_BEDROOM)
        out[t] = tuple(n for n in dict.fromkeys(names) if n not in _SKIP_ROOM_NAMES)
    return out


ROOMS = _rooms()
_ROOM_OF = {tuple(n.split()): t for t, names in ROOMS.items() for n in names}


def _composed(phrase: str, cls: str) -> bool:
    """Whether a kind is a room name + this class's noun and is drawn only in rooms of that category ("kitchen
    table" in KINDS[table][kitchen]): then it is left to the chunker, which reads the object in that room."""
    toks = tuple(phrase.split())
    nouns = {tuple(n.split()) for n in SO.NOUNS[cls]} | {tuple(k.split()) for opts in SO.KINDS[cls].values()
                                                         for k, _ in opts if k}
    for k in range(1, len(toks)):
        room = _ROOM_OF.get(toks[:k])
        if room is not None and toks[k:] in nouns:
            return phrase in {n for n, _ in SO.KINDS[cls].get(room, ())}
    return False


def _objects() -> dict[str, tuple[str, ...]]:
    out: dict[str, list[str]] = {c: [] for c in C.OBJECT_CLASSES}
    for phrase, i in SO.PHRASE_CLASS.items():
        cls = C.OBJECT_CLASSES[i]
        if not _composed(phrase, cls):
            out[cls] += [phrase, SL.plural(phrase)]
    return {c: tuple(dict.fromkeys(v)) for c, v in out.items()}


OBJECTS = _objects()
COLOURS = {c: tuple(SL.COLOUR_NAMES[c]) for c in C.COLOURS}
DOORS = tuple(SL.DOOR_WORDS)


def _attributes() -> tuple[str, ...]:
    words = [m for ms in SO.MATERIALS.values() for m in ms] + list(SO.STYLES) + list(SL.ADJ_NICE)
    words += [w for t in (SL.OBJECT_SIZE, SL.ROOM_SIZE, SL.FLOORING) for ws in t.values() for w in ws]
    words += ["larger", "bigger", "smaller", "largest", "biggest", "smallest", "circular", "rounded"]
    return tuple(dict.fromkeys(words))


ATTRIBUTES = _attributes()

# where an object stands, as the speaker (and annotators) say it after the noun
PLACEMENTS = ("in the corner", "in the corner of the room", "tucked in the corner", "in a corner",
              "standing in the corner", "on the wall", "hanging on the wall", "mounted on the wall", "against the wall",
              "along the wall", "by the wall", "up against the wall", "pushed against the wall",
              "in the middle of the room", "in the center of the room", "in the centre of the room",
              "at the center of the room", "on the floor", "on the ground", "in the middle of the floor")


def _trailers() -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(after an object noun, after a room noun), each a tuple of phrases."""
    obj = [d for ds in SO.DETAILS.values() for d in ds] + ["of " + s for s in SO.SUBJECTS] + list(PLACEMENTS)
    room = list(SL.ROOM_FEATURES) + [f for fs in SL.WALL_PATTERN_FORMS.values() for f in fs]
    for v in SL.FLOOR_FORMS.values():
        room += [f"{w} {v}" for w in ("with", "that has", "floored with")]
    return tuple(dict.fromkeys(obj)), tuple(dict.fromkeys(room))


OBJECT_TRAILERS, ROOM_TRAILERS = _trailers()
# A room's wall colour ("with pale blue walls", "painted sage"): the speaker's WALL_FORMS with any colour words (at
# most three) in place of {c}; the chunker matches them after a room noun.
WALL_FORMS = tuple(tuple(f.split()) for f in SL.WALL_FORMS)


def _heads(*tables) -> set[str]:
    return {p.split()[0] for table in tables for p in table} - {"back", "make", "get", "keep", "turn", "press", "push",
                                                                 "carry", "come", "end", "finish", "rest", "hold",
                                                                 "park", "pull", "cease", "stay", "stand"}


def inflections(heads) -> set[str]:
    """Each verb with its -ing form and past participle (the speaker's own inflection)."""
    out = set()
    for h in heads:
        out |= {h, SL.ing(h), SL.participle(h).split()[0]}
    return out


# verbs of motion (clause verbs) and those of them that are a move on their own ("saunter forward")
MOVE_HEADS = frozenset(inflections(_heads(SL.MOVE, SL.ENTER, SL.EXIT, SL.PASS, SL.CROSS, SL.FOLLOW)))
BARE_HEADS = frozenset(inflections(_heads(SL.MOVE)))

# every word the speaker can say: the typo mender leaves them alone ("cease" is no typo of "case", "freeze" none of
# "freezer", "heather" none of "heater")
VOCABULARY = frozenset(w for p in SL.all_phrases() + SO.object_phrases() + list(SO.SUBJECT_NOUNS)
                       for w in p.replace("'", " ").split() if w.isalpha())
# the speaker's connectives, manners, hedges, openers and sign-offs: words the parser knows without a slot
FILLERS = frozenset(w for t in (SL.MANNER, SL.OPENERS, SL.NOW, SL.FINALLY, SL.HEDGE, SL.STOP_TAIL, SL.DONE, SL.FEW,
                                SL.SHORT, SL.LONG, SL.ARRIVE, SL.YOU_ARE, SL.GOAL)
                    for p in t for w in p.lower().replace(".", " ").replace(",", " ").split() if w.isalpha())
