"""A recurrent cross-modal transformer agent, after Hong et al. 2021 ("VLN BERT: A Recurrent Vision-and-Language BERT
for Navigation"), on the panoramic action space.

Instruction (once per episode; ``encode``):
    X = TextEncoder([CLS; w_1 .. w_L])   word embedding + learned positions, LayerNorm, ``text_layers`` pre-LN
                                         self-attention blocks (padding masked);
    words = X[1:] (zero at padding),  s_0 = X[0] (the initial state token);  the keys / values of the words for
    every cross-modal layer are projected here once (``Ctx.keys``).
Step t (``step``; carry = (s_{t-1},)):
    s   = LN(s_{t-1} + W_a a_{t-1})                   a_{t-1}: the chosen candidate's [feature, angle] (zeros at
                                                      the start / after STOP), fed back through the carry
    V   = [LN(W_v [feat_k, angle_k]) + e_view]_k  ++  [stop]        K candidates + a learned STOP token
    Z   = [s + e_state; V] -> ``layers`` x CrossModalBlock -> LN    early fusion: the state and the views attend to
                                                                    each other and to the words (fixed)
    logits_k = mean_h (W_q^h z_s)^T (W_k^h z_k) / sqrt(d_h)       the state's attention over the candidates + STOP
                                                                  (invalid slots NEG_INF)
    x^  = sum_l alpha_l words_l    alpha: the state's cross-attention over the words in the last layer (mean over
                                   heads; ``text_attn``)
    v^  = sum_k softmax(logits)_k z_k
    s_t = LN(W_s [z_s ; x^ * v^])                     the updated state token: the recurrent carry
    value = W_c s_t;  progress (``progress_monitor``) = tanh(W_p s_t);  room head on s_t ("ht"), v^ ("img") or both;
    ``StepOut.state`` = s_t (what the AuxRN terms read).

Reference size: hidden 768, 4 cross-modal layers, 12 heads; ``VLNBertConfig`` has the fields.
"""

from __future__ import annotations

import flax.linen as nn
import jax
import jax.numpy as jnp

from vlnjax.models import layers
from vlnjax.models.base import Agent, Ctx, Obs, StepOut
from vlnjax.models.configs import VLNBertConfig
from vlnjax.models.transformer import CrossModalBlock, MultiHeadAttention, SelfAttentionBlock


class TextEncoder(nn.Module):
    """tokens [B, L] -> (cls [B, D], words [B, L, D] zero at padding, mask [B, L]); a learned [CLS] in front."""

    cfg: VLNBertConfig
    dtype: object = jnp.float32

    def setup(self):
        c = self.cfg
        self.embed = nn.Embed(c.vocab_size, c.hidden, name="embed")
        self.cls = self.param("cls", nn.initializers.normal(0.02), (c.hidden,))
        self.pos = self.param("pos", nn.initializers.normal(0.02), (c.max_len + 1, c.hidden))
        self.ln = nn.LayerNorm(dtype=self.dtype)
        self.blocks = [SelfAttentionBlock(c.hidden, c.heads, c.dropout, self.dtype, name=f"block{i}")
                       for i in range(c.text_layers)]
        self.drop = nn.Dropout(c.dropout)

    def __call__(self, tokens, train: bool = False):
        b, length = tokens.shape
        mask = tokens != 0
        x = self.embed(tokens)
        x = jnp.concatenate([jnp.broadcast_to(self.cls, (b, 1, x.shape[-1])), x], 1) + self.pos[None, : length + 1]
        x = self.drop(self.ln(x.astype(self.dtype)), deterministic=not train)
        full = jnp.concatenate([jnp.ones((b, 1), bool), mask], 1)
        for blk in self.blocks:
            x = blk(x, full, train)
        words = x[:, 1:] * mask[..., None].astype(x.dtype)
        return x[:, 0], words, mask


class VLNBert(Agent):
    cfg: VLNBertConfig

    def setup(self):
        c, dt = self.cfg, self.cdtype
        self.text = TextEncoder(c, dt)
        if c.obs_mode == "pixels":
            self.pixel_enc = layers.ConvEncoder(c.cnn_channels, c.cnn_strides, c.cnn_out, dtype=dt)
        self.view_proj = self.dense(c.hidden)
        self.view_ln = nn.LayerNorm(dtype=dt)
        self.act_proj = self.dense(c.hidden)
        self.state_ln = nn.LayerNorm(dtype=dt)
        self.stop = self.param("stop", nn.initializers.normal(0.02), (c.hidden,))
        self.type_embed = self.param("type_embed", nn.initializers.normal(0.02), (2, c.hidden))  # state, view
        self.blocks = [CrossModalBlock(c.hidden, c.heads, c.dropout, dt, name=f"xblock{i}") for i in range(c.layers)]
        self.out_ln = nn.LayerNorm(dtype=dt)
        self.action_attn = MultiHeadAttention(c.hidden, c.heads, 0.0, dt)  # only its query / key projections are used
        self.update = self.dense(c.hidden)
        self.update_ln = nn.LayerNorm(dtype=dt)
        self.value_head = self.dense(1)
        if c.progress_monitor:
            self.progress_head = self.dense(1)
        if c.room_head is not None:
            self.room = layers.RoomHead(c.room_hidden, c.num_rooms, dtype=dt)
        self.drop = nn.Dropout(c.dropout)

    def encode(self, tokens, train: bool = False):
        if tokens.ndim != 2:
            raise ValueError(f"VLNBert.encode: tokens must be [B, L] int, got shape {tokens.shape}")
        if tokens.shape[1] > self.cfg.max_len:
            raise ValueError(f"VLNBert: instruction length {tokens.shape[1]} exceeds cfg.max_len={self.cfg.max_len}")
        cls, words, mask = self.text(tokens.astype(jnp.int32), train)
        kv = tuple(blk.project_context(words) for blk in self.blocks)
        return Ctx(words, mask, kv), (cls,)

    def step(self, carry, ctx: Ctx, obs: Obs, prev_action_feat, train: bool = False):
        c, dt = self.cfg, self.cdtype
        (s_prev,) = carry
        s = self.state_ln(s_prev + self.act_proj(prev_action_feat.astype(dt)))
        raw, mask = self.candidates(obs)
        v = self.view_ln(self.view_proj(raw)) + self.type_embed[1].astype(dt)
        b = v.shape[0]
        v = jnp.concatenate([v, jnp.broadcast_to(self.stop.astype(v.dtype), (b, 1, c.hidden))], 1)
        vmask = jnp.concatenate([mask, jnp.ones((b, 1), bool)], 1)  # STOP always valid
        z = jnp.concatenate([(s + self.type_embed[0].astype(dt))[:, None], v], 1)
        zmask = jnp.concatenate([jnp.ones((b, 1), bool), vmask], 1)
        z = self.dropout(z, train)
        w = None
        for blk, kv in zip(self.blocks, ctx.keys):
            z, w = blk(z, zmask, kv, ctx.mask, train)
        z = self.out_ln(z)
        zs, zv = z[:, 0], z[:, 1:]
        k = self.action_attn.k(zv)
        logits = self.action_attn.scores(zs[:, None], k, vmask).mean(1)[:, 0]  # [B, K+1], mean over heads
        logits = layers.masked_logits(logits, vmask)
        alpha = w[:, :, 0].mean(1)  # [B, L]: the state's cross-attention over the words, last layer
        x_hat = jnp.einsum("bl,bld->bd", alpha.astype(dt), ctx.words)
        beta = jax.nn.softmax(logits, -1)
        v_hat = jnp.einsum("bk,bkd->bd", beta.astype(dt), zv)
        new = self.update_ln(self.update(self.dropout(jnp.concatenate([zs, x_hat * v_hat], -1), train)))
        progress = jnp.tanh(self.progress_head(new))[..., 0].astype(jnp.float32) if c.progress_monitor else None
        out = StepOut(
            logits=logits,
            value=self.value_head(new)[..., 0].astype(jnp.float32),
            progress=progress,
            room_logits=self.room_logits(new, v_hat, train),
            text_attn=alpha,
            state=new,
        )
        return (new,), out
