"""How v2 says a route: noun phrases, clauses and sentences from a ``RoutePlan`` (a small phrase grammar).

    NP      -> det [opinion] [size] [style] [colour] [material] noun [of SUBJECT] [DETAIL] [in ROOM]
    ROOM_NP -> det [size] [flooring] name | "the room with" NP | "outside"
    PP      -> past NP | between NP and NP | towards NP | across NP | past the door to ROOM_NP on your SIDE ...
    CLAUSE  -> TURN [at NP] | VERB [ROOM part] PP* [DISTANCE] | STOP RELATION NP [in ROOM_NP] | ASIDE
    SENT    -> CLAUSE (CONNECTIVE CLAUSE)* | SUBORDINATE(CLAUSE), CLAUSE

``Voice`` holds one instruction's random choices (an annotator's style: how much detail, how varied the words,
how long the sentences) and records every claim it makes (``config.Claim``) and every object and room it names.
Words are drawn from the ``lexicon`` / ``objects`` tables with Zipf weights over their order. The annotator
errors of ``SpeakerConfig.noise_side`` / ``noise_landmark`` happen here, and are recorded as ``noisy`` claims.
"""

from __future__ import annotations

import bisect
import dataclasses
import functools
import itertools
import random

import numpy as np

from vlnjax.env import constants as C
from vlnjax.env.language.speaker import lexicon as L
from vlnjax.env.language.speaker import objects as O
from vlnjax.env.language.speaker.config import Claim, SpeakerConfig
from vlnjax.env.language.speaker.plan import RoutePlan

OUT, HALL, STAIRS = C.ROOM_INDEX["outdoors"], C.ROOM_INDEX["hallway"], C.ROOM_INDEX["stairs"]
ROUND = ("table", "rug", "mirror", "bench", "plant")  # every object is a cylinder: "round" is true of these


@functools.lru_cache(maxsize=4096)
def _zipf_cumulative(n: int, s: float) -> list[float]:
    """Cumulative Zipf weights 1 / r ** s of ranks 1..n."""
    return list(itertools.accumulate(1.0 / (i + 1) ** s for i in range(n)))


@dataclasses.dataclass(frozen=True)
class Style:
    """An annotator: ``detail`` in [-2, 3] (fewer / more landmarks, attributes, asides), ``zipf`` (higher:
    the common words), ``clauses`` (mean clauses per sentence), ``merge`` / ``skip`` (chance to fold a step into
    the next one / leave a minor step out)."""

    detail: float
    zipf: float
    clauses: float
    merge: float
    skip: float


@dataclasses.dataclass
class Clause:
    """An imperative clause 'verb rest'; ``verb`` is inflected for subordinate forms ('after passing ...')."""

    verb: str
    rest: str = ""
    step: int = -1
    subordinate_ok: bool = True
    filler: bool = False  # says only "walk forward"

    def imp(self) -> str:
        return f"{self.verb} {self.rest}".strip()

    def gerund(self) -> str:
        return f"{L.ing(self.verb)} {self.rest}".strip()

    def perfect(self) -> str:
        return f"{L.participle(self.verb)} {self.rest}".strip()


class Voice:
    """One instruction's choices and what it said."""

    def __init__(self, rng: random.Random, cfg: SpeakerConfig, plan: RoutePlan, style: Style):
        self.rng, self.cfg, self.plan, self.sc, self.style = rng, cfg, plan, plan.scene, style
        self.claims: list[Claim] = []
        self.objects: list[int] = []  # padded object indices named
        self.coloured: list[bool] = []
        self.rooms: list[int] = []
        self.used: set[int] = set()
        self.noun_of: dict[int, str] = {}
        self.last_turn = 0  # side of the last turn said (for "turn left again")
        self.head = ""

    # -- choices ----------------------------------------------------------------------------------

    def pick(self, forms, zipf: float | None = None):
        if len(forms) == 1:
            return forms[0]
        s = self.style.zipf if zipf is None else zipf
        cw = _zipf_cumulative(len(forms), s)
        return forms[bisect.bisect(cw, self.rng.random() * cw[-1])]

    def chance(self, p: float) -> bool:
        return self.rng.random() < p

    def level(self, lo: float, hi: float) -> float:
        """A probability that grows with the detail level (-2 -> lo, 3 -> hi; linear beyond, down to -4)."""
        return lo + (hi - lo) * (self.style.detail + 2.0) / 5.0

    @property
    def terse(self) -> float:
        """0 at detail >= -2, rising to 1 at -4: the annotators who say only the rooms and the goal."""
        return min(1.0, max(0.0, (-2.0 - self.style.detail) / 2.0))

    def claim(self, kind: str, **kw) -> Claim:
        c = Claim(kind, **kw)
        self.claims.append(c)
        return c

    # -- words ------------------------------------------------------------------------------------

    def side(self, side: int) -> tuple[str, int, bool]:
        """('left' / 'right', the side said, whether it was flipped by the noise)."""
        noisy = self.cfg.noise_side > 0 and self.chance(self.cfg.noise_side)
        s = -side if noisy else side
        return ("right" if s > 0 else "left"), s, noisy

    def side_phrase(self, word: str) -> str:
        w = self.pick(L.SIDE_WORDS[word], zipf=2.0)
        return self.pick((f"on your {w}", f"to your {w}", f"on the {w}", f"to the {w}", f"at your {w}",
                          f"on your {w} side" if w in ("left", "right") else f"on your {w}"))

    def obj_np(self, o: int, definite: bool = True, room: bool = False, brief: bool = False) -> tuple[str, bool]:
        """Noun phrase for local object o; (phrase, noisy). ``brief``: no attributes beyond the colour.
        ``self.head`` is left holding the phrase's head noun."""
        sc = self.sc
        cls = C.OBJECT_CLASSES[int(sc.obj_cls[o])]
        col = C.COLOURS[int(sc.obj_col[o])]
        noisy = self.cfg.noise_landmark > 0 and self.chance(self.cfg.noise_landmark)
        if noisy:  # a class nothing visible from the path has: certainly the wrong object
            absent = [c for c in C.OBJECT_CLASSES if c != cls and not any(
                C.OBJECT_CLASSES[int(sc.obj_cls[p])] == c for p in np.nonzero(self.plan.visible)[0])]
            noisy = bool(absent)
            if noisy:
                cls = absent[self.rng.randrange(len(absent))]
        self.used.add(o)
        unique_key = len(self.plan.key_visible_of(o)) == 1
        p_col = 0.95 if not unique_key else self.level(0.3, 0.9)
        with_colour = self.chance(p_col)
        attrs = []
        p_attr = 0.0 if brief else self.level(0.1, 0.5)
        if not noisy:
            if sc.opinion[o] and self.chance(p_attr * 0.5):
                attrs.append(sc.opinion[o])
            if sc.size[o] and self.chance(p_attr * 1.4):
                attrs.append("size")  # a marker: the comparative chosen below takes its slot
            if sc.style[o] and self.chance(p_attr):
                attrs.append(sc.style[o])
        cmp_word = "" if noisy or brief else self._compare(o, p_attr)
        if "size" in attrs:  # a comparative ("the larger sofa") takes the size word's place
            attrs[attrs.index("size")] = cmp_word or self.pick(L.OBJECT_SIZE[sc.size[o]])
        elif cmp_word:
            attrs.insert(1 if attrs and attrs[0] == sc.opinion[o] else 0, cmp_word)
        if not noisy and cls in ROUND and self.chance(p_attr * 0.4):
            attrs.append(self.pick(("round", "circular", "rounded")))
        if with_colour:
            c = col if self.chance(0.75) else sc.shade[o]
            attrs.append(f"{c} {self.pick(('colored', 'coloured', 'toned', 'hued'))}" if self.chance(0.05) else c)
        if not noisy and sc.material[o] and self.chance(p_attr * 1.2):
            attrs.append(sc.material[o])
        kind = sc.kind[o] if not noisy else ""
        noun = self.noun_of.get(o) if not noisy else None  # the same object keeps its noun within an instruction
        if noun is None:
            noun = kind if kind and self.chance(0.6) else self.pick(O.NOUNS[cls], zipf=1.3)
            if not noisy:
                self.noun_of[o] = noun
        subject = not noisy and sc.subject[o] and self.chance(p_attr + 0.3)
        if subject and noun not in O.SUBJECT_NOUNS:
            noun = self.pick(O.SUBJECT_NOUNS[:6], zipf=1.0)
        if kind and noun == kind and sc.material[o] and sc.material[o] in attrs and sc.material[o] in kind:
            attrs.remove(sc.material[o])
        phrase = " ".join(attrs + [noun])
        self.head = noun
        if subject:
            phrase += f" of {sc.subject[o]}"
        elif not noisy and sc.detail[o] and self.chance(p_attr):
            phrase += f" {sc.detail[o]}"
        elif not noisy and not brief and self.chance(p_attr * 0.7):
            phrase += self._where(o)
        if room and not noisy:
            r = int(sc.obj_room[o])
            if r >= 0 and sc.rtype(r) >= 0 and self.chance(0.5):
                phrase += f" in {self.room_np(r, brief=True)}"
        det = "the" if definite else L.article(phrase)
        if definite and self.chance(0.04):
            det = "that"
        elif not definite and self.chance(0.05):
            det = self.pick(("what looks like", "what appears to be", "what seems to be", "something like")) + " " + det
        self.objects.append(int(sc.obj_idx[o]))
        self.coloured.append(with_colour)
        return f"{det} {phrase}", noisy

    def _compare(self, o: int, p_attr: float) -> str:
        """'larger' / 'smallest' when o's radius stands out among the objects of its class visible from the path."""
        sc = self.sc
        same = [q for q in np.nonzero(self.plan.visible)[0] if q != o and sc.obj_cls[q] == sc.obj_cls[o]]
        if not same or not self.chance(p_attr * 1.5):
            return ""
        r, others = sc.obj_r[o], sc.obj_r[same]
        if r >= 1.12 * others.max():
            rel = "larger"
        elif r <= 0.89 * others.min():
            rel = "smaller"
        else:
            return ""
        self.claim("compare", objects=(int(sc.obj_idx[o]),) + tuple(int(sc.obj_idx[q]) for q in same), relation=rel)
        if len(same) == 1:
            return self.pick(("larger", "bigger") if rel == "larger" else ("smaller",))
        return self.pick(("largest", "biggest") if rel == "larger" else ("smallest",))

    def _where(self, o: int) -> str:
        """' in the corner' / ' against the wall' / ' next to the sofa' ('' when nothing true to say)."""
        sc = self.sc
        nb = sc.neighbour[o]
        if nb >= 0 and self.plan.visible[nb] and nb not in self.used and self.chance(0.5):
            self.used.add(o)
            np_, noisy = self.obj_np(nb, brief=True)
            self.claim("obj_near", objects=(int(sc.obj_idx[o]), int(sc.obj_idx[nb])), noisy=noisy)
            return f" {self.pick(('next to', 'beside', 'by', 'near', 'close to', 'alongside'))} {np_}"
        up = sc.above[o]
        if up >= 0 and self.plan.visible[up] and up not in self.used and self.chance(0.6):
            self.used.add(o)
            np_, noisy = self.obj_np(up, brief=True)
            self.claim("above", objects=(int(sc.obj_idx[o]), int(sc.obj_idx[up])), noisy=noisy)
            return f" {self.pick(('above', 'over', 'hanging above', 'hung over', 'just above'))} {np_}"
        place = sc.place[o]
        if not place:
            return ""
        self.claim("placed", objects=(int(sc.obj_idx[o]),), relation=place)
        if place == "corner":
            return " " + self.pick(("in the corner", "in the corner of the room", "tucked in the corner",
                                    "in a corner", "standing in the corner"))
        if place == "wall":
            on = C.OBJECT_CLASSES[int(sc.obj_cls[o])] in ("painting", "mirror", "tv")
            return " " + self.pick(("on the wall", "hanging on the wall", "mounted on the wall") if on else
                                   ("against the wall", "along the wall", "by the wall", "up against the wall",
                                    "pushed against the wall"))
        return " " + self.pick(("in the middle of the room", "in the center of the room", "in the centre of the room",
                                "in the middle", "at the center of the room"))

    def _look(self, r: int) -> str:
        """'with pale blue walls' / 'with striped walls' / 'with a marble floor' (appearance v2, rendered)."""
        sc = self.sc
        what = self.pick(("wall", "wall", "floor", "pattern") if sc.wall_pattern[r] != "plain" else
                         ("wall", "wall", "floor"), zipf=0.5)
        self.claim("room_look", room=r, relation=what,
                   count={"wall": C.WALL_COLOURS.index(sc.wall_colour[r].replace("off white", "off-white")),
                          "floor": C.FLOOR_MATERIALS.index(sc.floor_material[r]),
                          "pattern": C.WALL_PATTERNS.index(sc.wall_pattern[r])}[what])
        if what == "wall":
            return self.pick(L.WALL_FORMS).format(c=sc.wall_colour[r])
        if what == "pattern":
            return self.pick(L.WALL_PATTERN_FORMS[sc.wall_pattern[r]])
        return f"{self.pick(('with', 'that has', 'with', 'floored with'))} {L.FLOOR_FORMS[sc.floor_material[r]]}"

    def room_np(self, r: int, brief: bool = False, article: bool = True) -> str:
        sc = self.sc
        t = sc.rtype(r)
        name = C.ROOM_TYPES[t]
        self.rooms.append(r)
        if t == OUT and self.chance(0.3):
            return "outside"
        kind = sc.room_kind[r]
        if kind and self.chance(0.55 if t == OUT or name == "other room" else 0.35):
            base = kind
        else:
            base = self.pick(L.ROOM_NAMES[name], zipf=max(self.style.zipf, 1.3))
            if base == "outside":
                return base
        adj = []
        p = 0.0 if brief else self.level(-0.02, 0.3)
        if sc.room_size[r] and self.chance(p):
            adj.append(self.pick(L.ROOM_SIZE[sc.room_size[r]]))
        if sc.room_floor[r] and self.chance(p * 0.6):
            adj.append(sc.room_floor[r])
        phrase = " ".join(adj + [base])
        if not brief and sc.wall_colour[r] and self.chance(p * 0.8):
            phrase += " " + self._look(r)
        elif not brief and sc.room_feature[r] and self.chance(p * 0.4):
            phrase += " " + sc.room_feature[r]
        elif not brief and self.chance(p * 0.5):
            own = [o for o in np.nonzero(self.plan.visible)[0] if int(sc.obj_room[o]) == r and o not in self.used
                   and sc.obj_cls[o] != C.OBJECT_INDEX["rug"]]
            if own:
                o = own[self.rng.randrange(len(own))]
                np_, noisy = self.obj_np(int(o), definite=False, brief=True)
                self.claim("room_has", objects=(int(sc.obj_idx[o]),), room=r, noisy=noisy)
                phrase += f" with {np_}"
        return f"the {phrase}" if article else phrase

    # -- phrases ----------------------------------------------------------------------------------

    def turn_words(self, deg: float, first: bool, node: int) -> str | None:
        a = abs(deg)
        if a < (25.0 if first else 20.0):
            return None
        if a >= 140.0 and first:
            return self.pick(L.AROUND)
        if a < 70.0 and self.chance(self.level(0.75, 0.05) if not first else self.level(0.5, 0.0)):
            return None  # slight turns are often not worth saying
        word, s, noisy = self.side(1 if deg > 0 else -1)
        self.claim("side_turn", node=node, side=s, noisy=noisy)
        again = self.last_turn == s and a >= 70.0
        self.last_turn = s
        if again and self.chance(0.4):
            return self.pick((f"make another {word}", f"turn {word} again", f"take another {word}",
                              f"go {word} once more", f"turn {word} one more time", f"make a second {word}"))
        if a < 70.0:
            return self.pick((f"turn slightly {word}", f"bear {word}", f"veer {word}", f"go slightly {word}",
                              f"edge {word}", f"shift {word}", f"lean {word}", f"bend {word}", f"fork {word}",
                              f"turn half {word}", f"make a soft {word}", f"take a gentle {word}", f"keep {word}",
                              f"turn diagonally {word}", f"move diagonally to the {word}", f"angle to the {word}",
                              f"make a slight {word}", f"turn a little to the {word}", f"curve {word}",
                              f"angle {word}", f"head slightly {word}", f"veer to the {word}", f"bear to your {word}",
                              f"turn {self.pick(L.SLIGHTLY)} {word}", f"drift {word}"))
        if a >= 140.0:
            return self.pick((f"make a sharp {word}", f"turn sharply {word}", f"take a hard {word}",
                              f"turn all the way {word}", f"make a hairpin {word}", f"double back to the {word}"))
        return self.pick((f"turn {word}", f"make a {word}", f"take a {word}", f"turn to the {word}",
                          f"turn to your {word}", f"make a {word} turn", f"hang a {word}", f"take a {word} turn",
                          f"go {word}", f"swing {word}", f"head {word}", f"turn {word}",
                          f"make a {self.pick(L.SHARP)} {word}", f"rotate {word}", f"pivot {word}",
                          f"turn your body to the {word}", f"face {word}", f"swivel {word}", f"twist to the {word}",
                          f"go {word}wards", f"turn {word}ward", f"take the {word}", f"make a {word} hand turn",
                          f"rotate to your {word}", f"pivot to the {word}", f"spin to the {word}", f"bank {word}",
                          f"turn to face {word}", f"take a {word} hand turn", f"swing to the {word}",
                          f"make a quarter turn to the {word}", f"turn ninety degrees to the {word}",
                          f"turn {'clockwise' if word == 'right' else 'counterclockwise'}",
                          f"rotate {'clockwise' if word == 'right' else 'anticlockwise'}"))

    def landmark_pp(self, lm, step: int) -> str | None:
        sc = self.sc
        if lm.kind == "between":
            same = sc.obj_cls[lm.obj] == sc.obj_cls[lm.other] and self.chance(0.6)
            if same:
                a_np, noisy = self.obj_np(lm.obj, brief=True)
                self.objects.append(int(sc.obj_idx[lm.other]))
                self.coloured.append(False)
                self.used.add(lm.other)
                noun = self.head
                if noisy:
                    return None
                self.claim("between", objects=(int(sc.obj_idx[lm.obj]), int(sc.obj_idx[lm.other])), edge=lm.edge)
                return self.pick((f"between the two {L.plural(noun)}", f"in between the two {L.plural(noun)}",
                                  f"between the pair of {L.plural(noun)}"))
            a_np, na = self.obj_np(lm.obj, brief=True)
            b_np, nb = self.obj_np(lm.other, brief=True)
            self.claim("between", objects=(int(sc.obj_idx[lm.obj]), int(sc.obj_idx[lm.other])), edge=lm.edge,
                       noisy=na or nb)
            return self.pick((f"between {a_np} and {b_np}", f"in between {a_np} and {b_np}",
                              f"through the gap between {a_np} and {b_np}", f"straight between {a_np} and {b_np}"))
        np_, noisy = self.obj_np(lm.obj)
        pid = (int(sc.obj_idx[lm.obj]),)
        if lm.kind == "cross":
            self.claim("cross", objects=pid, edge=lm.edge, noisy=noisy)
            return self.pick((f"across {np_}", f"over {np_}", f"across {np_} on the floor", f"over the top of {np_}",
                              f"onto {np_}", f"along {np_}", f"over {np_} on the ground"))
        if lm.kind == "towards":
            self.claim("towards", objects=pid, node=lm.node, edge=lm.edge, noisy=noisy)
            return self.pick((f"{self.pick(L.TOWARD)} {np_}", f"until you reach {np_}", f"until you get to {np_}",
                              f"straight for {np_}", f"until you are near {np_}", f"heading for {np_}",
                              f"until you {self.pick(L.ARRIVE)} {np_}", f"in the direction of {np_}"))
        if self.chance(self.level(0.1, 0.6)):
            word, s, ns = self.side(lm.side)
            self.claim("past", objects=pid, edge=lm.edge, side=s, noisy=noisy or ns)
            sp = self.side_phrase(word)
            return self.pick((f"past {np_} {sp}", f"with {np_} {sp}", f"keeping {np_} {sp}", f"by {np_} {sp}",
                              f"leaving {np_} {sp}",
                              f"past {np_}, which is {sp}", f"past {np_} that sits {sp}", f"past {np_} located {sp}",
                              f"past {np_} positioned {sp}", f"by {np_} standing {sp}"))
        self.claim("past", objects=pid, edge=lm.edge, noisy=noisy)
        return self.pick((f"past {np_}", f"by {np_}", f"alongside {np_}", f"beside {np_}", f"next to {np_}",
                          f"beyond {np_}", f"just past {np_}"))

    def door_past_pp(self, d) -> str:
        word, s, noisy = self.side(d.side)
        self.claim("door_past", node=d.edge, edge=d.edge, side=s, room=d.room, noisy=noisy, count=d.door)
        door = self.door_np(d.door, zipf=1.6)
        r = self.room_np(d.room, brief=True)
        sp = self.side_phrase(word)
        return self.pick((f"past the {door} to {r} {sp}", f"past {r} {sp}", f"past the {door} of {r} {sp}",
                          f"by the {door} leading to {r} {sp}", f"past the entrance to {r} {sp}",
                          f"past the {door} that leads to {r} {sp}", f"past the {door} {sp}, which leads to {r}",
                          f"past the {door} {sp} that opens onto {r}"))

    def door_np(self, d: int, zipf: float = 1.5, words=L.DOOR_WORDS) -> str:
        """'door' / 'sliding door' / 'doorway' for local door d (its look is consistent, ``scene.door_kind``)."""
        word = self.pick(words, zipf=zipf)
        kind = self.sc.door_kind[d] if d >= 0 else ""
        if kind and word in ("door", "doorway", "entrance", "archway") and self.chance(self.level(0.2, 0.7)):
            return f"{kind} {word}" if not (kind == "arched" and word == "archway") else word
        return word

    def distance(self, length: float, s: int, e: int) -> str:
        """'about five meters' for the walk from path node s to e (claim: kind distance, node s, edge e)."""
        if length < 1.2:
            return self.pick(L.SHORT)
        if length < 3.5 and self.chance(0.3):
            return f"{self.pick(L.FEW)} {self.pick(('steps', 'paces', 'feet', 'strides', 'meters'))}"
        unit = self.pick(("meters", "steps", "feet", "metres", "paces", "yards"), zipf=1.2)
        per = {"meters": 1.0, "metres": 1.0, "steps": 0.75, "paces": 0.75, "feet": 0.3048, "yards": 0.9144}[unit]
        n = int(round(length / per))
        if unit == "feet":
            n = max(5, int(round(n / 5.0)) * 5)
        if n < 2:
            return self.pick(L.SHORT)
        self.claim("distance", node=s, edge=e, count=n, relation=unit)
        about = self.pick(("about", "around", "roughly", "approximately", "some", "nearly", "maybe", "about",
                           "close to", "just about"))
        return self.pick((f"{about} {L.number(n)} {unit}", f"{L.number(n)} {unit}", f"for {about} {L.number(n)} {unit}",
                          f"{L.number(n)} or so {unit}"))
