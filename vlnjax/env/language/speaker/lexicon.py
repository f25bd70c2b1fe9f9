"""v2's lexicon: words with their synonyms (most common first), inflection, numbers, rooms, colours, verbs.

Every synonym list is ordered by how often people say it: ``Voice.pick`` draws from it with Zipf weights
(rank r weighs ``1 / r ** s``), which gives the instructions a long tail of rare words as human annotators'
have. Object words (nouns per class and room, materials, styles, painting subjects) are in ``objects``.

Grounding (what each word rests on): colour words name the object's ``obj_colour`` (shades map back to it);
room words name the room's category (``room_type``); size words the object's radius relative to its class
(``house.OBJECT_SHAPE``) or the room's area; left / right, past, between, towards, ... the geometry of the path
(``plan``). Words with no counterpart in the house (a chair's material, a painting's subject, a room's
flooring) are drawn once per object / room from a hash of its position (``scene``), so every instruction that
mentions it says the same.
"""

from __future__ import annotations

import re

from vlnjax.env import constants as C

# ----------------------------------------------------------------------------- inflection

_VOWELS = "aeiou"
_AN_EXCEPT = ("uni", "use", "one", "eur")  # "a unit", "a used", "a one", "a european"


def article(phrase: str) -> str:
    """'a' or 'an' for a noun phrase."""
    w = phrase.split()[0].lower()
    if w[0] in _VOWELS and not w.startswith(_AN_EXCEPT):
        return "an"
    return "a"


def with_article(phrase: str) -> str:
    return f"{article(phrase)} {phrase}"


_ING = {"be": "being", "see": "seeing", "lie": "lying", "flee": "fleeing", "veer": "veering"}
_NO_DOUBLE = {"enter", "exit", "visit", "open", "travel", "wander", "walk", "turn", "head", "look", "pass",
              "cross", "reach", "keep", "wait", "halt", "go", "follow", "continue", "make", "take", "move", "proceed",
              "leave", "bear", "veer", "climb", "stand", "rotate", "pivot", "spin", "face", "pause", "circle",
              "navigate", "advance", "stroll", "amble", "approach", "arrive", "come", "get", "find", "hang", "pull",
              "swing", "loop", "curve", "round", "skirt", "hug", "trace", "track", "wind", "weave"}
_DOUBLE = {"stop", "step", "get", "spin", "swing", "hug", "run", "jog", "put", "sit", "begin", "plan", "cut"}


def ing(verb: str) -> str:
    """Gerund of the first word of a (phrasal) verb: 'walk past' -> 'walking past', 'stop' -> 'stopping'."""
    head, _, rest = verb.partition(" ")
    if head in _ING:
        g = _ING[head]
    elif head in _DOUBLE:
        g = head + head[-1] + "ing"
    elif head.endswith("ie"):
        g = head[:-2] + "ying"
    elif head.endswith("e") and not head.endswith(("ee", "ye", "oe")):
        g = head[:-1] + "ing"
    else:
        g = head + "ing"
    return f"{g} {rest}" if rest else g


_PARTICIPLE = {"go": "gone", "make": "made", "take": "taken", "come": "come", "see": "seen", "get": "gotten",
               "find": "found", "spin": "spun", "swing": "swung", "wind": "wound", "run": "run", "stand": "stood",
               "begin": "begun", "keep": "kept", "cut": "cut", "leave": "walked out of", "hit": "hit",
               "put": "put"}


def participle(verb: str) -> str:
    """Past participle of the first word: 'pass' -> 'passed', 'go through' -> 'gone through'."""
    head, _, rest = verb.partition(" ")
    if head in _PARTICIPLE:
        p = _PARTICIPLE[head]
    elif head in _DOUBLE:
        p = head + head[-1] + "ed"
    elif head.endswith("e"):
        p = head + "d"
    elif re.search(r"[^aeiou]y$", head):
        p = head[:-1] + "ied"
    else:
        p = head + "ed"
    return f"{p} {rest}" if rest else p


_PLURAL = {"shelf": "shelves", "bookshelf": "bookshelves", "cactus": "cacti", "person": "people", "man": "men",
           "woman": "women", "child": "children", "tv": "tvs", "leaf": "leaves", "sofa": "sofas", "piano": "pianos",
           "photo": "photos", "stereo": "stereos", "radio": "radios"}


def plural(noun: str) -> str:
    """Plural of a noun phrase's head: 'coffee table' -> 'coffee tables', 'chest of drawers' -> 'chests of drawers'."""
    if " of " in noun:
        head, _, tail = noun.partition(" of ")
        return f"{plural(head)} of {tail}"
    *head, last = noun.split()
    if last in _PLURAL:
        p = _PLURAL[last]
    elif last.endswith(("s", "x", "z", "ch", "sh")):
        p = last + "es"
    elif re.search(r"[^aeiou]y$", last):
        p = last[:-1] + "ies"
    else:
        p = last + "s"
    return " ".join(head + [p])


NUMBER_WORDS = ("zero", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten", "eleven",
                "twelve", "thirteen", "fourteen", "fifteen", "sixteen", "seventeen", "eighteen", "nineteen", "twenty",
                "twenty one", "twenty two", "twenty three", "twenty four", "twenty five", "twenty six",
                "twenty seven", "twenty eight", "twenty nine", "thirty")
ORDINALS = ("zeroth", "first", "second", "third", "fourth", "fifth", "sixth", "seventh", "eighth", "ninth", "tenth")


def number(n: int) -> str:
    return NUMBER_WORDS[n] if 0 <= n < len(NUMBER_WORDS) else str(n)


# ----------------------------------------------------------------------------- rooms

# Generic names per category, most common first (any instance may be called any of these).
ROOM_NAMES: dict[str, tuple[str, ...]] = {
    "bathroom": ("bathroom", "restroom", "washroom", "powder room", "lavatory", "water closet", "bath room",
                 "toilet room", "loo", "wash room", "comfort room", "bathing room"),
    "bedroom": ("bedroom", "bed room", "sleeping area", "sleeping quarters", "bedchamber", "sleeping space",
                "resting room", "dormitory", "bed chamber", "boudoir"),
    "dining room": ("dining room", "dining area", "eating area", "dining space", "breakfast room", "dinner room",
                    "eating room", "dining section", "meal area"),
    "hallway": ("hallway", "hall", "corridor", "hall way", "passageway", "passage", "walkway", "gallery",
                "hallway area", "corridor space", "thoroughfare", "connecting hall"),
    "kitchen": ("kitchen", "kitchen area", "cooking area", "galley", "kitchenette", "cookery", "kitchen space",
                "cooking space", "scullery"),
    "living room": ("living room", "lounge", "family room", "sitting room", "living area", "den", "great room",
                    "front room", "parlor", "parlour", "drawing room"),
    "lobby": ("lobby", "foyer", "entryway", "entrance hall", "vestibule", "front hall",
              "reception area", "atrium", "mudroom"),
    "office": ("office", "study", "home office", "workroom", "study room", "office area", "work room",
               "computer room", "office space", "study area", "work area", "office room", "office den"),
    "outdoors": ("patio", "outside", "outdoor area", "terrace", "deck", "outdoor space", "open air", "grounds",
                 "exterior", "outdoor seating area"),
    "stairs": ("stairs", "staircase", "stairway", "stairwell", "stair landing", "landing", "stair case",
               "stair well", "set of stairs", "stair area"),
    "other room": ("room", "spare room", "side room", "extra room", "other room"),
}
# A name one instance keeps (drawn once per room from its hash; weights in the second field). "" = none.
ROOM_KINDS: dict[str, tuple[tuple[str, float], ...]] = {
    "bedroom": (("", 3.0), ("guest bedroom", 1.0), ("guest room", 1.0), ("spare bedroom", 0.6),
                ("kids room", 0.4), ("nursery", 0.25), ("childrens bedroom", 0.2), ("teen bedroom", 0.1),
                ("guest suite", 0.2), ("kids bedroom", 0.2), ("boys room", 0.15), ("girls room", 0.15),
                ("junior suite", 0.1), ("bunk room", 0.1), ("sleeping room", 0.1)),
    "bathroom": (("", 4.0), ("guest bathroom", 0.6), ("half bath", 0.3), ("shower room", 0.3), ("ensuite", 0.2),
                 ("en suite bathroom", 0.2), ("wet room", 0.1), ("guest bath", 0.2), ("full bathroom", 0.2)),
    "outdoors": (("patio", 2.0), ("garden", 1.5), ("backyard", 1.0), ("yard", 1.0), ("courtyard", 0.6),
                 ("porch", 0.6), ("veranda", 0.3), ("lawn", 0.3), ("terrace", 0.3), ("balcony", 0.3),
                 ("front yard", 0.3), ("back patio", 0.3), ("rear garden", 0.2), ("side yard", 0.2), ("lanai", 0.1),
                 ("outdoor patio", 0.2), ("garden patio", 0.2), ("sun deck", 0.1), ("back porch", 0.2)),
    "kitchen": (("", 5.0), ("galley kitchen", 0.3), ("eat in kitchen", 0.3), ("open kitchen", 0.3),
                ("country kitchen", 0.2), ("chef kitchen", 0.1)),
    "living room": (("", 5.0), ("tv room", 0.4), ("sun lounge", 0.2), ("family lounge", 0.2), ("reading nook", 0.1),
                    ("rec room", 0.2), ("media lounge", 0.1)),
    "dining room": (("", 5.0), ("formal dining room", 0.4), ("breakfast nook", 0.3), ("dining hall", 0.2),
                    ("supper room", 0.1)),
    "lobby": (("", 5.0), ("entry hall", 0.4), ("front entrance", 0.3), ("reception", 0.2), ("mud room", 0.2),
              ("porch entry", 0.1), ("arrival hall", 0.1)),
    "stairs": (("", 5.0), ("spiral staircase", 0.3), ("stair hall", 0.3), ("staircase landing", 0.3),
               ("flight of stairs", 0.3), ("back stairs", 0.2)),
    "hallway": (("", 6.0), ("main hallway", 0.4), ("central corridor", 0.3), ("hall corridor", 0.1)),
    "other room": (("laundry room", 1.0), ("storage room", 1.0), ("utility room", 1.0), ("spare room", 1.0),
                   ("box room", 0.2), ("hobby room", 0.2), ("art studio", 0.15), ("attic room", 0.1),
                   ("coat room", 0.15), ("boiler room", 0.1), ("trophy room", 0.1),
                   ("game room", 0.6), ("playroom", 0.5), ("sunroom", 0.4), ("craft room", 0.3),
                   ("music room", 0.3), ("workshop", 0.3), ("library", 0.3), ("gym", 0.3), ("pantry", 0.2),
                   ("closet", 0.2), ("media room", 0.2), ("sewing room", 0.15), ("exercise room", 0.15),
                   ("billiard room", 0.1), ("wine cellar", 0.1)),
    "office": (("", 3.0), ("reading room", 0.3), ("computer room", 0.2), ("studio", 0.2), ("writing room", 0.1),
               ("home study", 0.2), ("work space", 0.1)),
}
# The largest bedroom of a house may be called the master bedroom (grounded: it is the largest).
MASTER_BEDROOM = ("master bedroom", "main bedroom", "master suite", "master")
ROOM_SIZE = {"small": ("small", "little", "tiny", "compact", "cramped", "smallish", "modest"),
             "large": ("large", "big", "huge", "spacious", "enormous", "massive", "roomy", "vast", "sizable")}
OBJECT_SIZE = {"small": ("small", "little", "smallish", "compact", "petite", "miniature", "dainty"),
               "large": ("large", "big", "oversized", "sizable", "hefty", "bulky", "wide", "giant")}
# Flooring / feel per room (consistent per room instance, not rendered). With appearance v2 houses, whose floors
# are rendered, only the feel words (``FLOOR_ONLY`` excluded) are said; the floor itself is described as it is.
FLOOR_ONLY = ("tiled", "marble", "carpeted", "wooden floored", "wooden", "paved", "grassy", "stone")
FLOORING: dict[str, tuple[str, ...]] = {
    "bathroom": ("tiled", "marble", "bright"),
    "kitchen": ("tiled", "modern", "bright", "open"),
    "hallway": ("carpeted", "wooden floored", "tiled", "dim", "bright"),
    "living room": ("carpeted", "cozy", "bright", "sunny", "open"),
    "bedroom": ("carpeted", "cozy", "quiet", "bright"),
    "dining room": ("formal", "elegant", "bright"),
    "lobby": ("marble", "tiled", "grand", "bright"),
    "office": ("quiet", "carpeted", "cluttered", "tidy"),
    "stairs": ("carpeted", "wooden", "spiral", "steep", "winding"),
    "outdoors": ("paved", "sunny", "open", "grassy", "stone"),
    "other room": ("dim", "bright", "empty", "cluttered", "quiet"),
}

# ----------------------------------------------------------------------------- colours

# The category's words first, then shades that still read as that category (a grounded colour word).
COLOUR_NAMES: dict[str, tuple[str, ...]] = {
    "red": ("red", "dark red", "bright red", "crimson", "maroon", "burgundy", "scarlet", "cherry red", "wine red",
            "rust red", "ruby"),
    "blue": ("blue", "dark blue", "light blue", "navy", "navy blue", "royal blue", "sky blue", "baby blue", "cobalt",
             "turquoise", "teal", "powder blue", "aqua"),
    "green": ("green", "dark green", "light green", "olive", "olive green", "lime green", "forest green", "mint green",
              "emerald", "sage", "sage green", "pale green"),
    "white": ("white", "off white", "cream", "ivory", "bright white", "snow white", "pearl"),
    "black": ("black", "dark", "jet black", "charcoal", "ebony", "pitch black"),
    "brown": ("brown", "dark brown", "light brown", "tan", "beige", "chocolate", "chestnut", "caramel", "khaki",
              "sandy brown", "cocoa"),
    "yellow": ("yellow", "bright yellow", "golden", "gold", "mustard", "mustard yellow", "lemon yellow", "pale yellow",
               "butter yellow", "amber"),
    "gray": ("gray", "grey", "light gray", "dark gray", "silver", "slate", "slate gray", "ash gray", "gunmetal",
             "steel gray", "light grey", "dark grey", "pewter"),
}
# shade word -> colour category (the test and the reverse index use it)
COLOUR_OF_WORD: dict[str, str] = {}
for _c, _forms in COLOUR_NAMES.items():
    for _f in _forms:
        COLOUR_OF_WORD.setdefault(_f.split()[-1], _c)
for _c in C.COLOURS:
    COLOUR_OF_WORD[_c] = _c
COLOUR_OF_WORD.pop("dark", None)  # "dark" alone also modifies other colours ("dark blue")
COLOUR_OF_WORD["grey"] = "gray"

# ----------------------------------------------------------------------------- verbs and function words

MOVE = ("walk", "go", "head", "proceed", "move", "continue", "make your way", "travel", "step", "keep going", "keep walking",
        "carry on", "advance", "stroll", "go on", "walk on", "venture", "wander", "amble", "press on", "push on",
        "march", "stride", "trek", "saunter", "meander", "mosey", "trot", "shuffle", "tread", "roam", "hike",
        "journey", "progress", "go ahead", "move ahead", "walk ahead", "head on", "keep moving", "keep heading",
        "continue walking", "continue moving", "keep on walking", "make tracks", "get going")
ENTER = ("enter", "go into", "walk into", "step into", "head into", "go inside", "move into", "come into", "proceed into",
         "walk inside", "duck into", "pass into", "make your way into", "get into", "step inside", "go on into",
         "walk on into", "stroll into", "wander into", "slip into", "pop into", "head inside", "proceed inside",
         "venture into", "turn into", "cut into", "swing into")
EXIT = ("exit", "leave", "walk out of", "go out of", "step out of", "get out of", "head out of", "come out of",
        "make your way out of", "move out of", "depart", "walk out from", "head out from",
        "emerge from", "pass out of", "go out from", "back out of", "slip out of", "walk away from", "move away from")
PASS = ("walk past", "go past", "pass", "pass by", "walk by", "go by", "move past", "head past", "continue past",
        "walk beside", "skirt", "walk alongside", "stroll past", "continue by", "move by", "head by", "keep past",
        "travel past", "wander past", "slip past", "walk on by", "sweep past", "go beyond", "walk beyond")
CROSS = ("cross", "walk across", "go across", "walk through", "go through", "pass through", "move through",
         "head through", "cut through", "traverse", "make your way through", "cut across", "walk the length of",
         "go the length of", "navigate through", "proceed through", "journey through", "stroll through",
         "wander through", "pass across", "hurry through", "weave through", "thread through", "travel through",
         "proceed across", "move across", "head across")
FOLLOW = ("follow", "walk down", "go down", "head down", "walk along", "go along", "continue down", "proceed down",
          "move down", "make your way down", "travel down", "continue along", "follow along", "head along",
          "continue through", "travel along", "proceed along", "move along", "stroll down", "stride down",
          "wander down", "walk the length of", "keep following", "go the length of", "trace", "track along",
          "walk straight down", "head straight down", "go straight down", "continue straight down")
TOWARD = ("towards", "toward", "to", "up to", "over to", "in the direction of", "straight to")
STOP = ("stop", "wait", "halt", "stand", "pause", "come to a stop", "remain", "stay", "park yourself",
        "come to a halt", "finish", "end", "freeze", "stay put", "hold your position",
        "stand still", "come to rest", "wait patiently", "remain standing", "pull up", "rest", "linger", "stop walking",
        "cease walking", "end up", "finish up", "conclude", "stand and wait", "stop and wait")
STOP_ALONE = ("stop", "wait", "halt", "pause", "come to a stop", "come to a halt", "freeze", "stay put", "stand still",
              "stop walking", "stop and wait", "stand and wait", "wait patiently", "finish", "cease walking")
STOP_TAIL = ("and wait there", "and wait", "and stop", "and stop there", "and stay there", "and wait for further instructions",
             "and you are done", "and you're done", "and you have arrived", "and that's it", "and stand there",
             "and remain there", "and you will be at your destination", "and you have reached the goal")
DONE = ("You are done.", "That is your destination.", "You have arrived.", "You're there.", "This is the goal.",
        "You have reached your destination.", "That's it.", "Your goal is there.", "That is where you stop.",
        "Done.", "This is your stopping point.", "Mission accomplished.")
ARRIVE = ("reach", "get to", "arrive at", "come to", "hit", "come upon", "find", "approach", "are at", "near",
          "draw level with", "come up to", "get close to", "come alongside", "are next to", "are beside", "meet",
          "run into", "bump into", "encounter", "happen upon", "are level with")
SEE = ("see", "notice", "spot", "find", "pass", "come across", "encounter", "observe", "walk by", "catch sight of",
       "glimpse", "discover", "behold", "view", "make out", "detect", "pass by", "come upon", "catch a glimpse of",
       "walk past", "go past", "get a view of", "stumble upon", "note", "spy", "witness", "look at")
THERE_IS = ("there is", "there's", "you will see", "you should see", "you'll see", "you'll pass", "you will pass",
            "keep an eye out for", "look out for", "watch for", "be on the lookout for", "you can't miss",
            "make note of", "pay attention to", "notice", "take note of", "you will walk by", "you'll go by",
            "you will notice", "you should notice", "you can see", "you may notice", "look for", "you'll find")
DIRECTLY = ("straight", "forward", "ahead", "straight ahead", "directly", "onward", "forwards", "onwards",
            "dead ahead", "straight on")
SLIGHTLY = ("slightly", "a little", "a bit", "a little bit", "softly", "gently", "just slightly", "somewhat",
            "a touch", "marginally")
SHARP = ("sharp", "hard", "tight", "full", "quick", "complete", "ninety degree", "decisive", "proper", "clean",
         "clear", "definite", "abrupt")
NOW = ("now", "next", "then", "from there", "after that", "at this point", "here", "once there", "from here",
       "afterwards", "after this", "at that point", "subsequently", "thereafter", "next up", "following that",
       "just after that", "once you are there", "following this", "moving on",
       "after doing that", "having done that", "when done", "when you are done", "soon after", "shortly after that",
       "immediately after", "directly after that", "at this stage", "okay", "great", "good", "perfect", "alright")
FINALLY = ("finally", "then", "lastly", "and", "at last", "in the end", "eventually", "ultimately", "to finish")
OPENERS = ("", "", "", "", "okay", "ok", "alright", "so", "first", "first of all", "to start", "please", "well",
           "to get started", "for starters", "let's begin", "here we go", "go ahead", "step one", "hi", "hello",
           "ready", "now then", "at once", "as a first step", "to begin with", "off you go", "listen", "alrighty",
           "start by", "begin by", "to begin", "from your position", "from where you are", "from where you stand",
           "from the start", "initially", "straight away")
THEN = (", then", " and", " and then", ",", ", and then", ", and", " then", ". Then", ". Next,", ". After that,",
        ". From there,", ". Now", ". Once there,", ". Afterward,", ". Subsequently,", " and immediately", ", next",
        ". Continue and", ". Now,", ". From here,", ". At this point,")
MANNER = ("slowly", "carefully", "quickly", "calmly", "briskly", "casually", "quietly", "steadily", "cautiously",
          "leisurely", "gradually", "immediately", "promptly", "swiftly", "gently", "directly", "smoothly",
          "confidently", "purposefully", "at a normal pace", "without stopping", "at a steady pace", "unhurriedly",
          "deliberately", "attentively", "easily", "lightly", "softly", "patiently", "carefully and slowly")
HEDGE = ("you should", "you will want to", "make sure to", "be sure to", "try to", "go ahead and", "you need to",
         "you will need to", "you have to", "you must", "you want to", "you'll want to", "you can", "you are going to",
         "you're going to", "now you will", "you will", "you'll", "i want you to", "i need you to", "we need to")
FEW = ("a few", "a couple of", "several", "some", "two or three", "three or four", "a handful of", "a couple more",
       "a few more", "just a few", "only a few")
SHORT = ("a short distance", "a little way", "a bit", "a few steps", "a short way", "a little further", "a tad",
         "just a little", "a touch further", "a step or two", "one step")
LONG = ("all the way", "to the end", "all the way to the end", "to the very end", "as far as it goes", "to its end",
        "the whole way down", "until it ends", "until the end", "to the far end", "through to the end",
        "as far as you can", "almost to the end", "nearly to the end")
END_WORDS = ("end", "far end", "very end", "back", "end part", "farthest end", "opposite end", "last part",
             "extreme end", "tail end", "furthest end", "terminus", "dead end", "final stretch")
MIDDLE = ("middle", "center", "centre", "heart", "midpoint", "central part", "dead center", "very middle", "centre point")
NEAR = ("next to", "near", "by", "beside", "close to", "alongside", "just by", "adjacent to",
        "nearby", "in the vicinity of", "within reach of", "just next to")
FRONT = ("in front of", "before", "facing", "just in front of", "directly in front of", "opposite",
         "across from", "facing toward", "straight in front of")
SIDE_WORDS = {"left": ("left", "left hand side", "left side", "lefthand side", "left hand"),
              "right": ("right", "right hand side", "right side", "righthand side", "right hand")}
BEHIND = ("behind you", "at your back", "to your back", "behind your back", "at your rear")
DOOR_WORDS = ("door", "doorway", "opening", "entrance", "entry", "archway", "door frame", "threshold", "doorframe",
              "portal", "entry way", "passage way")
# A doorway's look (consistent per door, not rendered: every door is an opening in the wall).
DOOR_KINDS = (("", 6.0), ("wooden", 0.5), ("open", 0.6), ("glass", 0.3), ("sliding", 0.3), ("double", 0.3),
              ("arched", 0.3), ("french", 0.15), ("pocket", 0.1), ("barn style", 0.1), ("swinging", 0.1),
              ("paneled", 0.15), ("dutch", 0.05), ("louvered", 0.05),
              ("carved", 0.05), ("heavy", 0.1), ("frosted glass", 0.05))
# Room surfaces (consistent per room, not rendered; with appearance v2 only those on the ceiling and lights, the first
# ``ROOM_FEATURES_CEILING`` ones below are about walls and floors).
ROOM_FEATURES_CEILING = ("with a high ceiling", "with a low ceiling", "with crown molding", "with exposed beams",
                         "with a vaulted ceiling", "with a slanted ceiling", "with skylights", "with recessed spotlights",
                         "with track lighting", "with a coffered ceiling")
ROOM_FEATURES = ROOM_FEATURES_CEILING + (
    "with wood paneling", "with wallpaper", "with a tiled floor", "with hardwood floors", "with wainscoting",
    "with carpeting", "with a wooden floor", "with a stone floor", "with parquet floors", "with a checkered floor",
    "with a brick wall", "with exposed brick", "with floral wallpaper", "with a linoleum floor")
# Appearance v2 (rendered, so grounded): how a room's walls and floor are said (constants.WALL_COLOURS, WALL_PATTERNS,
# FLOOR_MATERIALS of the appearance commit). A wall colour is always said with "walls" / "painted" ("lavender" is
# also a plant), a carpet as "carpeting" / "carpeted" ("carpet" is also a rug).
WALL_FORMS = ("with {c} walls", "with the {c} walls", "painted {c}", "with walls painted {c}", "with {c} colored walls")
WALL_PATTERN_FORMS = {"striped": ("with striped walls", "with stripes on the walls", "with striped wallpaper"),
                      "panelled": ("with paneled walls", "with wood paneling", "with wainscoting",
                                   "with panelled walls")}
FLOOR_FORMS = {"oak": "an oak floor", "walnut": "a dark wood floor", "light tile": "light tiles on the floor",
               "dark tile": "a dark tiled floor", "gray carpet": "gray carpeting", "blue carpet": "blue carpeting",
               "beige carpet": "beige carpeting", "terracotta tile": "a terracotta tiled floor",
               "concrete": "a concrete floor", "marble": "a marble floor"}
AROUND = ("turn around", "turn back", "turn all the way around", "turn around completely", "do a u turn",
          "make a u turn", "spin around", "face the other way", "reverse direction", "turn to face the other way",
          "do an about face", "turn a hundred and eighty degrees", "double back", "head back the way you came")
GOAL = ("destination", "goal", "target", "stopping point", "final spot", "end point", "final destination",
        "finishing point", "final position", "end goal", "objective", "stopping place", "resting point")
YOU_ARE = ("you are", "you're", "you will be", "you'll be", "you should be", "you will find yourself",
           "you should find yourself", "you'll end up", "you will end up", "you ought to be", "you should now be")
ADJ_NICE = ("nice", "beautiful", "lovely", "pretty", "fancy", "elegant", "cute", "stylish", "gorgeous", "attractive",
            "handsome", "charming", "striking", "unusual", "interesting", "distinctive", "simple", "plain",
            "classy", "sturdy", "comfortable", "comfy", "cozy", "shiny", "worn", "elaborate", "decorative",
            "ornate", "neat", "tidy", "clean", "dusty", "faded", "gleaming", "spotless", "wonderful", "lovely looking",
            "impressive", "eye catching", "noticeable", "prominent", "fine", "exquisite", "quirky", "odd", "strange",
            "funny looking", "awesome", "cool", "neat looking", "solid", "heavy", "flimsy", "expensive",
            "inviting", "welcoming", "well worn", "brand new", "adorable", "magnificent", "splendid", "homely",
            "sophisticated", "tasteful", "understated", "bold", "vibrant", "muted", "textured", "glossy", "matte")


def all_phrases():
    """Every phrase table above (for the vocabulary tests)."""
    out = []
    for name, v in globals().items():
        if name.isupper() and isinstance(v, tuple):
            out.extend(x if isinstance(x, str) else x[0] for x in v)
        elif name.isupper() and isinstance(v, dict):
            for forms in v.values():
                out.extend(x if isinstance(x, str) else x[0] for x in forms)
    return out
