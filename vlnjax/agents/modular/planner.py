"""Planner of the modular navigator: shortest paths on the viewpoint graph through the sub-goals' landmarks, in order.

Everything here is jittable and written for one episode (``jax.vmap`` batches it). Inputs:

- ``HouseMap``: what the navigator knows of its house -- the viewpoint graph with its geodesics (``Houses.dist``: the
  graph is used as a **map**) and the detector's per-viewpoint tables (``DetectionMaps``: landmark nearness per key,
  room probabilities). With ``knowledge="map"`` the detections of *every* viewpoint are known from the start (a
  pre-explored map: the agent has seen every panorama before the episode). With ``knowledge="visited"`` only the
  viewpoints it has stood at are known; unvisited ones are assumed to match with probability
  ``PlannerConfig.unknown_prior`` (optimism that drives exploration to the nearest unvisited viewpoint) unless the
  current panorama shows the landmark in a neighbour's direction.
- the parsed instruction of the episode (``parser.Slots`` rows, [G] each);
- ``Memory``: the sub-goal pointer, visited viewpoints, the direction cue waiting for the next move, the room
  distribution where the pointer last advanced.

Sub-goal g is *located* when it names a landmark or a room: its waypoint likelihood at viewpoint v is
``p_g(v)`` = nearness of the landmark (max over the keys its colour / class allow) times the probability of the room
(``enter`` / ``go`` / ``pass`` / ``turn`` / ``stop`` with a room), or the probability of leaving the room (``exit``,
and a door or "the next room" without a name: a room different from the anchor room). Missing a sub-goal costs
``miss_cost * (1 - p_g(v))`` metres, so a landmark no detector found is skipped rather than blocking the plan. A
backward dynamic programme over the sub-goals gives the cost-to-go of every viewpoint

    J_g(v) = c_g(v) + min_u [dist(v, u) + J_{g+1}(u)]      (located g),      J_g = J_{g+1}      (free g),

so following ``argmin_k len_k + min_v dist(nbr_k, v) + J_g(v)`` walks the shortest path through one waypoint per
located sub-goal in instruction order (``plan_path`` returns that path, for tests and maps). When the agent stands on
its current sub-goal's best waypoint the pointer advances; a sub-goal's direction ("turn left", "enter the room on
the right", "go straight") is armed when it is done (a free one at once, a located one at its waypoint) and adds
``direction_bonus`` to neighbours in that half-plane of the current heading at the next move; while a cue is armed no
later sub-goal is done, so "turn left, then stop" moves once before stopping. STOP is chosen when every sub-goal (the stop clause's last) is
done; an instruction that parsed to no located sub-goal follows its direction cues (one move each) and stops (a fully
empty parse stops at once: counted as such in the report). Ordinals ("the second door") are parsed but not used.
"""

from __future__ import annotations

import dataclasses

import flax.struct as struct
import jax
import jax.numpy as jnp

from vlnjax.agents.modular.detectors import key_mask
from vlnjax.env import constants as C
from vlnjax.env.language import parser as P

_A = P.ACTION_INDEX
_D = P.DIRECTION_INDEX
INF = 1e9


@dataclasses.dataclass(frozen=True)
class PlannerConfig:
    knowledge: str = "map"  # "map" (pre-explored detections everywhere) | "visited"
    miss_cost: float = 15.0  # metres charged for a located sub-goal at a viewpoint where p_g = 0
    direction_bonus: float = 2.0  # metres of preference for a neighbour in the cued half-plane
    unknown_prior: float = 0.5  # "visited": p_g of viewpoints not yet seen
    seen_gain: float = 0.9  # "visited": p_g of a neighbour whose view shows the landmark
    stop_score: float = 1e6  # STOP's score once every sub-goal is done
    move_length: float = 1.5  # metres of walking implied by each free move between two waypoints (0: off)
    move_weight: float = 1.0  # charge per metre of a leg shorter than that
    stop_weight: float = 1.0  # the stop sub-goal's miss cost is miss_cost * stop_weight
    stop_spread: float = 0.0  # metres per metre of expected distance to the stop target's other matches (see doc)

    def __post_init__(self):
        if self.knowledge not in ("map", "visited"):
            raise ValueError(f"PlannerConfig.knowledge must be 'map' or 'visited', got {self.knowledge!r}")
        if self.miss_cost <= 0:
            raise ValueError(f"PlannerConfig.miss_cost must be > 0, got {self.miss_cost}")


@struct.dataclass
class HouseMap:
    """One house as the navigator knows it (vmapped / gathered per episode)."""

    dist: jax.Array  # [V, V] geodesic metres (inf unreachable)
    next_hop: jax.Array  # [V, V] int32 first node after i on a shortest i -> j path (Houses.next_hop)
    vp_mask: jax.Array  # [V] bool
    near: jax.Array  # [V, KEYS] landmark nearness per viewpoint (detector)
    room: jax.Array  # [V, NUM_ROOM_TYPES] room probabilities per viewpoint (detector)


@struct.dataclass
class Candidates:
    """The panoramic candidates at the current viewpoint."""

    here: jax.Array  # [] int32 current viewpoint
    node: jax.Array  # [K] int32 neighbour viewpoints
    mask: jax.Array  # [K] bool
    length: jax.Array  # [K] float32 edge metres
    rel_heading: jax.Array  # [K] float32 radians, heading to the neighbour minus the agent's (R2R: > 0 is right)
    seen: jax.Array  # [K, KEYS] presence of each key in the view containing the neighbour (current panorama)


@struct.dataclass
class Memory:
    subgoal: jax.Array  # [] int32 pointer into the sub-goals (== num: all done)
    visited: jax.Array  # [V] bool
    direction: jax.Array  # [] int32 armed direction cue (index into DIRECTIONS; 0 none)
    anchor_room: jax.Array  # [NUM_ROOM_TYPES] room distribution where the pointer last advanced
    last_node: jax.Array  # [] int32 viewpoint of the previous decision (-1 before the first)


def init_memory(num_viewpoints: int) -> Memory:
    return Memory(subgoal=jnp.zeros((), jnp.int32), visited=jnp.zeros((num_viewpoints,), bool),
                  direction=jnp.zeros((), jnp.int32), anchor_room=jnp.zeros((C.NUM_ROOM_TYPES,)),
                  last_node=jnp.full((), -1, jnp.int32))


def _node_probs(hm: HouseMap, slots, anchor_room):
    """p [G, V] waypoint likelihood per sub-goal and located [G] bool."""
    act, col, obj, room = slots.action, slots.colour, slots.obj, slots.room
    km = key_mask(obj, col)  # [G, KEYS]
    has_lm = km.any(-1)
    p_lm = jnp.max(jnp.where(km[:, None, :], hm.near[None].astype(jnp.float32), 0.0), -1)  # [G, V]
    r = jnp.maximum(room, 0)
    p_room = hm.room.T[r]  # [G, V]
    same = hm.room @ anchor_room  # [V] probability v is in the anchor room
    is_exit = act == _A["exit"]
    transition = (act == _A["enter"]) | is_exit
    p_r = jnp.where((room >= 0)[:, None], jnp.where(is_exit[:, None], 1.0 - p_room, p_room), 1.0)
    p_r = jnp.where(((room < 0) & transition)[:, None], 1.0 - same[None], p_r)
    p = jnp.where(has_lm[:, None], p_lm, 1.0) * p_r
    located = has_lm | (room >= 0) | transition
    return p, located & slots.mask


def cost_to_go(hm: HouseMap, slots, cost, located, free_move=None, cfg: "PlannerConfig | None" = None):
    """J [G + 1, V]: metres to complete sub-goals g.. from a waypoint of g at v (row G = 0: all done).

    cost [G, V]: the charge for taking v as sub-goal g's waypoint; located [G]: sub-goals that have waypoints;
    free_move [G]: free sub-goals that imply a move ("turn left", "walk forward"). Between two waypoints with k such
    sub-goals in between, a leg shorter than k * ``cfg.move_length`` metres is charged the shortfall times
    ``cfg.move_weight`` (the instruction says to walk on, so the next match is unlikely to be right there)."""
    g_max = slots.action.shape[0]
    c = jnp.where(hm.vp_mask[None], cost, INF)
    dist = jnp.where(jnp.isfinite(hm.dist), hm.dist, INF)
    free_move = jnp.zeros((g_max,), bool) if free_move is None else free_move
    unit = 0.0 if cfg is None else cfg.move_length
    weight = 0.0 if cfg is None else cfg.move_weight

    def back(carry, g):
        j_next, k = carry  # J of the next located sub-goal; free moves between g and it
        leg = dist + weight * jnp.maximum(k * unit - dist, 0.0)
        moved = jnp.min(leg + j_next[None, :], -1)  # [V] min_u leg(v, u) + J_{g+1}(u)
        j = jnp.where(located[g], c[g] + moved, j_next)
        j = jnp.where(slots.mask[g], j, 0.0)
        k = jnp.where(located[g] | ~slots.mask[g], 0.0, k + free_move[g].astype(jnp.float32))
        return (j, k), j

    zero = jnp.zeros_like(c[0])
    _, js = jax.lax.scan(back, (zero, jnp.zeros(())), jnp.arange(g_max), reverse=True)
    return jnp.concatenate([js, zero[None]], 0)


def plan_tables(hm: HouseMap, slots, memory: Memory, cands: Candidates | None, cfg: PlannerConfig):
    """(p [G, V], located [G], J [G + 1, V]) with the knowledge of ``cfg`` applied."""
    p, located = _node_probs(hm, slots, memory.anchor_room)
    if cfg.knowledge == "visited":
        known = memory.visited.at[cands.here].set(True) if cands is not None else memory.visited
        p = jnp.where(known[None], p, cfg.unknown_prior)
        if cands is not None:  # the current panorama shows a landmark in a neighbour's direction
            km = key_mask(slots.obj, slots.colour)  # [G, KEYS]
            seen = jnp.max(jnp.where(km[:, None, :], cands.seen[None].astype(jnp.float32), 0.0), -1)  # [G, K]
            cur = p[:, cands.node]
            upd = jnp.where((cands.mask & ~known[cands.node])[None], jnp.maximum(cur, cfg.seen_gain * seen), cur)
            p = p.at[:, cands.node].set(upd)
    cost = cfg.miss_cost * (1.0 - p)
    is_stop = (slots.action == _A["stop"])[:, None]
    cost = jnp.where(is_stop, cost * cfg.stop_weight, cost)
    if cfg.stop_spread > 0:
        # stand in the middle of the stop target's matches: + spread * E_u[d(v, u)] over nearby u weighted by p(u)
        dist = jnp.where(jnp.isfinite(hm.dist), hm.dist, INF)
        w = p[:, None, :] * (dist[None] < 6.0)  # [G, V, U]
        spread = (w * jnp.minimum(dist[None], 6.0)).sum(-1) / jnp.maximum(w.sum(-1), 1e-6)
        cost = jnp.where(is_stop, cost + cfg.stop_spread * spread, cost)
    free_move = ~located & slots.mask & ((slots.direction > 0) | (slots.action == _A["go"]))
    return p, located, cost_to_go(hm, slots, cost, located, free_move, cfg)


def _waypoint(hm: HouseMap, j_g, here):
    dist = jnp.where(jnp.isfinite(hm.dist[here]), hm.dist[here], INF)
    tot = dist + j_g
    return jnp.argmin(tot), jnp.min(tot)


def advance(hm: HouseMap, slots, memory: Memory, cands: Candidates, cfg: PlannerConfig) -> Memory:
    """Move the pointer past every sub-goal that is done at the current viewpoint (see module doc)."""
    return advance_and_plan(hm, slots, memory, cands, cfg)[0]


def advance_and_plan(hm: HouseMap, slots, memory: Memory, cands: Candidates, cfg: PlannerConfig):
    """``advance`` and the plan tables it used (p, located, J), which ``score`` can reuse: one dynamic programme
    per decision."""
    here = cands.here
    moved = memory.last_node != here
    memory = memory.replace(visited=memory.visited.at[here].set(True),
                            direction=jnp.where(moved & (memory.last_node >= 0), 0, memory.direction),
                            anchor_room=jnp.where(memory.last_node < 0, hm.room[here], memory.anchor_room))
    g_max = slots.action.shape[0]
    # one plan per decision (the tables depend on the memory only through the anchor room and the visited set,
    # which advancing at this viewpoint does not change for the sub-goals it can complete here)
    tables = plan_tables(hm, slots, memory, cands, cfg)
    _, located, j = tables

    def body(_, m):
        g = m.subgoal
        live = g < slots.num
        gi = jnp.minimum(g, g_max - 1)
        wp, _ = _waypoint(hm, j[gi], here)
        # an armed cue waits for its move: nothing after it is done before the agent has moved
        done = live & (~located[gi] | (wp == here)) & (m.direction == 0)
        d = slots.direction[gi]
        return m.replace(subgoal=jnp.where(done, g + 1, g), direction=jnp.where(done & (d > 0), d, m.direction),
                         anchor_room=jnp.where(done, hm.room[here], m.anchor_room))

    return jax.lax.fori_loop(0, g_max, body, memory), tables


def direction_match(direction, rel_heading):
    """[K] in {0, 1}: neighbours in the half-plane (or cone) a direction cue prefers. rel_heading > 0 is right."""
    a = jnp.degrees(rel_heading)
    table = jnp.stack([
        jnp.zeros_like(a),  # none
        ((a < -20.0) & (a > -150.0)).astype(jnp.float32),  # left (not straight back)
        ((a > 20.0) & (a < 150.0)).astype(jnp.float32),  # right
        ((a < -10.0) & (a > -100.0)).astype(jnp.float32),  # slight left
        ((a > 10.0) & (a < 100.0)).astype(jnp.float32),  # slight right
        (jnp.abs(a) > 110.0).astype(jnp.float32),  # around
        (jnp.abs(a) < 45.0).astype(jnp.float32),  # straight
        jnp.zeros_like(a),  # up (single-floor houses: no cue)
        jnp.zeros_like(a),  # down
    ])
    return table[direction]


def score(candidates: Candidates, parsed, detections: HouseMap, memory: Memory,
          cfg: PlannerConfig = PlannerConfig(), tables=None) -> jax.Array:
    """Scores [K + 1] of the K neighbours and STOP (last) for one episode; higher is better, masked slots -inf.

    ``parsed``: the episode's ``parser.Slots`` row; ``detections``: its ``HouseMap``; ``memory``: after ``advance``;
    ``tables``: the plan ``advance_and_plan`` returned (else planned again from ``memory``).
    """
    p, located, j = plan_tables(detections, parsed, memory, candidates, cfg) if tables is None else tables
    g = memory.subgoal
    done = g >= parsed.num
    gi = jnp.minimum(g, parsed.action.shape[0] - 1)
    dist = jnp.where(jnp.isfinite(detections.dist), detections.dist, INF)
    to_go = jnp.min(dist[candidates.node] + j[gi][None, :], -1)  # [K]
    s = -(candidates.length + to_go) + cfg.direction_bonus * direction_match(memory.direction, candidates.rel_heading)
    s = jnp.where(candidates.mask, s, -jnp.inf)
    stop = jnp.where(done, cfg.stop_score, -jnp.inf)
    # nothing left to do but the plan is stuck (no valid neighbour): stop
    stop = jnp.where(~candidates.mask.any(), cfg.stop_score, stop)
    return jnp.concatenate([s, stop[None]])


def plan_path(hm: HouseMap, slots, start, cfg: PlannerConfig = PlannerConfig(), max_len: int = 64):
    """The node sequence [max_len] (padded with its last node) the planner walks from ``start`` with full knowledge,
    ignoring direction cues: shortest path through one waypoint per located sub-goal, in order. For tests / maps."""
    mem = init_memory(hm.vp_mask.shape[0])
    mem = mem.replace(anchor_room=hm.room[start])

    def body(carry, _):
        node, m = carry
        p, located, j = plan_tables(hm, slots, m, None, cfg)
        g = m.subgoal
        gi = jnp.minimum(g, slots.action.shape[0] - 1)
        live = g < slots.num
        wp, _ = _waypoint(hm, j[gi], node)
        done = live & (~located[gi] | (wp == node))
        m = m.replace(subgoal=jnp.where(done, g + 1, g), anchor_room=jnp.where(done, hm.room[node], m.anchor_room))
        nxt = jnp.where(done | ~live, node, hm.next_hop[node, wp])
        return (nxt, m), node

    (_, _), nodes = jax.lax.scan(body, (jnp.asarray(start, jnp.int32), mem), None, length=max_len)
    return nodes
