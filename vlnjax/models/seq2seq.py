"""Seq2Seq + attention (Anderson et al. 2018) and the Speaker-Follower follower (Fried et al. 2018).

Seq2Seq step (h_{t-1} = decoder LSTM state):
    x_t = [tanh(W_a a_{t-1}), relu(W_v v_t)]         v_t = current view feature (low-level default) or
                                                    the mean-pooled panorama [feat, angle] (panoramic default)
    h_t = LSTM(x_t, h_{t-1})
    c_t = sum_j alpha_tj x_j,  alpha = softmax_j(v^T tanh(W1 h_t + W2 x_j))     (word attention, masked)
    h~_t = tanh(W_c [c_t, h_t])
    low-level:  logits = W_out h~_t                          (6 actions)
    panoramic:  logits_k = (W_q h~_t)^T g([feat_k, angle_k])  (K candidates + learned STOP embedding)

Follower step: the visual input is attention over the 36-view panorama with h_{t-1},
    v_t = sum_i beta_i [feat_i, angle_i],  beta = softmax_i(e(h_{t-1}, view_i)),
then as panoramic Seq2Seq (candidate scoring by dot product).
"""

from __future__ import annotations

import flax.linen as nn
import jax.numpy as jnp

from vlnjax.models import layers
from vlnjax.models.base import Agent, Ctx, Obs, StepOut
from vlnjax.models.configs import FollowerConfig, Seq2SeqConfig


class _AttentionLSTM(Agent):
    """The decoder both Seq2Seq and the follower share (Anderson et al. 2018; Fried et al. 2018): an LSTM over
    [previous action, visual feature], soft attention over the words from its state h_t, and
    h~_t = tanh(W [c_t; h_t]) scoring the actions. Subclasses say what the visual feature is
    (``visual_feature``) and set up what it needs (``setup_visual``)."""

    def setup(self):
        c = self.cfg
        self.setup_common()
        self.word_attn = layers.Attention(c.attention, c.hidden, self.cdtype)
        self.act_embed = self.dense(c.action_embed)
        self.lstm = layers.LSTMCell(c.hidden)
        self.out_proj = self.dense(c.hidden)
        self.setup_action_head()
        self.setup_visual()

    def setup_visual(self):
        raise TypeError(f"{type(self).__name__} must define setup_visual()")

    def visual_feature(self, carry, obs: Obs, train: bool):
        """[B, D] visual input of this step (may attend with the previous LSTM state ``carry[1]``)."""
        raise TypeError(f"{type(self).__name__} must define visual_feature()")

    def encode(self, tokens, train: bool = False):
        words, mask, summary = self.encode_words(tokens, train)
        return Ctx(words, mask, self.word_attn.project_keys(words) if self.word_attn.needs_projection else None), self.initial_lstm_carry(summary)

    def step(self, carry, ctx: Ctx, obs: Obs, prev_action_feat, train: bool = False):
        v = self.visual_feature(carry, obs, train)
        a = jnp.tanh(self.act_embed(prev_action_feat))
        carry, h = self.lstm(carry, jnp.concatenate([a, v], -1))
        c_t, alpha = self.word_attn(h, keys=ctx.words, values=ctx.words, mask=ctx.mask, projected_keys=ctx.keys)
        h_tilde = self.dropout(jnp.tanh(self.out_proj(jnp.concatenate([c_t, h], -1))), train)
        out = StepOut(
            logits=self.action_logits(h_tilde, obs),
            value=self.value(h),
            room_logits=self.room_logits(h, v, train),
            text_attn=alpha,
            state=h,
        )
        return carry, out


class Seq2Seq(_AttentionLSTM):
    cfg: Seq2SeqConfig

    def setup_visual(self):
        self.vis_proj = self.dense(self.cfg.img_proj)

    def visual_input(self, obs: Obs):
        if self.cfg.visual == "view":
            return self.current_view(obs)
        return self.panorama(obs).mean(1)

    def visual_feature(self, carry, obs: Obs, train: bool):
        return self.dropout(nn.relu(self.vis_proj(self.visual_input(obs))), train)


class Follower(_AttentionLSTM):
    cfg: FollowerConfig

    def setup_visual(self):
        self.pano_attn = layers.Attention(self.cfg.pano_attention, self.cfg.hidden, self.cdtype)

    def visual_feature(self, carry, obs: Obs, train: bool):
        v, _ = self.pano_attn(carry[1], self.panorama(obs))  # attend over the 36 views with h_{t-1}
        return self.dropout(v, train)

