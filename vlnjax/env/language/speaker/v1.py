"""The v1 template speaker (``SpeakerConfig.version = "v1"``): R2R-style English instructions from reference paths
(DESIGN 3.4). Frozen: it reproduces the instructions of every earlier result for the same seed.

Host-side NumPy/Python. For every episode the reference path is cut into segments at room changes
and at significant turns; each segment becomes a clause with

- a turn word relative to the agent's heading at that point (the start heading ``Episodes.heading``
  for the first segment, the direction of travel afterwards): "turn left", "bear right",
  "turn around";
- a room transition or a room by name: "exit the bedroom", "go into the kitchen",
  "walk down the hallway";
- optionally a landmark: a coloured object near that part of the path, preferring objects whose
  class + colour is unique in the house ("past the red chair", "towards the blue sofa",
  "with the green plant on your left");

and the instruction ends with a stop clause that identifies the goal by its room and/or a nearby
landmark ("stop next to the blue sofa in the living room", "wait by the door of the bathroom").

Everything said is true of the house: every landmark exists within ``SpeakerConfig.landmark_radius``
(+ its own radius) of the described part of the path, every room named is one the path goes
through (door viewpoints count for both rooms of their door), left/right agree with the geometry.

Door viewpoints carry the label of one of their two rooms (``vp_room``); shortest paths often
chain door viewpoints along a hallway. For describing a path each door viewpoint is assigned the
one of its two rooms that gives the fewest room changes (a small dynamic programme), so a walk
along the hallway past three doorways reads "walk down the hallway", not "enter the bedroom, exit
the bedroom, enter the office".

Three instructions per path (R2R), deterministic for ``SpeakerConfig.seed``; each instruction's
random stream depends only on (seed, path_id, house, start, goal, k), not on the order of episodes.
"""

from __future__ import annotations

import math
import random

import numpy as np

from vlnjax.env import constants as C
from vlnjax.env.language.speaker.config import InstructionInfo, SpeakerConfig
from vlnjax.env.language.speaker.geometry import House, Path, Seg, distinct, path_nodes
from vlnjax.env.language.speaker.text import (_CONTRACT, COLOUR_WORDS, MOVE_VERBS, OBJECT_WORDS, ROOM_WORDS, STOP_WORDS,
                                              word_count)

# ----------------------------------------------------------------------------- speaking


class _Voice:
    """Random choices for one instruction."""

    def __init__(self, rng: random.Random, cfg: SpeakerConfig, verbosity: int):
        self.rng = rng
        self.cfg = cfg
        self.variety = cfg.variety
        self.verbosity = verbosity  # -3 .. +2: < 0 shorter, > 0 longer
        self.used: set[int] = set()
        self.rooms: list[int] = []
        self.objects: list[int] = []
        self.coloured: list[bool] = []
        self.walked: set[int] = set()  # rooms already described as walked through

    def pick(self, options):
        if self.verbosity <= -2:  # compressing: one of the shortest wordings
            n = min(len(s.split()) for s in options)
            short = [s for s in options if len(s.split()) == n]
            return short[0] if len(short) == 1 or self.rng.random() >= self.variety else short[self.rng.randrange(len(short))]
        if len(options) == 1 or self.rng.random() >= self.variety:
            return options[0]
        return options[self.rng.randrange(len(options))]

    def chance(self, p: float) -> bool:
        return self.rng.random() < p

    def verb(self) -> str:
        return self.pick(MOVE_VERBS)


def _room_np(v: _Voice, hs: House, room: int, article: bool = True) -> str:
    v.rooms.append(room)
    name = v.pick(ROOM_WORDS[C.ROOM_TYPES[hs.rtype(room)]])
    return f"the {name}" if article else name


def _object_np(v: _Voice, hs: House, o: int, definite: bool = True) -> str:
    """'the red chair' (or 'the piano' when the class is unique in the house, sometimes)."""
    cls = C.OBJECT_CLASSES[int(hs.obj_cls[o])]
    col = C.COLOURS[int(hs.obj_col[o])]
    noun = v.pick(OBJECT_WORDS[cls])
    colour = v.pick(COLOUR_WORDS[col])
    with_colour = not (hs.cls_count[o] == 1 and v.chance(0.25 * v.cfg.variety))
    v.used.add(o)
    v.objects.append(int(hs.obj_idx[o]))
    v.coloured.append(with_colour)
    phrase = f"{colour} {noun}" if with_colour else noun
    if definite:
        return f"the {phrase}"
    return ("an " if phrase[0] in "aeiou" else "a ") + phrase


def _choose_object(v: _Voice, hs: House, cands: list[int]) -> int | None:
    """Weighted choice preferring class+colour unique in the house; never reuse one."""
    cands = [o for o in cands if o not in v.used]
    if not cands:
        return None
    w = []
    for o in cands:
        if hs.key_count[o] == 1:
            w.append(6.0)
        elif sum(1 for p in cands if hs.obj_cls[p] == hs.obj_cls[o] and hs.obj_col[p] == hs.obj_col[o]) == 1:
            w.append(1.5)
        else:
            w.append(0.5)
    return v.rng.choices(cands, weights=w)[0]


def _side_word(side: float) -> str:
    return "right" if side > 0 else "left"


def _turn_phrase(v: _Voice, deg: float, first: bool) -> str | None:
    a = abs(deg)
    side = _side_word(deg)
    if a < (25.0 if first else 20.0):
        return None
    if a < 70.0:
        if v.chance(v.cfg.omit) and not first:
            return None
        return v.pick((f"turn slightly {side}", f"bear {side}", f"veer {side}", f"make a slight {side}",
                       f"turn a little to the {side}", f"go slightly {side}"))
    if a < 140.0:
        return v.pick((f"turn {side}", f"make a {side}", f"take a {side}", f"turn to the {side}",
                       f"make a {side} turn", f"turn to your {side}", f"hang a {side}", f"take a {side} turn"))
    return v.pick(("turn around", "turn back", "turn all the way around", "turn around completely"))


def _named(v: _Voice, hs: House, room: int, p_keep: float = 1.0) -> bool:
    """Whether to name ``room`` (known category, not omitted)."""
    if room < 0 or hs.rtype(room) < 0:
        return False
    return not v.chance(v.cfg.omit) and v.chance(p_keep)


def _landmark_phrase(v: _Voice, path: Path, seg: Seg, where: str, o: int, k: int) -> str:
    hs = path.hs
    np_ = _object_np(v, hs, o)
    if hs.obj_cls[o] == C.OBJECT_INDEX["rug"] and where == "past" and path.obj_edge_dist[o, k] <= 0.0:
        return v.pick((f"across {np_}", f"over {np_}"))
    if where == "towards":
        return v.pick((f"towards {np_}", f"toward {np_}", f"on towards {np_}", f"until you reach {np_}"))
    side = _side_word(path.obj_side[o, k])
    if v.verbosity >= 0 and v.chance(0.25):
        return v.pick((f"past {np_} on your {side}", f"with {np_} on your {side}", f"keeping {np_} on your {side}"))
    return v.pick((f"past {np_}", f"by {np_}", f"past {np_}", f"alongside {np_}"))


def _move_phrase(v: _Voice, path: Path, j: int, seg: Seg, last_into_goal_door: bool) -> tuple[str, bool]:
    """(movement part of segment j: room transition / room / landmark, whether it is a bare filler)."""
    phrase = _move_words(v, path, j, seg, last_into_goal_door)
    generic = not seg.crossing and phrase.split()[-1] in ("forward", "ahead", "straight", "steps")
    return phrase, generic


def _move_words(v: _Voice, path: Path, j: int, seg: Seg, last_into_goal_door: bool) -> str:
    hs = path.hs
    verb = v.verb()
    p_lm = v.cfg.p_landmark * {-3: 0.0, -2: 0.25, -1: 0.5, 0: 1.0, 1: 1.6, 2: 2.0}[max(-3, min(2, v.verbosity))]
    lm = ""
    if v.chance(p_lm):
        cands = path.seg_candidates(seg, v.cfg.landmark_radius)
        o = _choose_object(v, hs, [c[0] for c in cands])
        if o is not None:
            _, k, where = next(c for c in cands if c[0] == o)
            lm = " " + _landmark_phrase(v, path, seg, where, o, k)
    ta, tb = hs.rtype(seg.room_a), hs.rtype(seg.room_b)
    hall, out, stairs = C.ROOM_INDEX["hallway"], C.ROOM_INDEX["outdoors"], C.ROOM_INDEX["stairs"]
    if seg.via is not None and _named(v, hs, seg.via, 0.9):
        through = _room_np(v, hs, seg.via)
        if last_into_goal_door or not _named(v, hs, seg.room_b):
            return v.pick((f"{verb} through {through}{lm}", f"cross {through}{lm}", f"{verb} across {through}{lm}"))
        b = _room_np(v, hs, seg.room_b)
        return v.pick((f"{verb} through {through}{lm} into {b}", f"cross {through}{lm} into {b}",
                       f"{verb} across {through}{lm} and into {b}"))
    if seg.crossing and not last_into_goal_door:
        name_a = _named(v, hs, seg.room_a, 0.75 if j == 0 else 0.5)
        name_b = _named(v, hs, seg.room_b, 0.9)
        if not name_b and not name_a:
            return v.pick((f"{verb} through the doorway{lm}", f"{verb} through the door{lm}",
                           f"exit the room{lm}", f"{verb} into the next room{lm}"))
        if tb == out and name_b:
            opts = [f"{verb} outside{lm}", f"step outside{lm}"] if v.chance(0.5) else [f"{verb} out to {_room_np(v, hs, seg.room_b)}{lm}"]
            if "outside" in opts[0]:
                v.rooms.append(seg.room_b)
            return v.pick(opts)
        if ta == hall and name_a and seg.e - seg.s >= 2 and seg.room_a not in v.walked and v.verbosity > -3:
            v.walked.add(seg.room_a)  # a walk along the hallway that ends in a doorway
            a = _room_np(v, hs, seg.room_a)
            if name_b:
                b = _room_np(v, hs, seg.room_b)
                return v.pick((f"{verb} down {a}{lm} into {b}", f"{verb} down {a}{lm} and enter {b}",
                               f"{verb} along {a}{lm} into {b}", f"continue down {a}{lm} into {b}"))
            return v.pick((f"{verb} down {a}{lm} and through the doorway", f"{verb} along {a}{lm} and through the door"))
        if ta == hall and not name_b:  # "exit the hallway" is not how people say it
            return v.pick((f"{verb} through the doorway{lm}", f"{verb} through the door{lm}", f"{verb} into the next room{lm}"))
        if name_a and ta != hall and (not name_b or v.chance(0.4)):
            a = _room_np(v, hs, seg.room_a)
            if name_b and v.chance(0.5):
                b = _room_np(v, hs, seg.room_b)
                if lm:
                    return v.pick((f"exit {a}{lm} into {b}", f"leave {a}{lm} and enter {b}"))
                return v.pick((f"exit {a} into {b}", f"leave {a} and enter {b}", f"{verb} out of {a} and into {b}",
                               f"{verb} from {a} into {b}"))
            return v.pick((f"exit {a}{lm}", f"leave {a}{lm}", f"{verb} out of {a}{lm}", f"step out of {a}{lm}"))
        b = _room_np(v, hs, seg.room_b)
        if tb == stairs:
            return v.pick((f"{verb}{lm} to {b}", f"{verb}{lm} over to {b}"))
        if tb == hall:
            return v.pick((f"{verb}{lm} out into {b}", f"{verb}{lm} into {b}", f"enter {b}{lm}", f"step{lm} into {b}"))
        if lm:
            return v.pick((f"{verb}{lm} into {b}", f"{verb}{lm} and enter {b}", f"enter {b}{lm}"))
        return v.pick((f"enter {b}", f"{verb} into {b}", f"step into {b}", f"{verb} through the door into {b}",
                       f"{verb} into {b} through the doorway"))
    # within one room (or walking up to the goal's door from this side)
    if ta == hall and seg.room_a not in v.walked and _named(v, hs, seg.room_a, 0.9):
        v.walked.add(seg.room_a)
        a = _room_np(v, hs, seg.room_a)
        return v.pick((f"{verb} down {a}{lm}", f"{verb} along {a}{lm}", f"{verb} through {a}{lm}",
                       f"continue down {a}{lm}"))
    if (ta >= 0 and ta != hall and (j == 0 or not lm) and seg.room_a not in v.walked and v.verbosity > -3
            and _named(v, hs, seg.room_a, 0.45 if j == 0 else 0.25)):
        v.walked.add(seg.room_a)
        a = _room_np(v, hs, seg.room_a)
        if ta == stairs:
            return v.pick((f"{verb} past {a}{lm}", f"{verb} by {a}{lm}"))
        return v.pick((f"{verb} through {a}{lm}", f"{verb} across {a}{lm}"))
    if lm:
        return v.pick((f"{verb}{lm}", f"{verb} forward{lm}", f"{verb} straight{lm}"))
    if seg.length < 3.0:
        return v.pick((f"{verb} forward", f"{verb} a few steps forward", f"{verb} ahead a few steps", f"{verb} straight"))
    return v.pick((f"{verb} forward", f"{verb} straight ahead", f"{verb} straight", f"{verb} ahead", "continue forward"))


def _stop_clause(v: _Voice, path: Path) -> tuple[str, bool]:
    """(clause, names the goal viewpoint's room category)."""
    hs = path.hs
    goal = path.nodes[-1]
    groom = int(hs.vp_room[goal])  # the labelled room of the goal
    eff = path.rooms[-1]
    gtype = hs.rtype(groom)
    rooms_here = {eff, groom} | (set(int(r) for r in hs.door_rooms[path.goal_door]) if path.goal_door >= 0 else set())
    cands = path.node_candidates(len(path.nodes) - 1, v.cfg.goal_radius, rooms_here)
    stop = v.pick(STOP_WORDS)
    o = _choose_object(v, hs, cands) if cands and not v.chance(0.5 * v.cfg.omit) else None
    last = path.segs[-1]
    entered = last.crossing and last.e == len(path.nodes) - 1 and path.goal_door < 0
    if path.goal_door >= 0 and gtype >= 0 and (o is None or v.chance(0.5)):
        prev = path.rooms[-2]
        other = [int(r) for r in hs.door_rooms[path.goal_door] if r != groom and hs.rtype(int(r)) >= 0]
        if prev == groom and other:  # reached from inside the goal's labelled room: name where the door leads
            r = _room_np(v, hs, other[0])
            return v.pick((f"{stop} in the doorway to {r}", f"{stop} at the door to {r}",
                           f"{stop} at the door leading to {r}", f"{stop} at the door into {r}")), hs.rtype(other[0]) == gtype
        r = _room_np(v, hs, groom)
        bare = r[4:]
        return v.pick((f"{stop} in the doorway of {r}", f"{stop} by the door of {r}", f"{stop} at {r} door",
                       f"{stop} at the entrance to {r}", f"{stop} in the {bare} doorway")), True
    if o is not None:
        lm = _object_np(v, hs, o)
        rel = v.pick(("next to", "by", "beside", "near", "in front of" if path.obj_node_dist[o, -1] <= 1.2 else "near"))
        if gtype >= 0 and groom >= 0 and v.chance(0.45 + 0.25 * v.verbosity):
            r = _room_np(v, hs, groom)
            return v.pick((f"{stop} {rel} {lm} in {r}", f"{stop} in {r} {rel} {lm}")), True
        return v.pick((f"{stop} {rel} {lm}", f"{stop} once you reach {lm}", f"{stop} when you get to {lm}",
                       f"{stop} {rel} {lm} and wait there" if stop != "wait" else f"{stop} {rel} {lm}")), False
    if gtype >= 0 and groom >= 0 and not v.chance(0.3 * v.cfg.omit):
        r = _room_np(v, hs, groom)
        if entered and groom == eff:
            return v.pick((f"{stop} as soon as you enter {r}", f"{stop} just inside {r}", f"{stop} once you are inside {r}",
                           f"{stop} once you enter {r}")), True
        return v.pick((f"{stop} in {r}", f"{stop} inside {r}", f"{stop} there in {r}")), True
    return v.pick((f"{stop} there", f"{stop}", f"{stop} right there")), False


def _distractor(v: _Voice, path: Path) -> tuple[int, str] | None:
    """A true but unneeded detail about an object along the path: (segment index, sentence)."""
    hs = path.hs
    options = []
    for j, seg in enumerate(path.segs):
        for o, k, _ in path.seg_candidates(seg, v.cfg.landmark_radius + 0.4):
            if o not in v.used:
                options.append((j, o, k))
    if not options:
        return None
    j, o, k = options[v.rng.randrange(len(options))]
    np_ = _object_np(v, hs, o, definite=False)
    side = _side_word(path.obj_side[o, k])
    return j, v.pick((f"you will pass {np_} on your {side}", f"there is {np_} on your {side}",
                      f"you will see {np_} on your {side}", f"you should see {np_} to your {side}"))


def _render(sentences: list[list[str]], v: _Voice) -> str:
    out = []
    for clauses in sentences:
        s = clauses[0]
        for c in clauses[1:]:
            s += v.rng.choice((", then ", " and ", ", ", ", then ", " and then "))
            s += c
        out.append(s[0].upper() + s[1:] + ".")
    return " ".join(out)


def _speak(path: Path, v: _Voice) -> tuple[str, bool]:
    segs = path.segs
    clauses: list[tuple[int, str]] = []  # (segment, clause)
    into_goal_door = path.goal_door >= 0
    for j, seg in enumerate(segs):
        last = j == len(segs) - 1
        turn = _turn_phrase(v, seg.turn, first=(j == 0))
        if v.verbosity <= -3 and turn is not None and abs(seg.turn) < 70.0 and j > 0:
            turn = None
        move, filler = _move_phrase(v, path, j, seg, last and into_goal_door)
        if turn is None:
            if not (filler and j > 0 and clauses):  # a bare "walk forward" after another clause says nothing
                clauses.append((j, move))
            continue
        at = ""
        if j > 0 and v.verbosity >= 0 and v.chance(0.5 * v.cfg.p_landmark):
            cands = path.node_candidates(seg.s, v.cfg.landmark_radius, {path.rooms[seg.s], path.rooms[seg.s - 1]})
            o = _choose_object(v, path.hs, cands)
            if o is not None:
                at = _object_np(v, path.hs, o)
        if filler and v.verbosity <= -3:
            clauses.append((j, turn))
            continue
        words = move.split()
        if (words[0] in MOVE_VERBS and len(words) > 1 and words[1] in _CONTRACT and turn.split()[-1] in ("left", "right")
                and v.chance(0.6)):
            move = " ".join(words[1:])  # "turn left into the kitchen"
            clauses.append((j, f"{turn} at {at} {move}" if at else f"{turn} {move}"))
            continue
        if at:
            clauses.append((j, v.pick((f"{turn} at {at} and {move}", f"at {at}, {turn} and {move}",
                                       f"{turn} at {at}, then {move}"))))
        else:
            clauses.append((j, v.pick((f"{turn} and {move}", f"{turn}, then {move}", f"{turn} to {move}"
                                       if not move.startswith(("continue", "step ", "enter", "exit", "leave")) else f"{turn} and {move}"))))
    distract = None
    if v.verbosity >= 0 and (v.chance(v.cfg.distract) or v.verbosity >= 2):
        distract = _distractor(v, path)
    stop, names_goal = _stop_clause(v, path)
    # sentences: group clauses, 1-3 per sentence
    sentences: list[list[str]] = [[]]
    for idx, (j, c) in enumerate(clauses):
        if sentences[-1] and (len(sentences[-1]) >= 2 or v.chance(0.45)):
            sentences.append([])
        sentences[-1].append(c)
        if distract is not None and distract[0] == j and idx + 1 < len(clauses) and clauses[idx + 1][0] != j:
            sentences.append([distract[1]])
            sentences.append([])
            distract = None
    sentences = [s for s in sentences if s]
    if distract is not None:
        sentences.append([distract[1]])
        sentences.append([stop])
    elif len(sentences[-1]) >= 2 or v.chance(0.5):
        sentences.append([stop])
    else:
        sentences[-1].append(stop)
    return _render(sentences, v), names_goal


def _one(path: Path, cfg: SpeakerConfig, rng_key: str) -> InstructionInfo:
    """One instruction within [min_words, max_words], near a length target drawn per instruction.

    The target ~ N(target_words, target_spread) clipped to the bounds; the speaker tries detail
    levels (0, then shorter or longer) until one lands within 3 words of it, and keeps the closest
    one inside the bounds (trying other random draws if none is).
    """
    target = random.Random(rng_key).gauss(cfg.target_words, cfg.target_spread)
    target = min(max(target, cfg.min_words), cfg.max_words)
    best, best_key = None, (math.inf, math.inf)

    def attempt(level: int, variant: int):
        nonlocal best, best_key
        v = _Voice(random.Random(f"{rng_key}/{level}/{variant}"), cfg, level)
        text, names_goal = _speak(path, v)
        n = word_count(text)
        err = max(cfg.min_words - n, 0) + max(n - cfg.max_words, 0)
        key = (err, abs(n - target))
        if key < best_key:
            best_key = key
            best = InstructionInfo(text=text, words=n, rooms=list(v.rooms), landmarks=list(v.objects),
                                   coloured=list(v.coloured), names_room=bool(v.rooms),
                                   names_landmark=any(v.coloured), final_names_goal_room=names_goal)
        return n, err

    level, step, tried = 0, 0, set()
    while level not in tried and -3 <= level <= 2:
        tried.add(level)
        n, err = attempt(level, 0)
        if err == 0 and abs(n - target) <= 3:
            break
        want = -1 if n > target else 1
        if step and want != step and best_key[0] == 0:
            break  # overshot: the closest so far is as good as it gets
        step = want
        level += want
    variant = 1
    while best_key[0] > 0 and variant <= 24:  # out of bounds everywhere so far: other draws, all levels
        attempt((-3, -2, -1, 0, 1, 2)[variant % 6], variant)
        variant += 1
    return best


def describe(houses, episodes, i: int, cfg: SpeakerConfig = SpeakerConfig(), _cache: dict | None = None) -> list[InstructionInfo]:
    """``cfg.num_instructions`` distinct instructions (with annotations) for episode ``i``."""
    cache = {} if _cache is None else _cache
    h = int(episodes.house[i])
    if h not in cache:
        cache[h] = House(houses, h)
    nodes = path_nodes(episodes, i)
    path = Path(cache[h], nodes, float(episodes.heading[i]), cfg)
    base = f"{cfg.seed}/{int(episodes.path_id[i])}/{h}/{nodes[0]}/{nodes[-1]}"
    return distinct(lambda k: _one(path, cfg, f"{base}/{k}"), cfg.num_instructions)
