"""The parser's lexicon: surface forms of rooms, objects, colours, doors and ordinals (the template speaker's tables
plus synonyms of real R2R text), matched longest first, and the word classes the chunker and the slot filler read
(verbs, prepositions and what context they give the next noun phrase, determiners, function words)."""

from __future__ import annotations

from vlnjax.env import constants as C
from vlnjax.env.language import speaker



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
