"""The viewpoint graph's state and its transition: action spaces, the step rule, the shortest-path teacher.

Action spaces (DESIGN 3.2):
- ``panoramic``: action k < K moves to neighbour slot k, action K is STOP. Masked (padded) slots are no-ops that
  still spend a step; policies mask their logits with ``action_mask``.
- ``lowlevel``: 0 stop, 1 forward (to the neighbour nearest the view centre within the horizontal field of view),
  2 turn left 30 deg, 3 turn right 30 deg, 4 look up 30 deg, 5 look down 30 deg (the original R2R simulator).

``cfg`` below is any object with ``action_space``, ``max_steps`` and ``hfov_deg`` (``GraphNavEnv``).
"""

from __future__ import annotations

import math

import flax.struct as struct
import jax
import jax.numpy as jnp

from vlnjax.env import constants as C
from vlnjax.env.graph_nav.geometry import TURN, neighbour_geometry, rel_angle, wrap
from vlnjax.env.world.types import Episodes, Houses

STOP, FORWARD, LEFT, RIGHT, UP, DOWN = range(6)
NUM_LOWLEVEL_ACTIONS = C.NUM_LOWLEVEL_ACTIONS
ACTION_SPACES = ("panoramic", "lowlevel")


@struct.dataclass
class GraphState:
    """Batch of B agents on the graph. The pose is continuous so the robot environment can share its metrics."""

    house: jax.Array  # [B] int32
    node: jax.Array  # [B] int32 current viewpoint
    start: jax.Array  # [B] int32
    goal: jax.Array  # [B] int32 (privileged: policies never see the state)
    x: jax.Array  # [B] float32 metres
    y: jax.Array  # [B] float32
    heading: jax.Array  # [B] float32 radians, R2R convention, in [0, 2pi)
    elevation: jax.Array  # [B] float32 radians
    t: jax.Array  # [B] int32 actions taken
    done: jax.Array  # [B] bool (stopped or out of steps)
    stopped: jax.Array  # [B] bool (chose STOP)


def num_actions(action_space: str, houses: Houses) -> int:
    return houses.max_neighbours + 1 if action_space == "panoramic" else NUM_LOWLEVEL_ACTIONS


def initial_state(houses: Houses, episodes: Episodes) -> GraphState:
    """Agents at their episode starts, facing the episode heading, level gaze."""
    h, s = episodes.house, episodes.start
    pos = houses.vp_pos[h, s]
    b = h.shape
    return GraphState(
        house=h, node=s, start=s, goal=episodes.goal, x=pos[..., 0], y=pos[..., 1],
        heading=wrap(episodes.heading.astype(jnp.float32)), elevation=jnp.zeros(b, jnp.float32),
        t=jnp.zeros(b, jnp.int32), done=jnp.zeros(b, bool), stopped=jnp.zeros(b, bool),
    )


def forward_slot(houses: Houses, house, node, heading, hfov_deg: float):
    """Neighbour slot nearest the view centre within the horizontal FOV; -1 if none. [...]."""
    hd, _ = neighbour_geometry(houses, house, node)
    delta = jnp.abs(rel_angle(hd - heading[..., None]))
    ok = houses.nbr_mask[house, node] & (delta <= math.radians(hfov_deg) / 2)
    delta = jnp.where(ok, delta, jnp.inf)
    k = jnp.argmin(delta, -1)
    return jnp.where(ok.any(-1), k, -1)


def action_mask(houses: Houses, state: GraphState, cfg):
    """[B, A] bool: valid actions. STOP is always valid; low-level FORWARD only with a neighbour in view."""
    if cfg.action_space == "panoramic":
        m = houses.nbr_mask[state.house, state.node]
        return jnp.concatenate([m, jnp.ones(m.shape[:-1] + (1,), bool)], -1)
    can_fwd = forward_slot(houses, state.house, state.node, state.heading, cfg.hfov_deg) >= 0
    ones = jnp.ones(state.node.shape + (NUM_LOWLEVEL_ACTIONS,), bool)
    return ones.at[..., FORWARD].set(can_fwd)


def transition(houses: Houses, state: GraphState, action, cfg) -> GraphState:
    """Advance every agent by one action ([B] int32). Done agents do not change."""
    live = ~state.done
    hh, node = state.house, state.node
    if cfg.action_space == "panoramic":
        k_max = houses.max_neighbours
        stop = action >= k_max
        slot = jnp.clip(action, 0, k_max - 1)
        valid = houses.nbr_mask[hh, node, slot] & ~stop
        new_node = jnp.where(valid, houses.nbr[hh, node, slot], node)
        p0, p1 = houses.vp_pos[hh, node], houses.vp_pos[hh, new_node]
        move_heading = wrap(jnp.arctan2(p1[..., 0] - p0[..., 0], p1[..., 1] - p0[..., 1]))
        new_heading = jnp.where(valid, move_heading, state.heading)
        new_elev = state.elevation
    else:
        stop = action == STOP
        fwd_slot = forward_slot(houses, hh, node, state.heading, cfg.hfov_deg)
        moves = (action == FORWARD) & (fwd_slot >= 0)
        slot = jnp.maximum(fwd_slot, 0)
        new_node = jnp.where(moves, houses.nbr[hh, node, slot], node)
        turn = jnp.where(action == LEFT, -TURN, jnp.where(action == RIGHT, TURN, 0.0))
        new_heading = wrap(state.heading + turn)  # forward keeps the heading, as in the R2R simulator
        tilt = jnp.where(action == UP, TURN, jnp.where(action == DOWN, -TURN, 0.0))
        new_elev = jnp.clip(state.elevation + tilt, -TURN, TURN)
    pos = houses.vp_pos[hh, new_node]
    t = state.t + 1
    done = stop | (t >= cfg.max_steps)

    def sel(new, old):
        return jnp.where(live, new, old)

    return state.replace(
        node=sel(new_node, node), x=sel(pos[..., 0], state.x), y=sel(pos[..., 1], state.y),
        heading=sel(new_heading, state.heading), elevation=sel(new_elev, state.elevation), t=sel(t, state.t),
        done=state.done | done, stopped=state.stopped | (live & stop),
    )


def teacher_action(houses: Houses, state: GraphState, cfg):
    """Shortest-path action to the goal: [B] int32 (STOP at the goal)."""
    hh, node, goal = state.house, state.node, state.goal
    at_goal = node == goal
    nxt = houses.next_hop[hh, node, goal]
    slots = houses.nbr[hh, node]
    is_next = (slots == nxt[..., None]) & houses.nbr_mask[hh, node]
    k = jnp.argmax(is_next, -1).astype(jnp.int32)
    if cfg.action_space == "panoramic":
        return jnp.where(at_goal, houses.max_neighbours, k).astype(jnp.int32)
    heading, elev = neighbour_geometry(houses, hh, node)
    tgt_h = jnp.take_along_axis(heading, k[..., None], -1)[..., 0]
    tgt_e = jnp.take_along_axis(elev, k[..., None], -1)[..., 0]
    # Level the gaze to the target's elevation bin first, then turn until forward reaches it.
    ebin = jnp.clip(jnp.round(tgt_e / TURN), -1, 1) * TURN
    de = ebin - state.elevation
    fwd = forward_slot(houses, hh, node, state.heading, cfg.hfov_deg)
    # Turn (the short way) to the nearest of the 12 headings from which FORWARD reaches the target;
    # turning toward the target's bearing alone can oscillate when another neighbour lies close to it.
    cand_h = wrap(state.heading[..., None] + jnp.arange(-5, 7) * TURN)  # [B, 12], offsets -150..180 deg
    reach = forward_slot(houses, hh[..., None], node[..., None], cand_h, cfg.hfov_deg) == k[..., None]
    cost = jnp.where(reach, jnp.abs(jnp.arange(-5, 7)), 99)
    best = jnp.argmin(cost, -1) - 5
    dh = jnp.where(reach.any(-1), best.astype(jnp.float32), rel_angle(tgt_h - state.heading))
    turn = jnp.where(dh < 0, LEFT, RIGHT)
    act = jnp.where(fwd == k, FORWARD, turn)
    act = jnp.where(jnp.abs(de) > 1e-3, jnp.where(de > 0, UP, DOWN), act)
    return jnp.where(at_goal, STOP, act).astype(jnp.int32)
