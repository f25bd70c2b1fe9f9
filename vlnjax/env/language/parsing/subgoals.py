"""What the tier-1 parser produces: ``SubGoal`` (one step of an instruction) and ``Parse`` (the ordered sub-goals of
one instruction, the stop last), with the action and direction vocabularies the slot arrays index into."""

from __future__ import annotations

import dataclasses

from vlnjax.env import constants as C

ACTIONS = ("go", "turn", "enter", "exit", "pass", "stop")
DIRECTIONS = ("none", "left", "right", "slight left", "slight right", "around", "straight", "up", "down")
ACTION_INDEX = {a: i for i, a in enumerate(ACTIONS)}
DIRECTION_INDEX = {d: i for i, d in enumerate(DIRECTIONS)}
STOP_ACTION = ACTION_INDEX["stop"]
MAX_SUBGOALS = 8


@dataclasses.dataclass(frozen=True)
class SubGoal:
    action: str  # one of ACTIONS
    direction: str  # one of DIRECTIONS ("none" when absent)
    colour: int  # landmark colour index or -1
    obj: int  # landmark object class index or -1
    room: int  # room category index or -1
    ordinal: int  # "the second door" -> 2; 0 when absent
    text: str  # the clause it came from

    def __post_init__(self):
        if self.action not in ACTION_INDEX:
            raise ValueError(f"SubGoal.action must be one of {ACTIONS}, got {self.action!r}")
        if self.direction not in DIRECTION_INDEX:
            raise ValueError(f"SubGoal.direction must be one of {DIRECTIONS}, got {self.direction!r}")
        for name, n in (("colour", C.NUM_COLOURS), ("obj", C.NUM_OBJECT_CLASSES), ("room", C.NUM_ROOM_TYPES)):
            v = getattr(self, name)
            if not -1 <= v < n:
                raise ValueError(f"SubGoal.{name} must be -1 or an index < {n}, got {v}")

    def slots(self) -> tuple:
        """Everything but the text (what the gold test set compares)."""
        return (self.action, self.direction, self.colour, self.obj, self.room, self.ordinal)

    @property
    def has_landmark(self) -> bool:
        return self.obj >= 0 or self.colour >= 0


@dataclasses.dataclass(frozen=True)
class Parse:
    subgoals: tuple[SubGoal, ...]  # in instruction order; the last one is the stop clause's (action "stop")
    unknown_words: tuple[str, ...]  # words outside the parser's lexicon, in order of first appearance

    @property
    def stop(self) -> SubGoal:
        return self.subgoals[-1]

    @property
    def empty(self) -> bool:
        """Nothing but a bare stop: the navigator falls back to its no-sub-goal behaviour."""
        s = self.subgoals
        return len(s) == 1 and s[0].slots() == ("stop", "none", -1, -1, -1, 0)
