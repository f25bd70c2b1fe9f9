"""Per-step agent outputs for a replay, through the one rollout (``vlnjax.env.rollout.rollout``), not a fork of it.

The rollout already records every step's ``extras`` (a policy's ``act`` outputs: ``logits``, ``progress``,
``room_logits`` of the learned agents; ``scores`` and ``subgoal`` of tiers 1 and 3) and ``labels`` (the progress and
room targets). Two things a replay also wants are not in them, and two thin wrappers add them:

- ``Traced(policy)``: a policy whose ``act`` is the wrapped policy's ``act`` plus ``probe`` outputs in its extras:
  a Flax agent's textual attention ``text_attn [B, L]`` (``StepOut.text_attn``, which ``FlaxPolicy`` does not pass
  on: the probe calls the same pure model step again; under ``jit`` the two identical calls are one computation);
  tier 3's memory graph (``mem_visited / mem_frontier [B, V]``, ``mem_fscore [B, V]``, ``mem_target [B]``) and
  tier 1's visited set from the carry the step returns.
- ``PoseRecorder(env)``: an environment whose ``record`` is ``{"node", "pose" [x, y, heading, elevation],
  "collided"}`` instead of the node alone (graph and robot states both have these fields; the graph never
  collides), so a replay shows low-level turns and the MJX robot's driven path. Everything else is delegated.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax.numpy as jnp

from vlnjax.agents.modular import policy as modular_policy
from vlnjax.agents.policy import FlaxPolicy
from vlnjax.agents.zero_shot import policy as zero_shot_policy


def probe(policy, params, context, carry, new_carry, obs) -> dict:
    """The per-step outputs ``policy.act`` computes but does not return (see the module docstring)."""
    if isinstance(policy, FlaxPolicy):
        rnn, paf = carry
        _, out = policy.fns.step(params, rnn, context, obs, paf)
        return {} if out.text_attn is None else {"text_attn": out.text_attn.astype(jnp.float32)}
    if isinstance(policy, zero_shot_policy.ZeroShotPolicy):
        m = new_carry
        return {"mem_visited": m.visited, "mem_frontier": m.frontier, "mem_fscore": m.fscore, "mem_target": m.target}
    if isinstance(policy, modular_policy.ModularPolicy):
        return {"mem_visited": new_carry.visited}
    return {}


@dataclasses.dataclass(frozen=True)
class Traced:
    """``policy`` with ``probe`` outputs added to the extras of every step."""

    policy: Any

    @property
    def privileged(self) -> bool:
        return bool(getattr(self.policy, "privileged", False))

    def init(self, params, key, instruction, obs):
        return self.policy.init(params, key, instruction, obs)

    def act(self, params, context, carry, obs, key):
        action, new_carry, extras = self.policy.act(params, context, carry, obs, key)
        return action, new_carry, {**extras, **probe(self.policy, params, context, carry, new_carry, obs)}

    def commit(self, params, context, carry, obs, action):
        return self.policy.commit(params, context, carry, obs, action)


@dataclasses.dataclass(frozen=True)
class PoseRecorder:
    """``env`` recording the full pose and the collision flag of every step (``record``)."""

    env: Any

    @property
    def max_steps(self) -> int:
        return self.env.max_steps

    @property
    def action_space(self) -> str:
        return self.env.action_space

    def num_actions(self, world):
        return self.env.num_actions(world)

    def reset(self, world, episodes, key=None):
        return self.env.reset(world, episodes, key)

    def step(self, world, state, action, key=None):
        return self.env.step(world, state, action, key)

    def teacher_action(self, world, state):
        return self.env.teacher_action(world, state)

    def labels(self, world, state):
        return self.env.labels(world, state)

    def record(self, state):
        collided = getattr(state, "collided", None)
        return {"node": state.node,
                "pose": jnp.stack([state.x, state.y, state.heading, state.elevation], -1),
                "collided": jnp.zeros_like(state.done) if collided is None else collided}
