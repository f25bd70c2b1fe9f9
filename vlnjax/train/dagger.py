"""DAgger (Ross et al. 2011) as a training mode, ``forcing="dagger"``, beside student forcing.

Each iteration i of round r = i // ``dagger_round``:

1. collect: roll a batch of training episodes with the beta-mixture of teacher and learner, beta_r =
   ``dagger_beta * dagger_decay ** r`` (per step and episode the teacher's action with probability beta_r, else a
   sample of the current policy: the one rollout's ``mixed`` mode, no gradient);
2. aggregate: append every visited state of those episodes, each with the teacher's action there, to the buffer;
3. train: the loss on a batch drawn uniformly from the whole aggregate (every round so far).

What a state is for a recurrent agent: its recurrent state at a step is a function of the parameters, so a stored
hidden state goes stale with every update. A state here is the *episode prefix* -- the instruction and the
actions executed so far -- which determines the viewpoint, the heading and (through the current parameters) the
agent's memory. The buffer stores whole visited trajectories (row of the instruction, executed actions, the
teacher's label and the live flag at every step: every prefix of one is a visited state) and training re-rolls the
agent's recurrence along the stored actions (``agents.policy.ReplayPolicy`` through the one rollout) with the
current parameters, so every stored state is scored with the memory the current policy would have there.

``Buffer`` lives on the device in ``TrainState.dagger`` (per seed): fixed capacity N (``dagger_capacity``
trajectories), padded, ``count`` = trajectories ever written, ``fill = min(count, N)`` valid; once full the oldest
are overwritten (a FIFO: size N to keep every round).
"""

from __future__ import annotations

from typing import Any

import flax.struct as struct
import jax
import jax.numpy as jnp

ACTION_DTYPE = jnp.int16


@struct.dataclass
class Buffer:
    row: Any  # [N] int32 row of the training split (episode + instruction)
    actions: Any  # [N, T] int16 executed actions
    teacher: Any  # [N, T] int16 the teacher's action at each visited state
    live: Any  # [N, T] bool the step was taken
    round: Any  # [N] int32 the DAgger round that collected it
    count: Any  # [] int32 trajectories written so far

    @property
    def capacity(self) -> int:
        return self.row.shape[-1]

    @property
    def fill(self):
        return jnp.minimum(self.count, self.capacity)


def empty(capacity: int, steps: int) -> Buffer:
    return Buffer(row=jnp.zeros((capacity,), jnp.int32), actions=jnp.zeros((capacity, steps), ACTION_DTYPE),
                  teacher=jnp.zeros((capacity, steps), ACTION_DTYPE), live=jnp.zeros((capacity, steps), bool),
                  round=jnp.full((capacity,), -1, jnp.int32), count=jnp.zeros((), jnp.int32))


def add(buf: Buffer, row, actions, teacher, live, rnd) -> Buffer:
    """Append B trajectories (time-major ``actions`` / ``teacher`` / ``live`` [T, B], ``row`` [B]) collected in
    round ``rnd``, at the next B slots of the ring."""
    b = row.shape[0]
    if b > buf.capacity:
        raise ValueError(f"DAgger buffer of {buf.capacity} trajectories cannot take a batch of {b}")
    pos = (buf.count + jnp.arange(b, dtype=jnp.int32)) % buf.capacity
    return buf.replace(
        row=buf.row.at[pos].set(row.astype(jnp.int32)),
        actions=buf.actions.at[pos].set(actions.T.astype(ACTION_DTYPE)),
        teacher=buf.teacher.at[pos].set(teacher.T.astype(ACTION_DTYPE)),
        live=buf.live.at[pos].set(live.T),
        round=buf.round.at[pos].set(jnp.broadcast_to(jnp.asarray(rnd, jnp.int32), (b,))),
        count=buf.count + b,
    )


def sample(buf: Buffer, key, n: int):
    """[n] indices drawn uniformly (with replacement) from the ``fill`` valid entries."""
    return jax.random.randint(key, (n,), 0, jnp.maximum(buf.fill, 1))


def batch(buf: Buffer, idx) -> dict:
    """The stored trajectories ``idx`` (batch-major): row [n], actions / teacher [n, T] int32, live [n, T]."""
    return {"row": buf.row[idx], "actions": buf.actions[idx].astype(jnp.int32),
            "teacher": buf.teacher[idx].astype(jnp.int32), "live": buf.live[idx]}


def round_of(cfg, iteration):
    return jnp.asarray(iteration, jnp.int32) // cfg.dagger_round


def beta(cfg, iteration):
    """beta_r = dagger_beta * dagger_decay ** r of the round of ``iteration``."""
    return cfg.dagger_beta * jnp.power(jnp.float32(cfg.dagger_decay), round_of(cfg, iteration).astype(jnp.float32))
