"""What the tier-1 parser produces: ``SubGoal`` (one step of an instruction) and ``Parse`` (the ordered sub-goals of
one instruction, the stop last), with the action and direction vocabularies the slot arrays index into.

Open-class landmarks: a landmark whose head noun is outside the 21 object classes ("the fireplace", "two white
pillars") keeps its head noun in ``SubGoal.landmark`` (singular, lower case) and has ``obj == OPEN_OBJECT`` (-2), an id
no detector matches (``detectors.key_mask`` gives it no key, so tier 1 locates such a sub-goal by its room alone, or
treats it as a free move; its colour is kept but not matched on its own: "the white pillar" is not "something
white")."""

from __future__ import annotations

import dataclasses

from vlnjax.env import constants as C

ACTIONS = ("go", "turn", "enter", "exit", "pass", "stop")
DIRECTIONS = ("none", "left", "right", "slight left", "slight right", "around", "straight", "up", "down")
ACTION_INDEX = {a: i for i, a in enumerate(ACTIONS)}
DIRECTION_INDEX = {d: i for i, d in enumerate(DIRECTIONS)}
STOP_ACTION = ACTION_INDEX["stop"]
MAX_SUBGOALS = 8
OPEN_OBJECT = -2  # obj of an open-class landmark (the head noun is in SubGoal.landmark)


@dataclasses.dataclass(frozen=True)
class SubGoal:
    action: str  # one of ACTIONS
    direction: str  # one of DIRECTIONS ("none" when absent)
    colour: int  # landmark colour index or -1
    obj: int  # landmark object class index, -1 absent, OPEN_OBJECT (-2) for an open-class landmark
    room: int  # room category index or -1
    ordinal: int  # "the second door" -> 2; 0 when absent
    text: str  # the clause it came from
    landmark: str = ""  # the head noun of an open-class landmark ("fireplace"); "" otherwise

    def __post_init__(self):
        if self.action not in ACTION_INDEX:
            raise ValueError(f"SubGoal.action must be one of {ACTIONS}, got {self.action!r}")
        if self.direction not in DIRECTION_INDEX:
            raise ValueError(f"SubGoal.direction must be one of {DIRECTIONS}, got {self.direction!r}")
        for name, n in (("colour", C.NUM_COLOURS), ("obj", C.NUM_OBJECT_CLASSES), ("room", C.NUM_ROOM_TYPES)):
            v = getattr(self, name)
            if not (-1 <= v < n or (name == "obj" and v == OPEN_OBJECT)):
                raise ValueError(f"SubGoal.{name} must be -1{', -2 (open class)' if name == 'obj' else ''} or an "
                                 f"index < {n}, got {v}")
        if (self.obj == OPEN_OBJECT) != bool(self.landmark):
            raise ValueError(f"SubGoal.landmark must be given exactly when obj == OPEN_OBJECT ({OPEN_OBJECT}); got "
                             f"obj={self.obj}, landmark={self.landmark!r}")

    def slots(self) -> tuple:
        """The array slots (what ``to_slots`` packs): action, direction, colour, obj, room, ordinal."""
        return (self.action, self.direction, self.colour, self.obj, self.room, self.ordinal)

    def labels(self) -> tuple:
        """Everything but the text (what the gold sets compare): ``slots()`` + the open-class head noun."""
        return self.slots() + (self.landmark,)

    @property
    def has_landmark(self) -> bool:
        """A landmark the detectors can match: an object class, or a colour alone ("the red one")."""
        return self.obj >= 0 or (self.obj == -1 and self.colour >= 0)

    @property
    def open_landmark(self) -> bool:
        """An open-class landmark (head noun outside the object classes, in ``landmark``): no detector matches it."""
        return self.obj == OPEN_OBJECT


@dataclasses.dataclass(frozen=True)
class Parse:
    subgoals: tuple[SubGoal, ...]  # in instruction order; the last one is the stop clause's (action "stop")
    unknown_words: tuple[str, ...]  # words outside the parser's lexicon, in order of first appearance (open-class
    # landmark heads excepted: they are read, as ``SubGoal.landmark``)

    @property
    def stop(self) -> SubGoal:
        return self.subgoals[-1]

    @property
    def empty(self) -> bool:
        """Nothing but a bare stop: the navigator falls back to its no-sub-goal behaviour."""
        s = self.subgoals
        return len(s) == 1 and s[0].slots() == ("stop", "none", -1, -1, -1, 0)
