"""The parser's lexicon: surface forms of rooms, objects, colours, doors and ordinals (the template speaker's tables
plus synonyms of real R2R text), matched longest first, and the word classes the chunker and the slot filler read
(verbs, prepositions and what context they give the next noun phrase, determiners, function words), and the open
class: landmark head nouns outside the 21 object classes (``OPEN_HEADS``: fireplace, pillar, window, ...; any other
unknown noun after a determiner is read as one too) and the part words ("the foot of the bed") that are not."""

from __future__ import annotations

from vlnjax.env import constants as C
from vlnjax.env.language import speaker
from vlnjax.env.language.parsing import speaker_words as W

# Synonyms beyond the template speaker's (real R2R instructions use them); the speaker's tables are included below.
_ROOM_EXTRA = {
    "bathroom": ("bath room", "powder room", "half bath", "toilet room", "shower room", "en suite", "ensuite",
                 "master bath", "master bathroom", "bathrooms", "lavatory", "restrooms"),
    "bedroom": ("bed room", "master bedroom", "guest bedroom", "guest room", "nursery", "bedrooms", "master suite",
                "guest suite"),
    "dining room": ("dining hall", "dining space", "breakfast room", "dining rooms", "dining areas"),
    "hallway": ("hallways", "passage", "passageway", "walkway", "landing area", "hall way", "halls", "corridors"),
    "kitchen": ("kitchenette", "kitchens"),
    "living room": ("living area", "family area", "tv room", "sitting room", "den", "great room", "living space",
                    "sitting area", "seating area", "lounge area", "living rooms", "family rooms", "tv area"),
    "lobby": ("entrance hall", "entry hall", "front hall", "vestibule", "reception", "reception area"),
    "office": ("library", "work room", "workroom", "study room"),
    "outdoors": ("backyard", "back yard", "porch", "deck", "balcony", "terrace", "courtyard", "lawn", "outdoors",
                 "veranda", "front yard", "driveway"),
    "stairs": ("stairwell", "stair", "staircases", "flight of stairs", "landing", "stair case", "stair well",
               "stairways"),
    "other room": ("laundry room", "laundry", "closet", "storage room", "pantry", "garage", "gym", "game room",
                   "playroom", "spare bedroom", "walk in closet", "closets", "laundry area", "mudroom", "mud room",
                   "sauna", "spa", "cellar", "wine cellar", "basement", "theater", "theatre", "media room",
                   "home theater", "workshop", "storage", "storage area", "boiler room", "exercise room",
                   "dressing room", "washing room", "utility", "attic", "billiard room", "rec room"),
}
_OBJECT_EXTRA = {
    "chair": ("armchair", "arm chair", "stool", "recliner", "seat", "barstool", "rocking chair", "chaise"),
    "table": ("coffee table", "dining table", "end table", "side table", "nightstand", "night stand", "dinner table",
              "bedside table", "night table", "nightstands"),
    "sofa": ("loveseat", "love seat", "settee", "sectional"),
    "bed": ("beds",),
    "sink": ("basin", "washbasin", "wash basin", "sinks"),
    "bathtub": ("bath tub", "jacuzzi", "hot tub", "bath", "tubs"),
    "stove": ("cooker", "range", "stovetop", "stove top"),
    "counter": ("countertop", "counter top", "island", "bar", "counters", "countertops"),
    "tv": ("tv screen", "flat screen", "screen", "television set", "tv set", "tvs"),
    "lamp": ("floor lamp", "lamps", "table lamp"),
    "plant": ("potted plant", "houseplant", "plants", "flowers", "tree", "flower", "potted plants"),
    "bookshelf": ("bookshelves", "book shelf", "shelf", "shelves", "bookcases", "book case", "book shelves",
                  "shelving"),
    "painting": ("artwork", "art", "portrait", "poster", "photo", "photograph", "framed picture", "paintings",
                 "pictures", "picture frame", "photos", "photographs", "mural", "wall art"),
    "piano": ("grand piano",),
    "rug": ("mat", "rugs", "area rug", "mats", "runner"),
    "cabinet": ("dresser", "wardrobe", "chest of drawers", "drawers", "armoire", "cabinets", "cupboards", "hutch",
                "sideboard", "bureau", "tv stand", "chest"),
    "mirror": ("mirrors",),
    "bench": ("benches",),
}
_COLOUR_EXTRA = {"brown": ("wooden", "wood", "tan"), "gray": ("silver",), "white": ("cream",),
                 "yellow": ("golden", "gold")}
DOOR_WORDS = ("door", "doors", "doorway", "doorways", "entrance", "opening", "archway", "arch", "double doors",
              "glass door", "sliding door", "front door", "back door", "door way", "entry way", "archways", "arches",
              "openings", "entrances", "glass doors", "sliding doors", "french doors", "screen door", "gate", "gates",
              "threshold", "door frame", "doorframe", "entranceway", "entry")
GENERIC_ROOM_WORDS = ("room", "rooms", "area", "house", "building", "home", "suite", "space")
ORDINALS = {"first": 1, "1st": 1, "second": 2, "2nd": 2, "third": 3, "3rd": 3, "fourth": 4, "4th": 4, "fifth": 5,
            "5th": 5, "sixth": 6, "6th": 6, "seventh": 7, "7th": 7, "eighth": 8, "8th": 8, "ninth": 9, "9th": 9,
            "tenth": 10, "10th": 10}

# The open class: landmark heads outside the object classes that annotators use (read as landmarks even without a
# determiner; any unknown noun after a determiner is one too). Plurals are added below.
OPEN_HEADS = tuple("""
fireplace chandelier pillar column post statue sculpture bust shower curtain drape drapery blind wall window rail
railing banister bannister handrail vase urn clock fountain pool washer dryer machine microwave dishwasher grill
barbecue bbq car elevator computer printer rack towel fan light ottoman trunk basket bin sign crib treadmill bike
bicycle easel doll globe candle hamper locker switch thermostat speaker stereo pot jar aquarium fence bush hedge
planter heater radiator vent frame lantern sconce toaster kettle umbrella cart coat hanger hook tapestry armor armour
cushion pillow blanket bookend chart bead
""".split())
OPEN_PHRASES = {"fire place": "fireplace", "fish tank": "aquarium", "washing machine": "machine",
                "light switch": "switch", "grandfather clock": "clock", "coat rack": "rack", "towel rack": "rack"}
# "X of the Y": X is a part or place of the landmark Y, not a landmark itself
PART_WORDS = ("end", "foot", "head", "top", "bottom", "side", "edge", "corner", "middle", "center", "centre", "front",
              "back", "rest", "base", "tip", "length", "half", "part", "section", "remainder", "far", "entrance",
              "inside", "outside", "opposite", "left", "right", "threshold", "landing")
# "a set of stairs", "a row of chairs": quantity nouns read like determiners before "of"
QUANTITY_WORDS = ("set", "sets", "flight", "flights", "row", "rows", "pair", "couple", "bunch", "series", "group",
                  "line", "lot", "lots", "number")
# modifiers that never head a noun phrase ("the leather chairs" -> chair; "the marble" alone is no landmark)
ADJECTIVES = frozenset("""
metal metallic leather marble stone brick tiled carpeted circular oval rectangular triangular shaped striped
patterned mirrored cushioned wicker antique old new modern dark pale bright beige pink purple orange teal tan arched
beaded hanging covered padded upholstered ornate decorative built curved spiral winding empty roped gated lit
circled colorful colourful floral plaid checkered painted carved framed glass wood oak granite concrete plush fancy
formal informal giant massive huge enormous tiny little cozy comfy lone lonely solitary sole matching twin outdoor
""".split())
NUMBER_WORDS = ("one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten", "twelve", "few",
                "several", "couple")


def _plural(w: str) -> str:
    if w.endswith(("s", "x", "ch", "sh")):
        return w + "es"
    if w.endswith("y") and w[-2:-1] not in "aeiou":
        return w[:-1] + "ies"
    if w.endswith("f"):
        return w[:-1] + "ves"
    return w + "s"


# Phrases whose R2R meaning (the hand-labelled sets' convention) the parser keeps where the v2 speaker means another
# class: a nightstand is a table there, a cabinet kind in the speaker (2 of 600 small val_seen v2 instructions).
_R2R_KEEP = frozenset({"nightstand", "nightstands", "night stand", "night stands", "bedside table", "bedside tables",
                       "night table", "night tables"})


def _merge(own: dict[str, tuple[str, ...]], v2: dict[str, tuple[str, ...]]) -> dict[str, tuple[str, ...]]:
    """The parser's forms per category plus the v2 speaker's; a phrase the speaker gives one category leaves the
    others (the speaker's meaning wins: it is the benchmark's annotator), except the ``_R2R_KEEP`` phrases."""
    v2 = {c: tuple(f for f in fs if f not in _R2R_KEEP) for c, fs in v2.items()}
    owner = {f: c for c, fs in v2.items() for f in fs}
    return {c: tuple(dict.fromkeys([f for f in fs if owner.get(f, c) == c] + list(v2.get(c, ()))))
            for c, fs in own.items()}


def _tables():
    rooms = {t: tuple(speaker.ROOM_WORDS[t]) + _ROOM_EXTRA.get(t, ()) for t in C.ROOM_TYPES}
    objects = {}
    for c in C.OBJECT_CLASSES:
        forms = tuple(speaker.OBJECT_WORDS[c]) + _OBJECT_EXTRA.get(c, ())
        plurals = tuple(_plural(f) for f in forms if " " not in f and not f.endswith("s"))
        objects[c] = tuple(dict.fromkeys(forms + plurals))
    colours = {c: tuple(speaker.COLOUR_WORDS[c]) + _COLOUR_EXTRA.get(c, ()) for c in C.COLOURS}
    return _merge(rooms, W.ROOMS), _merge(objects, W.OBJECTS), _merge(colours, W.COLOURS)


ROOM_FORMS, OBJECT_FORMS, COLOUR_FORMS = _tables()
# the words real annotators mistype (the typo mender's targets): the parser's own tables, not the v2 speaker's long
# tail, which is never mistyped ("butler" is no typo of "butter yellow")
OWN_WORDS = frozenset(w for t in (speaker.ROOM_WORDS, speaker.OBJECT_WORDS, speaker.COLOUR_WORDS, _ROOM_EXTRA,
                                  _OBJECT_EXTRA, _COLOUR_EXTRA) for fs in t.values() for f in fs for w in f.split())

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
for _f in DOOR_WORDS + W.DOORS:
    _PHRASES.setdefault(tuple(_f.split()), ("door", 0))
for _f in GENERIC_ROOM_WORDS:
    _PHRASES.setdefault((_f,), ("generic", 0))
for _f, _n in ORDINALS.items():
    _PHRASES[(_f,)] = ("ord", _n)
# open-class heads: phrase -> its head noun (singular), stored apart since unit values are ints
OPEN_HEAD_OF: dict[tuple[str, ...], str] = {}
for _f in OPEN_HEADS:
    for _g in (_f, _plural(_f)):
        OPEN_HEAD_OF.setdefault((_g,), _f)
for _f, _h in OPEN_PHRASES.items():
    OPEN_HEAD_OF[tuple(_f.split())] = _h
for _p in OPEN_HEAD_OF:
    _PHRASES.setdefault(_p, ("open", 0))
for _f in W.ATTRIBUTES:  # multi-word modifiers ("wrought iron", "mid century"; single words: ADJECTIVES below)
    _toks = tuple(_f.split())
    if len(_toks) > 1 and not any(_PHRASES.get((_w,), ("",))[0] in ("room", "obj", "door") for _w in _toks):
        _PHRASES.setdefault(_toks, ("adj", 0))
_PHRASES[("next", "door")] = ("word", 0)  # "the room next door": no door of its own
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
    "turning", "bear", "veer", "hang", "swing", "stay", "traverse", "face", "facing", "see", "there's", "ascend",
    "ascending", "stroll", "wander", "hop",
}
_MOVE_VERBS |= W.MOVE_HEADS | {"use"}  # the v2 speaker's ("saunter", "stride", "traverse"; "after traveling down ...")
_TURN_VERBS = {"turn", "turning", "bear", "veer", "swing", "curve"}
_TAKE_VERBS = {"make", "take", "hang", "taking", "making"}
_GO_VERBS = {"go", "walk", "head", "move", "step", "going", "walking", "heading", "moving"}
_KEEP_VERBS = {"keep", "stay"}
_SLIGHT = {"slightly", "slight", "little", "bit", "gentle", "soft"}
_TURN_FILLER = {"a", "an", "the", "to", "your", "sharp", "hard", "quick", "immediate", "slight", "slightly", "little",
                "bit", "gentle", "soft", "90", "ninety", "degree", "degrees", "around", "all", "way", "45"}
_STRAIGHT = {"straight", "forward", "forwards", "ahead", "onward", "onwards", "directly"}
_DET = {"the", "a", "an", "this", "that", "another", "your", "these", "those", "two", "three", "both", "some", "each",
        "other", "next", "far", "near", "nearest", "closest", "open", "big", "large", "small", "long", "little",
        "tall", "round", "square", "double", "main", "same", "single", "my", "their", "four", "five", "six",
        "several", "whole", "entire", "very", "few", "many", "huge", "tiny", "narrow", "wide", "short", "closed",
        "first", "only"} | set(NUMBER_WORDS)
_LEADING_FRAGMENT = {"at", "in", "inside", "once", "when", "after", "upon", "with", "on", "from", "near", "by",
                     "past", "before", "as", "keeping", "passing", "going", "while"}
_CTX_WORDS = {
    # word -> context for the next noun phrase
    "into": "enter", "enter": "enter", "entering": "enter", "enters": "enter", "onto": "enter",
    "to": "to", "towards": "to", "toward": "to", "reach": "to", "reaching": "to", "approach": "to",
    "approaching": "to", "until": "to", "till": "to", "arrive": "to",
    "through": "go", "thru": "go", "down": "go", "along": "go", "across": "go", "via": "go", "throughout": "go",
    "cross": "go", "crossing": "go", "follow": "go", "following": "go", "traverse": "go", "take": "go", "up": "go",
    "use": "go",
    "past": "pass", "passing": "pass", "pass": "pass", "passed": "pass", "by": "pass", "alongside": "pass",
    "beside": "pass", "beyond": "pass",
    "between": "pass", "with": "pass", "keeping": "pass", "see": "pass", "near": "pass", "around": "pass",
    "exit": "exit", "exiting": "exit", "leave": "exit", "leaving": "exit", "out": "exit", "from": "exit",
    "depart": "exit", "departing": "exit", "skirt": "pass", "skirting": "pass",
    "at": "at",
    "in": "qual", "inside": "qual", "within": "qual",
    "under": "ignore", "beneath": "ignore", "behind": "ignore", "above": "ignore", "below": "ignore",
    "opposite": "ignore", "underneath": "ignore", "against": "ignore",
}
_VERB_CTX_RESET = {"walk", "walking", "go", "going", "head", "heading", "proceed", "proceeding", "move", "moving",
                   "continue", "continuing", "step", "stepping", "travel", "come", "get", "run", "make", "stay",
                   "keep", "navigate"}
_VERB_CTX_RESET |= W.BARE_HEADS
_EXIT_VERBS = {"exit", "exiting", "leave", "leaving", "depart", "departing", "emerge", "emerging"}
# verbs that are a movement on their own ("walk forward"; not "once you get there")
_BARE_GO = {"walk", "walking", "go", "going", "head", "heading", "proceed", "proceeding", "move", "moving", "continue",
            "continuing", "step", "stepping", "travel", "stroll", "wander"} | W.BARE_HEADS
# verbs that open a clause even without "and" or a full stop before them ("turn right walk towards the window")
RUN_ON_VERBS = {"turn", "walk", "go", "head", "take", "make", "stop", "wait", "exit", "enter", "continue", "proceed",
                "leave", "climb", "descend", "pass", "follow", "cross", "move", "keep", "halt", "veer", "bear"}
# nouns after a determiner that are not landmarks ("the second floor", "the wooden floor")
NON_LANDMARK_NOUNS = {"floor", "floors", "level", "levels", "story", "storey", "ceiling", "ground", "tile", "tiles",
                      "flooring", "way", "direction", "intersection", "junction", "path", "spot", "point", "place",
                      "location", "position", "meter", "meters", "metre", "metres", "feet", "inch", "inches",
                      "distance", "time", "view", "sight", "start", "beginning", "bend", "hallway", "step", "steps",
                      "stairstep", "stairsteps", "pathway", "sidewalk", "trail", "line", "lines", "carpeting",
                      "wood", "hardwood", "linoleum", "marble", "stone", "grass", "gravel", "concrete", "middle",
                      "paces", "pace", "yards", "strides", "stride", "metres"}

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
front back glass sliding floor floors ceiling stairs level levels leading leads lead colored coloured without
whole entire full please finally quickly slowly carefully really too than if its their my them turned walked entered
exited went came kept something anything everything ninety forty five hundred left-hand right-hand lefthand righthand
using looking off either against upwards downwards made visible staying parallel clockwise counterclockwise
diagonally adjacent even underneath leftmost rightmost finish located placed sitting hanging seen shown indoors
indoor upright nearby halfway midway closer locked stands stoop burst pants diving works loves cases
fairly quite somewhere shortly roughly approximately nearly dead toned hued eventually alright
""".split())
# the v2 speaker's single-word attributes are modifiers too, where the parser has no other use for the word
ADJECTIVES = ADJECTIVES | frozenset(
    w for w in W.ATTRIBUTES if " " not in w and (w,) not in _PHRASES and not (
        w in _FUNCTION_WORDS or w in _DET or w in _TURN_FILLER or w in _CTX_WORDS or w in _MOVE_VERBS
        or w in STOP_WORDS or w in NON_LANDMARK_NOUNS or w in PART_WORDS or w in _STRAIGHT or w in _SLIGHT))
_FUNCTION_WORDS |= W.FILLERS | {"maybe"}
_KNOWN = (_FUNCTION_WORDS | {w for p in _PHRASES for w in p} | set(STOP_WORDS) | set(_MOVE_VERBS) | set(_CTX_WORDS)
          | set(_DET) | set(PART_WORDS) | set(QUANTITY_WORDS) | NON_LANDMARK_NOUNS | set(RUN_ON_VERBS) | ADJECTIVES)


def lexicon() -> dict[str, dict[str, int]]:
    """The landmark vocabulary: {"room" | "object" | "colour": {surface form: category index}} (every form parses)."""
    out: dict[str, dict[str, int]] = {"room": {}, "object": {}, "colour": {}}
    for p, (kind, v) in _PHRASES.items():
        key = {"room": "room", "obj": "object", "colour": "colour"}.get(kind)
        if key:
            out[key][" ".join(p)] = v
    return out
