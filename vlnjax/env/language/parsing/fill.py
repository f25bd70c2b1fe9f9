"""Slot filling: each clause -> sub-goals (turn phrases, noun phrases under the context of the verb or preposition
before them, stop clauses, descriptions of the goal room) and ``parse``, which orders them and merges the stop clauses
into the final stop."""

from __future__ import annotations

import dataclasses

from vlnjax.env.language.parsing import normalise
from vlnjax.env.language.parsing.chunker import (_NP, _Unit, _clauses, _read_np, _side_at, _text, _units, singular)
from vlnjax.env.language.parsing.lexicon import (_BARE_GO, _CTX_WORDS, _DET, _EXIT_VERBS, _GO_VERBS, _KEEP_VERBS,
                                                 _KNOWN, _OUTDOORS, _SLIGHT, _STAIRS, _STRAIGHT, _TAKE_VERBS,
                                                 _TURN_FILLER, _TURN_VERBS, _VERB_CTX_RESET, PART_WORDS, STOP_WORDS)
from vlnjax.env.language.parsing.subgoals import OPEN_OBJECT, Parse, SubGoal


@dataclasses.dataclass
class _SG:
    action: str
    direction: str = "none"
    colour: int = -1
    obj: int = -1
    room: int = -1
    ordinal: int = 0
    door: bool = False  # a door / generic-room phrase (may still take a room from "to / into / of ROOM")
    turn: bool = False
    landmark: str = ""  # open-class head (obj == OPEN_OBJECT)

    def freeze(self, text: str) -> SubGoal:
        return SubGoal(self.action, self.direction, self.colour, self.obj, self.room, self.ordinal, text,
                       self.landmark)

    def set_landmark(self, np_: _NP):
        self.colour, self.obj, self.landmark = _landmark_of(np_)

    @property
    def has_lm(self) -> bool:
        return self.obj != -1 or self.colour >= 0

    @property
    def has_target(self) -> bool:
        return self.has_lm or self.room >= 0


# the action a noun phrase gets from the context word before it (rooms; landmarks; doors)
_ROOM_ACTION = {"enter": "enter", "to": "enter", "go": "go", "pass": "pass", "exit": "exit", "at": "go", "endof": "go",
                "side": "go"}
_LM_ACTION = {"pass": "pass", "go": "pass"}  # else "go"
_COPULA_AFTER = {"will", "'ll", "should", "would", "might", "must", "can"}


def _landmark_of(np_: _NP) -> tuple[int, int, str]:
    """(colour, obj, landmark) of a landmark noun phrase (an open-class one gets OPEN_OBJECT and its head noun)."""
    if np_.kind == "open":
        return np_.colour, OPEN_OBJECT, np_.head
    return np_.colour, np_.obj, ""


def _turn_at(c: list[_Unit], i: int) -> tuple[_SG | None, int]:
    """A turn phrase starting at c[i]: (turn sub-goal, next index) or (None, i)."""
    n = len(c)
    w = c[i].word if c[i].kind == "word" else None
    if w is None:
        return None, i
    if w in _TURN_VERBS or w in _TAKE_VERBS or w in _GO_VERBS or w in _KEEP_VERBS:
        j = i + 1
        slight = w in ("bear", "veer")
        ordinal = 0
        while j < n and ((c[j].kind == "word" and c[j].word in _TURN_FILLER and not (
                c[j].word == "around" and w in _TURN_VERBS)) or c[j].kind == "ord"):
            if c[j].kind == "ord":
                ordinal = c[j].value
            elif c[j].word in _SLIGHT:
                slight = True
            if w in _GO_VERBS and c[j].kind == "word" and c[j].word not in ("slightly", "a", "little", "bit", "to",
                                                                            "the", "your"):
                return None, i  # "go all the way", "walk the ...": not a turn
            j += 1
        if j < n and c[j].kind == "word":
            d = c[j].word
            if d in ("left", "right") and not (j + 1 < n and c[j + 1].word in ("of", "side")):  # "the left side of"
                if w in _TAKE_VERBS and j == i + 1:
                    return None, i
                k = j + 1
                if k < n and c[k].word in ("turn", "hand", "handed"):
                    k += 1
                if w in _KEEP_VERBS:
                    return _SG("go", direction=d), k
                return _SG("turn", direction=("slight " + d) if slight else d, ordinal=ordinal, turn=True), k
            if w in _TURN_VERBS or w in _TAKE_VERBS:
                if d in ("around", "back") or (d == "u" and j + 1 < n and c[j + 1].word == "turn"):
                    k = j + (2 if d == "u" else 1)
                    while k < n and c[k].word in ("all", "the", "way", "around", "completely", "turn"):
                        k += 1
                    return _SG("turn", direction="around", turn=True), k
            if d == "180" and (w in _TURN_VERBS or w in _TAKE_VERBS):
                k = j + 1
                while k < n and c[k].word in ("degree", "degrees", "turn"):
                    k += 1
                return _SG("turn", direction="around", turn=True), k
    return None, i


def _bare_outside(c: list[_Unit], i: int) -> bool:
    """"outside" used as a place ("stop outside", "walk outside"), not as a preposition ("outside the kitchen")."""
    return c[i].word == "outside" and not (i + 1 < len(c) and (c[i + 1].word in _DET or c[i + 1].kind in (
        "room", "obj", "door", "generic", "colour", "ord")))


def _stop_clause(c: list[_Unit]) -> _SG:
    """The stop sub-goal of a stop clause: what follows the stop verb ("past the sofa, stop by the chair": the
    chair), or, when that names nothing, what comes before it ("at the red chair, stop")."""
    k = next((j for j, u in enumerate(c) if u.kind == "word" and u.word in STOP_WORDS), 0)
    sg = _stop_slots(c[k:])
    if k and not sg.has_target:
        before = _stop_slots(c[:k])
        before.direction = sg.direction if sg.direction != "none" else before.direction
        before.ordinal = sg.ordinal or before.ordinal
        return before
    return sg


def _stop_slots(c: list[_Unit]) -> _SG:
    sg = _SG("stop")
    i, n = 0, len(c)
    got_lm = got_room = False
    while i < n:
        if c[i].word in ("across", "opposite") and (got_lm or got_room):
            break  # "wait by the bookcase across from the stairs": the rest are references
        side, j = _side_at(c, i)
        if side is not None:
            if sg.direction == "none":
                sg.direction = side
            i = j
            continue
        if _bare_outside(c, i):
            if not got_room:
                sg.room, got_room = _OUTDOORS, True
            i += 1
            continue
        np_, j = _read_np(c, i)
        if np_ is None:
            i += 1
            continue
        if np_.ordinal and not sg.ordinal:
            sg.ordinal = np_.ordinal
        if np_.kind in ("obj", "colour", "open") and not got_lm:
            sg.set_landmark(np_)
            got_lm = True
        if np_.room >= 0 and not got_room:
            sg.room, got_room = np_.room, True
        i = j
    return sg


def _movement_clause(c: list[_Unit]) -> list[_SG]:
    subs: list[_SG] = []
    n = len(c)
    ctx: str | None = None
    verb_exit = any(u.word in _EXIT_VERBS for u in c)
    verb_enter = any(u.word in ("enter", "entering") for u in c)
    ctx_word: str | None = None  # the word that set ctx
    skip_ref = False  # "the doorway to the right of the plant": the plant is only a reference
    turn_idx: int | None = None
    has_turn = any(_turn_at(c, k)[0] is not None and _turn_at(c, k)[0].turn for k in range(n))
    pending_at: _NP | None = None
    pending_room: int = -1  # "in the kitchen, turn left"
    pending_side: str | None = None
    straight = False
    stairs_dir: str | None = None  # "up" / "down" right before a stairs phrase
    made_any = False
    verb_action: str | None = None

    def add(sg: _SG):
        nonlocal pending_side, pending_room, made_any
        if pending_side and sg.direction == "none" and not sg.turn:
            sg.direction, pending_side = pending_side, None
        if pending_room >= 0 and sg.room < 0:
            sg.room, pending_room = pending_room, -1
        # "step outside onto the patio": one transition
        if subs and subs[-1].action == sg.action and sg.room >= 0 and subs[-1].room == sg.room and not sg.has_lm \
                and not subs[-1].has_lm:
            return
        subs.append(sg)
        made_any = True

    i = 0
    while i < n:
        u = c[i]
        w = u.word if u.kind == "word" else None
        sg, j = _turn_at(c, i)
        if sg is not None:
            if sg.turn:
                if pending_at is not None:
                    sg.set_landmark(pending_at)
                    sg.room = pending_at.room
                    pending_at = None
                if pending_room >= 0:
                    sg.room, pending_room = pending_room, -1
                subs.append(sg)
                turn_idx = len(subs) - 1
                made_any = True
            else:
                add(sg)
            ctx = None
            i = j
            continue
        side, j = _side_at(c, i)
        if side is not None:
            tgt = next((s for s in reversed(subs) if not s.turn), None)
            of = j < n and c[j].word == "of"  # "to the left of X"
            if tgt is not None and tgt.direction == "none":
                tgt.direction = side
                skip_ref = of
            elif tgt is None:
                pending_side = side
                if of:
                    ctx, ctx_word = "side", "of"
            i = j + of
            continue
        if w in _STRAIGHT:
            straight = True
            i += 1
            continue
        if w in ("upstairs", "downstairs"):
            add(_SG("go", direction="up" if w == "upstairs" else "down", room=_STAIRS))
            i += 1
            continue
        if _bare_outside(c, i):
            add(_SG("enter", room=_OUTDOORS))
            i += 1
            continue
        if w in ("up", "down") and (i + 1 < n) and any(
                x.kind == "room" and x.value == _STAIRS for x in c[i + 1: i + 6]):  # "down two sets of stairs"
            stairs_dir = w
            ctx = "go"
            i += 1
            continue
        if w in ("climb", "climbing", "ascend"):
            stairs_dir, ctx = "up", "go"
            i += 1
            continue
        if w in ("descend", "descending"):
            stairs_dir, ctx = "down", "go"
            i += 1
            continue
        if w in ("up", "down") and subs and subs[-1].room == _STAIRS and subs[-1].direction == "none":
            subs[-1].direction = w  # "take the stairs up"
            i += 1
            continue
        if w == "end" and i + 1 < n and c[i + 1].word == "of":
            if ctx not in ("at", "qual"):
                ctx = "endof"  # "to the end of the hallway": go along it
            i += 2
            continue
        if w in PART_WORDS and w not in _CTX_WORDS and i + 1 < n and c[i + 1].word == "of":
            i += 2  # "at the top of the stairs", "the foot of the bed": keeps the context
            continue
        if w in ("before", "after"):
            ctx, ctx_word = ("at" if has_turn else "ignore"), w  # "turn left before the fridge"
            i += 1
            continue
        if w in ("in", "inside") and i + 1 == n and verb_action == "go":
            add(_SG("enter"))  # "go in", "step inside"
            i += 1
            continue
        if w == "in" and i + 2 < n and c[i + 1].word == "front" and c[i + 2].word == "of":
            ctx = "pass"
            i += 3
            continue
        if w == "across" and i + 1 < n and c[i + 1].word == "from":
            ctx, ctx_word = "ignore", w  # "the door across from the stairs": where it is
            i += 2
            continue
        if w == "next" and i + 1 < n and c[i + 1].word == "to":
            ctx = "pass"
            i += 2
            continue
        if w == "out" and i + 1 < n and c[i + 1].word == "of":
            ctx = "exit"
            i += 2
            continue
        if w in ("there", "you") and i + 1 < n and c[i + 1].word in ("is", "are", "will", "should", "'ll"):
            ctx = "pass"  # "there is a red chair on your left", "you will see ..."
            i += 1
            continue
        if w in ("of", "to", "leading", "leads", "into", "onto", "that", "which", "opens") and subs and \
                subs[-1].door and subs[-1].action == "pass":
            ctx, ctx_word = "ignore", w  # "past the door to the kitchen": where the door leads, not a room entered
            i += 1
            continue
        if w == "of" and subs and subs[-1].door and subs[-1].room < 0:
            ctx, ctx_word = "of", w
            i += 1
            continue
        if w in ("leading", "to", "into") and subs and subs[-1].door and subs[-1].room < 0 \
                and subs[-1].action in ("enter", "go") and ctx != "to":
            ctx, ctx_word = "of", w  # "the door to the kitchen" (an exit door's "to the patio" is a new enter)
            i += 1
            continue
        if w in ("of", "on") and i and c[i - 1].kind in ("obj", "open") and subs and subs[-1].has_lm:
            ctx, ctx_word = "ignore", w  # "the wall of pictures", "the mirror on the wall": a qualifier
            i += 1
            continue
        if w in _CTX_WORDS:
            new = _CTX_WORDS[w]
            if w == "out" and i + 1 < n and c[i + 1].word in ("into", "to", "onto"):
                i += 1  # "out into the hall": the next word decides
                continue
            if w in ("inside",) and not subs:
                new = "enter"
            if w == "at" and not has_turn:
                last = subs[-1] if subs else None  # "the bedroom at the end of the hall": where it is
                new = "qual" if last is not None and not last.turn and (last.room >= 0 or last.has_lm) else "go"
            if w in _EXIT_VERBS or w == "enter" or w == "pass":
                verb_action = new if new != "pass" else "pass"
            ctx, ctx_word = new, w
            i += 1
            continue
        if w in _VERB_CTX_RESET:
            if w in _BARE_GO:
                verb_action = verb_action or "go"
            ctx = None
            i += 1
            continue
        np_, j = _read_np(c, i)
        if np_ is None:
            i += 1
            continue
        i = j
        if skip_ref:
            skip_ref = False
            continue
        if np_.kind in ("obj", "colour", "open"):
            if ctx == "at" and has_turn:
                if turn_idx is not None and not subs[turn_idx].has_lm:
                    subs[turn_idx].set_landmark(np_)
                elif turn_idx is None:
                    pending_at = np_
                continue
            if ctx in ("qual", "ignore", "of"):
                continue
            action = "exit" if ctx == "exit" and ctx_word in _EXIT_VERBS else _LM_ACTION.get(ctx or "", "go")
            sg = _SG(action, room=np_.room, ordinal=np_.ordinal)
            sg.set_landmark(np_)
            add(sg)
            continue
        if np_.kind == "room":
            r = np_.room
            if ctx == "at" and has_turn:
                if turn_idx is not None and subs[turn_idx].room < 0:
                    subs[turn_idx].room = r
                elif turn_idx is None:
                    pending_at = _NP("room", room=r)
                continue
            if ctx == "ignore":
                continue
            if ctx == "of" and subs and subs[-1].door and subs[-1].room < 0:
                subs[-1].room = r  # "the door of the kitchen"; "the door to / into the kitchen": into it
                if subs[-1].action == "go":
                    subs[-1].action = "enter"
                continue
            if ctx == "qual":
                tgt = subs[-1] if subs else None
                if tgt is None:
                    pending_room = r
                elif tgt.room < 0:
                    tgt.room = r
                continue
            if stairs_dir and r == _STAIRS:
                add(_SG("go", direction=stairs_dir, room=r, ordinal=np_.ordinal))
                stairs_dir = None
                continue
            action = _ROOM_ACTION.get(ctx or "", "enter")
            if action == "enter" and subs and subs[-1].door and subs[-1].action in ("enter", "go") \
                    and subs[-1].room < 0:
                subs[-1].room, subs[-1].action = r, "enter"  # "through the door into the kitchen"
                continue
            add(_SG(action, room=r, ordinal=np_.ordinal))
            continue
        # door / generic room
        if subs and not subs[-1].turn and subs[-1].action in ("enter", "exit") and (
                not subs[-1].door or np_.kind == "door") and (ctx in (None, "go", "pass") or (
                ctx == subs[-1].action and np_.kind == "door")):
            last = subs[-1]  # "leave the bedroom through the door on the left"
            last.ordinal = last.ordinal or np_.ordinal
            last.door = False
            continue
        if ctx == "at" and has_turn:
            continue  # "turn left at the door"
        if np_.kind == "generic" and ctx in ("go", "endof", "ignore") and not np_.ordinal:
            continue  # "walk across the room": no sub-goal of its own
        if ctx == "exit" or (verb_exit and ctx in (None, "go")):
            action = "exit"
        elif ctx in ("enter", "qual") or ctx_word in ("take", "use") or np_.kind == "generic" or (
                verb_enter and ctx in (None, "go")):
            action = "enter"  # "into the door", "take the second door", "the next room"
        elif ctx == "pass":
            action = "pass"
        else:
            action = "go"  # "through / to / towards the door": not a room of its own
        add(_SG(action, room=np_.room, ordinal=np_.ordinal, door=np_.room < 0))
    if pending_at is not None and turn_idx is None:
        sg = _SG("go", room=pending_at.room)
        if pending_at.kind != "room":
            sg.set_landmark(pending_at)
        add(sg)
    if pending_room >= 0 and subs:
        tgt = subs[-1]
        if tgt.room < 0:
            tgt.room = pending_room
    elif pending_room >= 0 and verb_action == "go":
        subs.append(_SG("enter", room=pending_room))  # "go in the bedroom on the left"
        if pending_side:
            subs[-1].direction = pending_side
    if not made_any and verb_action in ("exit", "enter", "pass") and not subs:
        subs.append(_SG(verb_action))
    if straight:
        tgt = next((s for s in subs if not s.turn), None)
        if tgt is None:
            subs.append(_SG("go", direction="straight"))
        elif tgt.direction == "none":
            tgt.direction = "straight"
    elif not subs and verb_action == "go":
        subs.append(_SG("go"))
    return subs


def _aside(c: list[_Unit]) -> bool:
    """A remark about what a room holds ("The dining room has four chairs.", "the lobby contains a piano"): no step."""
    np_, j = _read_np(c, 0)
    return np_ is not None and np_.kind == "room" and j < len(c) and c[j].word in ("has", "have", "contains")


def _description(c: list[_Unit]) -> int:
    """The room of a clause that describes where you will be ("the room you enter will be a living room", "you will
    be in the kitchen", "this is the office"): its room index, or -1 for any other clause."""
    if c[0].kind != "word" or c[0].word in STOP_WORDS or c[0].word == "there" or (
            c[0].word in _GO_VERBS | _TURN_VERBS | _EXIT_VERBS | {"enter", "take", "make", "continue", "pass"}):
        return -1
    for k, u in enumerate(c):
        if u.word in ("is", "are") or (u.word == "be" and _COPULA_AFTER & {x.word for x in c[max(0, k - 2): k]}):
            m = k + 1
            while m < len(c) and c[m].word in ("now", "in", "inside", "entering", "standing", "at", "then"):
                m += 1
            np_, _ = _read_np(c, m) if m < len(c) else (None, m)
            if np_ is not None and np_.kind == "room":
                return np_.room
            return -1
    return -1


def parse(text: str) -> Parse:
    """Sub-goals of one instruction (see the module doc). Never raises on odd text; an empty or unparseable one gives
    a single bare stop sub-goal (``Parse.empty``)."""
    if not isinstance(text, str):
        raise TypeError(f"parse expects a str, got {type(text).__name__}")
    tokens = normalise.tokens(text)
    units = _units(tokens)
    items: list[tuple[bool, _SG, str]] = []  # (from a stop clause, sub-goal, clause text)
    described = -1  # the goal room a description names
    for c in _clauses(units):
        txt = _text(c)
        if any(u.kind == "word" and u.word in STOP_WORDS for u in c):
            sg = _stop_clause(c)
            k = next(j for j, u in enumerate(c) if u.kind == "word" and u.word in STOP_WORDS)
            if k and _stop_slots(c[k:]).has_target:  # "past the sofa, stop by the chair": the sofa is a step too
                items.extend((False, m, txt) for m in _movement_clause(c[:k]) if m.has_lm or m.room >= 0)
            items.append((True, sg, txt))
        elif _aside(c):
            continue
        elif (r := _description(c)) >= 0:
            described = r
        else:
            items.extend((False, sg, txt) for sg in _movement_clause(c))
    # the last run of stop clauses is the stop; earlier stops with a target become a "go" there
    last_move = max((k for k, (is_stop, _, _) in enumerate(items) if not is_stop), default=-1)
    moves: list[SubGoal] = []
    for is_stop, sg, txt in items[: last_move + 1]:
        if is_stop:
            if not sg.has_lm and sg.room < 0:
                continue
            sg = dataclasses.replace(sg, action="go")
        moves.append(sg.freeze(txt))
    stops = [(sg, txt) for _, sg, txt in items[last_move + 1:]]
    final = _SG("stop")
    for sg, _ in stops:
        if not final.has_lm and sg.has_lm:
            final.colour, final.obj, final.landmark = sg.colour, sg.obj, sg.landmark
        if final.room < 0:
            final.room = sg.room
        if final.direction == "none":
            final.direction = sg.direction
        if not final.ordinal:
            final.ordinal = sg.ordinal
    if final.room < 0:
        final.room = described
    stop = final.freeze(" ".join(t for _, t in stops))
    heads = {s.landmark for s in moves} | {stop.landmark}
    unknown = tuple(dict.fromkeys(u.word for u in units if u.kind == "word" and u.word[0].isalpha()
                                  and u.word not in _KNOWN and singular(u.word) not in heads))
    return Parse(tuple(moves) + (stop,), unknown)
