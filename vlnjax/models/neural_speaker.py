"""The neural speaker of the Speaker-Follower (Fried et al. 2018): a route's observations -> an instruction.

Not the template speaker that writes the benchmark's instructions (``vlnjax.env.language.speaker``): this one is
learned, from the benchmark's train instructions, and describes new routes (data augmentation) or scores how well an
instruction describes a route (pragmatic inference).

``RouteObs`` (time-major, the follower's inputs along a route, T steps, B routes): at step t the agent stands at the
route's t-th viewpoint and takes the route's t-th action:

    pano_feat  [T, B, 36, F]   the panorama there          pano_angle [T, B, 36, 128]  relative to the agent
    act_feat   [T, B, F]       the feature of the view toward the next viewpoint (zeros for the final STOP)
    act_angle  [T, B, 128]     its angle feature (zeros for STOP)
    mask       [T, B] bool     real steps (a route of n viewpoints has n steps: n - 1 moves and STOP)

Encoder (per step, then over steps):
    a_t = tanh(W_a [act_feat_t, act_angle_t])                 the action
    v_t = sum_i beta_i [pano_i, angle_i],  beta = softmax_i(e(a_t, view_i))     attention over the panorama with a_t
    s_1..s_T = (Bi)LSTM([a_t, v_t])                           route states, masked past the route's end
Decoder (per word j, teacher forcing in training, own output at inference):
    h_j = LSTM(E w_{j-1}, h_{j-1}),  h_0 from the encoder's summary, w_0 = <bos>
    c_j = sum_t alpha_t s_t,  alpha = softmax_t(e(h_j, s_t))                  attention over the route
    logits_j = W_o tanh(W_c [c_j, h_j])                       over the vocabulary

Methods (``model.apply({'params': p}, ..., method=...)``; dropout with ``train=True`` needs ``rngs={'dropout': k}``):

    encode(route: RouteObs, train) -> SpeakerCtx(states [B, T, H], mask [B, T], keys), carry (c, h) [B, H]
    step(carry, ctx, word [B] int32, train) -> (carry, logits [B, V] float32)
    __call__(tokens [B, L], obs, train) -> logits [B, V]: a one-step route from ``obs`` + one word (for ``init``)
"""

from __future__ import annotations

from typing import Any, Optional

import flax.linen as nn
import flax.struct as struct
import jax.numpy as jnp

from vlnjax.env.api import Observation
from vlnjax.env.language.tokenizer import BOS_ID
from vlnjax.models import layers
from vlnjax.models.configs import NeuralSpeakerConfig

Array = Any


@struct.dataclass
class RouteObs:
    pano_feat: Array  # [T, B, 36, F]
    pano_angle: Array  # [T, B, 36, 128]
    act_feat: Array  # [T, B, F]
    act_angle: Array  # [T, B, 128]
    mask: Array  # [T, B] bool

    @property
    def lengths(self):
        return self.mask.sum(0).astype(jnp.int32)


@struct.dataclass
class SpeakerCtx:
    states: Array  # [B, T, H]
    mask: Array  # [B, T] bool
    keys: Optional[Array] = None  # the decoder attention's projected keys


def route_of_observation(obs: Observation) -> RouteObs:
    """A one-step route (T = 1) from one observation, taking candidate 0 (for ``init``: shapes only)."""
    return RouteObs(pano_feat=obs.pano_feat[None], pano_angle=obs.pano_angle[None], act_feat=obs.cand_feat[None, :, 0],
                    act_angle=obs.cand_angle[None, :, 0], mask=jnp.ones((1,) + obs.cand_feat.shape[:1], bool))


class NeuralSpeaker(nn.Module):
    cfg: NeuralSpeakerConfig

    def setup(self):
        c = self.cfg
        dt = jnp.dtype(c.dtype)
        self.act_proj = nn.Dense(c.img_proj, dtype=dt)
        self.view_attn = layers.Attention("additive", c.hidden, dt)
        self.route_rnn = _RouteRNN(c.hidden, c.bidirectional, dt)
        self.init_h = nn.Dense(c.hidden, dtype=dt)
        self.init_c = nn.Dense(c.hidden, dtype=dt)
        self.embed = nn.Embed(c.vocab_size, c.word_embed)
        self.lstm = layers.LSTMCell(c.hidden)
        self.word_attn = layers.Attention(c.attention, c.hidden, dt)
        self.out_proj = nn.Dense(c.hidden, dtype=dt)
        self.logits_proj = nn.Dense(c.vocab_size, dtype=dt)
        self.drop = nn.Dropout(c.dropout)

    def _dropout(self, x, train: bool):
        return self.drop(x, deterministic=not train)

    def encode(self, route: RouteObs, train: bool = False):
        dt = jnp.dtype(self.cfg.dtype)
        t, b = route.mask.shape
        act = jnp.concatenate([route.act_feat.astype(dt), route.act_angle.astype(dt)], -1)  # [T, B, Ra]
        a = self._dropout(jnp.tanh(self.act_proj(act)), train)
        views = jnp.concatenate([route.pano_feat.astype(dt), route.pano_angle.astype(dt)], -1)  # [T, B, 36, R]
        v, _ = self.view_attn(a.reshape(t * b, -1), views.reshape((t * b,) + views.shape[2:]))
        x = jnp.concatenate([a, self._dropout(v.reshape(t, b, -1), train)], -1)
        x = jnp.swapaxes(x, 0, 1) * jnp.swapaxes(route.mask, 0, 1)[..., None].astype(x.dtype)  # [B, T, E]
        states, (c, h) = self.route_rnn(x, route.lengths)
        mask = jnp.swapaxes(route.mask, 0, 1)
        states = states * mask[..., None].astype(states.dtype)
        carry = (self.init_c(c).astype(jnp.float32), jnp.tanh(self.init_h(h)))
        return SpeakerCtx(states, mask, self.word_attn.project_keys(states)), carry

    def step(self, carry, ctx: SpeakerCtx, word, train: bool = False):
        dt = jnp.dtype(self.cfg.dtype)
        e = self._dropout(self.embed(word.astype(jnp.int32)).astype(dt), train)
        carry, h = self.lstm(carry, e)
        c_j, _ = self.word_attn(h, values=ctx.states, mask=ctx.mask, projected_keys=ctx.keys)
        h_tilde = self._dropout(jnp.tanh(self.out_proj(jnp.concatenate([c_j, h], -1))), train)
        return carry, self.logits_proj(h_tilde).astype(jnp.float32)

    def __call__(self, tokens, obs: Observation, train: bool = False):
        ctx, carry = self.encode(route_of_observation(obs), train)
        word = jnp.full(tokens.shape[:1], BOS_ID, jnp.int32)
        return self.step(carry, ctx, word, train)[1]


class _RouteRNN(nn.Module):
    """The route encoder's (Bi)LSTM (``layers.bilstm``) as a submodule with its own parameter scope."""

    hidden: int
    bidirectional: bool = True
    dtype: Any = jnp.float32

    @nn.compact
    def __call__(self, x, lengths):
        return layers.bilstm(x, lengths, self.hidden, self.bidirectional, self.dtype)
