"""v2's clause and sentence grammar: a route plan's steps become clauses (turn, move, stop, asides) and the
clauses become sentences (connectives, subordinate "after passing ...", "once you have entered ...").

``speak(voice)`` returns the instruction's text; everything it asserts is in ``voice.claims``.
Annotator variation lives here: a step may be merged into the next one ("walk through the kitchen into the
dining room") or, when minor (a small turn inside a room), left out; a start sentence, asides ("you will see a
piano on your left") and the goal's description come and go with the annotator's detail level.
"""

from __future__ import annotations

import re

import numpy as np

from vlnjax.env import constants as C
from vlnjax.env.language.speaker import lexicon as L
from vlnjax.env.language.speaker import objects as O
from vlnjax.env.language.speaker.realise import HALL, OUT, STAIRS, Clause, Voice

STAIRS_PASS = ("walk past", "go past", "pass", "walk around", "go around", "walk by")  # the stairs are not crossed
_CONTRACT = ("into", "down", "through", "past", "towards", "toward", "out", "across", "along", "by", "between", "up")


def _choose(v: Voice, cands, k: int):
    """Up to k landmarks, weighted by their score, never an object twice."""
    out = []
    pool = [c for c in cands if c.obj not in v.used and (c.other < 0 or c.other not in v.used)]
    while pool and len(out) < k:
        c = v.rng.choices(pool, weights=[c.score for c in pool])[0]
        out.append(c)
        taken = {c.obj, c.other}
        pool = [p for p in pool if p.obj not in taken and p.other not in taken]
    return out


def _room_part(v: Voice, plan, step, last: bool, walked: set) -> tuple[str, str]:
    """(verb, rest) of a segment's room transition or walk ('exit', 'the bedroom into the hallway')."""
    sc, seg = v.sc, step.seg
    last_to_goal_door = last and plan.goal.door >= 0
    ta, tb = sc.rtype(seg.room_a), sc.rtype(seg.room_b)
    move = v.pick(L.MOVE)
    if seg.via is not None and sc.rtype(seg.via) >= 0:
        through = v.room_np(seg.via)
        verb = v.pick(L.CROSS) if sc.rtype(seg.via) != STAIRS else v.pick(STAIRS_PASS)
        if last_to_goal_door or tb < 0 or v.chance(0.25):
            return verb, through
        return verb, f"{through} {v.pick(('into', 'and into', 'to', 'and enter'))} {v.room_np(seg.room_b)}"
    if seg.room_a != seg.room_b and not last_to_goal_door:
        dt = step.door_taken
        if dt is not None and dt.ordinal and ta == HALL and v.chance(v.level(0.35, 0.9)):
            word, s, noisy = v.side(dt.side)
            v.claim("door", node=dt.start, edge=dt.edge, side=s, count=dt.ordinal, room=dt.room, noisy=noisy)
            door = v.door_np(dt.door, zipf=2.0)
            sp = v.side_phrase(word)
            verb = v.pick(("take", "go through", "enter", "walk through", "use", "go into", "head through",
                           "turn into"))
            into = ""
            if tb >= 0 and v.chance(0.6):
                into = f" {v.pick(('into', 'to enter', 'leading into', 'to get into', 'into'))} {v.room_np(dt.room)}"
            return verb, f"the {L.ORDINALS[dt.ordinal]} {door} {sp}{into}"
        if ta >= 0 and ta != HALL and (tb < 0 or v.chance(0.35)):
            a = v.room_np(seg.room_a)
            if tb >= 0 and v.chance(0.5):
                glue = v.pick(("into", "and go into", "and enter", "and step into", "to"))
                return v.pick(L.EXIT), f"{a} {glue} {v.room_np(seg.room_b)}"
            return v.pick(L.EXIT), a
        if ta == HALL and seg.e - seg.s >= 2 and seg.room_a not in walked and v.chance(0.6) and tb >= 0:
            walked.add(seg.room_a)
            glue = v.pick(("into", "and into", "and enter", "to", "until you reach"))
            return v.pick(L.FOLLOW), f"{v.room_np(seg.room_a)} {glue} {v.room_np(seg.room_b)}"
        if tb < 0:
            return move, v.pick(("through the doorway", "through the door", "into the next room",
                                 "through the opening"))
        if ta == OUT and tb >= 0 and v.chance(0.3):
            return move, f"{v.pick(('back indoors', 'back inside', 'indoors', 'inside'))} {v.pick(('into', 'to'))} " \
                         f"{v.room_np(seg.room_b)}"
        b = v.room_np(seg.room_b)
        if tb == OUT and b == "outside":
            return move, v.pick(("outside", "outdoors", "out the door", "out of the house", "out into the open"))
        if tb == STAIRS:
            return move, f"{v.pick(('to', 'over to', 'towards'))} {b}"
        if v.chance(0.5):
            return v.pick(L.ENTER), b
        return move, f"{v.pick(('into', 'through the door into', 'through the doorway into', 'on into', 'inside'))} {b}"
    room = seg.room_a
    if room >= 0 and sc.rtype(room) >= 0 and room not in walked:
        t = sc.rtype(room)
        if t == HALL and v.chance(0.75):
            walked.add(room)
            if last and plan.goal.hall_end and v.chance(0.4):
                v.claim("hall_end", node=len(plan.nodes) - 1)
                return v.pick(L.FOLLOW), f"{v.room_np(room)} {v.pick(L.LONG)}"
            return v.pick(L.FOLLOW), v.room_np(room)
        if t != HALL and v.chance(v.level(0.1, 0.4)):
            walked.add(room)
            return v.pick(L.CROSS) if t != STAIRS else v.pick(STAIRS_PASS), v.room_np(room)
    return move, v.pick(L.DIRECTLY, zipf=1.6) if v.chance(0.6) else ""


def move_clause(v: Voice, plan, step, last: bool, walked: set) -> Clause:
    """The move of a step: room part, landmarks, doorways passed, distance."""
    verb, rest = _room_part(v, plan, step, last, walked)
    filler = rest in L.DIRECTLY or not rest
    pps = []
    n = (1 if v.chance(v.level(0.6, 0.95) * (1.0 - 0.5 * v.terse)) else 0) + (1 if v.chance(v.level(-0.1, 0.4)) else 0)
    for lm in _choose(v, step.landmarks, n):
        pp = v.landmark_pp(lm, step.index)
        if pp:
            pps.append(pp)
    if step.doors_passed and v.chance(v.level(-0.1, 0.3)):
        d = step.doors_passed[v.rng.randrange(len(step.doors_passed))]
        pps.append(v.door_past_pp(d))
    dist = ""
    if step.seg.length >= 1.0 and ((filler and not pps and v.chance(v.level(-0.1, 0.5)))
                                   or v.chance(v.level(-0.2, 0.2))):
        dist = v.distance(step.seg.length, step.seg.s, step.seg.e)
    parts = [rest] if rest else []  # the room part (the verb's object, "into the kitchen", "straight") comes first
    if (pps and rest and not filler and pps[0].startswith(("past", "by", "beside", "alongside"))
            and rest.startswith(("into", "to ", "through", "down", "along", "over", "towards", "inside"))
            and v.chance(0.3)):
        parts = pps[:1] + parts + pps[1:]  # "walk past the sofa into the kitchen"
    else:
        parts += pps
    if dist:
        parts.append(dist)
    if filler and len(pps) == 1 and not dist and pps[0].startswith("past ") and v.chance(0.5):
        verb, parts = v.pick(L.PASS), [pps[0][5:]]  # "walk past the piano", "pass the piano on your left"
    joined = parts[0] if parts else ""
    for p in parts[1:]:
        joined += v.pick((" ", ", ", " ")) + p
    if not joined and verb in L.MOVE:
        joined = v.pick(L.DIRECTLY)
    c = Clause(verb, joined, step.index)
    c.filler = filler and not pps and not dist
    return c


def turn_move(v: Voice, plan, j: int, walked: set) -> list[Clause]:
    """The clauses of step j: its turn (maybe at a landmark) and its move."""
    step = plan.steps[j]
    last = j == len(plan.steps) - 1
    turn = None if (step.seg.crossing and v.chance(0.6 * v.terse)) else v.turn_words(step.seg.turn, j == 0, step.seg.s)
    move = move_clause(v, plan, step, last, walked)
    if turn is None:
        if move.filler and j > 0 and v.chance(v.level(0.8, 0.1)):
            return []  # "walk forward" after another clause says nothing
        return [move]
    if move.filler and v.chance(v.level(0.8, 0.1)):
        move = None
    at = ""
    if step.at_turn and v.chance(v.level(0.05, 0.5)):
        lm = _choose(v, step.at_turn, 1)
        if lm:
            np_, noisy = v.obj_np(lm[0].obj)
            v.claim("turn_at", objects=(int(v.sc.obj_idx[lm[0].obj]),), node=lm[0].node, noisy=noisy)
            at = np_
    if at:
        form = v.pick(("{t} at {a}", "at {a}, {t}", "when you {r} {a}, {t}", "{t} when you {r} {a}",
                       "once you {r} {a}, {t}", "{t} just after {a}", "{t} by {a}", "{t} next to {a}",
                       "as soon as you {r} {a}, {t}", "upon reaching {a}, {t}", "on reaching {a}, {t}"))
        turn = form.format(t=turn, a=at, r=v.pick(L.ARRIVE, zipf=1.1))
    if move is None:
        return [Clause(turn.split()[0], " ".join(turn.split()[1:]), j, subordinate_ok=False)]
    words = move.imp().split()
    if (len(words) > 1 and words[0] in L.MOVE and words[1] in _CONTRACT and turn.split()[-1] in ("left", "right")
            and v.chance(0.6)):
        return [Clause(turn.split()[0], " ".join(turn.split()[1:] + words[1:]), j, subordinate_ok=False)]
    glue = v.pick((" and ", ", then ", " and then ", " to ", ", and ", " and ", ". ")) if not move.imp().startswith(
        ("continue", "carry", "keep")) else v.pick((" and ", ", then "))
    if glue == " to " and move.verb not in L.MOVE:
        glue = " and "
    if glue == ". ":
        return [Clause(turn.split()[0], " ".join(turn.split()[1:]), j, subordinate_ok=False), move]
    return [Clause(turn.split()[0], " ".join(turn.split()[1:]) + glue + move.imp(), j, subordinate_ok=False)]


def start_sentence(v: Voice, plan) -> str:
    """An optional sentence (or opening clause) about where the agent starts."""
    st, sc = plan.start, v.sc
    r = plan.path.rooms[0]
    opts = []
    if st.near and v.chance(v.level(-0.1, 0.3)):
        o = st.near[v.rng.randrange(len(st.near))]
        np_, noisy = v.obj_np(o)
        v.claim("start_near", objects=(int(sc.obj_idx[o]),), node=0, noisy=noisy)
        opts.append(v.pick((f"You are standing next to {np_}.", f"You start next to {np_}.", f"Starting beside {np_},",
                            f"Begin next to {np_}.", f"You are near {np_}.")))
    elif st.facing and v.chance(v.level(-0.1, 0.3)):
        o = st.facing[v.rng.randrange(len(st.facing))]
        np_, noisy = v.obj_np(o)
        v.claim("start_facing", objects=(int(sc.obj_idx[o]),), node=0, noisy=noisy)
        opts.append(v.pick((f"You are facing {np_}.", f"With {np_} in front of you,", f"Facing {np_},",
                            f"You should be facing {np_}.")))
    elif st.behind and v.chance(v.level(-0.1, 0.25)):
        o = st.behind[v.rng.randrange(len(st.behind))]
        np_, noisy = v.obj_np(o)
        v.claim("start_behind", objects=(int(sc.obj_idx[o]),), node=0, noisy=noisy)
        opts.append(v.pick((f"With {np_} {v.pick(L.BEHIND)},", f"{np_[0].upper()}{np_[1:]} is {v.pick(L.BEHIND)}.",
                            f"Keep {np_} {v.pick(L.BEHIND)} and")))
    elif r >= 0 and sc.rtype(r) >= 0 and v.chance(v.level(-0.1, 0.3)):
        rn = v.room_np(r)
        if rn == "outside":
            return "You are outside."
        opts.append(v.pick((f"You are in {rn}.", f"Starting in {rn},", f"You start in {rn}.", f"From {rn},",
                            f"You are standing in {rn}.", f"Begin in {rn}.")))
    return opts[0] if opts else ""


def stop_clause(v: Voice, plan) -> str:
    sc, g = v.sc, plan.goal
    groom = plan.goal_room
    stop = v.pick(L.STOP, zipf=1.4)
    rels = list(g.relations)
    v.rng.shuffle(rels)
    order = {"next to": 3, "between": 3, "in front of": 2.5, "near": 1.2, "left": 1.5, "right": 1.5, "before": 1.0,
             "past": 1.0, "on": 1.5}
    rels.sort(key=lambda r: -order[r[0]] * (0.5 + v.rng.random()) * (0.3 if any(o in v.used for o in r[1]) else 1.0))
    options = []
    if g.door >= 0 and v.chance(0.6):
        others = [int(r) for r in sc.door_rooms[g.door] if sc.rtype(int(r)) >= 0 and r != plan.path.rooms[-2]]
        r = others[0] if others else groom
        if r >= 0 and sc.rtype(r) >= 0:
            v.claim("goal_door", node=len(plan.nodes) - 1, room=r)
            rn = v.room_np(r, brief=True)
            door = v.door_np(g.door, words=("doorway", "doorway", "entrance", "opening", "threshold"))
            options.append(v.pick((f"{stop} in the {door} of {rn}", f"{stop} at the {door} to {rn}",
                                   f"{stop} at the entrance to {rn}",
                                   f"{stop} in the {door} leading to {rn}", f"{stop} at the threshold of {rn}",
                                   f"{stop} just at the {door} of {rn}")))
    if not options and rels and v.chance(v.level(0.75, 0.95)):
        rel, objs = rels[0]
        nps = []
        noisy = False
        for o in objs:
            p, n = v.obj_np(o, room=len(objs) == 1 and v.chance(0.4))
            nps.append(p)
            noisy |= n
        v.claim("at_goal", objects=tuple(int(sc.obj_idx[o]) for o in objs), node=len(plan.nodes) - 1, relation=rel,
                noisy=noisy)
        x = nps[0]
        if rel == "between":
            options.append(v.pick((f"{stop} between {nps[0]} and {nps[1]}",
                                   f"{stop} in between {nps[0]} and {nps[1]}")))
        elif rel in ("left", "right"):
            word, s, ns = v.side(1 if rel == "right" else -1)
            if ns:
                v.claims[-1] = v.claims[-1].__class__(**{**v.claims[-1].__dict__, "relation": word, "noisy": True})
            sp = v.side_phrase(word)
            options.append(v.pick((f"{stop} with {x} {sp}", f"{stop} when {x} is {sp}", f"{stop} once {x} is {sp}",
                                   f"{stop} so that {x} is {sp}")))
        else:
            words = {"next to": L.NEAR[:9] + ("level with", "in line with", "up against", "flush with",
                                               "at the side of", "immediately next to", "directly beside",
                                               "very close to"),
                     "near": ("near", "close to", "by", "in the vicinity of", "not far from", "fairly close to",
                              "quite near", "pretty close to", "somewhere near", "a short way from", "around"),
                     "in front of": L.FRONT, "before": ("just before", "before you reach", "before you get to",
                                                        "just short of", "shortly before"),
                     "past": ("just past", "once you have passed", "just after", "after passing", "shortly after"),
                     "on": ("on", "on top of", "standing on")}[rel]
            options.append(f"{stop} {v.pick(words)} {x}")
    if not options and g.hall_end and v.chance(0.7):
        v.claim("hall_end", node=len(plan.nodes) - 1)
        options.append(f"{stop} at the {v.pick(L.END_WORDS)} of {v.room_np(plan.path.rooms[-1], brief=True)}")
    if not options and g.just_inside and v.chance(0.6):
        v.claim("just_inside", node=len(plan.nodes) - 1, room=plan.path.rooms[-1])
        rn = v.room_np(plan.path.rooms[-1], brief=True)
        options.append(v.pick((f"{stop} just inside {rn}", f"{stop} as soon as you enter {rn}",
                               f"{stop} once you are inside {rn}",
                               f"{stop} just after you enter {rn}", f"{stop} just past the entrance of {rn}")))
    if not options and g.middle and v.chance(0.6):
        v.claim("middle", node=len(plan.nodes) - 1, room=plan.path.rooms[-1])
        options.append(f"{stop} in the {v.pick(L.MIDDLE)} of {v.room_np(plan.path.rooms[-1], brief=True)}")
    if not options and groom >= 0 and sc.rtype(groom) >= 0 and v.chance(v.level(0.5, 0.9)):
        rn = v.room_np(groom, brief=True)
        options.append(v.pick((f"{stop} in {rn}", f"{stop} inside {rn}", f"{stop} once you are in {rn}",
                               f"{stop} there in {rn}")) if rn != "outside" else f"{stop} outside")
    if not options:
        alone = stop if stop in L.STOP_ALONE else v.pick(L.STOP_ALONE, zipf=1.5)
        options.append(v.pick((f"{stop} there", alone, f"{stop} here", f"{stop} at that point")))
    out = options[0]
    rest = out[len(stop):].strip() if out.startswith(stop + " ") else ""
    if rest.startswith(("next", "near", "by", "beside", "in ", "at ", "between", "close", "just", "on ")) \
            and v.chance(0.12):
        # "your destination is next to the piano"
        out = v.pick((f"your {v.pick(L.GOAL)} is {rest}", f"{v.pick(L.YOU_ARE)} done once you are {rest}",
                      f"{v.pick(L.YOU_ARE)} at your {v.pick(L.GOAL)} when you are {rest}"))
    elif v.chance(v.level(0.02, 0.3)):
        out += " " + v.pick(L.STOP_TAIL)
    return out


def asides(v: Voice, plan) -> list[tuple[int, str]]:
    """(step, sentence) of true remarks the route does not need: 'You will see a piano on your left.'"""
    out = []
    if v.chance(v.level(-0.1, 0.5)):
        cands = [(j, lm) for j, st in enumerate(plan.steps) for lm in st.landmarks
                 if lm.kind == "past" and lm.obj not in v.used]
        if cands:
            j, lm = cands[v.rng.randrange(len(cands))]
            np_, noisy = v.obj_np(lm.obj, definite=False)
            word, s, ns = v.side(lm.side)
            v.claim("past", objects=(int(v.sc.obj_idx[lm.obj]),), edge=lm.edge, side=s, noisy=noisy or ns)
            sp = v.side_phrase(word)
            if v.chance(0.5):
                out.append((j, f"{v.pick(L.THERE_IS)} {np_} {sp}."))
            else:
                out.append((j, f"{v.pick(('you will', 'you should', 'you may', 'you might', 'you'))} "
                               f"{v.pick(L.SEE)} {np_} {sp}."))
    if v.chance(v.level(-0.2, 0.3)):
        rooms = [r for r in dict.fromkeys(plan.path.rooms) if r >= 0 and v.sc.rtype(r) >= 0]
        own = [(r, o) for r in rooms for o in np.nonzero(plan.visible)[0]
               if int(v.sc.obj_room[o]) == r and o not in v.used and v.sc.obj_cls[o] != C.OBJECT_INDEX["rug"]]
        if own:
            r, o = own[v.rng.randrange(len(own))]
            same = [int(q) for q in range(len(v.sc.obj_cls))
                    if int(v.sc.obj_room[q]) == r and v.sc.obj_cls[q] == v.sc.obj_cls[o]]
            if len(same) >= 2 and v.chance(0.6):  # "the dining room has four chairs": a count of the whole room
                out.append(_count_aside(v, plan, r, same))
                return out + _too_far(v, plan)
            rn = v.room_np(r, brief=True)
            np_, noisy = v.obj_np(int(o), definite=False)
            v.claim("room_has", objects=(int(v.sc.obj_idx[o]),), room=r, noisy=noisy)
            step = _step_of(plan, r)
            if rn == "outside":
                out.append((step, f"There is {np_} outside."))
            else:
                out.append((step, v.pick((f"{rn} has {np_}.", f"There is {np_} in {rn}.", f"{rn} contains {np_}.",
                                          f"In {rn} you will see {np_}.", f"{rn} has {np_} in it."))))
    return out + _too_far(v, plan)


def _step_of(plan, r: int) -> int:
    j = plan.path.rooms.index(r)
    return next((k for k, st in enumerate(plan.steps) if st.seg.s <= j <= st.seg.e), 0)


def _count_aside(v: Voice, plan, r: int, same: list[int]) -> tuple[int, str]:
    """'The dining room has four chairs.' (every object of the class in the room, some visible from the path)."""
    sc = v.sc
    cls = C.OBJECT_CLASSES[int(sc.obj_cls[same[0]])]
    kinds = {sc.kind[q] for q in same}
    noun = kinds.pop() if len(kinds) == 1 and "" not in kinds and v.chance(0.7) else v.pick(O.NOUNS[cls], zipf=1.3)
    cols = {int(sc.obj_col[q]) for q in same}
    colour = C.COLOURS[cols.pop()] + " " if len(cols) == 1 and v.chance(0.5) else ""
    n = len(same)
    many = v.pick(("a pair of", "a couple of")) if n == 2 and v.chance(0.3) else L.number(n)
    v.claim("room_count", objects=tuple(int(sc.obj_idx[q]) for q in same), room=r, count=n)
    for q in same:
        v.used.add(q)
        if plan.visible[q]:  # the ones seen from the path count as named (the count covers the whole room)
            v.objects.append(int(sc.obj_idx[q]))
            v.coloured.append(bool(colour))
    rn = v.room_np(r, brief=True)
    things = f"{many} {colour}{L.plural(noun)}"
    if rn == "outside":
        return _step_of(plan, r), f"There are {things} outside."
    return _step_of(plan, r), v.pick((f"{rn} has {things}.", f"There are {things} in {rn}.", f"{rn} contains {things}.",
                                      f"In {rn} you will see {things}.", f"You will see {things} in {rn}."))


def _too_far(v: Voice, plan) -> list[tuple[int, str]]:
    out = []
    before = [objs[0] for rel, objs in plan.goal.relations if rel == "before"]
    if before and v.chance(v.level(-0.3, 0.3)):
        o = before[v.rng.randrange(len(before))]
        np_, noisy = v.obj_np(o)
        v.claim("at_goal", objects=(int(v.sc.obj_idx[o]),), node=len(plan.nodes) - 1, relation="before", noisy=noisy)
        out.append((len(plan.steps), v.pick((f"If you reach {np_}, you have gone too far.",
                                              f"If you get to {np_}, you have gone too far.",
                                              f"Do not go as far as {np_}.", f"Don't go all the way to {np_}."))))
    return out


def _sentence_case(s: str) -> str:
    s = s.strip()
    return s[0].upper() + s[1:] if s else s


def speak(v: Voice, plan) -> str:
    """The instruction's text."""
    walked: set = set()
    clauses: list[Clause] = []
    steps = plan.steps
    j = 0
    while j < len(steps):
        st = steps[j]
        nxt = steps[j + 1] if j + 1 < len(steps) else None
        minor = abs(st.seg.turn) < 70.0 and not st.seg.crossing and j > 0
        t = v.terse
        terse = not st.seg.crossing and j > 0 and v.chance(0.1 + 0.6 * t)  # even a turn goes unsaid
        terse |= (st.seg.crossing and nxt is not None and nxt.seg.crossing and j > 0
                  and v.chance(0.5 * t))  # only the last of several rooms is named
        if nxt is not None and ((minor and v.chance(max(v.style.skip, v.level(0.6, 0.0)))) or terse):
            j += 1
            continue
        clauses.extend(turn_move(v, plan, j, walked))
        j += 1
    stop = stop_clause(v, plan)
    extra = asides(v, plan)
    opener = start_sentence(v, plan)
    # sentences of 1-3 clauses; a clause may become a subordinate opener of the next
    sentences: list[str] = []
    cur: list[str] = []
    target = max(1.0, v.style.clauses)
    i = 0
    while i < len(clauses):
        c = clauses[i]
        nxt = clauses[i + 1] if i + 1 < len(clauses) else None
        if nxt is not None and c.subordinate_ok and not cur and v.chance(v.level(0.05, 0.3)):
            form = v.pick(("after {g}, {n}", "once you have {p}, {n}", "after you have {p}, {n}",
                           "when you have {p}, {n}",
                           "as soon as you have {p}, {n}", "having {p}, {n}"))
            cur.append(form.format(g=c.gerund(), p=c.perfect(), n=nxt.imp()))
            i += 2
        else:
            text = c.imp()
            if v.chance(v.level(-0.1, 0.12)):
                manner = v.pick(L.MANNER)
                text = f"{manner} {text}" if v.chance(0.5) else f"{c.verb} {manner} {c.rest}".strip()
            if not cur and v.chance(v.level(-0.05, 0.12)):
                text = f"{v.pick(L.HEDGE)} {text}"
            cur.append(text)
            i += 1
        if len(cur) >= target + (v.rng.random() - 0.5) * 1.5:
            if sentences and v.chance(v.level(0.05, 0.25)):
                cur[0] = f"{v.pick(L.NOW)}, {cur[0]}"
            sentences.append(_join(v, cur))
            cur = []
    if cur and v.chance(0.5):
        if v.chance(0.3):
            fin = v.pick(L.FINALLY, zipf=1.5)
            cur[-1] += (", " if fin == "and" else v.pick((", ", " and ", ". "))) + fin + " " + stop
        else:
            cur.append(stop)
        sentences.append(_join(v, cur))
    else:
        if cur:
            sentences.append(_join(v, cur))
        sentences.append(_sentence_case(stop) + ".")
    for j, s in extra:
        pos = min(len(sentences) - 1, max(1, int(round(j * len(sentences) / max(len(steps), 1)))))
        sentences.insert(pos, _sentence_case(s))
    if v.chance(v.level(-0.3, 0.2)):
        sentences.append(v.pick(L.DONE))
    text = " ".join(sentences)
    if opener:
        text = opener + " " + (text if opener.endswith(".") else text[0].lower() + text[1:])
    elif v.chance(v.level(-0.1, 0.25)):
        op = v.pick(L.OPENERS)
        if op:
            text = _sentence_case(op) + (", " if op not in ("please", "start by", "begin by", "first") else " ") + \
                text[0].lower() + text[1:]
    text = text.replace(" .", ".").replace(" ,", ",").replace(",,", ",").replace("..", ".")
    return re.sub(r"([.!?] )([a-z])", lambda m: m.group(1) + m.group(2).upper(), text)


def _join(v: Voice, parts: list[str]) -> str:
    s = parts[0]
    for p in parts[1:]:
        glue = v.pick(L.THEN, zipf=1.2)
        if glue.startswith("."):
            s += "." + " " + _sentence_case(glue[1:].strip() + " " + p)
        elif glue.strip() in ("before you", ", after which you"):
            s += ", then " + p
        else:
            s += glue + " " + p
    s = _sentence_case(s)
    return s if s.endswith(".") else s + "."

