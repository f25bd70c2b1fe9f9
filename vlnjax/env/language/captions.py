"""Captions of rendered views for contrastive pretraining (tier 3): what a view *shows*, never where to go.

``view_facts`` reads the renderer's semantic channel (``View.kind / room / obj``) of a batch of views and returns,
per view, the dominant room category (the room whose walls / floor / ceiling cover most pixels, if they cover at
least ``min_room_share``) and the visible objects (class, colour, rough horizontal position left / centre / right
from the mean column of its pixels, pixel share), each covering at least ``min_object_share`` of the view, largest
first. ``caption`` turns one view's facts into English in varied phrasings ("a red armchair on the left in the
living room", "the kitchen with a white fridge ahead", ...): object, colour and room synonyms come from the
template speaker's lexicon; colour, position and room may be left out (never added), and a random subset of at
most ``max_objects`` objects is named. ``canonical_caption`` is the fixed, complete phrasing used for evaluation.
``caption_vocab`` is the tokenizer vocabulary of every word a caption or a prompt (``phrase``) can contain.
"""

from __future__ import annotations

import dataclasses
import random
from typing import NamedTuple

import numpy as np

from vlnjax.env import constants as C
from vlnjax.env.language import speaker as S
from vlnjax.env.language import tokenizer as tok_lib
from vlnjax.env.perception import render as R

POSITIONS = ("left", "centre", "right")
POSITION_WORDS = {
    "left": ("on the left", "to the left", "at the left"),
    "centre": ("in the centre", "in the middle", "ahead", "in front"),
    "right": ("on the right", "to the right", "at the right"),
}
_OUTDOORS = C.ROOM_INDEX["outdoors"]
CAPTION_MAX_LEN = 24  # tokens incl. <eos> (the longest caption naming 2 objects has 21)


@dataclasses.dataclass(frozen=True)
class CaptionConfig:
    """min_object_share: an object is named only if it covers at least this share of the view's pixels.
    min_room_share: the room is named only if its walls / floor / ceiling cover at least this share.
    max_objects: at most this many objects per caption. p_*: chance to leave a detail out (training captions).
    p_synonym: chance to use a synonym instead of the canonical word. variants: captions drawn per view."""

    min_object_share: float = 0.02
    min_room_share: float = 0.15
    max_objects: int = 3
    p_drop_colour: float = 0.15
    p_drop_position: float = 0.3
    p_drop_room: float = 0.2
    p_synonym: float = 0.25
    variants: int = 4

    def __post_init__(self):
        for name in ("min_object_share", "min_room_share", "p_drop_colour", "p_drop_position", "p_drop_room",
                     "p_synonym"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"CaptionConfig.{name} must be in [0, 1], got {v}")
        if self.max_objects < 1 or self.variants < 1:
            raise ValueError(f"CaptionConfig.max_objects and variants must be >= 1, got {self.max_objects}, "
                             f"{self.variants}")


class Seen(NamedTuple):
    """One visible object: class / colour indices, position (index into POSITIONS), pixel share."""

    cls: int
    colour: int
    pos: int
    share: float


class Facts(NamedTuple):
    """What one view shows: dominant room category (-1: none) and visible objects, largest first."""

    room: int
    objects: tuple[Seen, ...]

    def key(self) -> tuple:
        """Content identity (shares dropped): views with equal keys have the same canonical caption."""
        return (self.room,) + tuple((o.cls, o.colour, o.pos) for o in self.objects)


def view_facts(view: R.View, obj_class, obj_colour, cfg: CaptionConfig = CaptionConfig()) -> list[Facts]:
    """Facts of a batch of views. ``view`` leaves ``[N, h, w]`` (NumPy or device), ``obj_class / obj_colour``
    ``[N, O]`` the objects of each view's house. Vectorised over the batch (bincounts), host side."""
    kind, room, obj = (np.asarray(x) for x in (view.kind, view.room, view.obj))
    if kind.ndim != 3:
        raise ValueError(f"view_facts expects views [N, h, w], got semantic channel of shape {kind.shape}")
    n, h, w = kind.shape
    ocls, ocol = np.asarray(obj_class), np.asarray(obj_colour)
    if ocls.shape[0] != n or ocol.shape != ocls.shape:
        raise ValueError(f"view_facts: obj_class {ocls.shape} / obj_colour {ocol.shape} must be [N={n}, O]")
    n_obj = ocls.shape[1]
    npix = h * w
    rows = np.repeat(np.arange(n), npix).reshape(n, h, w)
    cols = np.broadcast_to(np.arange(w)[None, None, :], (n, h, w))
    is_obj = (kind == R.OBJECT) & (obj >= 0)
    flat = (rows * n_obj + np.maximum(obj, 0))[is_obj]
    count = np.bincount(flat, minlength=n * n_obj).reshape(n, n_obj)
    colsum = np.bincount(flat, weights=cols[is_obj], minlength=n * n_obj).reshape(n, n_obj)
    is_room = ((kind == R.WALL) | (kind == R.FLOOR) | (kind == R.CEILING)) & (room >= 0)
    rcount = np.bincount((rows * C.NUM_ROOM_TYPES + np.maximum(room, 0))[is_room],
                         minlength=n * C.NUM_ROOM_TYPES).reshape(n, C.NUM_ROOM_TYPES)
    out = []
    for i in range(n):
        r = int(np.argmax(rcount[i]))
        r = r if rcount[i, r] >= cfg.min_room_share * npix else -1
        seen = []
        for o in np.nonzero(count[i] >= cfg.min_object_share * npix)[0]:
            x = colsum[i, o] / count[i, o] / w  # mean column, 0 (left edge) .. 1 (right edge)
            pos = 0 if x < 1.0 / 3.0 else (2 if x > 2.0 / 3.0 else 1)
            seen.append(Seen(int(ocls[i, o]), int(ocol[i, o]), pos, float(count[i, o] / npix)))
        seen.sort(key=lambda s: (-s.share, s.cls, s.colour, s.pos))
        out.append(Facts(r, tuple(seen)))
    return out


# ----------------------------------------------------------------------------- phrasing


def _word(table: dict, name: str, rng: random.Random | None, p_syn: float) -> str:
    forms = table[name]
    if rng is not None and len(forms) > 1 and rng.random() < p_syn:
        return rng.choice(forms[1:])
    return forms[0]


def _room_phrase(room: int, rng: random.Random | None, p_syn: float) -> str:
    name = C.ROOM_TYPES[room]
    if room == _OUTDOORS and (rng is None or rng.random() < 0.5):
        return "outside"
    return "in the " + _word(S.ROOM_WORDS, name, rng, p_syn)


def _mention(o: Seen, colour: bool, position: bool, rng: random.Random | None, p_syn: float) -> str:
    words = ["a"]
    if colour:
        words.append(_word(S.COLOUR_WORDS, C.COLOURS[o.colour], rng, p_syn))
    words.append(_word(S.OBJECT_WORDS, C.OBJECT_CLASSES[o.cls], rng, p_syn))
    if position:
        forms = POSITION_WORDS[POSITIONS[o.pos]]
        words.append(forms[0] if rng is None else rng.choice(forms))
    return " ".join(words)


# {m}: the object mentions; {r}: the room phrase ("in the kitchen"); {n}: the bare room noun phrase ("the kitchen")
_WITH_ROOM = ("{m} {r}", "there is {m} {r}", "a view of {m} {r}", "you can see {m} {r}", "{n} with {m}",
              "{r}, {m}")
_NO_ROOM = ("{m}", "there is {m}", "a view of {m}", "you can see {m}")
_ROOM_ONLY = ("{n}", "a view of {n}", "a wall of {n}", "an empty part of {n}", "inside {n}")
_NOTHING = "a blank view"


def _noun_phrase(room_phrase: str) -> str:
    return "the outdoors" if room_phrase == "outside" else room_phrase[len("in "):]


def caption(facts: Facts, rng: random.Random | None = None, cfg: CaptionConfig = CaptionConfig()) -> str:
    """One caption of ``facts``; ``rng`` None gives the canonical one (``canonical_caption``)."""
    objs = list(facts.objects)
    if rng is not None and objs:
        k = rng.randint(1, min(cfg.max_objects, len(objs)))
        keep = sorted(rng.sample(range(len(objs)), k))
        objs = [objs[i] for i in keep]
    else:
        objs = objs[: cfg.max_objects]
    p_syn = cfg.p_synonym if rng is not None else 0.0
    drop = (lambda p: rng is not None and rng.random() < p)  # noqa: E731
    mentions = [_mention(o, not drop(cfg.p_drop_colour), not drop(cfg.p_drop_position), rng, p_syn) for o in objs]
    room = facts.room if facts.room >= 0 and not (objs and drop(cfg.p_drop_room)) else -1
    pick = (lambda ts: ts[0] if rng is None else rng.choice(ts))  # noqa: E731
    if room >= 0:
        r = _room_phrase(room, rng, p_syn)
        n = _noun_phrase(r)
        if not mentions:
            return pick(_ROOM_ONLY).format(n=n)
        return pick(_WITH_ROOM).format(m=" and ".join(mentions), r=r, n=n)
    if mentions:
        return pick(_NO_ROOM).format(m=" and ".join(mentions))
    return _NOTHING


def canonical_caption(facts: Facts, cfg: CaptionConfig = CaptionConfig()) -> str:
    """The fixed complete caption: the largest ``max_objects`` objects with colour and position, and the room."""
    return caption(facts, None, cfg)


def captions(facts: list[Facts], seed: int, cfg: CaptionConfig = CaptionConfig()) -> list[list[str]]:
    """``cfg.variants`` random captions per view (deterministic for ``seed``): N x variants strings."""
    rng = random.Random(seed)
    return [[caption(f, rng, cfg) for _ in range(cfg.variants)] for f in facts]


def phrase(obj: int = -1, colour: int = -1, room: int = -1, position: int = -1) -> str:
    """A prompt in caption wording from slot indices (-1 = absent), e.g. (chair, red, kitchen) -> "a red chair in
    the kitchen"; room only -> "the kitchen"; colour only -> "a red thing" is not a caption, so colour alone gives
    "something red". For zero-shot classification and for scoring parsed sub-instructions."""
    if obj < 0 and colour >= 0:
        base = "something " + C.COLOURS[colour]
        return base + (" " + _room_phrase(room, None, 0.0) if room >= 0 else "")
    if obj < 0:
        return _noun_phrase(_room_phrase(room, None, 0.0)) if room >= 0 else _NOTHING
    o = Seen(obj, max(colour, 0), max(position, 0), 0.0)
    m = _mention(o, colour >= 0, position >= 0, None, 0.0)
    return m + (" " + _room_phrase(room, None, 0.0) if room >= 0 else "")


def caption_vocab(max_len: int = CAPTION_MAX_LEN) -> tok_lib.Vocab:
    """Every word captions and ``phrase`` use (templates x all lexicon forms): a fixed vocabulary, independent of
    any data, so a checkpoint's token ids never depend on which houses were rendered."""
    texts = list(_WITH_ROOM + _NO_ROOM + _ROOM_ONLY + (_NOTHING, "something the outdoors outside"))
    for table in (S.ROOM_WORDS, S.OBJECT_WORDS, S.COLOUR_WORDS, POSITION_WORDS):
        texts += [f for forms in table.values() for f in forms]
    texts += ["a and in the"]
    return tok_lib.Vocab.build(texts, max_len=max_len)


def all_prompts() -> dict[str, list[str]]:
    """Zero-shot class prompts: ``room`` (11, "the kitchen"), ``object`` (21, "a chair"), ``colour`` (8)."""
    return {
        "room": [phrase(room=r) for r in range(C.NUM_ROOM_TYPES)],
        "object": [phrase(obj=o) for o in range(C.NUM_OBJECT_CLASSES)],
        "colour": [phrase(colour=c) for c in range(C.NUM_COLOURS)],
    }

