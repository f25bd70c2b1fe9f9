"""Token rewrites before chunking: multi-word expressions become the canonical tokens the chunker reads, and words
that describe no step of the route are dropped. The expressions are the v2 grammar speaker's (read from its tables,
``speaker.lexicon``) and their ordinary-English equivalents in R2R-style text:

- stop verbs ("come to a stop", "stay put", "hold your position", "come to rest" -> "stop"; "stay" / "rest" / "end"
  / "finish" / "linger" ... only where they open a clause and are not "the end of" / "stay left");
- the goal described instead of a stop ("your destination is next to ...", "you are at your goal when you are by
  ..." -> "stop next to ...", "stop by ...");
- turning around ("do a u turn", "face the other way", "double back" -> "turn around"), turn verbs ("rotate",
  "pivot", "swivel" + a side -> "turn"; "lean", "edge", "angle", "drift" + a side -> "bear", the slight turn),
  "leftwards" / "clockwise" -> left / right, "turn to face" / "turn your body to the" -> "turn";
- phrasal motion verbs ("make your way", "carry on", "back out of", "emerge from"), "you will notice" / "keep an eye
  out for" -> "there is", "until you come up to / draw level with" -> "until you reach";
- connectives that would read as moves ("From where you stand, ...", "moving on", "to finish",
  "without stopping") dropped or made a clause break ("then");
- sentences that are no step: where the agent starts ("You are standing next to the sofa.", "With the piano behind
  you, ..."), and what not to do ("If you reach the piano, you have gone too far.", "Do not go as far as ...").
"""

from __future__ import annotations

from vlnjax.env.language.speaker import lexicon as SL

_SIDES = {"left", "right"}
_PUNCT_END = {".", "!", "?", ";"}


def _t(phrase: str) -> tuple[str, ...]:
    return tuple(phrase.split())


def _table() -> dict[tuple[str, ...], tuple[str, ...]]:
    rep: dict[tuple[str, ...], tuple[str, ...]] = {}
    for p in SL.STOP + SL.STOP_ALONE:
        if " " in p:
            rep[_t(p)] = ("stop",)
    for p in SL.AROUND:
        rep[_t(p)] = ("turn", "around")
    for p in ("make your way", "make tracks", "get going"):
        rep[_t(p)] = ("walk",)
    for p in ("carry on", "press on", "push on", "keep on"):
        rep[_t(p)] = ("continue",)
    for p in ("back out of", "walk away from", "move away from", "emerge from"):
        rep[_t(p)] = ("walk", "out", "of")
    for p in ("walk the length of", "go the length of"):
        rep[_t(p)] = ("walk", "along")
    for p in ("at a normal pace", "at a steady pace", "without stopping", "what looks like",
              "what appears to be", "what seems to be", "something like"):
        rep[_t(p)] = ()
    for p in SL.THERE_IS:
        if p not in ("there is", "there's"):
            rep[_t(p)] = ("there", "is")
    for v in SL.SEE:  # "you will notice a piano on your left": an aside about a landmark passed
        for y in ("you will", "you'll", "you should", "you may", "you might", "you can", "you"):
            rep.setdefault(_t(f"{y} {v}"), ("there", "is"))
    for p in ("catch sight of", "catch a glimpse of", "get a view of", "come across", "stumble upon", "make out"):
        rep[_t(p)] = ("see",)
    for p in SL.NOW + SL.FINALLY:  # connectives with a verb or a place word in them: a clause break
        if " " in p or p in ("afterwards", "subsequently", "thereafter", "lastly"):
            rep.setdefault(_t(p), ("then",))
    rep[("afterward",)] = ("then",)
    for g in SL.GOAL:  # the goal described instead of a stop
        rep[_t(f"your {g} is")] = ("stop",)
        rep[_t(f"your {g} will be")] = ("stop",)
        for y in SL.YOU_ARE:
            rep[_t(f"{y} at your {g} when you are")] = ("stop",)
    for y in SL.YOU_ARE:
        for w in ("once", "when"):
            rep[_t(f"{y} done {w} you are")] = ("stop",)
    for p in ("in the vicinity of", "within reach of", "a short way from", "not far from", "fairly close to",
              "quite near", "pretty close to", "somewhere near", "level with", "in line with", "flush with",
              "at the side of", "immediately next to", "directly beside", "very close to", "just next to", "just by",
              "up against"):
        rep[_t(p)] = ("near",)  # the speaker's goal relations (its "next to" / "near" words), read as "near"
    rep[_t("in the direction of")] = ("towards",)
    for a, b in (("turn to face", "turn"), ("turn your body", "turn"), ("make a quarter turn", "turn"),
                 ("turn half", "bear"), ("turn diagonally", "bear"), ("move diagonally", "bear"),
                 ("turn sharply", "turn"), ("make a hairpin", "make a"), ("double back", "turn around")):
        rep.setdefault(_t(a), _t(b))
    return rep


_REPLACE = _table()
_MAX = max(len(k) for k in _REPLACE)
# after "you" ("until you draw level with the sofa"): an arrival, read as "reach"
_ARRIVE = {_t(p): ("reach",) for p in SL.ARRIVE if " " in p}
_ARRIVE_MAX = max(len(k) for k in _ARRIVE)
_TURN_LIKE = {"rotate", "pivot", "swivel", "twist", "spin", "bank", "face", "rotating", "pivoting", "swivelling",
              "twisting", "spinning"}
_SLIGHT_LIKE = {"edge", "shift", "lean", "bend", "fork", "angle", "drift", "curve"}
_SIDE_WORDS = {"left": "left", "right": "right", "leftwards": "left", "leftward": "left", "rightwards": "right",
               "rightward": "right", "lefthand": "left", "righthand": "right"}
_CLOCK = {"clockwise": "right", "counterclockwise": "left", "anticlockwise": "left"}
_GAP = {"to", "the", "your", "a", "little", "bit", "slightly", "another", "sharply"}
# single stop verbs that are other words elsewhere ("the end of", "stay left", "the rest of the way")
_SOFT_STOPS = {"stay", "rest", "end", "finish", "conclude", "freeze", "linger", "lingering", "staying", "resting"}
_NOT_AFTER_SOFT = {"of", "left", "right", "straight", "forward", "ahead", "on", "along", "to", "the", "a", "up",
                   "going", "walking", "moving", "heading"}
_CLAUSE_OPEN = {"and", "then", "finally", "lastly", "now", "eventually", "ultimately", "please", "just", "simply",
                "to", "should", "will", "'ll", "must", "can", "you", "immediately", "quickly", "slowly", "carefully"}
_CLAUSE_OPEN |= {m for m in SL.MANNER if " " not in m}
_START = ({_t(p) for p in SL.OPENERS if " " in p} | {("straight", "away")})
_BEHIND = [_t(p) for p in SL.BEHIND] + [("in", "front", "of", "you")]
_START_DESC = [("you", "are"), ("you're",), ("you", "start"), ("you", "should", "be"), ("starting",), ("begin",),
               ("facing",), ("you", "begin")]


def _is_punct(t: str) -> bool:
    return not t[0].isalnum() and t not in ("'ll",)


def _replace(tokens: list[str]) -> list[str]:
    out: list[str] = []
    i, n = 0, len(tokens)
    while i < n:
        for m in range(min(_MAX, n - i), 0, -1):
            rep = _REPLACE.get(tuple(tokens[i: i + m]))
            if rep is not None:
                out.extend(rep)
                i += m
                break
        else:
            if out and out[-1] == "you":
                hit = next(((m, _ARRIVE[tuple(tokens[i: i + m])]) for m in range(min(_ARRIVE_MAX, n - i), 1, -1)
                            if tuple(tokens[i: i + m]) in _ARRIVE), None)
                if hit:
                    out.extend(hit[1])
                    i += hit[0]
                    continue
            out.append(tokens[i])
            i += 1
    return out


def _turns(tokens: list[str]) -> list[str]:
    """Turn verbs and side words in the chunker's forms (see the module doc)."""
    out = [_SIDE_WORDS.get(t, t) for t in tokens]
    for i, t in enumerate(out):
        if t in _CLOCK and i and (out[i - 1] in _TURN_LIKE or out[i - 1] in ("turn", "turning", "go", "move")):
            out[i] = _CLOCK[t]
    for i, t in enumerate(out):
        if t in _TURN_LIKE or t in _SLIGHT_LIKE:
            j = i + 1
            while j < len(out) and j - i <= 4 and out[j] in _GAP:
                j += 1
            if j < len(out) and out[j] in _SIDES:
                out[i] = "turn" if t in _TURN_LIKE else "bear"
    # "take another left": another is no determiner of a noun here
    return [t for k, t in enumerate(out) if not (t == "another" and k + 1 < len(out) and out[k + 1] in _SIDES)]


_PLACED = [("that", "sits"), ("which", "sits"), ("that", "is"), ("which", "is"), ("located",), ("positioned",),
           ("standing",), ("sitting",), ("placed",)]


def _placed(tokens: list[str]) -> list[str]:
    """'past the sofa that sits / which is / located / standing on your left' -> 'past the sofa on your left' (the
    verb would end the phrase, and "standing" is a stop word)."""
    out, i = [], 0
    while i < len(tokens):
        hit = next((p for p in _PLACED if tuple(tokens[i: i + len(p)]) == p), None)
        if hit is not None and out:
            k = i + len(hit)
            if tokens[k: k + 1] in (["on"], ["to"], ["at"]) and tokens[k + 1: k + 2] in (["your"], ["the"]) and \
                    tokens[k + 2: k + 3] in (["left"], ["right"]):
                if out and out[-1] == ",":
                    out.pop()  # "past the sofa, which is on your left"
                i = k
                continue
        out.append(tokens[i])
        i += 1
    return out


def _soft_stops(tokens: list[str]) -> list[str]:
    out = list(tokens)
    for i, t in enumerate(out):
        if t not in _SOFT_STOPS:
            continue
        prev = out[i - 1] if i else "."
        nxt = out[i + 1] if i + 1 < len(out) else "."
        opens = _is_punct(prev) or prev in _CLAUSE_OPEN
        if opens and nxt not in _NOT_AFTER_SOFT and not (t == "end" and nxt == "up"):
            out[i] = "stop"
    return out


def _sentences(tokens: list[str]) -> list[list[str]]:
    out, cur = [], []
    for t in tokens:
        cur.append(t)
        if t in _PUNCT_END:
            out.append(cur)
            cur = []
    if cur:
        out.append(cur)
    return out


def _starts(seq: list[str], prefix: tuple[str, ...]) -> bool:
    return tuple(seq[: len(prefix)]) == prefix


def _contains(seq: list[str], phrase: tuple[str, ...]) -> int:
    """Index just past the first occurrence of phrase in seq, or -1."""
    m = len(phrase)
    return next((k + m for k in range(len(seq) - m + 1) if tuple(seq[k: k + m]) == phrase), -1)


def _drop_start(tokens: list[str], verbs: frozenset) -> list[str]:
    """The instruction's opener and a first clause that only says where the agent starts."""
    for p in sorted(_START, key=len, reverse=True):
        if _starts(tokens, p) and tokens[len(p): len(p) + 1] == [","]:
            tokens = tokens[len(p):]  # "From where you stand, ..." (not "go ahead and ...": v1's move forward)
            break
    while tokens and tokens[0] in (",", "."):
        tokens = tokens[1:]
    cut = next((k for k, t in enumerate(tokens) if t in (",", ".", ";")), len(tokens))
    first = tokens[:cut]
    if not first:
        return tokens
    moves = [t for t in first if t in verbs]
    behind = max((_contains(first, b) for b in _BEHIND), default=-1)
    if any(_starts(first, p) for p in _START_DESC) and not moves:
        return tokens[cut + 1:]  # "You are standing next to the sofa." / "Facing the piano,"
    if behind >= 0 and (first[0] == "with" or (behind == len(first) and "is" in first) or first[0] == "keep"):
        if first[0] == "keep" and behind < len(first) and first[behind] == "and":
            return tokens[behind + 1:]  # "Keep the piano behind you and turn left"
        if behind == len(first):
            return tokens[cut + 1:]  # "With the piano behind you," / "The piano is behind you."
    return tokens


def _negative(sentence: list[str]) -> bool:
    """'If you reach the piano, you have gone too far.' / 'Do not go as far as the piano.'"""
    return _contains(sentence, ("too", "far")) >= 0 or _starts(sentence, ("do", "not")) or _starts(
        sentence, ("don't",)) or _starts(sentence, ("dont",))


def rewrite(tokens: list[str], verbs: frozenset) -> list[str]:
    """The rewrites of the module doc, in order; ``verbs`` are the chunker's clause verbs (a first clause with one of
    them is a step, not a description of the start)."""
    toks = _soft_stops(_placed(_turns(_replace(tokens))))
    toks = _drop_start(toks, verbs)
    return [t for s in _sentences(toks) if not _negative(s) for t in s]
