"""Shared building blocks of the agents: masks, soft attention, instruction encoder, CNN, heads.

Every block takes an explicit boolean mask where a set may be padded, and masked entries never
influence real ones (softmax weights exactly 0, pooled means over real entries only, BiLSTM
backward direction starting at the last real token).
"""

from __future__ import annotations

import math
from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

from vlnjax.models.configs import ATTENTION_KINDS  # noqa: F401  (layers.ATTENTION_KINDS: the kinds Attention takes)

# Logit given to invalid entries. Finite on purpose: -inf turns 0 * log p into NaN in
# cross-entropies and makes a fully masked softmax NaN; exp(-1e9 - max) is exactly 0 in float32.
NEG_INF = -1e9



def masked_logits(logits, mask):
    """``logits`` where ``mask`` else NEG_INF (mask None: unchanged)."""
    if mask is None:
        return logits
    return jnp.where(mask, logits, NEG_INF)


def masked_softmax(logits, mask, axis: int = -1):
    """Softmax over ``axis`` with masked entries at exactly 0. All-masked rows give a uniform row."""
    return jax.nn.softmax(masked_logits(logits, mask), axis=axis)


def masked_pool(x, mask, axis: int = -2):
    """Mean of ``x [..., N, D]`` over the set axis using only entries with ``mask [..., N]``.

    mask None: plain mean. An all-masked set gives zeros.
    """
    if mask is None:
        return x.mean(axis)
    m = mask.astype(x.dtype)[..., None]
    return (x * m).sum(axis) / jnp.maximum(m.sum(axis), 1.0)


def positional_encoding(length: int, dim: int, dtype=jnp.float32):
    """Sinusoidal position encoding (Vaswani et al. 2017): [length, dim]."""
    pos = jnp.arange(length, dtype=jnp.float32)[:, None]
    i = jnp.arange((dim + 1) // 2, dtype=jnp.float32)[None, :]
    ang = pos / jnp.power(10000.0, 2.0 * i / dim)
    pe = jnp.stack([jnp.sin(ang), jnp.cos(ang)], -1).reshape(length, -1)[:, :dim]
    return pe.astype(dtype)


class Attention(nn.Module):
    """Soft attention of one query over a masked set, used by every agent.

    Kinds (score e_j of key k_j for query q, then alpha = masked softmax(e), c = sum_j alpha_j v_j):
      - ``additive`` (Bahdanau; the DESIGN's e_j = v^T tanh(W1 q + W2 k_j)); ``dim`` = scoring hidden size.
      - ``general`` (bilinear / Luong "general"): e_j = (W q)^T k_j; ``dim`` = key size (q is projected to it).
      - ``dot``: e_j = q^T k_j / sqrt(d); query and key sizes must be equal; no parameters.

    ``project_keys(keys)`` is the query-independent part (W2 k_j for ``additive``, identity otherwise);
    an agent can compute it once per episode (e.g. over the word states in ``encode``) and pass it as
    ``projected_keys`` at every step.
    """

    kind: str = "additive"
    dim: int = 256

    def setup(self):
        if self.kind not in ATTENTION_KINDS:
            raise ValueError(f"Attention.kind must be one of {ATTENTION_KINDS}, got {self.kind!r}")
        if self.kind == "additive":
            self.w_query = nn.Dense(self.dim, use_bias=False)
            self.w_key = nn.Dense(self.dim)
            self.w_score = nn.Dense(1, use_bias=False)
        elif self.kind == "general":
            self.w_query = nn.Dense(self.dim, use_bias=False)

    def project_keys(self, keys):
        if self.kind == "additive":
            return self.w_key(keys)
        return keys

    def scores(self, query, projected_keys):
        """Unmasked scores [B, N] of query [B, Dq] against projected keys [B, N, *]."""
        if self.kind == "additive":
            return self.w_score(jnp.tanh(self.w_query(query)[:, None, :] + projected_keys))[..., 0]
        if self.kind == "general":
            q = self.w_query(query)
            if q.shape[-1] != projected_keys.shape[-1]:
                raise ValueError(
                    f"general attention: dim={self.dim} must equal the key size {projected_keys.shape[-1]}"
                )
            return jnp.einsum("bnd,bd->bn", projected_keys, q)
        if query.shape[-1] != projected_keys.shape[-1]:
            raise ValueError(
                f"dot attention needs query size == key size, got {query.shape[-1]} vs "
                f"{projected_keys.shape[-1]}; use 'general' or 'additive'"
            )
        return jnp.einsum("bnd,bd->bn", projected_keys, query) / math.sqrt(query.shape[-1])

    def __call__(self, query, keys=None, values=None, mask=None, projected_keys=None):
        """query [B, Dq]; keys [B, N, Dk] (or ``projected_keys``); values [B, N, Dv] (default keys).

        Returns (context [B, Dv], alpha [B, N]); alpha is exactly 0 where mask is False.
        """
        if projected_keys is None:
            projected_keys = self.project_keys(keys)
        if values is None:
            values = keys
        alpha = masked_softmax(self.scores(query, projected_keys), mask)
        return jnp.einsum("bn,bnd->bd", alpha, values), alpha


class InstructionEncoder(nn.Module):
    """Word embedding (token 0 = padding, masked) + LSTM or BiLSTM over the real tokens.

    Padding is assumed to be trailing (right-padded tokens). The backward direction of the BiLSTM
    starts at the last real token (``flip_sequences`` with the lengths), so extra padding changes
    nothing at real positions. Output states at padded positions are zero.

    Returns (words [B, L, hidden], mask [B, L] bool, summary (c [B, hidden], h [B, hidden])) where the
    summary is the final forward state (and, for the BiLSTM, concatenated with the backward state at
    the first token); zeros for an empty instruction.
    """

    vocab_size: int
    embed_dim: int
    hidden: int
    bidirectional: bool = True
    dropout: float = 0.0

    @nn.compact
    def __call__(self, tokens, train: bool = False):
        mask = tokens != 0
        lengths = mask.sum(-1).astype(jnp.int32)
        emb = nn.Embed(self.vocab_size, self.embed_dim, name="embed")(tokens)
        emb = emb * mask[..., None].astype(emb.dtype)
        emb = nn.Dropout(self.dropout)(emb, deterministic=not train)
        if self.bidirectional:
            half = self.hidden // 2
            rnn = nn.Bidirectional(
                nn.RNN(nn.OptimizedLSTMCell(half), name="fwd"),
                nn.RNN(nn.OptimizedLSTMCell(half), name="bwd"),
                name="bilstm",
            )
            (cf, cb), out = rnn(emb, seq_lengths=lengths, return_carry=True)
            c = jnp.concatenate([cf[0], cb[0]], -1)
            h = jnp.concatenate([cf[1], cb[1]], -1)
        else:
            (c, h), out = nn.RNN(nn.OptimizedLSTMCell(self.hidden), name="lstm")(
                emb, seq_lengths=lengths, return_carry=True
            )
        out = out * mask[..., None].astype(out.dtype)
        nonempty = (lengths > 0)[:, None]
        c = jnp.where(nonempty, c, 0.0)
        h = jnp.where(nonempty, h, 0.0)
        return out, mask, (c, h)


class ConvEncoder(nn.Module):
    """Small CNN from images [..., h, w, C] to a vector [..., out_dim] (or a map [..., h', w', C']).

    3x3 convolutions with the given channels/strides and ReLU, then (unless ``spatial``) global
    average pooling and a Dense+ReLU to ``out_dim``. Any leading dims are flattened into the batch.
    """

    channels: Sequence[int] = (32, 64, 64)
    strides: Sequence[int] = (2, 2, 2)
    out_dim: int = 256
    spatial: bool = False

    @nn.compact
    def __call__(self, x):
        lead, img = x.shape[:-3], x.shape[-3:]
        x = x.reshape((-1,) + img).astype(jnp.float32)
        for i, (ch, st) in enumerate(zip(self.channels, self.strides)):
            x = nn.relu(nn.Conv(ch, (3, 3), strides=(st, st), padding="SAME", name=f"conv{i}")(x))
        if self.spatial:
            return x.reshape(lead + x.shape[1:])
        x = nn.relu(nn.Dense(self.out_dim, name="proj")(x.mean((1, 2))))
        return x.reshape(lead + (self.out_dim,))


def normalize_rgbd(pixels, depth_scale: float):
    """RGB-D [..., 4] (RGB in [0, 1], depth in metres) -> zero-centred RGB and depth / depth_scale."""
    if pixels.shape[-1] != 4:
        raise ValueError(f"pixels must be RGB-D [..., h, w, 4], got shape {pixels.shape}")
    if not jnp.issubdtype(pixels.dtype, jnp.floating):
        raise ValueError(f"pixels must be float (RGB in [0, 1], depth in metres), got dtype {pixels.dtype}")
    p = pixels.astype(jnp.float32)
    return jnp.concatenate([p[..., :3] * 2.0 - 1.0, p[..., 3:4] / depth_scale], -1)


class CandidateEncoder(nn.Module):
    """g(v): one-layer MLP (Dense + tanh) over raw candidate features, plus a learned STOP embedding.

    ``__call__(raw [B, K, R], mask [B, K])`` -> (G [B, K+1, dim], mask [B, K+1]) with STOP at index K
    (always valid). ``embed(raw)`` applies g alone (any leading dims).
    """

    dim: int

    def setup(self):
        self.proj = nn.Dense(self.dim)
        self.stop = self.param("stop", nn.initializers.normal(0.1), (self.dim,))

    def embed(self, raw):
        return jnp.tanh(self.proj(raw))

    def __call__(self, raw, mask):
        g = self.embed(raw)
        stop = jnp.broadcast_to(self.stop.astype(g.dtype), (g.shape[0], 1, self.dim))
        g = jnp.concatenate([g, stop], 1)
        mask = jnp.concatenate([mask.astype(bool), jnp.ones((mask.shape[0], 1), bool)], 1)
        return g, mask


def score_candidates(query, cand_emb, cand_mask):
    """Dot-product candidate logits [B, K+1] = G q, NEG_INF where masked."""
    return masked_logits(jnp.einsum("bkd,bd->bk", cand_emb, query), cand_mask)


class RoomHead(nn.Module):
    """Room-classification auxiliary head: two-layer MLP -> [B, num_classes] logits."""

    hidden: int = 256
    num_classes: int = 11

    @nn.compact
    def __call__(self, x):
        x = nn.relu(nn.Dense(self.hidden, name="fc1")(x))
        return nn.Dense(self.num_classes, name="fc2")(x)
