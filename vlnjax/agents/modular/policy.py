"""The modular navigator as a policy: parse (host) -> detect (tables) -> plan (jitted scoring), batched.

``ModularPolicy`` implements ``vlnjax.agents.policy.Policy`` (``init`` / ``act`` / ``commit``), so the one rollout
(``vlnjax.env.rollout``) and the one evaluator (``vlnjax.train.evaluate``) run and score it exactly like the learned
agents, per instruction, on the same episodes. Its params pytree is the navigator's *knowledge*
(``NavigatorParams``: the viewpoint graph of every house used as a map -- geodesics and next hops -- and one
detector's ``DetectionMaps``); nothing is learned at navigation time (give the params a leading seed axis to
evaluate, e.g., the learned detector's seeds in one vmapped program). The instruction's ``slots`` carry the parsed
sub-goals (``ParsedInstruction``: ``parser.Slots`` [B, G] and the episode's house index -- R2R agents know their
scan); ``act`` reads from the observation only the current viewpoint, the heading and the panoramic candidates
(``node``, ``pose``, ``cand_node`` and the panoramic ``action_mask``: a ``GraphNavEnv(observe=())`` fills them).

What the navigator knows, stated for a fair comparison with the learned agents (which see only their current
panorama and learn everything else):
- the graph of the house as a map (geodesic distances between all viewpoints, as ``Houses.dist`` / ``next_hop``);
- with ``PlannerConfig.knowledge="map"`` the detector's output at **every** viewpoint before the episode starts (a
  pre-explored map, like a robot that mapped the house first); with ``"visited"`` only at the viewpoints it has stood
  on plus the current panorama's views toward its neighbours.
It never sees the goal, the reference path, or navigation data.
"""

from __future__ import annotations

import dataclasses

import flax.struct as struct
import jax
import jax.numpy as jnp
import numpy as np

from vlnjax.agents.modular import planner as PL
from vlnjax.agents.modular.detectors import DetectionMaps
from vlnjax.env import api
from vlnjax.env import rollout as rollout_lib
from vlnjax.env.graph_nav import GraphNavEnv
from vlnjax.env.graph_nav import geometry as geo
from vlnjax.env.language import parser as P
from vlnjax.env.world.types import Houses

ENV = GraphNavEnv(action_space="panoramic", max_steps=15, observe=())  # candidates only: no visual features read


@struct.dataclass
class NavigatorParams:
    """The navigator's knowledge (leading H): the graph as a map and one detector's tables."""

    dist: jax.Array  # [H, V, V]
    next_hop: jax.Array  # [H, V, V]
    vp_mask: jax.Array  # [H, V]
    vp_pos: jax.Array  # [H, V, 3]
    near: jax.Array  # [H, V, KEYS]
    room: jax.Array  # [H, V, NUM_ROOM_TYPES]
    present: jax.Array  # [H, V, 36, KEYS] uint8 (255 = 1) or float


def make_params(houses: Houses, maps: DetectionMaps) -> NavigatorParams:
    """Device params from a (NumPy) Houses stack and a detector's tables for the same houses."""
    return NavigatorParams(dist=jnp.asarray(houses.dist), next_hop=jnp.asarray(houses.next_hop),
                           vp_mask=jnp.asarray(houses.vp_mask), vp_pos=jnp.asarray(houses.vp_pos),
                           near=jnp.asarray(np.asarray(maps.near, np.float32)),
                           room=jnp.asarray(np.asarray(maps.room, np.float32)), present=jnp.asarray(maps.present))


@struct.dataclass
class ParsedInstruction:
    """``api.Instruction.slots`` of the modular navigator."""

    slots: P.Slots  # [B, G]
    house: jax.Array  # [B] int32


def parse_instructions(texts, house, max_subgoals: int = P.MAX_SUBGOALS):
    """Host side: texts [B] -> (``ParsedInstruction`` on the device, parses). The only place text is touched."""
    parses = [P.parse(t) for t in texts]
    slots = P.to_slots(parses, max_subgoals)
    return ParsedInstruction(slots=jax.tree_util.tree_map(jnp.asarray, slots),
                             house=jnp.asarray(np.asarray(house), jnp.int32)), parses


def instruction_of(texts, house, max_subgoals: int = P.MAX_SUBGOALS, tokens=None):
    """``api.Instruction`` for B texts (``tokens`` default: an all-zero [B, 1] array, since this navigator reads
    only the slots, never tokens)."""
    parsed, parses = parse_instructions(texts, house, max_subgoals)
    tok = jnp.zeros((len(texts), 1), jnp.int32) if tokens is None else jnp.asarray(tokens)
    return api.Instruction(tokens=tok, slots=parsed), parses


@dataclasses.dataclass(frozen=True)
class ModularPolicy:
    planner: PL.PlannerConfig = PL.PlannerConfig()
    privileged = False

    def init(self, params: NavigatorParams, key, instruction: api.Instruction, obs):
        """context = the ParsedInstruction; carry = the planner's Memory [B]."""
        parsed = instruction.slots
        if not isinstance(parsed, ParsedInstruction):
            raise TypeError("ModularPolicy needs api.Instruction(slots=ParsedInstruction(...)) (see "
                            "parse_instructions); got slots of type " + type(parsed).__name__)
        v = params.vp_mask.shape[1]
        return parsed, jax.vmap(lambda _: PL.init_memory(v))(parsed.house)

    def _candidates(self, params: NavigatorParams, house, node, heading, cand_node, cand_mask):
        pos = params.vp_pos[house, node]  # [3]
        npos = params.vp_pos[house, cand_node]  # [K, 3]
        d = npos - pos
        abs_h = jnp.arctan2(d[:, 0], d[:, 1])
        rel = geo.rel_angle(abs_h - heading)
        elev = jnp.arctan2(d[:, 2], jnp.maximum(jnp.hypot(d[:, 0], d[:, 1]), 1e-6))
        view = geo.view_index(geo.wrap(abs_h), elev)
        seen = params.present[house, node][view]
        seen = seen.astype(jnp.float32) / 255.0 if seen.dtype == jnp.uint8 else seen
        length = params.dist[house, node, cand_node]
        return PL.Candidates(here=node, node=cand_node, mask=cand_mask, length=jnp.where(cand_mask, length, 0.0),
                             rel_heading=rel, seen=seen)

    def _house_map(self, params: NavigatorParams, house) -> PL.HouseMap:
        return PL.HouseMap(dist=params.dist[house], next_hop=params.next_hop[house], vp_mask=params.vp_mask[house],
                           near=params.near[house], room=params.room[house])

    def act(self, params: NavigatorParams, context: ParsedInstruction, carry: PL.Memory, obs, key):
        """obs needs ``node [B]``, ``pose [B, 4]`` (heading at index 2), ``cand_node [B, K]`` and ``cand_mask [B, K]``
        (or the panoramic ``action_mask [B, K + 1]``).
        Returns (action [B] int32: neighbour slot or K = STOP, carry, extras {"scores" [B, K + 1], "subgoal" [B]})."""
        cfg = self.planner

        def one(house, slots, mem, node, heading, cand_node, cand_mask):
            hm = self._house_map(params, house)
            cands = self._candidates(params, house, node, heading, cand_node, cand_mask)
            mem, tables = PL.advance_and_plan(hm, slots, mem, cands, cfg)
            s = PL.score(cands, slots, hm, mem, cfg, tables)
            a = jnp.argmax(s).astype(jnp.int32)
            return a, mem.replace(last_node=node), s, mem.subgoal

        cand_mask = obs.cand_mask if obs.cand_mask is not None else obs.action_mask[:, :-1]  # panoramic: K + STOP
        a, mem, s, g = jax.vmap(one)(context.house, context.slots, carry, obs.node, obs.pose[:, 2], obs.cand_node,
                                     cand_mask)
        return a, mem, {"scores": s, "subgoal": g}

    def commit(self, params, context, carry, obs, action):
        return carry  # ``advance`` reads the executed move from the next observation's node


def world_of(houses: Houses) -> api.World:
    """The World the navigator's environment needs (no visual features: it reads its own detection tables)."""
    hs = jax.tree_util.tree_map(jnp.asarray, houses)
    vm = np.asarray(houses.vp_mask)
    return api.World(houses=hs, features=jnp.zeros(vm.shape + (36, 1), jnp.float16),
                     room_label=jnp.full(vm.shape, -1, jnp.int32))


def run_episodes(policy: ModularPolicy, params: NavigatorParams, world: api.World, episodes, instruction, key,
                 env: GraphNavEnv = ENV):
    """The one rollout (``vlnjax.env.rollout.rollout``, mode "policy"): (traj [B, T + 1], traj_len [B])."""
    r = rollout_lib.rollout(env, world, policy, params, episodes, instruction, key,
                            rollout_lib.RolloutConfig(mode="policy", labels=False))
    return r.traj, r.traj_len
