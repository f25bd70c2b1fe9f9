"""Non-learned reference policies: the random baseline of Anderson et al. (2018) and the shortest-path oracle.

Both implement ``vlnjax.agents.policy.Policy`` (``params`` is None) and run through the one rollout and evaluator
like every learned agent, on the same per-instruction episodes. ``BASELINES`` pairs each with the environment it
runs in (the random walk uses R2R's low-level action space, the oracle the panoramic one).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from vlnjax.env.graph_nav import FORWARD, RIGHT, STOP, GraphNavEnv


@dataclasses.dataclass(frozen=True)
class RandomWalk:
    """R2R random baseline (Anderson et al. 2018): turn to a uniformly random heading (0-11 right turns, drawn from
    ``init``'s key), then make ``forward_steps`` successful FORWARD moves, turning right whenever nothing is ahead
    (``obs.action_mask``), then stop. Low-level action space."""

    forward_steps: int = 5
    privileged = False

    def init(self, params, key, instruction, obs):
        turns = jax.random.randint(key, obs.node.shape, 0, 12)
        return None, (turns, jnp.full_like(turns, self.forward_steps))

    def act(self, params, context, carry, obs, key):
        left_turns, left_fwd = carry
        can_fwd = obs.action_mask[:, FORWARD]
        a = jnp.where(left_turns > 0, RIGHT, jnp.where(left_fwd > 0, jnp.where(can_fwd, FORWARD, RIGHT), STOP))
        return a.astype(jnp.int32), carry, {}

    def commit(self, params, context, carry, obs, action):
        left_turns, left_fwd = carry
        walked = (left_turns == 0) & (action == FORWARD) & obs.action_mask[:, FORWARD]
        return left_turns - (left_turns > 0), left_fwd - walked


@dataclasses.dataclass(frozen=True)
class ShortestPathOracle:
    """PRIVILEGED: follows the teacher (the next hop on the geodesic path to the goal) and stops at the goal. A check
    of the metric pipeline (SR = SPL = 1), not an agent."""

    privileged = True

    def init(self, params, key, instruction, obs):
        return None, ()

    def act(self, params, context, carry, obs, key):
        return obs.teacher, carry, {}

    def commit(self, params, context, carry, obs, action):
        return carry


LOWLEVEL = GraphNavEnv(action_space="lowlevel", max_steps=30, observe=())
PANORAMIC = GraphNavEnv(action_space="panoramic", max_steps=15, observe=())
# name -> (label, policy, environment)
BASELINES = {
    "random": ("Random baseline", RandomWalk(), LOWLEVEL),
    "shortest-path oracle": ("Shortest-path oracle", ShortestPathOracle(), PANORAMIC),
}
