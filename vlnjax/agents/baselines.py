"""Non-learned reference agents: the random baseline of Anderson et al. (2018) and the shortest-path oracle."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from vlnjax.env import metrics
from vlnjax.env.graph_nav import nav
from vlnjax.env.world.types import Episodes, Houses

LOWLEVEL = nav.EnvConfig(action_space="lowlevel", max_steps=30)
PANORAMIC = nav.EnvConfig(action_space="panoramic", max_steps=15)


def random_agent(houses: Houses, episodes: Episodes, key, forward_steps: int = 5):
    """R2R random baseline (Anderson et al. 2018): turn to a uniformly random heading (0-11 right
    turns), then make ``forward_steps`` successful FORWARD moves, turning right whenever nothing is
    ahead, then stop. Returns (traj, traj_len)."""
    cfg = LOWLEVEL
    k_turn, k_roll = jax.random.split(key)
    turns = jax.random.randint(k_turn, episodes.house.shape, 0, 12)

    def policy(ps, st, _key):
        left_turns, left_fwd = ps
        can_fwd = nav._forward_target(houses, st, cfg) >= 0
        walking = (left_turns == 0) & (left_fwd > 0)
        a = jnp.where(left_turns > 0, nav.RIGHT,
                      jnp.where(left_fwd > 0, jnp.where(can_fwd, nav.FORWARD, nav.RIGHT), nav.STOP))
        return a.astype(jnp.int32), (left_turns - (left_turns > 0), left_fwd - (walking & can_fwd))

    ps = (turns, jnp.full_like(turns, forward_steps))
    _, traj, tlen = nav.rollout(houses, nav.reset(houses, episodes), policy, ps, k_roll, cfg)
    return traj, tlen


def oracle_agent(houses: Houses, episodes: Episodes, key):
    """Follows the teacher (next hop on the geodesic path) and stops at the goal."""
    cfg = PANORAMIC

    def policy(ps, st, _key):
        return nav.teacher_action(houses, st, cfg), ps

    _, traj, tlen = nav.rollout(houses, nav.reset(houses, episodes), policy, (), key, cfg)
    return traj, tlen


AGENTS = {"random": random_agent, "shortest-path oracle": oracle_agent}


def evaluate_agent(agent, houses: Houses, episodes: Episodes, key) -> dict:
    """Run a baseline on a split and summarise the R2R metrics (host floats)."""
    traj, tlen = jax.jit(agent)(houses, episodes, key)
    return metrics.summarize(metrics.batch_metrics(houses, episodes, traj, tlen))
