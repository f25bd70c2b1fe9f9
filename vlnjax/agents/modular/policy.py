"""The modular navigator as a policy: parse (host) -> detect (tables) -> plan (jitted scoring), batched.

``ModularPolicy`` follows the Policy interface (``init`` / ``act`` / ``commit``; BRIEF): a frozen dataclass holding
its static config, with the navigator's *knowledge* as the params pytree (``NavigatorParams``: the viewpoint graph
of every house used as a map -- geodesics and next hops -- and one detector's ``DetectionMaps``). Nothing is learned
at navigation time. The instruction pytree carries the parsed slots (``parser.Slots`` [B, G]) and the episode's house
index (R2R agents know their scan). ``act`` reads from the observation only the current viewpoint, the agent's
heading and the panoramic candidates (``node``, ``pose``, ``cand_node``, ``cand_mask``).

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
from vlnjax.env.graph_nav import nav
from vlnjax.env.language import parser as P
from vlnjax.env.world.types import Houses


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
class Carry:
    house: jax.Array  # [B] int32
    slots: P.Slots  # [B, G]
    memory: PL.Memory  # [B, ...]


def instruction_of(texts, house, max_subgoals: int = P.MAX_SUBGOALS):
    """Host side: texts [B] -> (instruction pytree {"slots", "house"}, parses). The only place text is touched."""
    parses = [P.parse(t) for t in texts]
    slots = P.to_slots(parses, max_subgoals)
    return {"slots": jax.tree_util.tree_map(jnp.asarray, slots), "house": jnp.asarray(house, jnp.int32)}, parses


@dataclasses.dataclass(frozen=True)
class ModularPolicy:
    planner: PL.PlannerConfig = PL.PlannerConfig()

    def init(self, params: NavigatorParams, key, instruction) -> Carry:
        house = instruction["house"]
        v = params.vp_mask.shape[1]
        mem = jax.vmap(lambda _: PL.init_memory(v))(house)
        return Carry(house=house, slots=instruction["slots"], memory=mem)

    def _candidates(self, params: NavigatorParams, house, node, heading, cand_node, cand_mask):
        pos = params.vp_pos[house, node]  # [3]
        npos = params.vp_pos[house, cand_node]  # [K, 3]
        d = npos - pos
        abs_h = jnp.arctan2(d[:, 0], d[:, 1])
        rel = nav.rel_angle(abs_h - heading)
        elev = jnp.arctan2(d[:, 2], jnp.maximum(jnp.hypot(d[:, 0], d[:, 1]), 1e-6))
        view = nav.view_index(nav.wrap(abs_h), elev)
        seen = params.present[house, node][view]
        seen = seen.astype(jnp.float32) / 255.0 if seen.dtype == jnp.uint8 else seen
        length = params.dist[house, node, cand_node]
        return PL.Candidates(here=node, node=cand_node, mask=cand_mask, length=jnp.where(cand_mask, length, 0.0),
                             rel_heading=rel, seen=seen)

    def _house_map(self, params: NavigatorParams, house) -> PL.HouseMap:
        return PL.HouseMap(dist=params.dist[house], next_hop=params.next_hop[house], vp_mask=params.vp_mask[house],
                           near=params.near[house], room=params.room[house])

    def act(self, params: NavigatorParams, carry: Carry, obs, key):
        """obs needs ``node [B]``, ``pose [B, 4]`` (heading at index 2), ``cand_node [B, K]``, ``cand_mask [B, K]``.
        Returns (action [B] int32: neighbour slot or K = STOP, carry, extras {"scores" [B, K + 1], "subgoal" [B]})."""
        cfg = self.planner

        def one(house, slots, mem, node, heading, cand_node, cand_mask):
            hm = self._house_map(params, house)
            cands = self._candidates(params, house, node, heading, cand_node, cand_mask)
            mem = PL.advance(hm, slots, mem, cands, cfg)
            s = PL.score(cands, slots, hm, mem, cfg)
            a = jnp.argmax(s).astype(jnp.int32)
            return a, mem.replace(last_node=node), s, mem.subgoal

        a, mem, s, g = jax.vmap(one)(carry.house, carry.slots, carry.memory, obs.node, obs.pose[:, 2], obs.cand_node,
                                     obs.cand_mask)
        return a, carry.replace(memory=mem), {"scores": s, "subgoal": g}

    def commit(self, params, carry, obs, action):
        return carry  # ``advance`` reads the executed move from the next observation's node


# ----------------------------------------------------------------------------- until the shared rollout lands


@struct.dataclass
class _Obs:
    node: jax.Array
    pose: jax.Array
    cand_node: jax.Array
    cand_mask: jax.Array


def observe(houses: Houses, state: nav.EnvState) -> _Obs:
    """The fields ``act`` reads, from the graph env's state (panoramic candidates = neighbour slots)."""
    pose = jnp.stack([state.x, state.y, state.heading, state.elevation], -1)
    return _Obs(node=state.node, pose=pose, cand_node=houses.nbr[state.house, state.node],
                cand_mask=houses.nbr_mask[state.house, state.node])


def run_episodes(policy: ModularPolicy, params: NavigatorParams, houses: Houses, episodes, instruction, key,
                 env_cfg: nav.EnvConfig = nav.EnvConfig()):
    """Roll the navigator on the panoramic graph env with ``nav.rollout``: (traj [B, T + 1], traj_len [B]).
    Jittable (``policy`` and ``env_cfg`` static)."""
    carry0 = policy.init(params, key, instruction)

    def fn(carry, st, k):
        a, carry, _ = policy.act(params, carry, observe(houses, st), k)
        return a, carry

    _, traj, tlen = nav.rollout(houses, nav.reset(houses, episodes), fn, carry0, key, env_cfg)
    return traj, tlen
