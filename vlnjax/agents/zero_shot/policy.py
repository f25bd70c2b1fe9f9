"""The zero-shot navigator as a policy: plan (host) -> sub-goal text embeddings (host) -> jitted scoring, batched.

``ZeroShotPolicy`` implements ``vlnjax.agents.policy.Policy``, so the one rollout and the one evaluator run and score it
like every other agent. Its params pytree is what it reads (``ZeroShotParams``): a view-embedding table [H, V, 36, D]
(an image encoder applied to every rendered view, e.g. the CLIP-style encoder; give it a leading seed axis to evaluate
several encoder seeds in one vmapped program) and the neighbour rows of the graph, read only at visited viewpoints
(see ``navigator``). The instruction's ``slots`` are a ``ZeroShotInstruction``: the planner's sub-goals as
``navigator.Goals`` (query embeddings from a sub-goal encoder) and the episode's house index (R2R agents know their
scan). From the observation it reads ``node``, ``pose`` (heading), ``t``, ``cand_node`` and the panoramic
``action_mask`` (a ``GraphNavEnv(observe=())`` fills them).

Sub-goal encoders (host side, ``list[SubGoal] -> [N, D]`` float32, L2-normalised rows):

- ``text_encoder(embed_text)``: each located sub-goal becomes a phrase in caption wording (``subgoal_query``: "a red
  chair in the kitchen", "the kitchen") embedded by ``embed_text(list[str]) -> [N, D]`` (the dual encoder's text
  tower);
- ``symbolic_views`` / ``symbolic_encoder``: an **upper bound** that reads the ground-truth detector's tables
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


def make_params(houses: Houses, emb) -> ZeroShotParams:
    """Device params from a (NumPy) Houses stack and a view-embedding table [H, V, 36, D] (or [S, H, V, 36, D]: then
    the graph is repeated along the leading seed axis)."""
    emb = jnp.asarray(emb)
    graph = [jnp.asarray(houses.nbr), jnp.asarray(houses.nbr_mask), jnp.asarray(houses.edge_len, jnp.float32),
             jnp.asarray(houses.vp_pos, jnp.float32)]
    if emb.ndim == 5:
        graph = [jnp.broadcast_to(x, (emb.shape[0],) + x.shape) for x in graph]
    elif emb.ndim != 4:
        raise ValueError(f"zero-shot make_params: emb must be [H, V, 36, D] or [S, H, V, 36, D], got {emb.shape}")
    if emb.shape[-2] != C.NUM_VIEWS or emb.shape[-3] != houses.vp_mask.shape[1]:
        raise ValueError(f"zero-shot make_params: emb {emb.shape} does not match houses [H={houses.vp_mask.shape[0]}, "
                         f"V={houses.vp_mask.shape[1]}] x {C.NUM_VIEWS} views")
    return ZeroShotParams(emb, *graph)


@struct.dataclass
class ZeroShotInstruction:
    """``api.Instruction.slots`` of the zero-shot navigator."""

    goals: N.Goals  # [B, ...]
    house: jax.Array  # [B] int32


# ----------------------------------------------------------------------------- host: sub-goals -> queries


def is_located(sg: P.SubGoal) -> bool:
    """A sub-goal the navigator matches by similarity: it names a landmark or a room (an ``exit`` names the room it
    leaves: not a place to find, so it is a free move)."""
    return sg.has_landmark or (sg.room >= 0 and sg.action != "exit")


def subgoal_query(sg: P.SubGoal) -> str | None:
    """The caption-wording phrase a located sub-goal is matched by (``captions.phrase``, the wording the dual
    encoder's text tower was trained on: "a red chair in the kitchen", "the kitchen"), None for a free one."""
    if not is_located(sg):
        return None
    return cap_lib.phrase(obj=sg.obj, colour=sg.colour, room=sg.room if sg.action != "exit" else -1)


def _normalise(x):
    x = np.asarray(x, np.float32)
    return x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-8)


def text_encoder(embed_text: Callable[[list[str]], np.ndarray]) -> Callable[[Sequence[P.SubGoal]], np.ndarray]:
    """A sub-goal encoder from a text embedding function (``list[str] -> [N, D]``); every phrase embedded once."""

    def encode(subgoals):
        texts = [subgoal_query(s) for s in subgoals]
        uniq = sorted({t for t in texts if t})
        if not uniq:
            return None
        e = _normalise(embed_text(uniq))
        if e.shape[0] != len(uniq):
            raise ValueError(f"text_encoder: embed_text returned {e.shape[0]} rows for {len(uniq)} texts")
        row = {t: i for i, t in enumerate(uniq)}
        out = np.zeros((len(texts), e.shape[1]), np.float32)
        for i, t in enumerate(texts):
            if t:
                out[i] = e[row[t]]
        return out

    return encode


def symbolic_views(maps: DetectionMaps) -> np.ndarray:
    """[H, V, 36, KEYS + R] upper-bound view embeddings from detector tables: each view's key presence, and the
    viewpoint's room distribution (the same for its 36 views), halves weighted equally, rows L2-normalised."""
    present = np.asarray(maps.present)
    present = present.astype(np.float32) / 255.0 if present.dtype == np.uint8 else present.astype(np.float32)
    room = np.broadcast_to(np.asarray(maps.room, np.float32)[:, :, None], present.shape[:3] + (C.NUM_ROOM_TYPES,))
    return _normalise(np.concatenate([present, room], -1))


def symbolic_encoder(subgoals: Sequence[P.SubGoal]) -> np.ndarray:
    """[N, KEYS + R] the query matching ``symbolic_views``: the landmark's keys (as tier 1's ``key_mask``) and the
    one-hot room, L2-normalised."""
    out = np.zeros((len(subgoals), KEYS + C.NUM_ROOM_TYPES), np.float32)
    for i, s in enumerate(subgoals):
        if not is_located(s):
            continue
        if s.has_landmark:
            km = np.asarray(key_mask(np.int32(s.obj), np.int32(s.colour)), np.float32)
            out[i, :KEYS] = km / max(km.sum(), 1.0) ** 0.5
        if s.room >= 0 and s.action != "exit":
            out[i, KEYS + s.room] = 1.0
    return _normalise(out)


def final_clause(plan: Sequence[P.SubGoal]) -> tuple[P.SubGoal, ...]:
    """A bare stop right after a located sub-goal ("walk to the red chair and stop") takes that sub-goal's target:
    the final clause the navigator verifies is "stop at the red chair"."""
    plan = tuple(plan)
    if len(plan) >= 2 and not is_located(plan[-1]) and plan[-1].direction == "none" and is_located(plan[-2]):
        prev = plan[-2]
        return plan[:-2] + (dataclasses.replace(prev, action="stop", text=f"{prev.text} {plan[-1].text}".strip()),)
    return plan


def encode_plans(plans: Sequence[Sequence[P.SubGoal]], encoder, house, max_subgoals: int = P.MAX_SUBGOALS):
    """Host side: plans [B] (sub-goal tuples, last = stop) -> ``ZeroShotInstruction`` on the device (``final_clause``
    applied). A plan with more sub-goals keeps its first ``max_subgoals - 1`` and its stop (as ``parser.to_slots``)."""
    if max_subgoals < 1:
        raise ValueError(f"encode_plans: max_subgoals must be >= 1, got {max_subgoals}")
    b, g = len(plans), max_subgoals
    plans = [final_clause(p) or (P.SubGoal("stop", "none", -1, -1, -1, 0, ""),) for p in plans]
    plans = [p if len(p) <= g else p[: g - 1] + (p[-1],) for p in plans]
    flat = [s for p in plans for s in p]
    q = encoder(flat)
    d = 1 if q is None else q.shape[1]
    query = np.zeros((b, g, d), np.float32)
    located = np.zeros((b, g), bool)
    direction = np.zeros((b, g), np.int32)
    mask = np.zeros((b, g), bool)
    k = 0
    for i, p in enumerate(plans):
        for j, s in enumerate(p):
            if q is not None:
                query[i, j] = q[k]
            located[i, j] = is_located(s)
            direction[i, j] = P.DIRECTION_INDEX[s.direction]
            mask[i, j] = True
            k += 1
    goals = N.Goals(query=jnp.asarray(query), located=jnp.asarray(located), direction=jnp.asarray(direction),
                    mask=jnp.asarray(mask), num=jnp.asarray([len(p) for p in plans], jnp.int32))
    return ZeroShotInstruction(goals=goals, house=jnp.asarray(np.asarray(house), jnp.int32))


def instruction_of(plans, encoder, house, max_subgoals: int = P.MAX_SUBGOALS, tokens=None) -> api.Instruction:
    """``api.Instruction`` for B plans (``tokens`` default: a [B, 1] placeholder; the navigator reads only slots)."""
    slots = encode_plans(plans, encoder, house, max_subgoals)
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
        a, mem, s, g, back = jax.vmap(one)(context.house, context.goals, carry, obs.node, obs.pose[:, 2], obs.t,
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
