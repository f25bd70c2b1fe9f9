"""The one rollout every model, the trainer and the evaluator share: a ``lax.scan`` over env steps.

At each step t (for every episode of the batch, B of them):
    obs_t       = models.observe(houses, features, state_t, agent_cfg)
    carry, out  = fns.step(params, carry, ctx, obs_t, prev_action_feature)
    teacher_t   = nav.teacher_action(houses, state_t, env_cfg)    (the IL label, every step)
    a_t         = by ``mode``: "teacher" teacher_t | "student" sample ~ softmax(logits) | "argmax" |
                  "mixed": teacher_t with probability ``mixed_ratio`` (per episode and step), else a sample
    state_{t+1} = nav.step(houses, state_t, a_t, env_cfg);  prev_action_feature = fns.action_feature(obs_t, a_t)
Finished episodes are frozen: their env state (nav.step), recurrent carry and action feature stop changing,
and ``live[t]`` (the step was taken) masks every loss.

Targets recorded per step (at the viewpoint x_t where the decision is taken):
    progress_target = clip(1 - d(x_t, goal) / d(x_0, goal), -1, 1)  (the SMNA progress monitor's normalised
                      progress toward the goal: 0 at the start, 1 at the goal, negative when farther than the
                      start; 1 when start == goal)
    room_target     = room category of x_t (data.room_label; -1 unknown, ignored by the room loss)
    reward          = see ``configs`` (distance gained, or its sign; +-success_reward at STOP; 0 once done)
The trajectory is ``traj [B, T + 1]`` (entry 0 the start, then the node after each step; repeats after the end)
with ``traj_len [B]`` = start + one entry per action other than STOP, as ``nav.rollout`` and an R2R results file.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Optional

import flax.struct as struct
import jax
import jax.numpy as jnp

from vlnjax.env.constants import SUCCESS_RADIUS
from vlnjax.env.graph_nav import nav
from vlnjax.models import base as mbase

MODES = ("teacher", "student", "argmax", "mixed")
Array = Any


@dataclasses.dataclass(frozen=True)
class RolloutConfig:
    mode: str = "teacher"
    mixed_ratio: float = 0.5
    train: bool = True  # dropout on (needs a key per step)
    success_reward: float = 3.0
    reward_shaping: str = "distance"  # "distance" | "sign"
    unroll: int = 1  # lax.scan unroll (speed only)

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"RolloutConfig.mode must be one of {MODES}, got {self.mode!r}")


@struct.dataclass
class Rollout:
    """Per-step records are time-major [T, B, ...]."""

    logits: Array  # [T, B, A] float32
    action: Array  # [T, B] int32 taken
    teacher: Array  # [T, B] int32 teacher action (IL label)
    live: Array  # [T, B] bool: the episode was running at step t
    value: Array  # [T, B]
    progress: Optional[Array]  # [T, B] or None
    room_logits: Optional[Array]  # [T, B, R] or None
    progress_target: Array  # [T, B]
    room_target: Array  # [T, B] int32 (-1 unknown)
    reward: Array  # [T, B]
    traj: Array  # [B, T + 1] int32
    traj_len: Array  # [B] int32
    final: nav.EnvState

    def success(self, houses) -> Array:
        """[B] float: final position within 3 m of the goal."""
        f = self.final
        return (houses.dist[f.house, f.node, f.goal] < SUCCESS_RADIUS).astype(jnp.float32)


def _freeze(live, new, old):
    def sel(n, o):
        m = live.reshape(live.shape + (1,) * (n.ndim - live.ndim))
        return jnp.where(m, n, o)

    return jax.tree_util.tree_map(sel, new, old)


def rollout(fns: mbase.AgentFns, params, tables, episodes, tokens, key, *, agent_cfg, env_cfg: nav.EnvConfig,
            cfg: RolloutConfig = RolloutConfig()) -> Rollout:
    """Roll B episodes (``episodes`` [B], ``tokens`` [B, L]) for ``env_cfg.max_steps`` steps. Jittable."""
    houses, features, room_label = tables.houses, tables.features, tables.room_label
    k_enc, k_steps = jax.random.split(key)
    train_rng = (lambda k: k) if cfg.train else (lambda k: None)
    state0 = nav.reset(houses, episodes)
    ctx, carry0 = fns.encode(params, tokens, rng=train_rng(k_enc))
    obs0 = mbase.observe(houses, features, state0, agent_cfg)
    paf0 = fns.start_feature(params, obs0)
    d0 = houses.dist[state0.house, state0.node, state0.goal]

    def body(c, k):
        state, carry, paf = c
        k_drop, k_sample, k_mix = jax.random.split(k, 3)
        obs = mbase.observe(houses, features, state, agent_cfg)
        new_carry, out = fns.step(params, carry, ctx, obs, paf, rng=train_rng(k_drop))
        logits = out.logits.astype(jnp.float32)
        teacher = nav.teacher_action(houses, state, env_cfg)
        if cfg.mode == "teacher":
            action = teacher
        elif cfg.mode == "argmax":
            action = jnp.argmax(logits, -1).astype(jnp.int32)
        else:
            sample = jax.random.categorical(k_sample, jax.lax.stop_gradient(logits), -1).astype(jnp.int32)
            if cfg.mode == "mixed":
                use_teacher = jax.random.bernoulli(k_mix, cfg.mixed_ratio, teacher.shape)
                action = jnp.where(use_teacher, teacher, sample)
            else:
                action = sample
        live = ~state.done
        d_t = houses.dist[state.house, state.node, state.goal]
        new_state = nav.step(houses, state, action, env_cfg)
        d_next = houses.dist[new_state.house, new_state.node, new_state.goal]
        stopped_now = new_state.stopped & ~state.stopped
        gain = d_t - d_next
        shaped = jnp.sign(gain) if cfg.reward_shaping == "sign" else gain
        bonus = jnp.where(d_t < SUCCESS_RADIUS, cfg.success_reward, -cfg.success_reward)
        reward = jnp.where(live, jnp.where(stopped_now, bonus, shaped), 0.0)
        progress_target = jnp.where(d0 > 0, jnp.clip(1.0 - d_t / jnp.where(d0 > 0, d0, 1.0), -1.0, 1.0), 1.0)
        new_paf = fns.action_feature(params, obs, action)
        carry = _freeze(live, new_carry, carry)
        paf = _freeze(live, new_paf, paf)
        rec = dict(
            logits=logits, action=action, teacher=teacher, live=live, value=out.value.astype(jnp.float32),
            progress=None if out.progress is None else out.progress.astype(jnp.float32),
            room_logits=None if out.room_logits is None else out.room_logits.astype(jnp.float32),
            progress_target=progress_target, room_target=room_label[state.house, state.node],
            reward=reward.astype(jnp.float32), node=new_state.node,
        )
        return (new_state, carry, paf), rec

    keys = jax.random.split(k_steps, env_cfg.max_steps)
    (final, _, _), rec = jax.lax.scan(body, (state0, carry0, paf0), keys, unroll=cfg.unroll)
    nodes = rec.pop("node")
    traj = jnp.concatenate([state0.node[None], nodes], 0).T
    traj_len = final.t - final.stopped.astype(jnp.int32) + 1
    return Rollout(traj=traj, traj_len=traj_len, final=final, **rec)
