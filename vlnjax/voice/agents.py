"""The agents a voice sub-task runs on, behind one small interface (``VoiceAgent``): tier 1, tier 3 or a learned
checkpoint, each with its graph environment, world and params, and ``instruction(subtasks, houses)`` turning
sub-tasks into the ``api.Instruction`` its policy reads.

- ``tier1``: ``agents.modular.ModularPolicy`` on the ground-truth or classical detector's tables
  (``detectors.build_tables``, cached), knowledge "map"; reads ``SubTask.subgoals`` as parser slots.
- ``tier3``: ``agents.zero_shot.ZeroShotPolicy`` on the symbolic encoder (the ground-truth detector's tables: the
  upper bound) or, with ``clip=RUN``, the CLIP-style encoder of ``experiments.pretrain_clip``; reads the
  sub-goals through a fixed-size phrase table (every target key of the lexicon, so one compile serves any plan).
- a learned agent: ``train.load_run(checkpoint)`` (seed ``seed_index``); reads ``SubTask.instruction`` as tokens
  of the run's vocabulary.
"""

from __future__ import annotations

import dataclasses
import itertools
from typing import Any, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from vlnjax.agents.modular import detectors as Det
from vlnjax.agents.modular import policy as ModPol
from vlnjax.agents.zero_shot import policy as Z
from vlnjax.env import api
from vlnjax.env import constants as C
from vlnjax.env.language import parser as P


@dataclasses.dataclass
class VoiceAgent:
    name: str
    policy: Any
    params: Any  # one model (no seed axis)
    env: Any  # the graph environment it was built for (panoramic GraphNavEnv)
    world: api.World
    reads: str  # "slots" (tier 1), "phrases" (tier 3) or "tokens" (learned)
    vocab: Any = None
    keys: tuple = ()  # tier 3: the phrase table's target keys

    def instruction(self, subtasks: Sequence, house) -> api.Instruction:
        """``api.Instruction`` [B] of B sub-tasks in houses ``house`` [B]."""
        house = np.asarray(house, np.int32)
        if self.reads == "slots":
            slots = P.to_slots([P.Parse(tuple(s.subgoals), ()) for s in subtasks], P.MAX_SUBGOALS, report=False)
            parsed = ModPol.ParsedInstruction(slots=jax.tree_util.tree_map(jnp.asarray, slots),
                                              house=jnp.asarray(house))
            return api.Instruction(tokens=jnp.zeros((len(subtasks), 1), jnp.int32), slots=parsed)
        if self.reads == "phrases":
            return Z.instruction_of([tuple(s.subgoals) for s in subtasks], self.keys, house)
        tokens, _ = self.vocab.encode([s.instruction for s in subtasks], report=False)
        return api.Instruction(tokens=jnp.asarray(tokens))


def all_keys() -> list[tuple[int, int, int]]:
    """Every (object, colour, room) target key a sub-goal can name (tier 3's fixed phrase table)."""
    objs, cols, rooms = range(-1, C.NUM_OBJECT_CLASSES), range(-1, C.NUM_COLOURS), range(-1, C.NUM_ROOM_TYPES)
    return sorted(k for k in itertools.product(objs, cols, rooms) if k != (-1, -1, -1))


def tier1(houses, name: str, detector: str = "ground_truth", progress: bool = False) -> VoiceAgent:
    tables = Det.build_tables(houses, name=name, progress=progress)
    if detector not in tables:
        raise ValueError(f"tier1: detector {detector!r} not in {sorted(tables)}")
    params = ModPol.make_params(houses, tables[detector])
    return VoiceAgent(f"tier 1 (modular, {detector} detector)", ModPol.ModularPolicy(), params, ModPol.ENV,
                      ModPol.world_of(houses), "slots")


def tier3(houses, name: str, clip: str = "", progress: bool = False) -> VoiceAgent:
    keys = all_keys()
    if clip:
        from vlnjax.train import pretrain_clip as PC
        from experiments.tiers import clip_view_tables

        enc = PC.load_encoder(clip, 0)
        views = clip_view_tables([enc], houses)[0]
        text = Z.text_table(lambda t: np.asarray(enc.embed_text(t)), keys)
        label = f"tier 3 (zero-shot, CLIP-style encoder {clip})"
    else:
        tables = Det.build_tables(houses, name=name, progress=progress)
        views, text = Z.symbolic_views(tables["ground_truth"]), Z.symbolic_table(keys)
        label = "tier 3 (zero-shot, symbolic encoder: ground-truth detections, the upper bound)"
    params = Z.make_params(houses, views, text)
    return VoiceAgent(label, Z.ZeroShotPolicy(), params, Z.ENV, Z.world_of(houses), "phrases", keys=tuple(keys))


def learned(checkpoint: str, seed_index: int = 0) -> tuple[VoiceAgent, Any]:
    """(agent, its NavData) of a training run's checkpoint."""
    from vlnjax.train import train as T

    cfg, data, fns, agent_cfg, state, meta = T.load_run(checkpoint)
    if not 0 <= seed_index < cfg.num_seeds:
        raise ValueError(f"--seed-index {seed_index}: the checkpoint holds {cfg.num_seeds} seed(s)")
    policy, env = T.policy_and_env(cfg, fns, agent_cfg)
    if getattr(env, "action_space", "panoramic") != "panoramic":
        raise ValueError(f"{checkpoint}: a {env.action_space} agent; the voice executor drives panoramic (waypoint) "
                         "agents")
    params = jax.tree_util.tree_map(lambda x: x[seed_index], state.params)
    world = T.make_world(cfg, data, agent_cfg)
    return VoiceAgent(f"learned {cfg.name} ({checkpoint}, iteration {meta.get('iteration')})", policy, params, env,
                      world, "tokens", vocab=data.vocab), data
