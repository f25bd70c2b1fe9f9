"""The v2 speaker (``SpeakerConfig.version = "v2"``): annotators, length, three instructions per path.

Per path one ``RoutePlan`` (``plan``) is built; each of its ``num_instructions`` instructions is written by a
different "annotator" (``realise.Style``: detail level, word variety, sentence length, how often steps are merged
or skipped) drawn from the instruction's own random stream. Its length target is drawn from a gamma distribution
with mean ``words_mean`` and sd ``words_sd`` (R2R's lengths are right-skewed: mean 26.3, median 24, p90 41);
the speaker tries detail levels until one lands within 3 words of the target (at most ``_TRIES`` attempts) and
keeps the closest within ``[_MIN_WORDS, words_max]``.
"""

from __future__ import annotations

import random

from vlnjax.env.language.speaker import grammar
from vlnjax.env.language.speaker.config import InstructionInfo, SpeakerConfig
from vlnjax.env.language.speaker.geometry import distinct, path_nodes
from vlnjax.env.language.speaker.plan import RoutePlan
from vlnjax.env.language.speaker.realise import Style, Voice
from vlnjax.env.language.speaker.scene import Scene
from vlnjax.env.language.speaker.text import parse, word_count

_TRIES = 4
_MIN_WORDS = 5
_LO, _HI = -4.0, 3.0  # detail levels (realise.Voice.level: below -2 the terse annotators)


def _one(plan: RoutePlan, cfg: SpeakerConfig, key: str) -> InstructionInfo:
    rng = random.Random(key)
    shape = (cfg.words_mean / max(cfg.words_sd, 1e-6)) ** 2
    target = rng.gammavariate(shape, cfg.words_mean / shape) if cfg.words_sd > 0 else cfg.words_mean
    target = min(max(target, _MIN_WORDS + 2), cfg.words_max)
    base = (rng.uniform(0.9, 1.5), rng.choice((1.0, 1.5, 2.0, 2.0, 2.5, 3.0)), rng.uniform(0.0, 0.5))
    detail = max(_LO, min(_HI, (target - 30.0) / 8.0 + rng.uniform(-0.5, 0.5)))
    best, best_key = None, (float("inf"), float("inf"))
    lo, hi = _LO, _HI
    for attempt in range(_TRIES):
        style = Style(detail=detail, zipf=base[0], clauses=base[1], merge=0.3 * cfg.difficulty,
                      skip=base[2] * cfg.difficulty)
        v = Voice(random.Random(f"{key}/{attempt}"), cfg, plan, style)
        text = grammar.speak(v, plan)
        n = word_count(text)
        err = max(_MIN_WORDS - n, 0) + max(n - cfg.words_max, 0)
        k = (err, abs(n - target))
        if k < best_key:
            best_key = k
            best = (text, n, v)
        if err == 0 and abs(n - target) <= 3:
            break
        if n > target:
            hi = detail
        else:
            lo = detail
        detail = (lo + hi) / 2.0 if hi - lo > 0.2 else detail + (1.0 if n < target else -1.0)
        detail = max(_LO, min(_HI, detail))
    text, n, v = best
    sc = plan.scene
    gtype = sc.rtype(plan.goal_room)
    return InstructionInfo(text=text, words=n, rooms=list(v.rooms), landmarks=list(v.objects),
                           coloured=list(v.coloured), names_room=bool(v.rooms), names_landmark=any(v.coloured),
                           final_names_goal_room=gtype >= 0 and gtype in parse(text).final_rooms(),
                           claims=list(v.claims))


def describe(houses, episodes, i: int, cfg: SpeakerConfig = SpeakerConfig(version="v2"),
             _cache: dict | None = None) -> list[InstructionInfo]:
    """``cfg.num_instructions`` distinct instructions (with their claims) for episode ``i``."""
    cache = {} if _cache is None else _cache
    h = int(episodes.house[i])
    if ("v2", h) not in cache:
        cache[("v2", h)] = Scene(houses, h)
    nodes = path_nodes(episodes, i)
    plan = RoutePlan(cache[("v2", h)], nodes, float(episodes.heading[i]), cfg)
    base = f"v2/{cfg.seed}/{int(episodes.path_id[i])}/{h}/{nodes[0]}/{nodes[-1]}"
    return distinct(lambda k: _one(plan, cfg, f"{base}/{k}"), cfg.num_instructions)
