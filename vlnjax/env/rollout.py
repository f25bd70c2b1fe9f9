"""The one rollout: any policy in any environment for ``env.max_steps`` steps as a single ``lax.scan``.

Training (teacher / student / mixed / argmax forcing, RL), greedy evaluation, progress inference, the baselines and
the tier-1 / tier-3 navigators all run through ``rollout``; beam search (W hypotheses per episode) reuses its pieces
(``env.step``, ``policy.act`` / ``commit``, ``api.freeze``, ``api.trajectory_length``). At each step t, for every
episode of the batch:

    proposal, carry', extras = policy.act(params, context, carry_t, obs_t, key)
    teacher_t  = env.teacher_action(world, state_t)          (the imitation label; privileged)
    a_t        = by ``mode``: "policy" the proposal | "teacher" teacher_t | "argmax" argmax(extras["logits"]) |
                 "student" a sample of softmax(logits) | "mixed" teacher_t with probability ``mixed_ratio`` (per
                 episode and step), else a sample
    obs_{t+1}, state_{t+1}, reward_t, done, info = env.step(world, state_t, a_t, key)
    carry_{t+1} = policy.commit(params, context, carry', obs_t, a_t)     (frozen once the episode is done)

Records are time-major ``[T, B, ...]``: ``action``, ``teacher``, ``live`` (the step was taken: it masks every loss),
``reward``, the policy's ``extras`` and the environment's ``labels`` at state_t (progress / room targets). The
trajectory is ``traj [B, T + 1]`` (entry 0 the start, then ``env.record`` after each step, repeating after the end)
with ``traj_len`` by ``api.trajectory_length`` (start + one entry per action other than STOP, as in an R2R results
file).

Keys: ``key`` splits into the policy's ``init`` key and one key per step; a step's key splits into the policy's
``act`` key, the sampling key and the mixing key, and folds into the environment's step key.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import flax.struct as struct
import jax
import jax.numpy as jnp

from vlnjax.env import api
from vlnjax.env.constants import SUCCESS_RADIUS

MODES = ("policy", "teacher", "student", "argmax", "mixed")
_RESET_KEY, _ENV_KEY = 11, 7


@dataclasses.dataclass(frozen=True)
class RolloutConfig:
    mode: str = "policy"
    mixed_ratio: float = 0.5
    labels: bool = True  # record the teacher action and env.labels every step (training, room accuracy)
    unroll: int = 1  # lax.scan unroll (speed only)

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"RolloutConfig.mode must be one of {MODES}, got {self.mode!r}")


@struct.dataclass
class Rollout:
    action: Any  # [T, B] int32 executed
    teacher: Any  # [T, B] int32 teacher action (None without labels)
    live: Any  # [T, B] bool
    reward: Any  # [T, B] float32
    extras: dict  # the policy's extras, each [T, B, ...]
    labels: dict  # the env's labels at state_t, each [T, B]
    traj: Any  # [B, T + 1] (a pytree of such for environments that record more than the node)
    traj_len: Any  # [B] int32
    final: Any  # the final env state

    def success(self, houses) -> jax.Array:
        """[B] float: final viewpoint within 3 m (geodesic) of the goal."""
        f = self.final
        return (houses.dist[f.house, f.node, f.goal] < SUCCESS_RADIUS).astype(jnp.float32)


def choose_action(mode, proposal, teacher, extras, k_sample, k_mix, mixed_ratio):
    """The executed action of one step under a forcing mode (see the module docstring)."""
    if mode == "policy":
        return proposal
    if mode == "teacher":
        return teacher
    if "logits" not in extras:
        raise ValueError(f"rollout mode {mode!r} needs a policy whose act returns extras['logits']")
    logits = extras["logits"]
    if mode == "argmax":
        return jnp.argmax(logits, -1).astype(jnp.int32)
    sample = jax.random.categorical(k_sample, jax.lax.stop_gradient(logits), -1).astype(jnp.int32)
    if mode == "mixed":
        return jnp.where(jax.random.bernoulli(k_mix, mixed_ratio, teacher.shape), teacher, sample)
    return sample


def stack_trajectory(first, records):
    """``env.record`` of the start and of each step [T, ...] -> [B, T + 1, ...] (leaf-wise)."""
    return jax.tree_util.tree_map(lambda a, r: jnp.moveaxis(jnp.concatenate([a[None], r], 0), 0, 1), first, records)


def rollout(env, world, policy, params, episodes, instruction: api.Instruction, key,
            cfg: RolloutConfig = RolloutConfig()) -> Rollout:
    """Roll B episodes (``episodes`` [B], ``instruction`` [B]) for ``env.max_steps`` steps. Jittable."""
    needs_teacher = cfg.labels or cfg.mode in ("teacher", "mixed") or policy.privileged
    k_init, k_steps = jax.random.split(key)
    obs0, state0 = env.reset(world, episodes, jax.random.fold_in(key, _RESET_KEY))
    context, carry0 = policy.init(params, k_init, instruction, obs0)

    def body(c, k):
        obs, state, carry = c
        k_act, k_sample, k_mix = jax.random.split(k, 3)
        teacher = env.teacher_action(world, state) if needs_teacher else None
        if policy.privileged:
            obs = obs.replace(teacher=teacher)
        proposal, new_carry, extras = policy.act(params, context, carry, obs, k_act)
        action = choose_action(cfg.mode, proposal, teacher, extras, k_sample, k_mix, cfg.mixed_ratio)
        live = ~state.done
        rec = dict(action=action, live=live, extras=extras,
                   teacher=teacher if cfg.labels else None, labels=env.labels(world, state) if cfg.labels else {})
        new_obs, new_state, reward, _, _ = env.step(world, state, action, jax.random.fold_in(k, _ENV_KEY))
        new_carry = policy.commit(params, context, new_carry, obs, action)
        carry = api.freeze(live, new_carry, carry)
        rec.update(reward=reward, record=env.record(new_state))
        return (new_obs, new_state, carry), rec

    keys = jax.random.split(k_steps, env.max_steps)
    (_, final, _), rec = jax.lax.scan(body, (obs0, state0, carry0), keys, unroll=cfg.unroll)
    traj = stack_trajectory(env.record(state0), rec.pop("record"))
    return Rollout(traj=traj, traj_len=api.trajectory_length(final), final=final, **rec)
