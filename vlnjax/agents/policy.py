"""The policy interface every agent implements: learned Flax agents, the baselines, the tier-1 / tier-3 navigators.

A policy is a frozen dataclass (static configuration only); its parameters are an explicit pytree (None for
non-learned policies). Three pure, jittable functions of a batch of B episodes::

    context, carry = policy.init(params, key, instruction, obs0)     # once per episode
    action, carry, extras = policy.act(params, context, carry, obs, key)
    carry = policy.commit(params, context, carry, obs, action)       # the action actually executed

``context`` is per-episode and constant (the encoded instruction); ``carry`` is the recurrent state, a pytree whose
leaves all have leading dimension B, so the rollout freezes finished episodes. ``act`` proposes an action and
returns ``extras`` (``logits`` [B, A] for learned policies, ``value``, ``progress``, ...: whatever the trainer or a
decoder may need); ``commit`` is told which action the environment executed, which differs from the proposal under
teacher forcing or sampling (a learned agent feeds it back as its previous-action input).

Policies see only the ``Observation``. A policy whose class sets ``privileged = True`` (only the shortest-path
oracle) is additionally given ``obs.teacher`` by the rollout.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Protocol

import jax
import jax.numpy as jnp

from vlnjax.env.api import Instruction, Observation
from vlnjax.models import base as mbase


class Policy(Protocol):
    privileged: bool

    def init(self, params, key, instruction: Instruction, obs: Observation) -> tuple[Any, Any]: ...

    def act(self, params, context, carry, obs: Observation, key) -> tuple[jax.Array, Any, dict]: ...

    def commit(self, params, context, carry, obs: Observation, action) -> Any: ...


@dataclasses.dataclass(frozen=True)
class FlaxPolicy:
    """A Flax agent (``vlnjax.models``) as a policy: ``act`` runs one model step and proposes the argmax action.

    ``train=True``: dropout on, with the keys the rollout passes (``init``'s key for the instruction encoder, each
    step's key for the step). carry = (recurrent state, previous-action feature); context = the encoded instruction.
    ``expose=True``: the extras also carry what auxiliary losses read (``vlnjax.train.losses``' AuxRN terms): the
    model's decision state ``state`` [B, D] (``StepOut.state``) and ``cand_angle`` [B, K, 4], the candidates'
    relative [sin h, cos h, sin e, cos e] (panoramic models).
    """

    fns: mbase.AgentFns
    train: bool = False
    expose: bool = False
    privileged = False

    def _rng(self, key):
        return key if self.train else None

    def init(self, params, key, instruction: Instruction, obs: Observation):
        ctx, rnn = self.fns.encode(params, instruction.tokens, rng=self._rng(key))
        return ctx, (rnn, self.fns.start_feature(params, obs))

    def act(self, params, context, carry, obs: Observation, key):
        rnn, paf = carry
        new_rnn, out = self.fns.step(params, rnn, context, obs, paf, rng=self._rng(key))
        logits = out.logits.astype(jnp.float32)
        extras = {"logits": logits, "value": out.value.astype(jnp.float32)}
        if out.progress is not None:
            extras["progress"] = out.progress.astype(jnp.float32)
        if out.room_logits is not None:
            extras["room_logits"] = out.room_logits.astype(jnp.float32)
        if self.expose:
            if out.state is None:
                raise ValueError(f"{type(self.fns.model).__name__} exposes no decision state (StepOut.state)")
            extras["state"] = out.state
            if obs.cand_angle is not None:
                extras["cand_angle"] = obs.cand_angle[..., :4].astype(jnp.float32)
        return jnp.argmax(logits, -1).astype(jnp.int32), (new_rnn, paf), extras

    def commit(self, params, context, carry, obs: Observation, action):
        rnn, _ = carry
        return rnn, self.fns.action_feature(params, obs, action)


@dataclasses.dataclass(frozen=True)
class ReplayPolicy:
    """Executes given actions while running an inner policy along them (DAgger's re-rolled aggregate, trajectory
    pretraining): ``params = (inner params, actions [B, T] int32)``; at step t (``obs.t``) it proposes
    ``actions[:, t]`` and returns the inner policy's extras (its logits at the replayed states), and commits the
    executed action to the inner policy. Roll it out in mode ``"policy"``."""

    inner: Any
    privileged = False

    def init(self, params, key, instruction: Instruction, obs: Observation):
        inner_params, actions = params
        ctx, carry = self.inner.init(inner_params, key, instruction, obs)
        return (ctx, jnp.asarray(actions, jnp.int32)), carry

    def act(self, params, context, carry, obs: Observation, key):
        ctx, actions = context
        _, carry, extras = self.inner.act(params[0], ctx, carry, obs, key)
        t = jnp.clip(obs.t, 0, actions.shape[1] - 1)
        return jnp.take_along_axis(actions, t[:, None], 1)[:, 0], carry, extras

    def commit(self, params, context, carry, obs: Observation, action):
        return self.inner.commit(params[0], context[0], carry, obs, action)
