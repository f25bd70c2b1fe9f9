"""Reward terms of the graph environment, composed by summing (navix-style): each term is a pure function
``term(world, prev_state, state, cfg) -> [B] float32`` of one transition; the environment adds the terms it is
configured with and zeroes finished episodes. EnvDrop's reward is ``progress`` (distance gained, or its sign) on a
move plus ``success`` (+-bonus) at STOP."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp

from vlnjax.env.constants import SUCCESS_RADIUS

SHAPINGS = ("distance", "sign")


@dataclasses.dataclass(frozen=True)
class RewardConfig:
    shaping: str = "distance"  # "distance": metres of geodesic distance gained; "sign": its sign (EnvDrop)
    success_reward: float = 3.0  # at STOP: +this within 3 m of the goal, -this otherwise
    terms: tuple = ("progress", "success")

    def __post_init__(self):
        if self.shaping not in SHAPINGS:
            raise ValueError(f"RewardConfig.shaping must be one of {SHAPINGS}, got {self.shaping!r}")
        bad = [t for t in self.terms if t not in TERMS]
        if bad:
            raise ValueError(f"RewardConfig.terms: unknown term(s) {bad}; known: {sorted(TERMS)}")


def goal_distance(world, state):
    """[B] geodesic metres from the current viewpoint to the goal."""
    return world.houses.dist[state.house, state.node, state.goal]


def progress(world, prev, state, cfg: RewardConfig):
    """Distance to the goal gained by a move (0 for STOP, whose step does not move)."""
    gain = goal_distance(world, prev) - goal_distance(world, state)
    stopped_now = state.stopped & ~prev.stopped
    shaped = jnp.sign(gain) if cfg.shaping == "sign" else gain
    return jnp.where(stopped_now, 0.0, shaped)


def success(world, prev, state, cfg: RewardConfig):
    """+-success_reward when the agent stops (within 3 m of the goal: +)."""
    stopped_now = state.stopped & ~prev.stopped
    bonus = jnp.where(goal_distance(world, prev) < SUCCESS_RADIUS, cfg.success_reward, -cfg.success_reward)
    return jnp.where(stopped_now, bonus, 0.0)


TERMS = {"progress": progress, "success": success}


def reward(world, prev, state, cfg: RewardConfig):
    """Sum of the configured terms, 0 for episodes that were already finished. [B] float32."""
    total = sum(TERMS[t](world, prev, state, cfg) for t in cfg.terms)
    return jnp.where(~prev.done, total, 0.0).astype(jnp.float32)
