"""Speakers: R2R-style English instructions from reference paths (DESIGN 3.4), three per path.

``generate_instructions(houses, episodes, SpeakerConfig(version=...))`` dispatches on the version:

- ``"v1"`` (``v1``): the template speaker of the earlier results, frozen (same seed, same instructions);
- ``"v2"`` (``v2``): a grammar speaker with R2R-sized language: ``lexicon`` (words, synonyms, inflection,
  per-object attributes), ``scene`` (what the house holds and what is visible from where), ``plan`` (what to
  say: segments, landmarks along the route and true relations), ``realise`` (how to say it: phrase grammar,
  clause merging, sentence building) and ``v2`` (annotator styles, length, noise, three per path).

Shared: ``config`` (``SpeakerConfig``, ``InstructionInfo``, ``Claim``), ``geometry`` (rooms along the path,
segments, object-to-edge distances) and ``text`` (the v1 word tables the tier-1 parser and captions read, word
counting, ``parse`` / ``annotate`` of any instruction's text).

Everything said is true of the house (v2 makes it wrong only on purpose, at the ``noise_*`` rates). Each
instruction's random stream depends only on (seed, path_id, house, start, goal, k), not on the order of episodes.
"""

from __future__ import annotations

import numpy as np

from vlnjax.env.language.speaker import v1
from vlnjax.env.language.speaker.config import VERSIONS, Claim, InstructionInfo, SpeakerConfig
from vlnjax.env.language.speaker.text import (COLOUR_WORDS, MOVE_VERBS, OBJECT_WORDS, ROOM_EXTRA, ROOM_WORDS,
                                              STOP_WORDS, Parsed, annotate, parse, tokens, word_count)

__all__ = ["VERSIONS", "Claim", "InstructionInfo", "SpeakerConfig", "COLOUR_WORDS", "MOVE_VERBS", "OBJECT_WORDS",
           "ROOM_EXTRA", "ROOM_WORDS", "STOP_WORDS", "Parsed", "annotate", "parse", "tokens", "word_count",
           "describe", "generate_instructions"]


def _module(cfg: SpeakerConfig):
    if cfg.version == "v1":
        return v1
    from vlnjax.env.language.speaker import v2  # noqa: PLC0415 (v2's tables are built on first use)

    return v2


def describe(houses, episodes, i: int, cfg: SpeakerConfig = SpeakerConfig(),
             _cache: dict | None = None) -> list[InstructionInfo]:
    """``cfg.num_instructions`` distinct instructions (with annotations) for episode ``i``."""
    return _module(cfg).describe(houses, episodes, i, cfg, _cache)


def generate_instructions(houses, episodes, cfg: SpeakerConfig = SpeakerConfig(), return_info: bool = False):
    """Instructions for every episode: ``list[list[str]]`` of shape N x ``cfg.num_instructions``.

    With ``return_info=True`` returns ``(instructions, infos)`` where ``infos[i][k]`` is the
    ``InstructionInfo`` of instruction k of episode i.
    """
    mod = _module(cfg)
    cache: dict = {}
    texts, infos = [], []
    for i in range(int(np.asarray(episodes.house).shape[0])):
        got = mod.describe(houses, episodes, i, cfg, cache)
        texts.append([g.text for g in got])
        infos.append(got)
    return (texts, infos) if return_info else texts
