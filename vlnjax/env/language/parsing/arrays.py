"""Parses -> fixed-size padded slot arrays for jit (``Slots`` [N, G]) and the coverage statistics of a set of parses."""

from __future__ import annotations

import dataclasses
from collections import Counter
from typing import Sequence

import flax.struct as struct
import numpy as np

from vlnjax.env.language.parsing.subgoals import (ACTION_INDEX, DIRECTION_INDEX, MAX_SUBGOALS, STOP_ACTION, Parse,
                                                  SubGoal)


@struct.dataclass
class Slots:
    """Fixed-size sub-goal arrays (NumPy on the host, device arrays after ``types.to_device``). G = max sub-goals."""

    action: np.ndarray  # [N, G] int32 index into ACTIONS (padding: stop)
    direction: np.ndarray  # [N, G] int32 index into DIRECTIONS
    colour: np.ndarray  # [N, G] int32 (-1 absent)
    obj: np.ndarray  # [N, G] int32 (-1 absent; OPEN_OBJECT = -2: an open-class landmark, its head noun only in the
    #                  host-side Parse, matched by no detector)
    room: np.ndarray  # [N, G] int32 (-1 absent)
    ordinal: np.ndarray  # [N, G] int32 (0 absent)
    mask: np.ndarray  # [N, G] bool real sub-goals
    num: np.ndarray  # [N] int32 number of real sub-goals (>= 1)

    @property
    def max_subgoals(self) -> int:
        return self.action.shape[-1]


def to_slots(parses: Sequence[Parse], max_subgoals: int = MAX_SUBGOALS, report: bool = True) -> Slots:
    """Pack parses into ``Slots`` ``[N, max_subgoals]``. A parse with more sub-goals keeps its first
    ``max_subgoals - 1`` and its stop (so the stop is always the last real one); truncations are reported once."""
    if max_subgoals < 1:
        raise ValueError(f"to_slots: max_subgoals must be >= 1, got {max_subgoals}")
    n, g = len(parses), max_subgoals
    out = {k: np.full((n, g), -1, np.int32) for k in ("colour", "obj", "room")}
    out["action"] = np.full((n, g), STOP_ACTION, np.int32)
    out["direction"] = np.zeros((n, g), np.int32)
    out["ordinal"] = np.zeros((n, g), np.int32)
    mask = np.zeros((n, g), bool)
    num = np.zeros(n, np.int32)
    truncated = 0
    for i, p in enumerate(parses):
        subs = list(p.subgoals) or [SubGoal("stop", "none", -1, -1, -1, 0, "")]
        if len(subs) > g:
            truncated += 1
            subs = subs[: g - 1] + [subs[-1]]
        for k, s in enumerate(subs):
            out["action"][i, k] = ACTION_INDEX[s.action]
            out["direction"][i, k] = DIRECTION_INDEX[s.direction]
            out["colour"][i, k], out["obj"][i, k], out["room"][i, k] = s.colour, s.obj, s.room
            out["ordinal"][i, k] = s.ordinal
        mask[i, : len(subs)] = True
        num[i] = len(subs)
    if truncated and report:
        print(f"vlnjax parser: {truncated} of {n} instructions had more than {g} sub-goals; kept the first {g - 1} "
              f"and the stop")
    return Slots(mask=mask, num=num, **out)


@dataclasses.dataclass
class ParseStats:
    """What parsing a set of instructions found: empty parses, truncations, unknown words, open-class landmarks (for
    reports)."""

    count: int
    empty: int  # parsed to nothing but a bare stop (the navigator's fallback applies)
    subgoals_mean: float
    over_max: int  # more sub-goals than the slot arrays hold
    unknown_words: Counter
    open_landmarks: Counter = dataclasses.field(default_factory=Counter)  # head noun -> sub-goals naming it
    open_stops: int = 0  # instructions whose stop target is an open-class landmark

    def message(self, name: str = "") -> str:
        where = f" ({name})" if name else ""
        top = ", ".join(f"{w!r} x{c}" for w, c in self.unknown_words.most_common(8))
        parts = [f"{self.count} instructions, {self.subgoals_mean:.2f} sub-goals each"]
        if self.empty:
            parts.append(f"{self.empty} parsed to no sub-goal (stop-only fallback)")
        if self.over_max:
            parts.append(f"{self.over_max} truncated")
        if self.open_landmarks:
            top_open = ", ".join(f"{w!r} x{c}" for w, c in self.open_landmarks.most_common(6))
            parts.append(f"{sum(self.open_landmarks.values())} open-class landmarks no detector matches (e.g. "
                         f"{top_open}; {self.open_stops} of them the stop target)")
        if self.unknown_words:
            parts.append(f"{sum(self.unknown_words.values())} unknown word occurrences ({len(self.unknown_words)} "
                         f"distinct{', e.g. ' + top if top else ''})")
        return f"vlnjax parser{where}: " + "; ".join(parts)


def parse_stats(parses: Sequence[Parse], max_subgoals: int = MAX_SUBGOALS) -> ParseStats:
    unk: Counter = Counter()
    opn: Counter = Counter()
    for p in parses:
        unk.update(p.unknown_words)
        opn.update(s.landmark for s in p.subgoals if s.open_landmark)
    n = len(parses)
    return ParseStats(
        count=n,
        empty=sum(p.empty for p in parses),
        subgoals_mean=float(np.mean([len(p.subgoals) for p in parses])) if n else 0.0,
        over_max=sum(len(p.subgoals) > max_subgoals for p in parses),
        unknown_words=unk,
        open_landmarks=opn,
        open_stops=sum(p.stop.open_landmark for p in parses),
    )
