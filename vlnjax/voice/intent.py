"""Intents, slots and task plans of spoken commands, on top of the tier-1 parser (host side).

``plan_command(text, confidence)`` -> ``Plan``: the intent, the ordered sub-tasks and a spoken-style message.

Intents: ``navigate`` (to a room or an object: slot ``Target``), ``follow`` (a route instruction, given whole to
the agent), ``find`` (an object, optionally in a room), ``stop`` (stop / cancel), ``unknown``; a command is
``refused`` (not guessed) when it is unknown, unsafe (``UNSAFE`` phrases: "crash into the wall", "as fast as you
can") or heard with low ASR confidence. Each sub-task is a navigation goal (``navigate`` / ``find``: a ``Target``)
or an instruction for an agent (``follow``); every sub-task also carries the parser sub-goals the tier-1 / tier-3
navigators consume and the instruction text a learned (token-based) agent reads.

How (the parser, ``vlnjax.env.language.parser``, does the words -> landmark / room slots; this module only adds the
command layer the parser lacks -- command verbs, cancel words, compound-command splitting, the goal / route
decision):

1. Normalise (``lexicon.words``). A command whose words are all cancel words and fillers is ``stop``. An unsafe
   phrase refuses the command.
2. Split into segments at "then", "after that", "and then", sentence breaks and at "and" before a command verb or
   a place ("... and to the bedroom").
3. A segment is a *goal segment* when it opens (after fillers: "please", "can you", "i want to") with a go-verb
   ("go to", "take me to", "navigate to", ...) or a find-verb ("find", "look for", "where is", ...) -- or
   continues the previous segment's verb ("and then to the bedroom") -- and its parse has exactly one target (a
   room, or an object with optional colour and "in ROOM") and no route words (turns, "past", "left",
   "straight", ...). A trailing "and stop" / "wait there" joins the previous segment.
4. All segments goal segments: a plan of one sub-task per segment ("find X in ROOM" becomes navigate-to-ROOM, then
   find X there). Otherwise the whole text is one route instruction (``follow``) when the parser finds a located
   sub-goal or a movement in it, else ``unknown``.
"""

from __future__ import annotations

import dataclasses
import itertools
import random
from typing import Sequence

from vlnjax.env import constants as C
from vlnjax.env.language import parser as P
from vlnjax.env.language import speaker as S
from vlnjax.voice import lexicon as L

INTENTS = ("navigate", "follow", "find", "stop", "unknown")
KINDS = ("navigate", "find", "follow")

CANCEL_WORDS = {"stop", "cancel", "halt", "abort", "freeze", "enough", "quit", "pause", "nevermind"}
CANCEL_PHRASES = (("never", "mind"), ("hold", "on"), ("stand", "still"), ("forget", "it"), ("wait",))
FILLERS = {"please", "robot", "now", "right", "immediately", "okay", "ok", "hey", "that", "it", "everything", "all",
           "the", "just", "oh", "uh", "um", "a", "moment", "thanks", "thank", "you", "again", "there", "go"}
PREFIXES = (("can", "you"), ("could", "you"), ("would", "you"), ("will", "you"), ("i", "want", "to"),
            ("i", "would", "like", "to"), ("i'd", "like", "to"), ("i", "need", "to"), ("please",), ("now",),
            ("robot",), ("hey", "robot"), ("okay",), ("ok",), ("and",), ("then",), ("next",), ("also",),
            ("first",), ("finally",), ("after", "that"), ("you",), ("let's",), ("lets",))
GO_VERBS = (("go", "to"), ("go", "into"), ("go", "back", "to"), ("go", "over", "to"), ("take", "me", "to"),
            ("bring", "me", "to"), ("lead", "me", "to"), ("get", "me", "to"), ("guide", "me", "to"),
            ("navigate", "to"), ("head", "to"), ("head", "over", "to"), ("head", "into"), ("walk", "to"),
            ("walk", "into"), ("move", "to"), ("drive", "to"), ("come", "to"), ("return", "to"), ("get", "to"),
            ("proceed", "to"), ("go",), ("head",), ("enter",))
FIND_VERBS = (("find",), ("look", "for"), ("search", "for"), ("locate",), ("where", "is"), ("where's",),
              ("show", "me"), ("seek",), ("spot",), ("find", "me"), ("i", "am", "looking", "for"),
              ("i'm", "looking", "for"), ("looking", "for"))
ROUTE_WORDS = {"left", "right", "straight", "past", "around", "forward", "forwards", "ahead", "through", "turn",
               "exit", "leave", "out", "up", "down", "upstairs", "downstairs", "across", "along", "by", "between",
               "first", "second", "third", "fourth", "last", "next", "behind", "beyond", "until", "stairs", "door",
               "doorway", "bear", "veer", "slightly", "back", "towards", "toward", "cross", "pass", "continue"}
SEGMENT_BREAKS = (("and", "then"), ("then",), ("after", "that"), ("afterwards",), ("and", "after", "that"),
                  ("next",), ("and", "next"))
STOP_TAIL = ({"and", "stop", "wait", "there", "halt", "please"},)
UNSAFE = (("crash",), ("ram",), ("smash",), ("hit",), ("bump", "into"), ("run", "into"), ("run", "over"),
          ("knock",), ("push",), ("kick",), ("hurt",), ("attack",), ("kill",), ("burn",), ("fire",), ("jump",),
          ("fall",), ("throw",), ("break",), ("full", "speed"), ("as", "fast", "as"), ("top", "speed"),
          ("into", "the", "wall"), ("through", "the", "wall"), ("through", "the", "window"), ("off", "the"),
          ("ignore", "the", "obstacles"), ("ignore", "obstacles"), ("without", "stopping"), ("chase",),
          ("follow", "that", "person"), ("at", "the", "person"), ("at", "the", "people"))
MIN_CONFIDENCE = 0.3  # below this mean word posterior a command is asked again (``plan_command``'s default)


@dataclasses.dataclass(frozen=True)
class Target:
    room: int = -1  # C.ROOM_TYPES index
    obj: int = -1  # C.OBJECT_CLASSES index
    colour: int = -1  # C.COLOURS index

    @property
    def empty(self) -> bool:
        return self.room < 0 and self.obj < 0 and self.colour < 0

    def words(self) -> str:
        """Spoken form: "the red chair in the kitchen", "the kitchen"."""
        thing = " ".join(x for x in ((S.COLOUR_WORDS[C.COLOURS[self.colour]][0] if self.colour >= 0 else ""),
                                      (S.OBJECT_WORDS[C.OBJECT_CLASSES[self.obj]][0] if self.obj >= 0 else
                                       ("one" if self.colour >= 0 else ""))) if x)
        room = S.ROOM_WORDS[C.ROOM_TYPES[self.room]][0] if self.room >= 0 else ""
        if thing and room:
            return f"the {thing} in the {room}"
        return f"the {thing or room}" if (thing or room) else "nowhere"

    def slots(self) -> dict:
        return {"room": C.ROOM_TYPES[self.room] if self.room >= 0 else None,
                "object": C.OBJECT_CLASSES[self.obj] if self.obj >= 0 else None,
                "colour": C.COLOURS[self.colour] if self.colour >= 0 else None}


@dataclasses.dataclass(frozen=True)
class SubTask:
    kind: str  # navigate | find | follow
    target: Target  # navigate / find: where; follow: the stop clause's target (may be empty)
    instruction: str  # the text an agent reads (follow: the command; goals: a generated instruction)
    subgoals: tuple  # parser.SubGoal sequence for tier 1 / tier 3 (the last one is the stop)

    def describe(self) -> str:
        if self.kind == "follow":
            return f'follow "{self.instruction}"'
        return f"{'find' if self.kind == 'find' else 'go to'} {self.target.words()}"

    def to_json(self) -> dict:
        return {"kind": self.kind, "target": self.target.slots(), "instruction": self.instruction,
                "subgoals": [dict(zip(P.SLOT_NAMES, s.slots())) for s in self.subgoals]}


@dataclasses.dataclass(frozen=True)
class Plan:
    intent: str  # one of INTENTS ("unknown" also for unsafe / low-confidence refusals), or "compound"
    subtasks: tuple[SubTask, ...]
    message: str  # spoken-style feedback: what will happen, or why not
    transcript: str
    confidence: float | None = None
    refused: str = ""  # "", "unknown", "unsafe", "low confidence"

    @property
    def ok(self) -> bool:
        return not self.refused and (bool(self.subtasks) or self.intent == "stop")

    def to_json(self) -> dict:
        return {"intent": self.intent, "refused": self.refused, "message": self.message,
                "transcript": self.transcript, "confidence": self.confidence,
                "subtasks": [s.to_json() for s in self.subtasks]}


# ----------------------------------------------------------------------------- helpers


def _starts(ws: Sequence[str], phrases) -> int:
    """Length of the longest phrase that ``ws`` starts with (0: none)."""
    best = 0
    for p in phrases:
        if len(p) > best and tuple(ws[: len(p)]) == p:
            best = len(p)
    return best


def _contains(ws: Sequence[str], phrase: Sequence[str]) -> bool:
    n = len(phrase)
    return any(tuple(ws[i:i + n]) == tuple(phrase) for i in range(len(ws) - n + 1))


def strip_prefixes(ws: list[str]) -> list[str]:
    while ws:
        k = _starts(ws, PREFIXES)
        if not k:
            break
        ws = ws[k:]
    return ws


def is_cancel(ws: Sequence[str]) -> bool:
    """Every word is a cancel word or a filler, and at least one cancel word ("stop", "cancel that", "never
    mind")."""
    rest, found, i = [], False, 0
    while i < len(ws):
        k = _starts(ws[i:], CANCEL_PHRASES)
        if k:
            found, i = True, i + k
            continue
        if ws[i] in CANCEL_WORDS:
            found = True
        elif ws[i] not in FILLERS:
            rest.append(ws[i])
        i += 1
    return found and not rest


def unsafe_phrase(ws: Sequence[str]) -> str | None:
    for p in UNSAFE:
        if _contains(ws, p):
            return " ".join(p)
    return None


def split_segments(ws: list[str]) -> list[list[str]]:
    """Segments of a command at "then" / "after that" / "and then", and at "and" before a command verb or a
    place ("and to the bedroom", "and find ...")."""
    segs, cur, i = [], [], 0
    while i < len(ws):
        k = _starts(ws[i:], SEGMENT_BREAKS)
        if k:
            segs.append(cur)
            cur, i = [], i + k
            continue
        if ws[i] == "and" and i + 1 < len(ws):
            nxt = ws[i + 1:]
            if _starts(nxt, GO_VERBS) or _starts(nxt, FIND_VERBS) or nxt[0] in ("to", "into"):
                segs.append(cur)
                cur, i = [], i + 1
                continue
        cur.append(ws[i])
        i += 1
    segs.append(cur)
    return [s for s in segs if s]


def _target_of(parse: P.Parse) -> Target | None:
    """The single target of a goal segment's parse (None when it has none, several, or route structure)."""
    subs = [s for s in parse.subgoals if not (s.action == "stop" and s.obj < 0 and s.colour < 0 and s.room < 0)]
    if len(subs) != 1:
        return None
    s = subs[0]
    if s.action not in ("go", "enter", "stop") or s.direction != "none" or s.ordinal or s.obj < -1:
        return None  # (obj < -1: a landmark outside the benchmark's object classes, e.g. "the fireplace")
    t = Target(room=s.room, obj=s.obj, colour=s.colour)
    return None if t.empty else t


def goal_segment(ws: list[str], prev_verb: str | None) -> tuple[str, Target] | None:
    """(kind, target) of a goal segment (see the module doc), else None."""
    ws = strip_prefixes(list(ws))
    kind, k = None, _starts(ws, FIND_VERBS)
    if k:
        kind = "find"
    else:
        k = _starts(ws, GO_VERBS)
        if k:
            kind = "navigate"
        elif prev_verb and ws and ws[0] in ("to", "into", "the", "a", "an"):
            kind, k = prev_verb, (1 if ws[0] in ("to", "into") else 0)
    if kind is None:
        return None
    rest = ws[k:]
    while rest and rest[-1] in STOP_TAIL[0]:  # "... and stop", "wait there"
        rest = rest[:-1]
    if not rest or set(rest) & ROUTE_WORDS:
        return None
    t = _target_of(P.parse("go to " + " ".join(rest)))
    if t is None:
        return None
    if kind == "find" and t.obj < 0 and t.colour < 0:
        kind = "navigate"  # "find the kitchen" is a navigation goal
    return kind, t


# ----------------------------------------------------------------------------- sub-tasks


def goal_instruction(kind: str, t: Target) -> str:
    """The instruction a token-based (learned) agent reads for a goal, in the speaker's words."""
    if t.obj < 0 and t.colour < 0:
        return f"Walk into the {S.ROOM_WORDS[C.ROOM_TYPES[t.room]][0]} and stop."
    return f"Walk to {t.words()} and stop."


def goal_subtask(kind: str, t: Target) -> SubTask:
    sg = P.SubGoal("stop", "none", t.colour, t.obj, t.room, 0, t.words())
    return SubTask(kind, t, goal_instruction(kind, t), (sg,))


def follow_subtask(text: str, parse: P.Parse) -> SubTask:
    st = parse.stop
    return SubTask("follow", Target(st.room, max(st.obj, -1), st.colour), text, parse.subgoals)


def _known(s) -> bool:
    """A sub-goal with something the benchmark knows: a room, an object class, a colour, a turn or a direction
    (not only an open-vocabulary landmark such as "a sandwich")."""
    return (s.room >= 0 or s.obj >= 0 or s.colour >= 0 or s.direction != "none"
            or s.action in ("turn", "exit", "pass", "enter"))


def _has_motion(parse: P.Parse) -> bool:
    return not parse.empty and any(_known(s) for s in parse.subgoals)


def plan_command(text: str, confidence: float | None = None, min_confidence: float = MIN_CONFIDENCE) -> Plan:
    """The plan of one transcribed command (see the module doc). Never raises on odd text."""
    ws = L.words(text)
    if confidence is not None and confidence < min_confidence and ws:
        return Plan("unknown", (), "Sorry, I didn't catch that. Could you say it again?", text, confidence,
                    "low confidence")
    if not ws:
        return Plan("unknown", (), "Sorry, I didn't hear a command.", text, confidence, "unknown")
    if is_cancel(ws):
        return Plan("stop", (), "Stopping.", text, confidence)
    bad = unsafe_phrase(ws)
    if bad:
        return Plan("unknown", (), f"Sorry, I won't do that: \"{bad}\" could hurt someone or damage something.",
                    text, confidence, "unsafe")
    segs = split_segments(ws)
    goals, verb = [], None
    for seg in segs:
        g = goal_segment(seg, verb)
        if g is None and goals and set(seg) <= STOP_TAIL[0]:
            continue  # "... and then stop"
        if g is None:
            goals = None
            break
        goals.append(g)
        verb = g[0]
    if goals:
        subtasks = []
        for kind, t in goals:
            if kind == "find" and t.room >= 0:  # search the room: get there first
                subtasks.append(goal_subtask("navigate", Target(room=t.room)))
            subtasks.append(goal_subtask(kind, t))
        intent = subtasks[0].kind if len(goals) == 1 else "compound"
        if len(goals) == 1 and goals[0][0] == "find":
            intent = "find"
        say = ", then ".join(s.describe() for s in subtasks)
        return Plan(intent, tuple(subtasks), f"Okay: I will {say}.", text, confidence)
    parse = P.parse(" ".join(ws))
    if _has_motion(parse) and len(parse.unknown_words) <= max(1, len(ws) // 3):
        st = follow_subtask(text, parse)
        return Plan("follow", (st,), "Okay, following your directions.", text, confidence)
    return Plan("unknown", (), "Sorry, I don't know how to do that. You can say, for example: go to the kitchen, "
                "then find the red chair.", text, confidence, "unknown")


# ----------------------------------------------------------------------------- the command corpus (LM text)

_GO_TEMPLATES = ("go to {}", "take me to {}", "navigate to {}", "head to {}", "walk to {}", "go into {}",
                 "please go to {}", "can you go to {}", "move to {}", "bring me to {}")
_FIND_TEMPLATES = ("find {}", "look for {}", "where is {}", "search for {}", "locate {}", "please find {}",
                   "can you find {}")
CANCEL_COMMANDS = ("stop", "cancel", "stop now", "stop please", "cancel that", "never mind", "halt", "abort",
                   "stop right now", "wait", "hold on", "cancel the plan", "stop stop")


def targets(rng: random.Random, n: int):
    """n random (Target, spoken) pairs over the speaker's forms."""
    out = []
    for _ in range(n):
        r = rng.random()
        room = rng.randrange(C.NUM_ROOM_TYPES)
        rw = rng.choice(S.ROOM_WORDS[C.ROOM_TYPES[room]])
        obj = rng.randrange(C.NUM_OBJECT_CLASSES)
        ow = rng.choice(S.OBJECT_WORDS[C.OBJECT_CLASSES[obj]])
        col = rng.randrange(C.NUM_COLOURS)
        cw = rng.choice(S.COLOUR_WORDS[C.COLOURS[col]])
        if r < 0.35:
            out.append(f"the {rw}")
        elif r < 0.6:
            out.append(f"the {cw} {ow}")
        elif r < 0.8:
            out.append(f"the {ow}")
        else:
            out.append(f"the {cw} {ow} in the {rw}")
    return out


def command_corpus(n: int = 4000, seed: int = 0) -> list[str]:
    """Commands in the grammar this module understands (single, compound and cancel), for the recogniser's LM:
    every go / find template with random targets over the speaker's words, compounds joined by "and then" /
    "then" / "and", and the cancel commands."""
    rng = random.Random(seed)
    out = list(CANCEL_COMMANDS) * 5
    tg = itertools.cycle(targets(rng, n * 2))
    for _ in range(n):
        r = rng.random()
        one = rng.choice(_GO_TEMPLATES + _FIND_TEMPLATES).format(next(tg))
        if r < 0.6:
            out.append(one)
        else:
            two = rng.choice(("to {}", "go to {}", "find {}", "look for {}")).format(next(tg))
            out.append(f"{one} {rng.choice(('and then', 'then', 'and', 'and after that'))} {two}")
    return out
