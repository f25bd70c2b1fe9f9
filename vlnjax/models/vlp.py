"""Vision-language pretraining heads on top of an agent (``vlnjax.train.pretrain_vln``).

``PretrainHeads(vocab_size, dim, heads)``:

    mlm(words [B, L, Dw], states [B, T, Ds], live [B, T]) -> logits [B, L, V]
        masked language modelling conditioned on the trajectory: each word state attends (one pre-LN
        cross-attention block) to the agent's decision states along the path, then LN -> Dense -> GELU -> Dense(V)
    itm(state [B, Ds]) -> logits [B]
        instruction-trajectory matching from the agent's final state (the state token has attended to the words at
        every step): Dense -> tanh -> Dense(1); sigmoid = P(the path is the one the instruction describes)

Single-step action prediction needs no head: it is the agent's own action logits along the replayed path.
"""

from __future__ import annotations

import flax.linen as nn
import jax.numpy as jnp

from vlnjax.models.transformer import MultiHeadAttention


class PretrainHeads(nn.Module):
    vocab_size: int
    dim: int
    heads: int = 2

    def setup(self):
        self.w_in = nn.Dense(self.dim)
        self.s_in = nn.Dense(self.dim)
        self.ln1 = nn.LayerNorm()
        self.attn = MultiHeadAttention(self.dim, self.heads)
        self.ln2 = nn.LayerNorm()
        self.fc = nn.Dense(self.dim)
        self.out = nn.Dense(self.vocab_size)
        self.itm_fc = nn.Dense(self.dim)
        self.itm_out = nn.Dense(1)

    def mlm(self, words, states, live):
        x = self.w_in(words.astype(jnp.float32))
        a, _, _ = self.attn(self.ln1(x), mask=live.astype(bool), context=self.s_in(states.astype(jnp.float32)))
        return self.out(nn.gelu(self.fc(self.ln2(x + a))))

    def itm(self, state):
        return self.itm_out(jnp.tanh(self.itm_fc(state.astype(jnp.float32))))[..., 0]

    def __call__(self, words, states, live):
        return self.mlm(words, states, live), self.itm(states[:, -1])
