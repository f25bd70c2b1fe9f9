"""The heads of AuxRN's auxiliary reasoning tasks (Zhu et al. 2020, "Vision-Language Navigation with Self-Supervised
Auxiliary Reasoning Tasks"), on the decision states any agent exposes (``StepOut.state``, D wide).

``AuxHeads(cfg)`` builds only the heads ``cfg`` turns on (a head that is off has no parameters); its methods:

    retell(states [B, T, D], live [B, T], tokens [B, L]) -> logits [B, L, V]
        trajectory retelling: a teacher-forced LSTM speaker decodes the instruction from the trajectory's states:
        inputs [<bos>, w_1 .. w_{L-1}] (embedded), h_0 = tanh(W_0 mean_live(states)), h_i = LSTM(...),
        c_i = Attn(h_i, states) over the live steps, logits_i = W_o tanh(W_c [h_i; c_i]) predicts w_i
    progress(states [..., D]) -> logits [...]         progress estimation: sigmoid(logit) ~ the step ratio
    angle(states [..., D]) -> [..., 4]                angle prediction: [sin h, cos h, sin e, cos e] of the
                                                      teacher's candidate, relative to the agent
    match(traj [B, D], text [B, Dw]) -> logits [B]    cross-modal matching: w^T tanh(W_t traj + W_x text) + b,
                                                      sigmoid(logit) = P(the trajectory follows the instruction)

The losses on them, with their targets and masks, are ``vlnjax.train.losses``' AuxRN terms.
"""

from __future__ import annotations

import dataclasses

import flax.linen as nn
import jax.numpy as jnp

from vlnjax.env.language.tokenizer import BOS_ID
from vlnjax.models import layers

TERMS = ("retell", "progress", "angle", "match")


@dataclasses.dataclass(frozen=True)
class AuxConfig:
    """Which heads exist (``terms``), and the sizes of the retelling decoder."""

    terms: tuple = ()
    vocab_size: int = 1000
    embed: int = 64
    hidden: int = 128

    def __post_init__(self):
        bad = [t for t in self.terms if t not in TERMS]
        if bad:
            raise ValueError(f"AuxConfig.terms: unknown AuxRN term(s) {bad}; known: {TERMS}")


class AuxHeads(nn.Module):
    cfg: AuxConfig

    def setup(self):
        c, on = self.cfg, set(self.cfg.terms)
        if "retell" in on:
            self.r_embed = nn.Embed(c.vocab_size, c.embed)
            self.r_init = nn.Dense(c.hidden)
            self.r_lstm = layers.LSTMCell(c.hidden)
            self.r_query = nn.Dense(c.hidden, use_bias=False)  # bilinear attention (W h_i)^T k_t
            self.r_key = nn.Dense(c.hidden)
            self.r_comb = nn.Dense(c.hidden)
            self.r_out = nn.Dense(c.vocab_size)
        if "progress" in on:
            self.p_head = nn.Dense(1)
        if "angle" in on:
            self.a_head = nn.Dense(4)
        if "match" in on:
            self.m_traj = nn.Dense(c.hidden)
            self.m_text = nn.Dense(c.hidden, use_bias=False)
            self.m_out = nn.Dense(1)

    def retell(self, states, live, tokens):
        c = self.cfg
        states = states.astype(jnp.float32)
        live = live.astype(bool)
        b, length = tokens.shape
        prev = jnp.concatenate([jnp.full((b, 1), BOS_ID, jnp.int32), tokens[:, :-1].astype(jnp.int32)], 1)
        emb = self.r_embed(prev)  # [B, L, E]
        h0 = jnp.tanh(self.r_init(layers.masked_pool(states, live)))
        wi, wh, bias = self.r_lstm.weights(c.embed)
        proj = jnp.einsum("ble,ef->lbf", emb, wi)[:, None]  # [L, 1, B, 4H]
        lengths = jnp.full((b,), length, jnp.int32)
        # lstm_scan starts from zeros: feed h0 in through the first step's recurrent term
        proj = proj.at[0, 0].add(h0 @ wh)
        out, _ = layers.lstm_scan(proj, wh[None], bias[None], lengths)
        h = jnp.swapaxes(out[:, 0], 0, 1)  # [B, L, H]
        keys = self.r_key(states)  # [B, T, H]
        alpha = layers.masked_softmax(jnp.einsum("blh,bth->blt", self.r_query(h), keys), live[:, None, :])
        ctx = jnp.einsum("blt,bth->blh", alpha, keys)
        return self.r_out(jnp.tanh(self.r_comb(jnp.concatenate([h, ctx], -1))))

    def progress(self, states):
        return self.p_head(states.astype(jnp.float32))[..., 0]

    def angle(self, states):
        return self.a_head(states.astype(jnp.float32))

    def match(self, traj, text):
        z = jnp.tanh(self.m_traj(traj.astype(jnp.float32)) + self.m_text(text.astype(jnp.float32)))
        return self.m_out(z)[..., 0]

    def __call__(self, states, live, tokens, text):
        """Every enabled head once (for ``init``): states [B, T, D], live [B, T], tokens [B, L], text [B, Dw]."""
        on, out = set(self.cfg.terms), {}
        if "retell" in on:
            out["retell"] = self.retell(states, live, tokens)
        if "progress" in on:
            out["progress"] = self.progress(states)
        if "angle" in on:
            out["angle"] = self.angle(states)
        if "match" in on:
            out["match"] = self.match(layers.masked_pool(states, live), text)
        return out
