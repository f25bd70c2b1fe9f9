"""The zero-shot navigator as a policy: plan (host) -> phrase ids (host) -> jitted scoring, batched.

``ZeroShotPolicy`` implements ``vlnjax.agents.policy.Policy``, so the one rollout and the one evaluator run and score it
like every other agent. Its params pytree is one encoder's tables (``ZeroShotParams``): the view embeddings
[H, V, 36, D] (the image tower applied to every rendered view), the phrase table [P, D] (the text tower applied to
each distinct sub-goal target, in caption wording) and the neighbour rows of the graph, read only at visited
viewpoints (see ``navigator``). Give the tables a leading seed axis to evaluate several encoder seeds in one vmapped
program. The instruction's ``slots`` are a ``ZeroShotInstruction``: the planner's sub-goals as arrays (each located
sub-goal's row in the phrase table, its direction cue) and the episode's house index (R2R agents know their scan).
From the observation it reads ``node``, ``pose`` (heading), ``t``, ``cand_node`` and the panoramic ``action_mask``
(a ``GraphNavEnv(observe=())`` fills them).

Tables (host side; rows L2-normalised; targets are ``target_key`` = (object, colour, room) of a sub-goal):

- ``text_table(embed_text, keys)``: each target's phrase (``captions.phrase``: "a red chair in the kitchen", "the
  kitchen", the wording the dual encoder's text tower was trained on) through ``embed_text(list[str]) -> [N, D]``;
- ``symbolic_views`` / ``symbolic_table``: an **upper bound** that reads the ground-truth detector's tables
  (``DetectionMaps``: which landmark keys each view shows, the viewpoint's room) instead of pixels -- the same
  navigator with perfect perception, to separate perception errors from navigation errors (tier 1's ground-truth
  detector plays the same role).
"""

from __future__ import annotations

import dataclasses
from typing import Callable, Sequence

import flax.struct as struct
import jax
import jax.numpy as jnp
import numpy as np

from vlnjax.agents.modular.detectors import KEYS, DetectionMaps, key_mask
from vlnjax.agents.modular.policy import world_of  # noqa: F401  (re-exported: the same World as tier 1)
from vlnjax.agents.zero_shot import navigator as N
from vlnjax.env import api
from vlnjax.env import constants as C
from vlnjax.env import rollout as rollout_lib
from vlnjax.env.graph_nav import GraphNavEnv
from vlnjax.env.graph_nav import geometry as geo
from vlnjax.env.language import captions as cap_lib
from vlnjax.env.language import parser as P
from vlnjax.env.world.types import Houses

ENV = GraphNavEnv(action_space="panoramic", max_steps=15, observe=())  # candidates only (tier 1's environment)


@struct.dataclass
class ZeroShotParams:
    emb: jax.Array  # [H, V, 36, D] view embeddings (L2-normalised rows)
    nbr: jax.Array  # [H, V, K] int32
    nbr_mask: jax.Array  # [H, V, K] bool
    edge_len: jax.Array  # [H, V, K] float32
    vp_pos: jax.Array  # [H, V, 3] (relative heading of the candidates, as the panorama shows them)
    text: jax.Array  # [P, D] phrase table: the text embedding of each sub-goal target (``phrase_keys`` order)


def make_params(houses: Houses, emb, text) -> ZeroShotParams:
    """Device params from a (NumPy) Houses stack, a view-embedding table [H, V, 36, D] and the phrase table [P, D]
    of the same encoder (or [S, H, V, 36, D] and [S, P, D]: S encoder seeds, the graph repeated along S)."""
    emb = jnp.asarray(emb)
    text = jnp.asarray(text, jnp.float32)
    if text.ndim != emb.ndim - 2 or text.shape[-1] != emb.shape[-1]:
        raise ValueError(f"zero-shot make_params: text {text.shape} does not match emb {emb.shape} (want [P, D] with "
                         "[H, V, 36, D], or [S, P, D] with [S, H, V, 36, D], same D)")
    graph = [jnp.asarray(houses.nbr), jnp.asarray(houses.nbr_mask), jnp.asarray(houses.edge_len, jnp.float32),
             jnp.asarray(houses.vp_pos, jnp.float32)]
    if emb.ndim == 5:
        graph = [jnp.broadcast_to(x, (emb.shape[0],) + x.shape) for x in graph]
    elif emb.ndim != 4:
        raise ValueError(f"zero-shot make_params: emb must be [H, V, 36, D] or [S, H, V, 36, D], got {emb.shape}")
    if emb.shape[-2] != C.NUM_VIEWS or emb.shape[-3] != houses.vp_mask.shape[1]:
        raise ValueError(f"zero-shot make_params: emb {emb.shape} does not match houses [H={houses.vp_mask.shape[0]}, "
                         f"V={houses.vp_mask.shape[1]}] x {C.NUM_VIEWS} views")
    return ZeroShotParams(emb, *graph, text)


@struct.dataclass
class ZeroShotInstruction:
    """``api.Instruction.slots`` of the zero-shot navigator: the plans as arrays [B, G] (G = max sub-goals)."""

    phrase: jax.Array  # [B, G] int32 row of each located sub-goal's target in the params' phrase table (-1: none)
    located: jax.Array  # [B, G] bool
    direction: jax.Array  # [B, G] int32 index into parser.DIRECTIONS
    mask: jax.Array  # [B, G] bool real sub-goals
    num: jax.Array  # [B] int32
    house: jax.Array  # [B] int32

    def goals(self, text) -> N.Goals:
        """The navigator's Goals [B, ...] with the queries gathered from a phrase table ``text`` [P, D]."""
        q = jnp.where((self.phrase >= 0)[..., None], text[jnp.maximum(self.phrase, 0)], 0.0)
        return N.Goals(query=q, located=self.located, direction=self.direction, mask=self.mask, num=self.num)


# ----------------------------------------------------------------------------- host: sub-goals -> queries


def is_located(sg: P.SubGoal) -> bool:
    """A sub-goal the navigator matches by similarity: it names a landmark or a room (an ``exit`` names the room it
    leaves: not a place to find, so it is a free move)."""
    return sg.has_landmark or (sg.room >= 0 and sg.action != "exit")


def subgoal_query(sg: P.SubGoal) -> str | None:
    """The phrase a located sub-goal is matched by (``captions.phrase`` of its ``target_key``), None for a free one."""
    k = target_key(sg)
    return None if k is None else cap_lib.phrase(obj=k[0], colour=k[1], room=k[2])


def _normalise(x):
    x = np.asarray(x, np.float32)
    return x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-8)


def target_key(sg: P.SubGoal) -> tuple[int, int, int] | None:
    """What a located sub-goal is matched by: (object class, colour, room) indices (-1 absent); None for a free one.
    An open-class landmark ("the fireplace") is matched by its room alone: the phrase table has no words for it."""
    if not is_located(sg):
        return None
    obj, colour = (-1, -1) if sg.open_landmark else (sg.obj, sg.colour)
    return (obj, colour, sg.room if sg.action != "exit" else -1)


def phrase_keys(plans: Sequence[Sequence[P.SubGoal]]) -> list[tuple[int, int, int]]:
    """The sorted distinct targets of many plans: the rows of a phrase table."""
    return sorted({k for p in plans for k in map(target_key, final_clause(p)) if k is not None})


def text_table(embed_text: Callable[[list[str]], np.ndarray], keys: Sequence[tuple[int, int, int]]) -> np.ndarray:
    """[P, D] L2-normalised text embeddings of each target's phrase in caption wording (``captions.phrase``) by a
    text embedding function ``list[str] -> [N, D]`` (the dual encoder's text tower)."""
    texts = [cap_lib.phrase(obj=o, colour=c, room=r) for o, c, r in keys]  # as subgoal_query
    e = _normalise(embed_text(texts)) if texts else np.zeros((0, 1), np.float32)
    if e.shape[0] != len(texts):
        raise ValueError(f"text_table: embed_text returned {e.shape[0]} rows for {len(texts)} texts")
    return e


def symbolic_views(maps: DetectionMaps) -> np.ndarray:
    """[H, V, 36, KEYS + R] upper-bound view embeddings from detector tables: each view's key presence, and the
    viewpoint's room distribution (the same for its 36 views), halves weighted equally, rows L2-normalised."""
    present = np.asarray(maps.present)
    present = present.astype(np.float32) / 255.0 if present.dtype == np.uint8 else present.astype(np.float32)
    room = np.broadcast_to(np.asarray(maps.room, np.float32)[:, :, None], present.shape[:3] + (C.NUM_ROOM_TYPES,))
    return _normalise(np.concatenate([present, room], -1))


def symbolic_table(keys: Sequence[tuple[int, int, int]]) -> np.ndarray:
    """[P, KEYS + R] the queries matching ``symbolic_views``: the landmark's keys (as tier 1's ``key_mask``) and the
    one-hot room, L2-normalised."""
    out = np.zeros((len(keys), KEYS + C.NUM_ROOM_TYPES), np.float32)
    for i, (obj, colour, room) in enumerate(keys):
        if obj >= 0 or colour >= 0:
            km = np.asarray(key_mask(np.int32(obj), np.int32(colour)), np.float32)
            out[i, :KEYS] = km / max(km.sum(), 1.0) ** 0.5
        if room >= 0:
            out[i, KEYS + room] = 1.0
    return _normalise(out)


def final_clause(plan: Sequence[P.SubGoal]) -> tuple[P.SubGoal, ...]:
    """A bare stop right after a located sub-goal ("walk to the red chair and stop") takes that sub-goal's target:
    the final clause the navigator verifies is "stop at the red chair"."""
    plan = tuple(plan)
    if len(plan) >= 2 and not is_located(plan[-1]) and plan[-1].direction == "none" and is_located(plan[-2]):
        prev = plan[-2]
        return plan[:-2] + (dataclasses.replace(prev, action="stop", text=f"{prev.text} {plan[-1].text}".strip()),)
    return plan


def encode_plans(plans: Sequence[Sequence[P.SubGoal]], keys: Sequence[tuple[int, int, int]], house,
                 max_subgoals: int = P.MAX_SUBGOALS) -> "ZeroShotInstruction":
    """Host side: plans [B] (sub-goal tuples, last = stop) -> ``ZeroShotInstruction`` on the device (``final_clause``
    applied; each located sub-goal's row in the phrase table ``keys``). A plan with more sub-goals keeps its first
    ``max_subgoals - 1`` and its stop (as ``parser.to_slots``)."""
    if max_subgoals < 1:
        raise ValueError(f"encode_plans: max_subgoals must be >= 1, got {max_subgoals}")
    b, g = len(plans), max_subgoals
    row = {k: i for i, k in enumerate(keys)}
    plans = [final_clause(p) or (P.SubGoal("stop", "none", -1, -1, -1, 0, ""),) for p in plans]
    plans = [p if len(p) <= g else p[: g - 1] + (p[-1],) for p in plans]
    phrase = np.full((b, g), -1, np.int32)
    located = np.zeros((b, g), bool)
    direction = np.zeros((b, g), np.int32)
    mask = np.zeros((b, g), bool)
    for i, p in enumerate(plans):
        for j, s in enumerate(p):
            k = target_key(s)
            if k is not None:
                if k not in row:
                    raise ValueError(f"encode_plans: target {k} of plan {i} is not in the phrase table (build it "
                                     "with phrase_keys over every plan)")
                phrase[i, j] = row[k]
            located[i, j] = k is not None
            direction[i, j] = P.DIRECTION_INDEX[s.direction]
            mask[i, j] = True
    return ZeroShotInstruction(phrase=jnp.asarray(phrase), located=jnp.asarray(located),
                               direction=jnp.asarray(direction), mask=jnp.asarray(mask),
                               num=jnp.asarray([len(p) for p in plans], jnp.int32),
                               house=jnp.asarray(np.asarray(house), jnp.int32))


def instruction_of(plans, keys, house, max_subgoals: int = P.MAX_SUBGOALS, tokens=None) -> api.Instruction:
    """``api.Instruction`` for B plans (``tokens`` default: an all-zero [B, 1] array, since this navigator reads
    only the slots, never tokens)."""
    slots = encode_plans(plans, keys, house, max_subgoals)
    tok = jnp.zeros((len(plans), 1), jnp.int32) if tokens is None else jnp.asarray(tokens)
    return api.Instruction(tokens=tok, slots=slots)


# ----------------------------------------------------------------------------- the policy


@dataclasses.dataclass(frozen=True)
class ZeroShotPolicy:
    config: N.NavigatorConfig = N.NavigatorConfig()
    max_steps: int = ENV.max_steps  # the environment's, for the path memory's length
    privileged = False

    def init(self, params: ZeroShotParams, key, instruction: api.Instruction, obs):
        """context = the ZeroShotInstruction; carry = the navigator's Memory [B]."""
        zi = instruction.slots
        if not isinstance(zi, ZeroShotInstruction):
            raise TypeError("ZeroShotPolicy needs api.Instruction(slots=ZeroShotInstruction(...)) (see encode_plans); "
                            "got slots of type " + type(zi).__name__)
        v = params.emb.shape[1]
        return zi, jax.vmap(lambda _: N.init_memory(v, self.max_steps))(zi.house)

    def act(self, params: ZeroShotParams, context: ZeroShotInstruction, carry: N.Memory, obs, key):
        """Returns (action [B] int32: neighbour slot or K = STOP, carry, extras {"scores" [B, K + 1], "subgoal" [B],
        "backtracks" [B] float: 1 at a step that walks back onto a visited viewpoint})."""
        cfg = self.config

        def one(house, goals, mem, node, heading, t, cand_node, cand_mask):
            scene = N.Scene(emb=params.emb[house], nbr=params.nbr[house], nbr_mask=params.nbr_mask[house],
                            edge_len=params.edge_len[house])
            d = params.vp_pos[house, cand_node] - params.vp_pos[house, node]
            abs_h = jnp.arctan2(d[:, 0], d[:, 1])
            elev = jnp.arctan2(d[:, 2], jnp.maximum(jnp.hypot(d[:, 0], d[:, 1]), 1e-6))
            view = geo.view_index(geo.wrap(abs_h), elev)
            sims = N.here_sims(scene, node, goals, cfg)
            mem = N.advance(goals, mem, node, sims, cfg)
            a, mem, s, back = N.decide(scene, goals, mem, node, sims, t, geo.rel_angle(abs_h - heading), cand_node,
                                       cand_mask, view, cfg)
            return a, mem.replace(last_node=node), s, mem.subgoal, back.astype(jnp.float32)

        cand_mask = obs.cand_mask if obs.cand_mask is not None else obs.action_mask[:, :-1]  # panoramic: K + STOP
        a, mem, s, g, back = jax.vmap(one)(context.house, context.goals(params.text), carry, obs.node, obs.pose[:, 2], obs.t,
                                           obs.cand_node, cand_mask)
        return a, mem, {"scores": s, "subgoal": g, "backtracks": back}

    def commit(self, params, context, carry, obs, action):
        return carry  # ``advance`` reads the executed move from the next observation's node


def run_episodes(policy: ZeroShotPolicy, params: ZeroShotParams, world: api.World, episodes, instruction, key,
                 env: GraphNavEnv = ENV):
    """The one rollout (mode "policy"): (traj [B, T + 1], traj_len [B], extras [T, B, ...])."""
    r = rollout_lib.rollout(env, world, policy, params, episodes, instruction, key,
                            rollout_lib.RolloutConfig(mode="policy", labels=False))
    return r.traj, r.traj_len, r.extras
