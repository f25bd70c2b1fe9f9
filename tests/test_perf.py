"""Issue 17's speed work: the one-scan BiLSTM encoder and the LSTM cell against Flax's modules, the bfloat16 compute
option against float32, and the HLO op counter of experiments/profile_train.py."""

from __future__ import annotations

import chex
import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import test_models as tm

from experiments import profile_train
from experiments.benchmarks.encoder import FlaxEncoder
from vlnjax import models as M
from vlnjax.models import layers


def _float_leaves(tree):
    return [x for x in jax.tree_util.tree_leaves(tree) if jnp.issubdtype(x.dtype, jnp.floating)]


@pytest.mark.parametrize("bidirectional", [True, False])
def test_encoder_matches_flax_bilstm(bidirectional):
    rng = np.random.default_rng(0)
    tok = tm.make_tokens(rng, [9, 4, 0, 1], 9)  # a full row, a short one, an empty one, a single token
    new, ref = layers.InstructionEncoder(30, 8, 12, bidirectional), FlaxEncoder(30, 8, 12, bidirectional)
    p_new, p_ref = new.init(jax.random.key(3), tok), ref.init(jax.random.key(3), tok)
    # same parameter tree and the same seeded initial values: checkpoints and seeded runs carry over
    assert jax.tree.structure(p_new) == jax.tree.structure(p_ref)
    for a, b in zip(jax.tree.leaves(p_new), jax.tree.leaves(p_ref)):
        np.testing.assert_array_equal(a, b)

    def loss(module, p):
        return sum(jnp.sum(jnp.sin(3.0 * x)) for x in _float_leaves(module.apply(p, tok)))

    @tm.jit
    def both(p):
        return [(module.apply(p, tok), jax.grad(lambda q: loss(module, q))(p)) for module in (new, ref)]

    (out_new, g_new), (out_ref, g_ref) = jax.device_get(both(p_new))
    for a, b in zip(_float_leaves(out_new), _float_leaves(out_ref)):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
    for a, b in zip(jax.tree.leaves(g_new), jax.tree.leaves(g_ref)):
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5)
    assert np.abs(out_new[0][2]).max() == 0.0 and np.abs(out_new[2][0][2]).max() == 0.0  # the empty row


def test_lstm_cell_matches_flax_cell():
    x = jax.random.normal(jax.random.key(1), (3, 5))
    carry = (jax.random.normal(jax.random.key(2), (3, 7)), jax.random.normal(jax.random.key(3), (3, 7)))
    new, ref = layers.LSTMCell(7), nn.OptimizedLSTMCell(7)
    p_new, p_ref = new.init(jax.random.key(4), carry, x), ref.init(jax.random.key(4), carry, x)
    assert jax.tree.structure(p_new) == jax.tree.structure(p_ref)
    for a, b in zip(jax.tree.leaves(p_new), jax.tree.leaves(p_ref)):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(jax.tree.leaves(new.apply(p_new, carry, x)), jax.tree.leaves(ref.apply(p_ref, carry, x))):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-6)


BF16_CASES = ["smna", "cma_panoramic", "seq2seq_lowlevel", "vlnbert"]


@pytest.mark.parametrize("case_id", BF16_CASES)
def test_bfloat16_step_is_finite_and_close_to_float32(case_id):
    """The same parameters through a 3-step scan (every head's loss) in float32 and bfloat16: parameters and their
    gradients stay float32, logits are float32, the loss and the gradients agree to bfloat16 accuracy."""
    _, name, over = next(c for c in tm.CASES if c[0] == case_id)
    rng = np.random.default_rng(5)
    full = tm.make_obs(rng)
    tokens = tm.make_tokens(rng, [5, 7, 2], tm.L)
    m32 = M.make_model(name, **tm.TINY, **over)
    m16 = M.make_model(name, **tm.TINY, **over, dtype="bfloat16")
    params = tm.quick_params(m32, tokens, tm.only(full, m32.cfg))
    steps = [tm.only(tm.make_obs(rng), m32.cfg) for _ in range(tm.T)]
    obs_seq = jax.tree.map(lambda *xs: np.stack(xs), *steps)
    if m32.cfg.action_space == "panoramic":
        m = np.concatenate([np.asarray(obs_seq.cand_mask), np.ones((tm.T, tm.B, 1), bool)], -1)
        actions = np.stack([[rng.choice(np.flatnonzero(m[t, b])) for b in range(tm.B)] for t in range(tm.T)])
    else:
        actions = rng.integers(0, M.NUM_LOWLEVEL_ACTIONS, (tm.T, tm.B))
    rooms = rng.integers(0, 11, (tm.T, tm.B)).astype(np.int32)
    targets = rng.uniform(-1, 1, (tm.T, tm.B)).astype(np.float32)

    def run(model):
        chex.clear_trace_counter()  # rollout_loss asserts one trace of its step per model
        return jax.device_get(tm.jit(lambda p: jax.value_and_grad(tm.rollout_loss, argnums=1, has_aux=True)(
            model, p, tokens, obs_seq, actions.astype(np.int32), rooms, targets))(params))

    ((l32, o32), g32), ((l16, o16), g16) = run(m32), run(m16)
    assert o16.logits.dtype == np.float32 and all(g.dtype == np.float32 for g in jax.tree.leaves(g16))
    assert np.isfinite(l16) and all(np.isfinite(g).all() for g in jax.tree.leaves(g16))
    np.testing.assert_allclose(l16, l32, rtol=2e-2)
    np.testing.assert_allclose(o16.logits, o32.logits, atol=0.1)
    # gradients: the whole vector within 5%, every parameter's gradient pointing the same way (cosine > 0.95: a
    # bias whose gradient is a small difference of large terms, e.g. the additive attention's key bias, is the least
    # accurate in bfloat16)
    flat32, flat16 = (np.concatenate([np.ravel(x) for x in jax.tree.leaves(g)]) for g in (g32, g16))
    assert np.linalg.norm(flat16 - flat32) < 0.05 * np.linalg.norm(flat32)
    for path, a, b in zip(jax.tree_util.tree_flatten_with_path(g32)[0], jax.tree.leaves(g32), jax.tree.leaves(g16)):
        a, b = np.ravel(a), np.ravel(b)
        if np.linalg.norm(a) > 1e-6:
            cos = a @ b / (np.linalg.norm(a) * np.linalg.norm(b))
            assert cos > 0.95, f"{case_id} {jax.tree_util.keystr(path[0])}: cosine {cos:.4f}"


def test_dtype_is_validated():
    with pytest.raises(ValueError, match="dtype must be one of"):
        M.make_model("smna", **tm.TINY, dtype="float16")


def test_hlo_counts_multiply_loop_bodies_by_their_trips():
    """A scan of n steps: the counter finds one loop of n trips whose body ops recur n times in the total."""
    def program(n):
        f = lambda x: jax.lax.scan(lambda c, _: (jnp.sin(c) * 2.0 + 1.0, jnp.cos(c)), x, None, length=n)
        return profile_train.hlo_counts(jax.jit(f).lower(jnp.ones((4, 8))).compile().as_text())

    c7, c14 = program(7), program(14)
    (trip7, per7, _), = [lp for lp in c7["loops"] if lp[0] == 7]
    (trip14, per14, _), = [lp for lp in c14["loops"] if lp[0] == 14]
    assert per7 == per14 > 0
    assert c14["ops"] - c7["ops"] == 7 * per7
    assert c7["dus"] >= 7  # the stacked output is written once per step
