"""Text -> tokens the lexicon can match, mending what real annotators type: line breaks and a capitalised verb after
a lower-case word are sentence ends ("...the sofa Turn left"), hyphens and slashes split ("u-turn", "chairs/stool"),
possessives drop their "'s" ("the butler's pantry"), words run together are split when the parts are a lexicon phrase
("livingroom", "hottub") or a word and "the" ("tothe"), and a word outside the lexicon one edit away from exactly one
target word is read as that word ("kitchn", "stiars", "untill", "refridgerator"). Targets are the parser's own
landmark, room and door words and a few direction / motion words (not every known word: "massage" is not "passage",
"circle" not "circled"; and no word of the v2 speaker's vocabulary is mended: "cease" is not "case"), the first
letter must agree (typos rarely hit it: "lower" is not "flower") and substitutions only count in words of six
letters or more. Then ``rewrite`` turns multi-word expressions into the chunker's canonical tokens and drops what is
no step of the route. Host-side."""

from __future__ import annotations

import functools
import re

from vlnjax.env.language.parsing import rewrite
from vlnjax.env.language.parsing import speaker_words as W
from vlnjax.env.language.parsing.lexicon import (_KNOWN, _MOVE_VERBS, _PHRASES, ADJECTIVES, DOOR_WORDS, OWN_WORDS,
                                                 RUN_ON_VERBS, STOP_WORDS)
from vlnjax.env.language.tokenizer import tokenize

_CLAUSE_START = sorted({w.capitalize() for w in RUN_ON_VERBS | set(STOP_WORDS) | {"then", "once", "at", "with"}})
_CAPITAL_VERB = re.compile(r"(?<=[a-z0-9])[ \t]+(?=(?:" + "|".join(_CLAUSE_START) + r")\b)")
_MIN_FUZZY = 5  # shorter words are left alone: too many real words lie one edit from a short lexicon word
_MOTION_WORDS = {"through", "straight", "immediately", "until", "towards", "toward", "directly", "continue", "front",
                 "forward", "right", "left", "around", "across", "between", "behind", "beside", "inside", "outside",
                 "walk", "turn", "enter", "exit", "wait", "stop", "again", "first", "second", "third", "next", "past",
                 "passed", "slightly", "upstairs", "downstairs"}
_OWN = OWN_WORDS | {w for f in DOOR_WORDS for w in f.split()}
_VOCAB = frozenset(w for p, (kind, _) in _PHRASES.items() if kind in ("room", "obj", "colour", "door", "open", "ord")
                   for w in p if w.isalpha() and len(w) >= 4 and w not in ADJECTIVES and w not in STOP_WORDS
                   and (kind in ("open", "ord") or w in _OWN)) | _MOTION_WORDS


def _one_edit(a: str, b: str) -> bool:
    """Damerau distance exactly 1 (one insertion, deletion, substitution or swap of neighbours)."""
    la, lb = len(a), len(b)
    if abs(la - lb) > 1 or a == b or (a[0] != b[0] and a[:2] != b[1::-1]):
        return False  # (the first letter agrees, or the first two are swapped)
    if la == lb:
        diff = [k for k in range(la) if a[k] != b[k]]
        if len(diff) == 1:
            return la >= 6  # a substitution only in longer words ("light" is not "right")
        return len(diff) == 2 and diff[1] == diff[0] + 1 and a[diff[0]] == b[diff[1]] and a[diff[1]] == b[diff[0]]
    s, t = (a, b) if la < lb else (b, a)
    k = next((k for k in range(len(s)) if s[k] != t[k]), len(s))
    return s[k:] == t[k + 1:]


_CLAUSE_VERBS = frozenset(_MOVE_VERBS - {"see", "face", "facing", "keep", "keeping"}) | {"turn", "walk"}


@functools.lru_cache(maxsize=8192)
def mend(word: str) -> tuple[str, ...]:
    """The tokens an unknown word stands for: itself when nothing fits (see the module doc)."""
    if word in _KNOWN or word in W.VOCABULARY or not word.isalpha():
        return (word,)
    for k in range(2, len(word) - 1):
        a, b = word[:k], word[k:]
        if (a, b) in _PHRASES or (b in ("the", "a") and a in _KNOWN and len(a) >= 2) or (a, b) == ("in", "front"):
            return (a, b)
    if len(word) >= _MIN_FUZZY:
        near = [w for w in _VOCAB if _one_edit(word, w)]
        if len(near) == 1:
            return (near[0],)
    return (word,)


def tokens(text: str) -> list[str]:
    """Lower-case tokens of ``text`` with the repairs of the module doc applied."""
    text = text.replace("\u2019", "'").replace("\u2018", "'").replace("\r", "\n")
    text = _CAPITAL_VERB.sub(" . ", text)
    text = re.sub(r"\n+", " . ", text).replace("-", " ").replace("/", " or ")
    out: list[str] = []
    for t in tokenize(text):
        if t.endswith("'s") and t not in _KNOWN:
            t = t[:-2]
        out.extend(mend(t))
    return rewrite.rewrite(out, _CLAUSE_VERBS)
