"""The instruction encoder before and after issue 17, in one process: forward + backward of a batch of instructions.

    python -m experiments.benchmarks.encoder [--batch 64] [--hidden 128 512] [--repeats 20] [--json-out FILE]

``before``: Flax's ``nn.Bidirectional(nn.RNN(nn.OptimizedLSTMCell))`` (what ``layers.InstructionEncoder`` was: two
scans of L steps, each step two matrix products, and as many again in the backward pass); ``after``:
``layers.InstructionEncoder`` (one scan of L steps for both directions, the input projections one product before
it). Same parameters (the tree and the seeded values are identical). Timings alternate between the two programs
(before, after, before, ...) so that a busy machine slows both alike; reported: median ms per call of the jitted
value-and-gradient, the ratio, and the HLO op counts per call (``profile_train.hlo_counts``).
"""

from __future__ import annotations

import argparse
import sys
import time

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from experiments import profile_train
from vlnjax import cli, fileio
from vlnjax.models import layers


class FlaxEncoder(nn.Module):
    """The encoder as it was before issue 17 (the reference of tests/test_perf.py and of this benchmark)."""

    vocab_size: int
    embed_dim: int
    hidden: int
    bidirectional: bool = True

    @nn.compact
    def __call__(self, tokens):
        mask = tokens != 0
        lengths = mask.sum(-1).astype(jnp.int32)
        emb = nn.Embed(self.vocab_size, self.embed_dim, name="embed")(tokens)
        emb = emb * mask[..., None].astype(emb.dtype)
        if self.bidirectional:
            half = self.hidden // 2
            rnn = nn.Bidirectional(nn.RNN(nn.OptimizedLSTMCell(half), name="fwd"),
                                   nn.RNN(nn.OptimizedLSTMCell(half), name="bwd"), name="bilstm")
            (cf, cb), out = rnn(emb, seq_lengths=lengths, return_carry=True)
            c, h = jnp.concatenate([cf[0], cb[0]], -1), jnp.concatenate([cf[1], cb[1]], -1)
        else:
            (c, h), out = nn.RNN(nn.OptimizedLSTMCell(self.hidden), name="lstm")(
                emb, seq_lengths=lengths, return_carry=True)
        out = out * mask[..., None].astype(out.dtype)
        nonempty = (lengths > 0)[:, None]
        return out, mask, (jnp.where(nonempty, c, 0.0), jnp.where(nonempty, h, 0.0))


def tokens(batch: int, length: int, vocab: int, seed: int = 0) -> np.ndarray:
    """[batch, length] right-padded token ids with lengths drawn like R2R's (10 .. length)."""
    rng = np.random.default_rng(seed)
    tok = np.zeros((batch, length), np.int32)
    for i, n in enumerate(rng.integers(10, length + 1, batch)):
        tok[i, :n] = rng.integers(1, vocab, n)
    return tok


def _program(module, tok):
    def loss(p):
        words, _, (c, h) = module.apply(p, tok)
        return jnp.sum(words ** 2) + jnp.sum(c * h)

    return jax.jit(jax.value_and_grad(loss))


def run(batch: int, hidden: int, embed: int, length: int = 80, repeats: int = 20, vocab: int = 1000) -> dict:
    tok = tokens(batch, length, vocab)
    mods = {"before": FlaxEncoder(vocab, embed, hidden), "after": layers.InstructionEncoder(vocab, embed, hidden)}
    params = mods["after"].init(jax.random.key(0), tok)
    progs = {k: _program(m, tok) for k, m in mods.items()}
    out = {"batch": batch, "hidden": hidden, "embed": embed, "length": length, "device": str(jax.devices()[0])}
    for k, f in progs.items():
        jax.block_until_ready(f(params))  # compile
        out[f"{k}_hlo"] = {a: b for a, b in profile_train.hlo_counts(f.lower(params).compile().as_text()).items()
                           if a != "loops"}
    times = {k: [] for k in progs}
    for _ in range(repeats):
        for k, f in progs.items():
            t0 = time.perf_counter()
            jax.block_until_ready(f(params))
            times[k].append(time.perf_counter() - t0)
    for k in progs:
        out[f"{k}_ms"] = 1e3 * float(np.median(times[k]))
    out["speedup"] = out["before_ms"] / out["after_ms"]
    return out


def main(argv=None):
    ap = cli.ArgumentParser(prog="python -m experiments.benchmarks.encoder", description=__doc__,
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch", type=cli.positive_int, default=64)
    ap.add_argument("--hidden", type=cli.positive_int, nargs="+", default=[128, 512])
    ap.add_argument("--length", type=cli.positive_int, default=80)
    ap.add_argument("--repeats", type=cli.positive_int, default=20)
    ap.add_argument("--json-out", default="")
    a = ap.parse_args(argv)
    rows = []
    for h in a.hidden:
        r = run(a.batch, h, 64 if h <= 128 else 256, a.length, a.repeats)
        rows.append(r)
        b, f = r["before_hlo"], r["after_hlo"]
        print(f"encoder B={a.batch} L={a.length} hidden {h}: before {r['before_ms']:.1f} ms ({b['ops']} ops, "
              f"{b['fusions']} fusions, {b['dus']} dus), after {r['after_ms']:.1f} ms ({f['ops']} ops, "
              f"{f['fusions']} fusions, {f['dus']} dus): {r['speedup']:.2f}x  [{r['device']}]", flush=True)
    if a.json_out:
        fileio.write_json(a.json_out, rows)


if __name__ == "__main__":
    sys.exit(cli.run_main(main))
