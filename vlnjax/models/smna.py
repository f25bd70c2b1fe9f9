"""Self-Monitoring Navigation Agent (Ma et al. 2019), as DESIGN 4 writes it.

With (h_{t-1}, c_{t-1}) the action LSTM state, X = word states [L, H], V = candidates (+ STOP):
    g(v_k)     = tanh(W_g [feat_k, angle_k] + b)                 one-layer MLP; STOP is a learned g
    visual     z_k = (W_v h_{t-1})^T g(v_k),  beta = softmax(z),  v^ = beta^T g(V)
    textual    z_l = (W_x h_{t-1})^T PE(x_l), alpha = softmax(z), x^ = alpha^T X   (PE: sinusoidal, added)
    LSTM       (h_t, c_t) = LSTM([v^, x^, g(a_{t-1})], (h_{t-1}, c_{t-1}))    a_{t-1}: previous action feature
    action     o_k = (W_a [h_{t-1}, x^])^T g(v_k)
    progress   h_pm = sigmoid(W_h [h_{t-1}, v^]) * tanh(c_t),  p_pm = tanh(W_pm [alpha_t, h_pm])
               (alpha_t zero-padded to cfg.max_len, so W_pm has max_len + hidden inputs)
    value      W_c h_t;  room head on h_t ("ht"), v^ ("img") or both.
"""

from __future__ import annotations

import flax.linen as nn
import jax.numpy as jnp

from vlnjax.models import layers
from vlnjax.models.base import Agent, Ctx, Obs, StepOut
from vlnjax.models.configs import SMNAConfig


class SMNA(Agent):
    cfg: SMNAConfig

    def setup(self):
        c = self.cfg
        self.setup_common()
        dt = self.cdtype
        self.cand_enc = layers.CandidateEncoder(c.img_proj, dt)  # g
        self.vis_attn = layers.Attention(c.attention, c.img_proj, dt)  # z_k = (W_v h)^T g(v_k)
        self.txt_attn = layers.Attention(c.attention, c.hidden, dt)  # z_l = (W_x h)^T PE(x_l)
        self.lstm = layers.LSTMCell(c.hidden)
        self.w_a = self.dense(c.img_proj)
        if c.progress_monitor:
            self.w_h = self.dense(c.hidden)
            self.w_pm = self.dense(1)

    def _word_pe(self, words):
        """PE [L, H] of the word states (None without ``text_pe``): a constant of the shapes, folded by XLA."""
        return layers.positional_encoding(words.shape[1], words.shape[2], words.dtype) if self.cfg.text_pe else None

    def encode(self, tokens, train: bool = False):
        words, mask, summary = self.encode_words(tokens, train)
        keys = None  # general / dot: the keys are words + PE, scored as two terms in step (no second [B, L, H])
        if self.txt_attn.needs_projection:
            pe = self._word_pe(words)
            keys = self.txt_attn.project_keys(words if pe is None else words + pe[None])
        return Ctx(words, mask, keys), self.initial_lstm_carry(summary)

    def step(self, carry, ctx: Ctx, obs: Obs, prev_action_feat, train: bool = False):
        c = self.cfg
        h_prev = carry[1]
        raw, mask = self.candidates(obs)
        g, gmask = self.cand_enc(raw, mask)
        g = self.dropout(g, train)
        v_hat, _ = self.vis_attn(h_prev, g, mask=gmask)
        if ctx.keys is None:
            x_hat, alpha = self.txt_attn(h_prev, keys=ctx.words, mask=ctx.mask, key_offset=self._word_pe(ctx.words))
        else:
            x_hat, alpha = self.txt_attn(h_prev, values=ctx.words, mask=ctx.mask, projected_keys=ctx.keys)
        a_prev = self.cand_enc.embed(prev_action_feat)
        carry, h = self.lstm(carry, jnp.concatenate([v_hat, x_hat, a_prev], -1))
        cell = carry[0]
        q = self.w_a(self.dropout(jnp.concatenate([h_prev, x_hat], -1), train))
        logits = layers.score_candidates(q, g, gmask)
        progress = None
        if c.progress_monitor:
            h_pm = nn.sigmoid(self.w_h(jnp.concatenate([h_prev, v_hat], -1))) * jnp.tanh(cell)
            alpha_pad = jnp.pad(alpha, ((0, 0), (0, c.max_len - alpha.shape[1])))
            progress = jnp.tanh(self.w_pm(jnp.concatenate([alpha_pad, h_pm], -1)))[..., 0]
        out = StepOut(
            logits=logits,
            value=self.value(h),
            progress=progress,
            room_logits=self.room_logits(h, v_hat, train),
            text_attn=alpha,
            state=h,
        )
        return carry, out
