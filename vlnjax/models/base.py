"""The agent interface shared by every model (one rollout function trains any of them).

Pytrees
-------
``Obs`` — ``vlnjax.env.api.Observation``, what the environment gives a model at one step (B = batch, K =
neighbour slots, F = feature size). Fields a model does not use may be None; ``cfg.required_obs()`` lists the ones
it needs (the environment's ``observe`` tuple), e.g. ``cand_feat [B, K, F]``, ``cand_angle [B, K, 128]``,
``cand_mask [B, K]`` (STOP is appended by the model as index K), ``pano_feat [B, 36, F]``, ``view_feat [B, F]``,
and in pixels mode ``cand_pixels [B, K, h, w, 4]`` etc. (RGB in [0, 1] + depth in metres).

``Ctx`` — per-episode instruction context from ``encode``, constant over the rollout:
``words [B, L, H]`` (zero at padding), ``mask [B, L]`` bool, ``keys`` (word keys precomputed for the
step's word attention; model-specific shape, may be None).

``carry`` — the recurrent state: an opaque tuple of [B, H] arrays (every leaf has leading dim B, so a
rollout can freeze finished episodes with ``tree_map(lambda n, o: jnp.where(done[:, None], o, n), ...)``).

``StepOut`` — one step's outputs:

    logits      [B, A]  float32  A = K + 1 (panoramic, STOP = index K) or 6 (low-level: stop, forward,
                                 left, right, up, down); invalid candidates are exactly NEG_INF (-1e9)
    value       [B]     float32  critic (linear on the decoder state) for A2C
    progress    [B] in [-1, 1] or None  progress monitor (SMNA)
    room_logits [B, 11] or None  room-classification head (``cfg.room_head``)
    text_attn   [B, L]           attention over the words used at this step (0 at padding)
    state       [B, D] or None   the agent's decision state after the step (the AuxRN losses read it)

Methods (``model.apply({'params': p}, ..., method=...)``; dropout when ``train=True`` needs
``rngs={'dropout': key}``, a fresh key per step inside a scan):

    __call__(tokens, obs, train=False) -> (carry, StepOut)    encode + one step; use it for ``init``
    encode(tokens [B, L] int32, train=False) -> (Ctx, carry)
    step(carry, ctx, obs, prev_action_feat [B, P], train=False) -> (carry, StepOut)
    action_feature(obs, action [B] int32) -> prev_action_feat [B, P] for the *next* step:
        panoramic: the chosen candidate's [feature, angle] (pixels mode: its CNN encoding + angle),
                   zeros for STOP (action == K) and for the start (action == START == -1);
        low-level: one-hot of the action (zeros for START).
    Call it with the Obs the action was chosen from. ``action_feature(obs, full(B, START))`` gives the
    first step's input (zeros).

``functional(model)`` wraps these as plain functions of params (see ``AgentFns``).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Optional

import flax.linen as nn
import flax.struct as struct
import jax
import jax.numpy as jnp

from vlnjax.env.api import Observation
from vlnjax.models import layers
from vlnjax.models.configs import NUM_LOWLEVEL_ACTIONS, AgentConfig

START = -1  # the "previous action" at t = 0
Obs = Observation  # what the environment gives a model at one step (vlnjax.env.api)

Array = Any


@struct.dataclass
class Ctx:
    words: Array  # [B, L, H]
    mask: Array  # [B, L] bool
    keys: Optional[Array] = None  # precomputed word keys for the step's word attention


@struct.dataclass
class StepOut:
    logits: Array  # [B, A]
    value: Array  # [B]
    progress: Optional[Array] = None  # [B]
    room_logits: Optional[Array] = None  # [B, NUM_ROOM_TYPES]
    text_attn: Optional[Array] = None  # [B, L]
    state: Optional[Array] = None  # [B, D] the decision state after the step (what auxiliary losses read)


# ----------------------------------------------------------------------------- configuration


# ----------------------------------------------------------------------------- base module


class Agent(nn.Module):
    """Base of all agents: instruction encoder, observation front end (features or pixels), heads.

    Subclasses implement ``setup`` (calling ``self.setup_common()``), ``encode`` and ``step``.
    """

    cfg: AgentConfig

    @property
    def cdtype(self):
        """The compute dtype (``cfg.dtype``): matrix products and activations; parameters stay float32."""
        return jnp.dtype(self.cfg.dtype)

    def dense(self, features: int, **kw) -> nn.Dense:
        """A Dense layer computing in ``cdtype`` (its float32 kernel is cast where it is used, so a gradient summed
        over the steps of a scan accumulates in float32)."""
        return nn.Dense(features, dtype=self.cdtype, **kw)

    def setup_common(self, init_carry: bool = True, pixel_encoder: bool = True):
        c, dt = self.cfg, self.cdtype
        self.encoder = layers.InstructionEncoder(c.vocab_size, c.word_embed, c.hidden, c.bidirectional, c.dropout, dt,
                                                 c.encoder_unroll)
        if init_carry:
            self.init_h = self.dense(c.hidden)
            self.init_c = self.dense(c.hidden)
        if c.obs_mode == "pixels" and pixel_encoder:
            self.pixel_enc = layers.ConvEncoder(c.cnn_channels, c.cnn_strides, c.cnn_out, dtype=dt)
        self.value_head = self.dense(1)
        if c.room_head is not None:
            self.room = layers.RoomHead(c.room_hidden, c.num_rooms, dtype=dt)
        self.drop = nn.Dropout(c.dropout)

    def setup_action_head(self):
        """The policy head: a linear layer over the 6 low-level actions, or (panoramic) candidate encodings g_k
        scored against a query projection of the decision state (``action_logits``)."""
        c = self.cfg
        if c.action_space == "lowlevel":
            self.action_head = self.dense(NUM_LOWLEVEL_ACTIONS)
        else:
            self.cand_enc = layers.CandidateEncoder(c.img_proj, self.cdtype)
            self.query_proj = self.dense(c.img_proj)

    # -- shared pieces -------------------------------------------------------------------------

    def action_logits(self, x, obs: "Obs", raw=None, mask=None):
        """Logits ``[B, A]`` from the decision state ``x [B, D]``: low-level ``[B, 6]``; panoramic ``[B, K+1]``
        over the candidates (``raw, mask``: their features ``[B, K, Fc]`` and mask, default ``candidates(obs)``)."""
        if self.cfg.action_space == "lowlevel":
            return self.action_head(x).astype(jnp.float32)
        if raw is None:
            raw, mask = self.candidates(obs)
        g, gmask = self.cand_enc(raw, mask)
        return layers.score_candidates(self.query_proj(x), g, gmask)

    def dropout(self, x, train: bool):
        return self.drop(x, deterministic=not train)

    def encode_words(self, tokens, train: bool):
        if tokens.ndim != 2:
            raise ValueError(f"{type(self).__name__}.encode: tokens must be [B, L] int, got shape {tokens.shape}")
        if tokens.shape[1] > self.cfg.max_len:
            raise ValueError(
                f"{type(self).__name__}: instruction length {tokens.shape[1]} exceeds cfg.max_len={self.cfg.max_len}"
            )
        return self.encoder(tokens.astype(jnp.int32), train)

    def initial_lstm_carry(self, summary):
        """(c float32, h in ``cdtype``): ``layers.LSTMCell`` keeps the cell state in float32."""
        c, h = summary
        return (self.init_c(c).astype(jnp.float32), jnp.tanh(self.init_h(h)))

    def value(self, h):
        return self.value_head(h)[..., 0]

    def room_logits(self, h, img, train: bool):
        mode = self.cfg.room_head
        if mode is None:
            return None
        x = {"ht": lambda: h, "img": lambda: img, "img+ht": lambda: jnp.concatenate([img, h], -1)}[mode]()
        return self.room(self.dropout(x, train))

    def need(self, obs: Obs, name: str):
        x = getattr(obs, name)
        if x is None:
            raise ValueError(
                f"{type(self).__name__} ({self.cfg.action_space}, {self.cfg.obs_mode} mode) needs obs.{name}, got None"
            )
        return x

    # -- observation front end -----------------------------------------------------------------

    def encode_view_input(self, x):
        """Feature (features mode) or image (pixels mode) with any leading dims -> vector."""
        if self.cfg.obs_mode == "pixels":
            return self.pixel_enc(layers.normalize_rgbd(x, self.cfg.depth_scale))
        return x.astype(self.cdtype)

    def candidate_raw(self, x, angle):
        """Raw candidate vector [..., R] from its feature/image and angle feature."""
        return jnp.concatenate([self.encode_view_input(x), angle.astype(self.cdtype)], -1)

    def candidates(self, obs: Obs):
        """(raw [B, K, R], mask [B, K])."""
        key = "cand_feat" if self.cfg.obs_mode == "features" else "cand_pixels"
        x, ang, mask = self.need(obs, key), self.need(obs, "cand_angle"), self.need(obs, "cand_mask")
        return self.candidate_raw(x, ang), mask.astype(bool)

    def panorama(self, obs: Obs):
        """Raw views [B, 36, R] = [feature or CNN encoding, angle]."""
        key = "pano_feat" if self.cfg.obs_mode == "features" else "pano_pixels"
        x, ang = self.need(obs, key), self.need(obs, "pano_angle")
        return jnp.concatenate([self.encode_view_input(x), ang.astype(self.cdtype)], -1)

    def current_view(self, obs: Obs):
        key = "view_feat" if self.cfg.obs_mode == "features" else "view_pixels"
        return self.encode_view_input(self.need(obs, key))

    def action_feature(self, obs: Obs, action):
        """Feature of the chosen action for the next step's input: [B, P] (see module docstring)."""
        action = jnp.asarray(action, jnp.int32)
        if self.cfg.action_space == "lowlevel":
            return jax.nn.one_hot(action, NUM_LOWLEVEL_ACTIONS, dtype=jnp.float32)  # START (-1) -> zeros
        key = "cand_feat" if self.cfg.obs_mode == "features" else "cand_pixels"
        x, ang = self.need(obs, key), self.need(obs, "cand_angle")
        k = x.shape[1]
        slot = jnp.clip(action, 0, k - 1)
        take = lambda a: jnp.take_along_axis(a, slot.reshape((-1,) + (1,) * (a.ndim - 1)), 1)[:, 0]
        raw = self.candidate_raw(take(x), take(ang))
        real = (action >= 0) & (action < k)
        return jnp.where(real[:, None], raw, 0.0)

    # -- the interface -------------------------------------------------------------------------

    def encode(self, tokens, train: bool = False):
        raise TypeError(f"{type(self).__name__} is an abstract Agent: subclasses define encode()")

    def step(self, carry, ctx: Ctx, obs: Obs, prev_action_feat, train: bool = False):
        raise TypeError(f"{type(self).__name__} is an abstract Agent: subclasses define step()")

    def __call__(self, tokens, obs: Obs, train: bool = False):
        """encode + action_feature(START) + one step (creates every parameter: use for ``init``)."""
        ctx, carry = self.encode(tokens, train)
        b = tokens.shape[0]
        # Encode a real action (0) then zero it, so parameters used only by action_feature exist too.
        feat = self.action_feature(obs, jnp.zeros((b,), jnp.int32)) * 0.0
        return self.step(carry, ctx, obs, feat, train)


# ----------------------------------------------------------------------------- helpers


@dataclasses.dataclass(frozen=True)
class AgentFns:
    """Pure functions of ``params`` around a model. ``rng`` given -> train mode (dropout) with that key."""

    model: Agent

    def init(self, key, tokens, obs: Obs):
        return self.model.init({"params": key}, tokens, obs)["params"]

    def _rngs(self, rng):
        return {} if rng is None else {"dropout": rng}

    def encode(self, params, tokens, rng=None):
        return self.model.apply(
            {"params": params}, tokens, rng is not None, rngs=self._rngs(rng), method=type(self.model).encode
        )

    def step(self, params, carry, ctx: Ctx, obs: Obs, prev_action_feat, rng=None):
        return self.model.apply(
            {"params": params}, carry, ctx, obs, prev_action_feat, rng is not None,
            rngs=self._rngs(rng), method=type(self.model).step,
        )

    def action_feature(self, params, obs: Obs, action):
        return self.model.apply({"params": params}, obs, action, method=type(self.model).action_feature)

    def start_feature(self, params, obs: Obs):
        b = jax.tree_util.tree_leaves(obs)[0].shape[0]
        return self.action_feature(params, obs, jnp.full((b,), START, jnp.int32))


def functional(model: Agent) -> AgentFns:
    return AgentFns(model)


def param_count(params) -> int:
    return int(sum(x.size for x in jax.tree_util.tree_leaves(params)))
