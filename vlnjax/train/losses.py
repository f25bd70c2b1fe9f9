"""Losses on time-major rollout records [T, B, ...]; every mean is over the live (masked) steps.

    action_loss     masked cross-entropy of the logits against the teacher action (imitation learning)
    progress_loss   masked MSE of the progress monitor against the progress target
    room_loss       masked cross-entropy of the room head; steps at viewpoints of unknown room (-1) ignored
    reinforce_loss  REINFORCE (Williams 1992): -mean(log pi(a_t) (G_t - b_t)) with a given baseline b_t [T], and the
                    batch means of G_t that update a moving-average baseline
    a2c_loss        advantage actor-critic: discounted returns G_t of the rewards (no bootstrap after the end),
                    advantage G_t - V_t with the learned value baseline (stop-gradient in the policy term),
                    policy -mean(log pi(a_t) A_t), value 0.5 mean((G_t - V_t)^2), entropy mean(H(pi_t))

AuxRN (Zhu et al. 2020), on the decision states of any agent (``FlaxPolicy(expose=True)``: extras ``state``
[T, B, D], ``cand_angle`` [T, B, K, 4]) and the heads of ``vlnjax.models.auxrn`` (``auxrn_losses`` composes them):

    retell_loss         trajectory retelling: masked CE of the decoded instruction (every real token, <eos> included)
    aux_progress_loss   progress estimation: BCE of sigmoid(head(s_t)) against the step ratio min((t + 1) / n, 1),
                        n = the reference path's actions (its moves + STOP)
    angle_loss          angle prediction: MSE of head(s_t) against [sin h, cos h, sin e, cos e] of the teacher's
                        candidate (steps whose teacher action is a move)
    matching_loss       cross-modal matching: BCE of the matching head on (mean live state, pooled words) of each
                        episode (target 1) and of each trajectory with the next episode's instruction (target 0)
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from vlnjax.models import auxrn as auxrn_lib
from vlnjax.models import layers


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


# ----------------------------------------------------------------------------- AuxRN (Zhu et al. 2020)

# AuxRN term -> (metric / loss-term name, TrainConfig weight field)
AUX_TERMS = {"retell": ("retell", "weight_retell"), "progress": ("aux_progress", "weight_aux_progress"),
             "angle": ("angle", "weight_angle"), "match": ("match", "weight_match")}


def aux_terms(cfg) -> tuple:
    """The AuxRN terms a TrainConfig turns on (weight > 0), in ``auxrn.TERMS`` order."""
    return tuple(t for t in auxrn_lib.TERMS if getattr(cfg, AUX_TERMS[t][1], 0.0) > 0)


def aux_weight(cfg, name: str) -> float:
    """The TrainConfig weight of the AuxRN loss term ``name`` (``retell``, ``aux_progress``, ``angle``, ``match``)."""
    return getattr(cfg, {n: w for n, w in AUX_TERMS.values()}[name])


def aux_heads(cfg, agent_cfg):
    """The ``auxrn.AuxHeads`` of the terms a TrainConfig turns on, or None when none is on (no parameters)."""
    terms = aux_terms(cfg)
    if not terms:
        return None
    return auxrn_lib.AuxHeads(auxrn_lib.AuxConfig(terms=terms, vocab_size=agent_cfg.vocab_size,
                                                  embed=agent_cfg.word_embed, hidden=cfg.aux_hidden))


def pooled_words(fns, params, tokens):
    """[B, H] the mean of an agent's word states (``fns.encode``, no dropout): AuxRN matching's instruction side."""
    ctx, _ = fns.encode(params, tokens)
    return layers.masked_pool(ctx.words.astype(jnp.float32), ctx.mask)


def sigmoid_bce(logits, target):
    """Binary cross-entropy of sigmoid(logits) against targets in [0, 1] (stable: softplus(x) - y x)."""
    x = logits.astype(jnp.float32)
    return jax.nn.softplus(x) - target * x


def retell_loss(logits, tokens):
    """logits [B, L, V] of the decoded instruction, tokens [B, L] (0 = padding) -> mean CE over real tokens."""
    return masked_mean(cross_entropy(logits, tokens), tokens != 0)


def step_progress_target(steps: int, path_len):
    """[T, B] min((t + 1) / n, 1): the share of the reference path's n = path_len actions (moves + STOP) done
    after step t."""
    t = jnp.arange(steps, dtype=jnp.float32)[:, None] + 1.0
    return jnp.clip(t / jnp.maximum(path_len.astype(jnp.float32), 1.0)[None], 0.0, 1.0)


def aux_progress_loss(logits, target, mask):
    return masked_mean(sigmoid_bce(logits, target), mask)


def teacher_angle(cand_angle, teacher):
    """The teacher's candidate's [sin h, cos h, sin e, cos e] [T, B, 4] from cand_angle [T, B, K, 4], and whether the
    teacher action is a move (not STOP = K) [T, B]."""
    k = cand_angle.shape[-2]
    slot = jnp.clip(teacher, 0, k - 1)
    target = jnp.take_along_axis(cand_angle, slot[..., None, None], -2)[..., 0, :]
    return target, teacher < k


def angle_loss(pred, target, mask):
    return masked_mean(jnp.mean((pred.astype(jnp.float32) - target) ** 2, -1), mask)


def matching_loss(pos_logits, neg_logits):
    """0.5 mean BCE(pos, 1) + 0.5 mean BCE(neg, 0)."""
    return 0.5 * (sigmoid_bce(pos_logits, 1.0).mean() + sigmoid_bce(neg_logits, 0.0).mean())


def auxrn_losses(heads, aux_params, ro, tokens, path_len, text=None) -> dict:
    """{loss-term name: value} of every term ``heads`` (an ``auxrn.AuxHeads``) has, from a rollout ``ro`` of
    ``FlaxPolicy(expose=True)`` (time-major), the instructions ``tokens`` [B, L], the episodes' ``path_len`` [B] and
    (matching) the pooled instruction states ``text`` [B, Dw]."""
    apply = lambda method, *a: heads.apply({"params": aux_params}, *a, method=method)  # noqa: E731
    states, live = ro.extras["state"], ro.live
    out = {}
    for term in heads.cfg.terms:
        name = AUX_TERMS[term][0]
        if term == "retell":
            logits = apply("retell", jnp.swapaxes(states, 0, 1), live.T, tokens)
            out[name] = retell_loss(logits, tokens)
        elif term == "progress":
            target = step_progress_target(states.shape[0], path_len)
            out[name] = aux_progress_loss(apply("progress", states), target, live)
        elif term == "angle":
            if "cand_angle" not in ro.extras:
                raise ValueError("the AuxRN angle term needs candidates (a panoramic model)")
            target, move = teacher_angle(ro.extras["cand_angle"], ro.teacher)
            out[name] = angle_loss(apply("angle", states), target, live & move)
        elif term == "match":
            if text is None:
                raise ValueError("the AuxRN matching term needs the pooled instruction states (text)")
            traj = layers.masked_pool(jnp.swapaxes(states, 0, 1).astype(jnp.float32), live.T)
            neg = jnp.roll(text, 1, axis=0)  # each trajectory with the next episode's instruction
            out[name] = matching_loss(apply("match", traj, text), apply("match", traj, neg))
    return out
