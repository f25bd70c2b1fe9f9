"""The graph navigation environment: pure ``reset`` / ``step`` over explicit pytrees.

Nothing here holds state. ``reset(houses, episodes)`` makes an ``EnvState`` for a batch of
episodes, ``step(houses, state, action, cfg)`` advances it, ``teacher_action`` gives the shortest-
path action and ``candidates`` / ``panorama`` gather observations from a per-viewpoint feature
table ``[H, V, 36, F]``. Everything is jittable and batched over a leading B axis; a whole rollout
is one ``lax.scan`` (see ``rollout``). Finished episodes are frozen: further steps change nothing.

Action spaces (DESIGN 3.2):
- ``panoramic``: action k < K moves to neighbour slot k, action K is STOP. Masked (padded)
  slots are no-ops that still spend a step; policies should mask their logits with ``action_mask``.
- ``lowlevel``: 0 stop, 1 forward (to the neighbour nearest the view centre within the horizontal
  field of view), 2 turn left 30 deg, 3 turn right 30 deg, 4 look up 30 deg, 5 look down 30 deg.
"""

from __future__ import annotations

import dataclasses
import math

import flax.struct as struct
import jax
import jax.numpy as jnp

from vlnjax.env import constants as C
from vlnjax.env.world.types import Episodes, Houses

STOP, FORWARD, LEFT, RIGHT, UP, DOWN = range(6)
NUM_LOWLEVEL_ACTIONS = 6
TURN = math.radians(C.HEADING_STEP)
TWO_PI = 2.0 * math.pi


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    action_space: str = "panoramic"  # "panoramic" | "lowlevel"
    max_steps: int = 15  # R2R agents: ~15 panoramic steps; low-level needs more (e.g. 40)
    hfov_deg: float = 75.0  # R2R simulator: 640x480 at 60 deg vertical FOV -> ~75 deg horizontal

    def __post_init__(self):
        if self.action_space not in ("panoramic", "lowlevel"):
            raise ValueError(f"EnvConfig.action_space must be 'panoramic' or 'lowlevel', got {self.action_space!r}")
        if self.max_steps < 1:
            raise ValueError(f"EnvConfig.max_steps must be >= 1, got {self.max_steps}")

    def num_actions(self, houses: Houses) -> int:
        return houses.max_neighbours + 1 if self.action_space == "panoramic" else NUM_LOWLEVEL_ACTIONS


@struct.dataclass
class EnvState:
    """Batch of B agents. Pose is continuous so the MJX robot mode can share it."""

    house: jax.Array  # [B] int32
    node: jax.Array  # [B] int32 current viewpoint
    start: jax.Array  # [B] int32
    goal: jax.Array  # [B] int32
    x: jax.Array  # [B] float32 metres
    y: jax.Array  # [B] float32
    heading: jax.Array  # [B] float32 radians, R2R convention, in [0, 2pi)
    elevation: jax.Array  # [B] float32 radians
    t: jax.Array  # [B] int32 actions taken
    done: jax.Array  # [B] bool (stopped or out of steps)
    stopped: jax.Array  # [B] bool (chose STOP)


def wrap(a):
    return jnp.mod(a, TWO_PI)


def rel_angle(a):
    """Wrap to (-pi, pi]."""
    return a - TWO_PI * jnp.round(a / TWO_PI)


def reset(houses: Houses, episodes: Episodes) -> EnvState:
    """Agents at their episode starts, facing the episode heading, level gaze."""
    h, s = episodes.house, episodes.start
    pos = houses.vp_pos[h, s]
    b = h.shape
    return EnvState(
        house=h,
        node=s,
        start=s,
        goal=episodes.goal,
        x=pos[..., 0],
        y=pos[..., 1],
        heading=wrap(episodes.heading.astype(jnp.float32)),
        elevation=jnp.zeros(b, jnp.float32),
        t=jnp.zeros(b, jnp.int32),
        done=jnp.zeros(b, bool),
        stopped=jnp.zeros(b, bool),
    )


# ----------------------------------------------------------------------------- geometry


def neighbour_geometry(houses: Houses, house, node):
    """Absolute heading and elevation from ``node`` to each neighbour slot: [..., K] each."""
    nb = houses.nbr[house, node]
    p0 = houses.vp_pos[house, node]
    p1 = houses.vp_pos[house[..., None], nb]
    d = p1 - p0[..., None, :]
    heading = wrap(jnp.arctan2(d[..., 0], d[..., 1]))
    horiz = jnp.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2)
    elev = jnp.arctan2(d[..., 2], jnp.maximum(horiz, 1e-6))
    return heading, elev


def view_index(heading, elevation):
    """Panorama view (0..35) whose centre is nearest an absolute direction (DESIGN 3.3 order)."""
    hbin = jnp.mod(jnp.round(heading / TURN).astype(jnp.int32), C.NUM_HEADINGS)
    ebin = jnp.clip(jnp.round(elevation / TURN).astype(jnp.int32) + 1, 0, C.NUM_ELEVATIONS - 1)
    return ebin * C.NUM_HEADINGS + hbin


def angle_feature(rel_heading, elevation):
    """EnvDrop angle feature [sin h, cos h, sin e, cos e] tiled to 128: [..., 128]."""
    f = jnp.stack([jnp.sin(rel_heading), jnp.cos(rel_heading), jnp.sin(elevation), jnp.cos(elevation)], -1)
    return jnp.tile(f, (1,) * (f.ndim - 1) + (C.ANGLE_FEATURE_SIZE // 4,))


# ----------------------------------------------------------------------------- actions


def action_mask(houses: Houses, state: EnvState, cfg: EnvConfig):
    """[B, A] bool: valid actions. STOP is always valid."""
    if cfg.action_space == "panoramic":
        m = houses.nbr_mask[state.house, state.node]
        return jnp.concatenate([m, jnp.ones(m.shape[:-1] + (1,), bool)], -1)
    b = state.node.shape
    return jnp.ones(b + (NUM_LOWLEVEL_ACTIONS,), bool)


def _forward_slot(houses: Houses, house, node, heading, cfg: EnvConfig):
    """Neighbour slot nearest the view centre within the horizontal FOV; -1 if none. [...]."""
    hd, _ = neighbour_geometry(houses, house, node)
    delta = jnp.abs(rel_angle(hd - heading[..., None]))
    ok = houses.nbr_mask[house, node] & (delta <= math.radians(cfg.hfov_deg) / 2)
    delta = jnp.where(ok, delta, jnp.inf)
    k = jnp.argmin(delta, -1)
    return jnp.where(ok.any(-1), k, -1)


def _forward_target(houses: Houses, state: EnvState, cfg: EnvConfig):
    return _forward_slot(houses, state.house, state.node, state.heading, cfg)


def step(houses: Houses, state: EnvState, action, cfg: EnvConfig) -> EnvState:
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
        fwd_slot = _forward_target(houses, state, cfg)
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
        node=sel(new_node, node),
        x=sel(pos[..., 0], state.x),
        y=sel(pos[..., 1], state.y),
        heading=sel(new_heading, state.heading),
        elevation=sel(new_elev, state.elevation),
        t=sel(t, state.t),
        done=state.done | done,
        stopped=state.stopped | (live & stop),
    )


def teacher_action(houses: Houses, state: EnvState, cfg: EnvConfig):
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
    fwd = _forward_target(houses, state, cfg)
    # Turn (the short way) to the nearest of the 12 headings from which FORWARD reaches the target;
    # turning toward the target's bearing alone can oscillate when another neighbour lies close to it.
    cand_h = wrap(state.heading[..., None] + jnp.arange(-5, 7) * TURN)  # [B, 12], offsets -150..180 deg
    reach = _forward_slot(houses, hh[..., None], node[..., None], cand_h, cfg) == k[..., None]
    cost = jnp.where(reach, jnp.abs(jnp.arange(-5, 7)), 99)
    best = jnp.argmin(cost, -1) - 5
    dh = jnp.where(reach.any(-1), best.astype(jnp.float32), rel_angle(tgt_h - state.heading))
    turn = jnp.where(dh < 0, LEFT, RIGHT)
    act = jnp.where(fwd == k, FORWARD, turn)
    act = jnp.where(jnp.abs(de) > 1e-3, jnp.where(de > 0, UP, DOWN), act)
    return jnp.where(at_goal, STOP, act).astype(jnp.int32)


# ----------------------------------------------------------------------------- observations


def candidates(houses: Houses, features, state: EnvState):
    """Candidate observations (panoramic action space).

    Args:
      features: [H, V, 36, F] per-viewpoint panorama features (any float dtype).
    Returns:
      cand_feat [B, K, F] (feature of the view containing each neighbour),
      cand_angle [B, K, 128] (relative heading/elevation EnvDrop feature),
      mask [B, K] bool.
    """
    hh, node = state.house, state.node
    heading, elev = neighbour_geometry(houses, hh, node)
    view = view_index(heading, elev)
    feat = features[hh[..., None], node[..., None], view]
    ang = angle_feature(rel_angle(heading - state.heading[..., None]), elev - state.elevation[..., None])
    return feat, ang, houses.nbr_mask[hh, node]


def panorama(houses: Houses, features, state: EnvState):
    """All 36 views at the current viewpoint: feat [B, 36, F] and their relative angle features [B, 36, 128]."""
    feat = features[state.house, state.node]
    vh = jnp.arange(C.NUM_VIEWS) % C.NUM_HEADINGS * TURN
    ve = (jnp.arange(C.NUM_VIEWS) // C.NUM_HEADINGS - 1) * TURN
    ang = angle_feature(rel_angle(vh - state.heading[..., None]), ve - state.elevation[..., None])
    return feat, ang


def random_feature_table(key, houses: Houses, dim: int = 512, dtype=jnp.float32):
    """A random [H, V, 36, dim] table with the right shape, for tests and benchmarks only.

    It carries no information about the scene; the perception module builds the real features.
    """
    h, v = houses.vp_mask.shape
    return jax.random.normal(key, (h, v, C.NUM_VIEWS, dim), dtype)


# ----------------------------------------------------------------------------- rollouts


def rollout(houses: Houses, state: EnvState, policy, policy_state, key, cfg: EnvConfig):
    """Roll a batch for ``cfg.max_steps`` steps in one ``lax.scan``.

    ``policy(policy_state, env_state, key) -> (action [B], policy_state)`` is any jittable function.
    Returns the final state and the visited nodes ``traj [B, max_steps + 1]`` (entry 0 is the start;
    entries after an episode ends repeat its final node) and ``traj_len [B]``: the start plus one
    entry per action other than STOP, as in an R2R results file (turns repeat the viewpoint).
    """

    def body(carry, k):
        st, ps = carry
        a, ps = policy(ps, st, k)
        st = step(houses, st, a, cfg)
        return (st, ps), st.node

    keys = jax.random.split(key, cfg.max_steps)
    (final, _), nodes = jax.lax.scan(body, (state, policy_state), keys)
    traj = jnp.concatenate([state.node[None], nodes], 0).T
    return final, traj, final.t - final.stopped.astype(jnp.int32) + 1
