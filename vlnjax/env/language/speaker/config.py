"""``SpeakerConfig`` (the knobs of both speakers) and what a generated instruction records (``InstructionInfo``)."""

from __future__ import annotations

import dataclasses

VERSIONS = ("v1", "v2")
# v2's wording revision: bump when v2's words or choices change. It is a SpeakerConfig field, so dataset cache
# keys built from ``dataclasses.asdict(config)`` follow it. v1 is frozen (it reproduces the earlier results).
V2_WORDING = 2


@dataclasses.dataclass(frozen=True)
class SpeakerConfig:
    """Knobs of the speakers.

    ``version``: "v1", the template speaker of the earlier results (``speaker.v1``, frozen: same seed, same
    instructions), or "v2", the grammar speaker with R2R-sized language (``speaker.plan`` / ``speaker.realise``).

    v1: ``difficulty`` in [0, 1] sets the three probabilities below unless they are given explicitly:
    paraphrase variety (chance that any wording choice departs from the canonical template),
    omission (chance to leave out an optional detail: a room name, a slight turn, a landmark) and
    distractor (chance of an extra, true but unneeded, detail about an object along the way).
    v2 reads ``difficulty`` as the annotators' sloppiness (how often steps are merged or skipped), and its own
    length target (``words_mean`` / ``words_sd`` / ``words_max``) and annotator-error rates: ``noise_side``
    (a left/right word flipped) and ``noise_landmark`` (a landmark named as an object class it is not), both 0
    for the benchmark; a noise study sets them.
    """

    seed: int = 0
    difficulty: float = 0.5
    paraphrase: float | None = None  # default 0.3 + 0.7 * difficulty
    p_omit: float | None = None  # default 0.3 * difficulty
    p_distractor: float | None = None  # default 0.4 * difficulty
    p_landmark: float = 0.4  # chance a segment with a candidate landmark mentions one
    num_instructions: int = 3
    min_words: int = 15
    max_words: int = 40
    target_words: float = 29.5  # mean of the per-instruction length target (R2R: ~29 words)
    target_spread: float = 6.0
    turn_deg: float = 40.0  # a change of direction at least this large starts a new segment
    landmark_radius: float = 1.6  # metres between the path and an object's surface
    goal_radius: float = 2.2  # metres between the goal and a stop landmark's surface
    version: str = "v1"
    # v2 only
    # mean / sd of v2's per-instruction length target (R2R train: 26.3 words, sd 11.7). The realised lengths come out
    # longer and narrower (r2r: mean ~28, sd ~10): a path's shortest truthful description has a floor.
    words_mean: float = 25.0
    words_sd: float = 12.0
    words_max: int = 70  # hard cap (the tokenizer keeps 80 tokens, punctuation and <eos> included)
    noise_side: float = 0.0
    noise_landmark: float = 0.0
    wording: int = V2_WORDING

    def __post_init__(self):
        def unit(name, v):
            if v is not None and not (0.0 <= v <= 1.0):
                raise ValueError(f"SpeakerConfig.{name} must be in [0, 1], got {v}")

        if self.version not in VERSIONS:
            raise ValueError(f"SpeakerConfig.version must be one of {list(VERSIONS)}, got {self.version!r}")
        for name in ("difficulty", "paraphrase", "p_omit", "p_distractor", "p_landmark", "noise_side",
                     "noise_landmark"):
            unit(name, getattr(self, name))
        if self.num_instructions < 1:
            raise ValueError(f"SpeakerConfig.num_instructions must be >= 1, got {self.num_instructions}")
        if not (1 <= self.min_words <= self.max_words):
            raise ValueError(f"SpeakerConfig needs 1 <= min_words <= max_words, got {self.min_words}, {self.max_words}")
        if not (0.0 < self.turn_deg < 180.0):
            raise ValueError(f"SpeakerConfig.turn_deg must be in (0, 180), got {self.turn_deg}")
        if not (0.0 < self.words_mean < self.words_max) or self.words_sd < 0:
            raise ValueError(f"SpeakerConfig needs 0 < words_mean < words_max and words_sd >= 0, got "
                             f"{self.words_mean}, {self.words_max}, {self.words_sd}")

    @property
    def variety(self) -> float:
        return self.paraphrase if self.paraphrase is not None else 0.3 + 0.7 * self.difficulty

    @property
    def omit(self) -> float:
        return self.p_omit if self.p_omit is not None else 0.3 * self.difficulty

    @property
    def distract(self) -> float:
        return self.p_distractor if self.p_distractor is not None else 0.4 * self.difficulty


@dataclasses.dataclass(frozen=True)
class Claim:
    """One thing a v2 instruction asserts about the house, for checking it against the geometry.

    kind (path positions: ``node``, ``edge`` = the edge from node ``edge`` to ``edge + 1``):
    "past" (the object lies beside edge ``edge``, on ``side`` if non-zero), "between" (two objects on opposite
    sides of edge ``edge``), "cross" (the edge runs over the rug), "towards" (walking from node ``edge`` to node
    ``node`` heads at the object, which is near node ``node``), "turn_at" (the object is near the turning node),
    "side_turn" (a turn of sign ``side`` at ``node``), "door_past" (door ``count`` beside edge ``edge`` on
    ``side``, leading to ``room``), "door" (the doorway at node ``edge`` is the ``count``-th on ``side`` counted
    from node ``node``), "at_goal" (the object(s) relate to the goal as ``relation``: next to / near / in front
    of / left / right / between / before / past / on), "goal_door" (the goal is a doorway of ``room``),
    "hall_end" / "just_inside" / "middle" (where the goal is), "start_near" / "start_facing" / "start_behind",
    "room_has" (the object stands in ``room``), "obj_near" / "above" (two objects), "placed" (corner / wall /
    middle of its room), "compare" (the first object is ``relation`` = larger / smaller than the others),
    "distance" (``count`` ``relation`` units from node ``node`` to node ``edge``).
    side: +1 right, -1 left of the walking direction, 0 none. noisy: the speaker made this one wrong on purpose.
    """

    kind: str
    objects: tuple[int, ...] = ()  # object indices into the house's padded object arrays
    node: int = -1  # position along the path (0 = start)
    edge: int = -1  # path edge (node edge -> edge + 1)
    side: int = 0
    relation: str = ""
    room: int = -1
    count: int = 0
    noisy: bool = False


@dataclasses.dataclass
class InstructionInfo:
    """What one generated instruction says, recorded while speaking (see also ``annotate``)."""

    text: str
    words: int
    rooms: list[int]  # room indices (into the house's rooms) named, in order
    landmarks: list[int]  # object indices mentioned (landmarks, stop landmark and distractors)
    coloured: list[bool]  # per mentioned object: said with its colour
    names_room: bool
    names_landmark: bool  # names a coloured landmark
    final_names_goal_room: bool  # the stop clause names the goal viewpoint's room category
    claims: list[Claim] = dataclasses.field(default_factory=list)  # v2: every relation asserted
