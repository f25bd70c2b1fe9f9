"""Shared building blocks of the agents: masks, soft attention, instruction encoder, CNN, heads.

Every block takes an explicit boolean mask where a set may be padded, and masked entries never
influence real ones (softmax weights exactly 0, pooled means over real entries only, BiLSTM
backward direction starting at the last real token).
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
from flax.linen.recurrent import DenseParams, flip_sequences

from vlnjax.env.perception.view_cnn import normalize_rgbd  # noqa: F401  (layers.normalize_rgbd)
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
    """Softmax over ``axis`` with masked entries at exactly 0. All-masked rows give a uniform row. Computed in
    float32 whatever the logits' dtype (a bfloat16 model's normalisers stay exact to float32)."""
    return jax.nn.softmax(masked_logits(logits.astype(jnp.float32), mask), axis=axis)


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
    ``projected_keys`` at every step. ``needs_projection``: only ``additive`` has such a part; for ``general`` /
    ``dot`` an agent passes the word states themselves as keys (no second [B, L, D] tensor to carry through a
    scan, read every step and accumulate gradients into).

    ``key_offset [N, Dk]`` (``general`` / ``dot``): a batch-independent term added to every key, e.g. a positional
    encoding: e_j = (W q)^T (k_j + o_j) is computed as (W q)^T k_j + (W q)^T o_j, so k + o is never materialised.
    """

    kind: str = "additive"
    dim: int = 256
    dtype: Any = jnp.float32  # compute dtype of the products (the softmax is float32)

    def setup(self):
        if self.kind not in ATTENTION_KINDS:
            raise ValueError(f"Attention.kind must be one of {ATTENTION_KINDS}, got {self.kind!r}")
        if self.kind == "additive":
            self.w_query = nn.Dense(self.dim, use_bias=False, dtype=self.dtype)
            self.w_key = nn.Dense(self.dim, dtype=self.dtype)
            self.w_score = nn.Dense(1, use_bias=False, dtype=self.dtype)
        elif self.kind == "general":
            self.w_query = nn.Dense(self.dim, use_bias=False, dtype=self.dtype)

    @property
    def needs_projection(self) -> bool:
        return self.kind == "additive"

    def project_keys(self, keys):
        if self.kind == "additive":
            return self.w_key(keys)
        return keys

    def scores(self, query, projected_keys, key_offset=None):
        """Unmasked scores [B, N] of query [B, Dq] against projected keys [B, N, *] (+ ``key_offset`` [N, Dk])."""
        if self.kind == "additive":
            if key_offset is not None:
                raise ValueError("additive attention: fold key_offset into the keys before project_keys")
            return self.w_score(jnp.tanh(self.w_query(query)[:, None, :] + projected_keys))[..., 0]
        if self.kind == "general":
            q = self.w_query(query)
            if q.shape[-1] != projected_keys.shape[-1]:
                raise ValueError(
                    f"general attention: dim={self.dim} must equal the key size {projected_keys.shape[-1]}"
                )
            s = jnp.einsum("bnd,bd->bn", projected_keys, q)
            return s if key_offset is None else s + jnp.einsum("nd,bd->bn", key_offset.astype(q.dtype), q)
        if query.shape[-1] != projected_keys.shape[-1]:
            raise ValueError(
                f"dot attention needs query size == key size, got {query.shape[-1]} vs "
                f"{projected_keys.shape[-1]}; use 'general' or 'additive'"
            )
        s = jnp.einsum("bnd,bd->bn", projected_keys, query)
        if key_offset is not None:
            s = s + jnp.einsum("nd,bd->bn", key_offset.astype(query.dtype), query)
        return s / math.sqrt(query.shape[-1])

    def __call__(self, query, keys=None, values=None, mask=None, projected_keys=None, key_offset=None):
        """query [B, Dq]; keys [B, N, Dk] (or ``projected_keys``); values [B, N, Dv] (default keys); ``key_offset``
        [N, Dk] (``general`` / ``dot``, see the class doc).

        Returns (context [B, Dv] in the values' dtype, alpha [B, N] float32); alpha is exactly 0 where mask is False.
        """
        if projected_keys is None:
            projected_keys = self.project_keys(keys)
        if values is None:
            values = keys
        alpha = masked_softmax(self.scores(query, projected_keys, key_offset), mask)
        return jnp.einsum("bn,bnd->bd", alpha.astype(values.dtype), values), alpha


def lstm_gates(z, c):
    """The LSTM update of ``OptimizedLSTMCell`` from the gate pre-activations z [..., 4H] (order i, f, g, o) and the
    cell state c: c' = f c + i g, h' = o tanh c'. The gates and c' are computed in float32 whatever z's dtype (a
    bfloat16 model keeps its cell state in float32; a no-op for a float32 model). Returns (c' float32, h' float32)."""
    zi, zf, zg, zo = jnp.split(z.astype(jnp.float32), 4, -1)
    new_c = jax.nn.sigmoid(zf) * c.astype(jnp.float32) + jax.nn.sigmoid(zi) * jnp.tanh(zg)
    return new_c, jax.nn.sigmoid(zo) * jnp.tanh(new_c)


class LSTMCell(nn.Module):
    """An LSTM cell with the parameters of ``flax.linen.OptimizedLSTMCell`` (same names ``ii .. io`` / ``hi .. ho``,
    shapes, initialisers and scopes, so seeded initial values and checkpoints are the Flax cell's) and its
    arithmetic (z = (h W_h + b) + x W_i, then ``lstm_gates``).

    ``weights(in_dim)`` returns them fused: input kernel [E, 4H], recurrent kernel [H, 4H], bias [4H] (for
    ``lstm_scan``, which hoists x W_i out of a recurrence). ``__call__((c, h), x)`` is one step: the products run in
    the dtype of x and h (bfloat16 for a bfloat16 model, the float32 parameters cast), the cell state c stays
    float32 and h' comes back in h's dtype. Returns ((c', h'), h').
    """

    features: int

    @nn.compact
    def weights(self, in_dim: int):
        x, h = jnp.zeros((1, in_dim), jnp.float32), jnp.zeros((1, self.features), jnp.float32)
        wi, wh, b = [], [], []
        for gate in "ifgo":
            wi.append(DenseParams(self.features, use_bias=False, kernel_init=nn.initializers.lecun_normal(),
                                  name=f"i{gate}")(x)[0])
            k, bias = DenseParams(self.features, use_bias=True, kernel_init=nn.initializers.orthogonal(),
                                  bias_init=nn.initializers.zeros_init(), name=f"h{gate}")(h)
            wh.append(k)
            b.append(bias)
        return jnp.concatenate(wi, -1), jnp.concatenate(wh, -1), jnp.concatenate(b, -1)

    def __call__(self, carry, x):
        c, h = carry
        wi, wh, b = self.weights(x.shape[-1])
        z = (jnp.dot(h, wh.astype(h.dtype)) + b.astype(h.dtype)) + jnp.dot(x, wi.astype(x.dtype))
        new_c, new_h = lstm_gates(z, c)
        new_h = new_h.astype(h.dtype)
        return (new_c, new_h), new_h


def lstm_scan(proj, wh, bias, lengths, unroll: int = 1):
    """D independent LSTMs (e.g. the two directions of a BiLSTM) advanced together in one ``lax.scan``.

    proj [L, D, B, 4H]: the input projections x_t W_i of every step, computed before the scan as one matrix product
    (the per-step work is only the recurrent product h W_h); wh [D, H, 4H]; bias [D, 4H]; lengths [B]. The cell is
    ``LSTMCell``'s (``lstm_gates``; products in proj's dtype, cell state float32). The state is frozen after a
    sequence's last real step, so the final carry is the state at step ``lengths - 1`` (the initial zeros for an
    empty sequence). Returns (outputs h_t [L, D, B, H] in proj's dtype, (c float32, h) [D, B, H]).
    """
    steps, d, b, h4 = proj.shape
    hid = h4 // 4
    dt = proj.dtype
    wh, bias = wh.astype(dt), bias.astype(dt)[:, None, :]

    def body(carry, xs):
        c, h = carry
        p, t = xs
        new_c, new_h = lstm_gates((jnp.einsum("dbh,dhk->dbk", h, wh) + bias) + p, c)
        new_h = new_h.astype(dt)
        live = (t < lengths)[None, :, None]
        return (jnp.where(live, new_c, c), jnp.where(live, new_h, h)), new_h

    ts = jnp.arange(steps, dtype=jnp.int32)
    init = (jnp.zeros((d, b, hid), jnp.float32), jnp.zeros((d, b, hid), dt))
    (c, h), out = jax.lax.scan(body, init, (proj, ts), unroll=unroll)
    return out, (c, h)


def bilstm(x, lengths, hidden: int, bidirectional: bool = True, dtype: Any = jnp.float32, unroll: int = 1):
    """A (Bi)LSTM over right-padded sequences ``x [B, L, E]`` with ``lengths [B]``, for use inside a compact Flax
    module: its cells are created in the calling module as ``OptimizedLSTMCell_0`` (forward) and ``_1`` (backward),
    of ``hidden // 2`` units each for a BiLSTM. Both directions run in ONE ``lstm_scan``, the input projections of
    all steps as one matrix product before it; the backward direction starts at the last real step
    (``flip_sequences``); ``unroll``: the scan's (speed only). Returns (states [B, L, hidden] (undefined past a sequence's end: mask them), (c, h)
    [B, hidden]: the final forward state, concatenated with the backward state at the first step for a BiLSTM)."""
    hid = hidden // 2 if bidirectional else hidden
    ndir = 2 if bidirectional else 1
    # the cells' scopes are named as the Flax modules named them (OptimizedLSTMCell_0 forward, _1 backward)
    weights = [LSTMCell(hid, name=f"OptimizedLSTMCell_{d}").weights(x.shape[-1]) for d in range(ndir)]
    inputs = [x] + ([flip_sequences(x, lengths, num_batch_dims=1, time_major=False)] if ndir == 2 else [])
    # the input projections: one plain 2-D product [L B, E] x [E, 4H] per direction, time-major (XLA:CPU is
    # several times slower on a batched einsum with this output layout, and on its gradient)
    b, steps = x.shape[:2]
    proj = [jnp.dot(jnp.swapaxes(v, 0, 1).reshape(steps * b, -1), w[0].astype(dtype)).reshape(steps, b, -1)
            for v, w in zip(inputs, weights)]  # D x [L, B, 4H]
    out, (c, h) = lstm_scan(jnp.stack(proj, 1), jnp.stack([w[1] for w in weights]),
                            jnp.stack([w[2] for w in weights]), lengths, unroll)
    out = jnp.swapaxes(out, 1, 2)  # [L, B, D, H]
    fwd = jnp.swapaxes(out[:, :, 0], 0, 1)  # [B, L, H]
    if ndir == 2:
        bwd = flip_sequences(jnp.swapaxes(out[:, :, 1], 0, 1), lengths, num_batch_dims=1, time_major=False)
        return jnp.concatenate([fwd, bwd], -1), (jnp.concatenate([c[0], c[1]], -1), jnp.concatenate([h[0], h[1]], -1))
    return fwd, (c[0], h[0])


class InstructionEncoder(nn.Module):
    """Word embedding (token 0 = padding, masked) + LSTM or BiLSTM over the real tokens.

    Padding is assumed to be trailing (right-padded tokens). The backward direction of the BiLSTM
    starts at the last real token (``flip_sequences`` with the lengths), so extra padding changes
    nothing at real positions. Output states at padded positions are zero.

    Speed (issue 17): both directions run in ONE scan over the tokens (``lstm_scan``), and the input projections
    of all tokens are one matrix product before it, so a BiLSTM costs L sequential steps of one recurrent product
    each instead of 2 L steps of two products (forward and again in the backward pass). The parameters are those
    of ``nn.Bidirectional(nn.RNN(nn.OptimizedLSTMCell))`` (``LSTMCell.weights``), and so are the results, up to float
    rounding of the reordered sums (tests/test_models.py compares against the Flax modules).

    Returns (words [B, L, hidden], mask [B, L] bool, summary (c [B, hidden], h [B, hidden])) where the
    summary is the final forward state (and, for the BiLSTM, concatenated with the backward state at
    the first token); zeros for an empty instruction.
    """

    vocab_size: int
    embed_dim: int
    hidden: int
    bidirectional: bool = True
    dropout: float = 0.0
    dtype: Any = jnp.float32  # compute dtype: of the embeddings, products and outputs (parameters stay float32)
    unroll: int = 1  # lax.scan unroll of the recurrence (speed only)

    @nn.compact
    def __call__(self, tokens, train: bool = False):
        mask = tokens != 0
        lengths = mask.sum(-1).astype(jnp.int32)
        emb = nn.Embed(self.vocab_size, self.embed_dim, name="embed")(tokens).astype(self.dtype)
        emb = emb * mask[..., None].astype(emb.dtype)
        emb = nn.Dropout(self.dropout)(emb, deterministic=not train)
        out, (c, h) = bilstm(emb, lengths, self.hidden, self.bidirectional, self.dtype, self.unroll)
        out = out * mask[..., None].astype(out.dtype)
        nonempty = (lengths > 0)[:, None]
        c = jnp.where(nonempty, c, 0.0).astype(self.dtype)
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
    dtype: Any = jnp.float32  # compute dtype

    @nn.compact
    def __call__(self, x):
        lead, img = x.shape[:-3], x.shape[-3:]
        x = x.reshape((-1,) + img).astype(self.dtype)
        for i, (ch, st) in enumerate(zip(self.channels, self.strides)):
            x = nn.relu(nn.Conv(ch, (3, 3), strides=(st, st), padding="SAME", name=f"conv{i}", dtype=self.dtype)(x))
        if self.spatial:
            return x.reshape(lead + x.shape[1:])
        x = nn.relu(nn.Dense(self.out_dim, name="proj", dtype=self.dtype)(x.mean((1, 2))))
        return x.reshape(lead + (self.out_dim,))




class CandidateEncoder(nn.Module):
    """g(v): one-layer MLP (Dense + tanh) over raw candidate features, plus a learned STOP embedding.

    ``__call__(raw [B, K, R], mask [B, K])`` -> (G [B, K+1, dim], mask [B, K+1]) with STOP at index K
    (always valid). ``embed(raw)`` applies g alone (any leading dims).
    """

    dim: int
    dtype: Any = jnp.float32  # compute dtype

    def setup(self):
        self.proj = nn.Dense(self.dim, dtype=self.dtype)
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
    """Dot-product candidate logits [B, K+1] = G q (float32, whatever the inputs' dtype), NEG_INF where masked."""
    return masked_logits(jnp.einsum("bkd,bd->bk", cand_emb, query).astype(jnp.float32), cand_mask)


class RoomHead(nn.Module):
    """Room-classification auxiliary head: two-layer MLP -> [B, num_classes] logits."""

    hidden: int = 256
    num_classes: int = 11
    dtype: Any = jnp.float32  # compute dtype

    @nn.compact
    def __call__(self, x):
        x = nn.relu(nn.Dense(self.hidden, name="fc1", dtype=self.dtype)(x))
        return nn.Dense(self.num_classes, name="fc2", dtype=self.dtype)(x)
