"""Transformer building blocks with explicit masks, a compute dtype and access to the attention scores.

    MultiHeadAttention   queries [B, Q, D] over keys/values [B, N, D] (mask [B, N]); ``project_kv`` is the
                         query-independent part, so keys/values fixed over an episode (the words) are projected once
    SelfAttentionBlock   pre-LN self-attention + MLP (the instruction encoder's layer)
    CrossModalBlock      pre-LN: self-attention over a token set, cross-attention to a fixed context (the words,
                         keys/values only: they are not updated), MLP (Recurrent VLN-BERT's cross-modal layer)

Scores and softmaxes are float32 whatever the compute dtype; masked keys get weight exactly 0 (``layers``'
``masked_softmax``); a query whose keys are all masked gets a uniform row (never NaN).
"""

from __future__ import annotations

import math
from typing import Any

import flax.linen as nn
import jax.numpy as jnp

from vlnjax.models import layers


class MultiHeadAttention(nn.Module):
    """Scaled dot-product attention with ``heads`` heads of size ``dim // heads``.

    ``__call__(x [B, Q, D], kv=(k, v) or None, mask [B, N] or None, context [B, N, D] or None)`` ->
    (out [B, Q, D], scores [B, heads, Q, N] float32 before the softmax, NEG_INF where masked, weights
    [B, heads, Q, N] float32). Keys/values: ``kv`` (from ``project_kv``), else ``context``, else ``x`` itself.
    """

    dim: int
    heads: int
    dropout: float = 0.0
    dtype: Any = jnp.float32

    def setup(self):
        if self.dim % self.heads:
            raise ValueError(f"MultiHeadAttention: dim {self.dim} must be divisible by heads {self.heads}")
        dense = lambda name: nn.DenseGeneral((self.heads, self.dim // self.heads), dtype=self.dtype, name=name)  # noqa: E731
        self.q, self.k, self.v = dense("query"), dense("key"), dense("value")
        self.out = nn.DenseGeneral(self.dim, axis=(-2, -1), dtype=self.dtype, name="out")
        self.drop = nn.Dropout(self.dropout)

    def project_kv(self, context):
        """(keys, values) [B, N, heads, d] of a context [B, N, D]."""
        return self.k(context), self.v(context)

    def scores(self, x, k, mask=None):
        """[B, heads, Q, N] float32 scaled scores of queries x [B, Q, D] on projected keys k, masked."""
        q = self.q(x)
        s = jnp.einsum("bqhd,bnhd->bhqn", q, k).astype(jnp.float32) / math.sqrt(self.dim // self.heads)
        return s if mask is None else layers.masked_logits(s, mask[:, None, None, :])

    def __call__(self, x, kv=None, mask=None, context=None, train: bool = False):
        k, v = kv if kv is not None else self.project_kv(x if context is None else context)
        s = self.scores(x, k, mask)
        w = layers.masked_softmax(s, None)
        wd = self.drop(w, deterministic=not train)
        o = jnp.einsum("bhqn,bnhd->bqhd", wd.astype(v.dtype), v)
        return self.out(o), s, w


class MLP(nn.Module):
    dim: int
    ratio: int = 4
    dropout: float = 0.0
    dtype: Any = jnp.float32

    @nn.compact
    def __call__(self, x, train: bool = False):
        h = nn.gelu(nn.Dense(self.ratio * self.dim, dtype=self.dtype, name="fc1")(x))
        h = nn.Dropout(self.dropout)(h, deterministic=not train)
        return nn.Dense(self.dim, dtype=self.dtype, name="fc2")(h)


class SelfAttentionBlock(nn.Module):
    """x + SA(LN x) then x + MLP(LN x); ``mask [B, N]`` masks keys (padded queries are computed and ignored)."""

    dim: int
    heads: int
    dropout: float = 0.0
    dtype: Any = jnp.float32

    def setup(self):
        self.ln1 = nn.LayerNorm(dtype=self.dtype)
        self.attn = MultiHeadAttention(self.dim, self.heads, self.dropout, self.dtype)
        self.ln2 = nn.LayerNorm(dtype=self.dtype)
        self.mlp = MLP(self.dim, dropout=self.dropout, dtype=self.dtype)
        self.drop = nn.Dropout(self.dropout)

    def __call__(self, x, mask, train: bool = False):
        a, _, _ = self.attn(self.ln1(x), mask=mask, train=train)
        x = x + self.drop(a, deterministic=not train)
        return x + self.drop(self.mlp(self.ln2(x), train), deterministic=not train)


class CrossModalBlock(nn.Module):
    """One cross-modal layer over tokens x [B, N, D] (mask [B, N]) and a fixed context (the words):

        x = x + SA(LN x)                  the tokens attend to each other
        x = x + XA(LN x, context)          and to the context (keys/values ``project_context`` once per episode)
        x = x + MLP(LN x)

    Returns (x, cross-attention weights [B, heads, N, L] float32)."""

    dim: int
    heads: int
    dropout: float = 0.0
    dtype: Any = jnp.float32

    def setup(self):
        self.ln1 = nn.LayerNorm(dtype=self.dtype)
        self.self_attn = MultiHeadAttention(self.dim, self.heads, self.dropout, self.dtype)
        self.ln2 = nn.LayerNorm(dtype=self.dtype)
        self.cross_attn = MultiHeadAttention(self.dim, self.heads, self.dropout, self.dtype)
        self.ln3 = nn.LayerNorm(dtype=self.dtype)
        self.mlp = MLP(self.dim, dropout=self.dropout, dtype=self.dtype)
        self.drop = nn.Dropout(self.dropout)

    def project_context(self, context):
        return self.cross_attn.project_kv(context)

    def __call__(self, x, mask, context_kv, context_mask, train: bool = False):
        a, _, _ = self.self_attn(self.ln1(x), mask=mask, train=train)
        x = x + self.drop(a, deterministic=not train)
        a, _, w = self.cross_attn(self.ln2(x), kv=context_kv, mask=context_mask, train=train)
        x = x + self.drop(a, deterministic=not train)
        return x + self.drop(self.mlp(self.ln3(x), train), deterministic=not train), w
