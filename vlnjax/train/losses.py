"""Losses on time-major rollout records [T, B, ...]; every mean is over the live (masked) steps.

    action_loss     masked cross-entropy of the logits against the teacher action (imitation learning)
    progress_loss   masked MSE of the progress monitor against the progress target
    room_loss       masked cross-entropy of the room head; steps at viewpoints of unknown room (-1) ignored
    reinforce_loss  REINFORCE (Williams 1992): -mean(log pi(a_t) (G_t - b_t)) with a given baseline b_t [T], and the
                    batch means of G_t that update a moving-average baseline
    a2c_loss        advantage actor-critic: discounted returns G_t of the rewards (no bootstrap after the end),
                    advantage G_t - V_t with the learned value baseline (stop-gradient in the policy term),
                    policy -mean(log pi(a_t) A_t), value 0.5 mean((G_t - V_t)^2), entropy mean(H(pi_t))
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def masked_mean(x, mask):
    m = mask.astype(jnp.float32)
    return (x * m).sum() / jnp.maximum(m.sum(), 1.0)


def cross_entropy(logits, target):
    """[..., A] logits, [...] int targets -> [...] -log softmax(logits)[target]."""
    logp = jax.nn.log_softmax(logits.astype(jnp.float32), -1)
    safe = jnp.clip(target, 0, logits.shape[-1] - 1)
    return -jnp.take_along_axis(logp, safe[..., None], -1)[..., 0]


def action_loss(logits, target, mask):
    return masked_mean(cross_entropy(logits, target), mask)


def progress_loss(pred, target, mask):
    return masked_mean((pred - target) ** 2, mask)


def room_loss(logits, target, mask):
    known = mask & (target >= 0)
    return masked_mean(cross_entropy(logits, target), known)


def discounted_returns(rewards, gamma: float):
    """G_t = r_t + gamma G_{t+1} over [T, B] (rewards are 0 after an episode ends)."""

    def body(g, r):
        g = r + gamma * g
        return g, g

    _, out = jax.lax.scan(body, jnp.zeros_like(rewards[0]), rewards, reverse=True)
    return out


def entropy(logits):
    logp = jax.nn.log_softmax(logits.astype(jnp.float32), -1)
    return -(jnp.exp(logp) * logp).sum(-1)


def a2c_loss(logits, actions, values, rewards, mask, gamma: float):
    """{'rl_policy', 'rl_value', 'rl_entropy'} (entropy as a positive quantity; the trainer subtracts it)."""
    returns = discounted_returns(rewards * mask, gamma)
    adv = jax.lax.stop_gradient(returns - values)
    logp = -cross_entropy(logits, actions)
    return {
        "rl_policy": masked_mean(-logp * adv, mask),
        "rl_value": masked_mean(0.5 * (returns - values) ** 2, mask),
        "rl_entropy": masked_mean(entropy(logits), mask),
    }


def reinforce_loss(logits, actions, rewards, mask, gamma: float, baseline):
    """{'rl_policy', 'rl_entropy'} of REINFORCE with the baseline ``baseline`` [T] (no gradient through it), and
    ``returns_mean`` [T]: the masked batch mean of G_t (the value the moving average moves toward; the old baseline
    where no episode was live at t)."""
    returns = discounted_returns(rewards * mask, gamma)
    adv = jax.lax.stop_gradient(returns - baseline[:, None])
    logp = -cross_entropy(logits, actions)
    m = mask.astype(jnp.float32)
    n = m.sum(1)
    mean = jnp.where(n > 0, (returns * m).sum(1) / jnp.maximum(n, 1.0), baseline)
    return {"rl_policy": masked_mean(-logp * adv, mask), "rl_entropy": masked_mean(entropy(logits), mask)}, mean
