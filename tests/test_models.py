"""Model zoo: shapes, masks, padding invariance, one compile inside lax.scan, gradients, registry errors."""

from __future__ import annotations

import functools

import chex
import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import make_graph_houses

from vlnjax import models as M
from vlnjax.env import api
from vlnjax.env import constants as C
from vlnjax.env.graph_nav import GraphNavEnv
from vlnjax.env.world import types
from vlnjax.models import layers

# XLA:CPU compile time dominates these tests; these options cut it ~3x here (every comparison below is
# between outputs compiled with the same options).
FAST_COMPILE = {"xla_cpu_use_fusion_emitters": False, "xla_backend_optimization_level": 0}
jit = functools.partial(jax.jit, compiler_options=FAST_COMPILE if jax.default_backend() == "cpu" else None)

B, K, L, F, HW, T = 3, 4, 7, 12, 8, 3
TINY = dict(
    vocab_size=30, max_len=16, word_embed=8, hidden=16, img_proj=12, action_embed=6, room_hidden=8,
    cnn_channels=(4,), cnn_strides=(2,), cnn_out=8, dropout=0.0,
)
# (id, registry name, overrides)
CASES = [
    ("seq2seq", "seq2seq", {}),
    ("seq2seq_lowlevel", "seq2seq_lowlevel", {"room_head": "ht"}),
    ("follower", "follower", {}),
    ("smna", "smna", {"room_head": "img+ht"}),
    ("cma", "cma", {"depth_proj": 6}),
    ("cma_panoramic", "cma_panoramic", {"depth_proj": 6, "room_head": "img"}),
    ("follower_pixels", "follower", {"obs_mode": "pixels"}),
    ("cma_pixels", "cma", {"obs_mode": "pixels", "depth_proj": 6}),
    ("cma_panoramic_pixels", "cma_panoramic", {"obs_mode": "pixels", "depth_proj": 6}),
    ("vlnbert", "vlnbert", {"layers": 2, "text_layers": 1, "heads": 2, "progress_monitor": True, "room_head": "img+ht"}),
]
IDS = [c[0] for c in CASES]
PANORAMIC = [c[0] for c in CASES if M.model_config(c[1], **TINY, **c[2]).action_space == "panoramic"]


def make_tokens(rng, lengths, width):
    tok = np.zeros((len(lengths), width), np.int32)
    for i, n in enumerate(lengths):
        tok[i, :n] = rng.integers(1, TINY["vocab_size"], n)
    return tok


def make_obs(rng, k=K, cand_mask=None):
    f = lambda *s: rng.normal(size=s).astype(np.float32)
    u = lambda *s: (rng.uniform(size=s) * np.array([1, 1, 1, 5.0])).astype(np.float32)
    if cand_mask is None:
        cand_mask = np.ones((B, k), bool)
        cand_mask[0, k - 1] = cand_mask[1, k - 2:] = False  # row 0: 3 real, row 1: 2 real, row 2: all real
    return M.Obs(
        cand_feat=f(B, k, F), cand_angle=f(B, k, 128), cand_mask=cand_mask,
        pano_feat=f(B, 36, F), pano_angle=f(B, 36, 128), view_feat=f(B, F),
        cand_pixels=u(B, k, HW, HW, 4), pano_pixels=u(B, 36, HW, HW, 4), view_pixels=u(B, HW, HW, 4),
    )


def only(obs, cfg):
    """Keep just the fields the config says it reads (the rest None): proves required_obs is right."""
    need = set(cfg.required_obs())
    return M.Obs(**{k: (v if k in need else None) for k, v in vars(obs).items()})


def quick_params(model, tokens, obs, seed=0):
    """Parameters with the model's exact tree (from eval_shape of init), filled by numpy.

    XLA:CPU compiles each initializer's RNG separately (~0.1 s per parameter here), so the tests
    skip running flax's initializers (eval_shape still traces them); values are N(0, 1/fan_in), biases N(0, 0.01).
    """
    return fill_params(jax.eval_shape(model.init, jax.random.key(0), tokens, obs)["params"], seed)


def fill_params(shapes, seed=0):
    rng = np.random.default_rng(seed)

    def fill(s):
        scale = 1.0 / np.sqrt(np.prod(s.shape[:-1])) if len(s.shape) >= 2 else 0.1
        return (rng.normal(size=s.shape) * scale).astype(s.dtype)

    return jax.tree.map(fill, shapes)


def forward_fn(model):
    """encode, start action feature, one step (jit it once per model)."""

    def forward(params, tokens, obs):
        v = {"params": params}
        ctx, carry0 = model.apply(v, tokens, method="encode")
        paf = model.apply(v, obs, jnp.full((tokens.shape[0],), M.START), method="action_feature")
        carry, out = model.apply(v, carry0, ctx, obs, paf, method="step")
        return carry, out, ctx, carry0, paf

    return forward


@functools.lru_cache(maxsize=None)
def setup(case_id):
    _, name, over = CASES[IDS.index(case_id)]
    model = M.make_model(name, **TINY, **over)
    rng = np.random.default_rng(0)
    tokens = make_tokens(rng, [5, 7, 2], L)
    obs = only(make_obs(rng), model.cfg)
    fwd = jit(forward_fn(model))
    return model, quick_params(model, tokens, obs), tokens, obs, lambda *a: jax.device_get(fwd(*a))


@pytest.mark.parametrize("case_id", IDS)
def test_shapes_dtypes_finite(case_id):
    model, params, tokens, obs, forward = setup(case_id)
    cfg = model.cfg
    carry, out, ctx, carry0, paf = forward(params, tokens, obs)
    a = (K + 1 if cfg.action_space == "panoramic" else C.NUM_LOWLEVEL_ACTIONS)
    chex.assert_shape(out.logits, (B, a))
    chex.assert_shape(out.value, (B,))
    chex.assert_shape(out.text_attn, (B, L))
    chex.assert_type([out.logits, out.value, out.text_attn], jnp.float32)
    chex.assert_tree_all_finite(out)
    chex.assert_tree_shape_prefix(carry, (B,))
    np.testing.assert_allclose(np.asarray(out.text_attn).sum(-1), 1.0, rtol=1e-5)
    assert np.abs(out.text_attn * (tokens == 0)).max() == 0.0  # no attention on padding
    if getattr(cfg, "progress_monitor", False):
        chex.assert_shape(out.progress, (B,))
        assert bool(((out.progress >= -1) & (out.progress <= 1)).all())
    else:
        assert out.progress is None
    if cfg.room_head is None:
        assert out.room_logits is None
    else:
        chex.assert_shape(out.room_logits, (B, 11))
    chex.assert_shape(ctx.words, (B, L, cfg.hidden))
    chex.assert_shape(ctx.mask, (B, L))
    assert np.abs(ctx.words * (tokens == 0)[..., None]).max() == 0.0
    chex.assert_trees_all_equal_shapes_and_dtypes(carry0, carry)
    assert paf.ndim == 2 and paf.shape[0] == B and np.abs(paf).max() == 0.0


@pytest.mark.parametrize("case_id", PANORAMIC)
def test_masked_candidates_never_win(case_id):
    model, params, tokens, obs, forward = setup(case_id)
    mask = np.concatenate([np.asarray(obs.cand_mask), np.ones((B, 1), bool)], 1)
    for seed in range(3):  # several random parameter draws
        p = fill_params(params, seed)
        _, out, *_ = forward(p, tokens, obs)
        logits = np.asarray(out.logits)
        assert np.all(logits[~mask] == M.NEG_INF)
        assert np.all(logits[mask] > M.NEG_INF / 2)
        assert mask[np.arange(B), logits.argmax(-1)].all()
        probs = np.exp(logits - logits.max(-1, keepdims=True))
        assert np.all(probs[~mask] == 0.0)


@pytest.mark.parametrize("case_id", IDS)
def test_padding_invariance(case_id):
    """Extra instruction padding changes nothing; extra (masked, garbage) candidate slots change no real logit."""
    model, params, tokens, obs, forward = setup(case_id)
    carry, out, *_ = forward(params, tokens, obs)
    extra = 5
    tokens2 = np.pad(tokens, ((0, 0), (0, extra)))
    obs2 = obs
    pano = model.cfg.action_space == "panoramic"
    if pano:  # two extra candidate slots filled with garbage, masked out
        rng = np.random.default_rng(7)
        big = make_obs(rng, k=K + 2, cand_mask=np.concatenate([np.asarray(obs.cand_mask), np.zeros((B, 2), bool)], 1))
        big = only(big, model.cfg)
        pad_slots = lambda small, large: None if small is None else np.concatenate([small, large[:, K:]], 1)
        obs2 = obs.replace(
            cand_feat=pad_slots(obs.cand_feat, big.cand_feat),
            cand_angle=pad_slots(obs.cand_angle, big.cand_angle),
            cand_mask=big.cand_mask,
            cand_pixels=pad_slots(obs.cand_pixels, big.cand_pixels),
        )
    carry2, out2, *_ = forward(params, tokens2, obs2)
    tol = dict(rtol=1e-5, atol=1e-5)
    if pano:
        np.testing.assert_allclose(out2.logits[:, :K], out.logits[:, :K], **tol)  # real slots
        np.testing.assert_allclose(out2.logits[:, -1], out.logits[:, -1], **tol)  # STOP
        assert np.all(np.asarray(out2.logits[:, K:K + 2]) == M.NEG_INF)
    else:
        np.testing.assert_allclose(out2.logits, out.logits, **tol)
    np.testing.assert_allclose(out2.value, out.value, **tol)
    np.testing.assert_allclose(out2.text_attn[:, :L], out.text_attn, **tol)
    assert np.abs(out2.text_attn[:, L:]).max() == 0.0
    for a, b in [(out.progress, out2.progress), (out.room_logits, out2.room_logits)]:
        if a is not None:
            np.testing.assert_allclose(b, a, **tol)
    chex.assert_trees_all_close(carry2, carry, **tol)


def test_bilstm_backward_direction_ignores_padding():
    enc = M.InstructionEncoder(vocab_size=30, embed_dim=8, hidden=10, bidirectional=True)
    tok = make_tokens(np.random.default_rng(3), [4, 6, 1], 6)
    shapes = jax.eval_shape(enc.init, jax.random.key(0), tok)
    rng = np.random.default_rng(0)
    p = jax.tree.map(lambda s: (rng.normal(size=s.shape) * 0.5).astype(s.dtype), shapes)
    tok_pad = np.pad(tok, ((0, 0), (0, 9)))
    tok3 = tok.copy()
    tok3[0, 3] = tok[0, 3] % 29 + 1  # change the last real token of row 0
    (w1, _, (c1, h1)), (w2, _, (c2, h2)), (w3, *_) = jax.device_get(
        jit(lambda p: [enc.apply(p, t) for t in (tok, tok_pad, tok3)])(p)
    )
    np.testing.assert_allclose(w2[:, :6], w1, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(h2, h1, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(c2, c1, rtol=1e-5, atol=1e-6)
    assert np.abs(w2[:, 6:]).max() == 0.0
    # the backward half at the first token starts from the last real token; the forward half ignores it
    assert np.abs(w3[0, 0, 5:] - w1[0, 0, 5:]).max() > 1e-6
    np.testing.assert_allclose(w3[0, 0, :5], w1[0, 0, :5], rtol=1e-6)


def rollout_loss(model, params, tokens, obs_seq, actions, rooms, targets):
    """A 3-step teacher-forced rollout (lax.scan over steps) and a loss on every head."""
    ctx, carry = model.apply({"params": params}, tokens, method="encode")
    obs0 = jax.tree.map(lambda x: x[0], obs_seq)
    paf = model.apply({"params": params}, obs0, jnp.full((B,), M.START), method="action_feature")

    def step(c, ctx, o, paf):
        return model.apply({"params": params}, c, ctx, o, paf, method="step")

    step = chex.assert_max_traces(step, n=1)

    def body(state, x):
        c, paf = state
        o, act, room, tgt = x
        c, out = step(c, ctx, o, paf)
        loss = -jnp.take_along_axis(jax.nn.log_softmax(out.logits), act[:, None], 1).mean()
        loss += 0.1 * (out.value**2).mean()
        if out.progress is not None:
            loss += ((out.progress - tgt) ** 2).mean()
        if out.room_logits is not None:
            loss += -jnp.take_along_axis(jax.nn.log_softmax(out.room_logits), room[:, None], 1).mean()
        paf = model.apply({"params": params}, o, act, method="action_feature")
        return (c, paf), (loss, out)

    _, (losses, outs) = jax.lax.scan(body, (carry, paf), (obs_seq, actions, rooms, targets))
    return losses.sum(), outs


@pytest.mark.parametrize("case_id", IDS)
def test_scan_compiles_once_and_gradients_reach_every_parameter(case_id):
    chex.clear_trace_counter()  # the counter is per function source, shared by the parametrized cases
    model, params, tokens, _, _ = setup(case_id)
    cfg = model.cfg

    @jit
    @chex.assert_max_traces(n=1)
    def loss_and_grad(params, tokens, obs_seq, actions, rooms, targets):
        return jax.value_and_grad(rollout_loss, argnums=1, has_aux=True)(
            model, params, tokens, obs_seq, actions, rooms, targets
        )

    for seed in range(2):  # new data, same shapes: no retrace
        rng = np.random.default_rng(100 + seed)
        steps = [only(make_obs(rng), cfg) for _ in range(T)]
        obs_seq = jax.tree.map(lambda *xs: np.stack(xs), *steps)
        if cfg.action_space == "panoramic":
            # a valid candidate (or STOP) per step
            m = np.concatenate([np.asarray(obs_seq.cand_mask), np.ones((T, B, 1), bool)], -1)
            actions = np.stack([[rng.choice(np.flatnonzero(m[t, b])) for b in range(B)] for t in range(T)])
        else:
            actions = rng.integers(0, M.NUM_LOWLEVEL_ACTIONS, (T, B))
        rooms = rng.integers(0, 11, (T, B))
        targets = rng.uniform(-1, 1, (T, B)).astype(np.float32)
        (loss, outs), grads = jax.device_get(loss_and_grad(
            params, make_tokens(rng, [5, 7, 2], L), obs_seq, actions.astype(np.int32), rooms.astype(np.int32), targets
        ))
    chex.assert_shape(outs.logits, (T, B, (K + 1 if cfg.action_space == "panoramic" else C.NUM_LOWLEVEL_ACTIONS)))
    assert np.isfinite(float(loss))
    chex.assert_tree_all_finite(grads)
    flat = jax.tree_util.tree_flatten_with_path(grads)[0]
    dead = [jax.tree_util.keystr(path) for path, g in flat if np.abs(g).max() == 0.0]
    assert not dead, f"{case_id}: parameters without gradient: {dead}"
    assert jax.tree.structure(grads) == jax.tree.structure(params)


def test_dropout_train_mode():
    """Dropout through the functional wrappers: keyed, reproducible, train != eval."""
    model = M.make_model("smna", **{**TINY, "dropout": 0.3})
    rng = np.random.default_rng(0)
    full = make_obs(rng)
    tokens, obs = make_tokens(rng, [5, 7, 2], L), only(full, model.cfg)
    fns = M.functional(model)
    params = quick_params(model, tokens, obs)

    @jit
    def run(params, rng_enc, rng_step):
        ctx, carry = fns.encode(params, tokens, rng=rng_enc)
        paf = fns.start_feature(params, obs)
        _, out = fns.step(params, carry, ctx, obs, paf, rng=rng_step)
        ctx, carry = fns.encode(params, tokens)
        _, out_eval = fns.step(params, carry, ctx, obs, paf)
        return out, out_eval

    k1, k2, k3 = (jax.random.key(i) for i in (1, 2, 3))
    o1, oe = jax.device_get(run(params, k1, k2))
    o1b, _ = jax.device_get(run(params, k1, k2))
    o2, _ = jax.device_get(run(params, k1, k3))
    chex.assert_tree_all_finite((o1, o2, oe))
    chex.assert_trees_all_equal(o1, o1b)  # same key, same output
    assert np.abs(o1.logits[2] - o2.logits[2]).max() > 0  # different dropout masks
    assert np.abs(o1.logits[2] - oe.logits[2]).max() > 0  # train != eval
    assert np.all(np.asarray(o1.logits)[~np.concatenate([obs.cand_mask, np.ones((B, 1), bool)], 1)] == M.NEG_INF)


def test_observe_from_graph_env_and_action_feature():
    """Obs built from the graph env drives a model; action_feature picks the chosen candidate."""
    pos = [[0, 0, 0], [2, 0, 0], [0, 2, 0], [2, 2, 0], [4, 0, 0]]
    edges = [[0, 1], [0, 2], [1, 3], [2, 3], [1, 4]]
    houses = jax.tree.map(jnp.asarray, make_graph_houses([(pos, edges)]))
    n = 2
    ep = types.Episodes(
        house=np.zeros(n, np.int32), start=np.array([0, 1], np.int32), goal=np.array([3, 4], np.int32),
        path=np.zeros((n, 3), np.int32), path_len=np.full(n, 3, np.int32), heading=np.zeros(n, np.float32),
        distance=np.ones(n, np.float32), path_id=np.arange(n, dtype=np.int32),
    )
    feats = jnp.asarray(np.random.default_rng(0).normal(size=houses.vp_mask.shape + (36, F)), jnp.float32)
    tokens = make_tokens(np.random.default_rng(0), [4, 6], 6)
    k = houses.max_neighbours
    smna, cma = M.make_model("smna", **TINY), M.make_model("cma", **TINY)
    world = api.World(houses=houses, features=feats, room_label=jnp.zeros(houses.vp_mask.shape, jnp.int32))
    env_of = lambda model: GraphNavEnv(action_space=model.cfg.action_space, observe=model.cfg.required_obs())  # noqa
    obs_shape = jax.eval_shape(lambda ep: env_of(smna).reset(world, ep)[0], ep)
    params = quick_params(smna, tokens, obs_shape)
    forward = forward_fn(smna)

    @jit
    def run(params, ep):
        obs, obs_cma = env_of(smna).reset(world, ep)[0], env_of(cma).reset(world, ep)[0]
        _, out, *_ = forward(params, tokens, obs)
        feat = lambda a: smna.apply({"params": params}, obs, jnp.asarray(a, jnp.int32), method="action_feature")
        onehot = cma.apply({}, obs_cma, jnp.array([2, M.START]), method="action_feature")
        return obs, obs_cma, out, feat([1, 0]), feat([k, M.START]), onehot

    obs, obs_cma, out, chosen, stop_start, onehot = jax.device_get(run(params, ep))
    for o, model in [(obs, smna), (obs_cma, cma)]:
        always = {"node", "pose", "t", "action_mask", "cand_node"}  # the env always fills these
        assert {f for f, v in vars(o).items() if v is not None} - always == set(model.cfg.required_obs())
    chex.assert_tree_all_finite(out)
    chex.assert_shape(out.logits, (n, k + 1))
    # panoramic: the chosen candidate's [feature, angle]; zeros for STOP / start
    np.testing.assert_allclose(chosen[0], np.concatenate([obs.cand_feat[0, 1], obs.cand_angle[0, 1]]))
    np.testing.assert_allclose(chosen[1], np.concatenate([obs.cand_feat[1, 0], obs.cand_angle[1, 0]]))
    assert np.abs(stop_start).max() == 0.0
    # low-level: one-hot of the action, zeros for start
    np.testing.assert_array_equal(onehot, np.array([[0, 0, 1, 0, 0, 0], [0] * 6], np.float32))


def test_attention_kinds_and_masks():
    rng = np.random.default_rng(0)
    q = jnp.asarray(rng.normal(size=(2, 6)), jnp.float32)
    keys = jnp.asarray(rng.normal(size=(2, 5, 6)), jnp.float32)
    vals = jnp.asarray(rng.normal(size=(2, 5, 3)), jnp.float32)
    mask = jnp.array([[1, 1, 0, 1, 0], [1, 0, 0, 0, 0]], bool)
    for kind in layers.ATTENTION_KINDS:
        att = M.Attention(kind, 6)
        shapes = jax.eval_shape(att.init, jax.random.key(0), q, keys, vals, mask)
        p = jax.tree.map(lambda s: jnp.asarray(rng.normal(size=s.shape), s.dtype), shapes)
        ctx, alpha = att.apply(p, q, keys, vals, mask)
        chex.assert_shape([ctx, alpha], [(2, 3), (2, 5)])
        np.testing.assert_allclose(alpha.sum(-1), 1.0, rtol=1e-6)
        assert float(jnp.abs(alpha * ~mask).max()) == 0.0
        np.testing.assert_allclose(ctx[1], vals[1, 0], rtol=1e-6)  # one real key: all weight on it
        if kind == "additive":  # e_j = v^T tanh(W1 q + W2 k_j)
            w = p["params"]
            pre = (q @ w["w_query"]["kernel"])[:, None] + keys @ w["w_key"]["kernel"] + w["w_key"]["bias"]
            e = jnp.tanh(pre) @ w["w_score"]["kernel"]
            ref = jax.nn.softmax(jnp.where(mask, e[..., 0], -jnp.inf))
            np.testing.assert_allclose(alpha, ref, rtol=1e-5, atol=1e-7)
    with pytest.raises(ValueError, match="dot attention"):
        jax.eval_shape(M.Attention("dot", 6).init, jax.random.key(0), q, keys[..., :4], vals, mask)


def test_registry_and_config_errors():
    for name in M.MODEL_NAMES:
        assert isinstance(M.make_model(name), nn.Module)
    with pytest.raises(ValueError, match="'transformer'"):
        M.make_model("transformer")
    with pytest.raises(ValueError, match="follower.*lowlevel|lowlevel.*follower"):
        M.make_model("follower", action_space="lowlevel")
    with pytest.raises(ValueError, match="lowlevel"):
        M.make_model("smna", action_space="lowlevel")
    with pytest.raises(ValueError, match="seq2seq_lowlevel"):
        M.make_model("seq2seq", M.Seq2SeqConfig(action_space="lowlevel"))
    with pytest.raises(ValueError, match="'cnn'"):
        M.make_model("smna", room_head="cnn")
    with pytest.raises(ValueError, match="'rgb'"):
        M.make_model("cma", obs_mode="rgb")
    with pytest.raises(ValueError, match="'softmax'"):
        M.make_model("seq2seq", attention="softmax")
    with pytest.raises(ValueError, match="hiden"):
        M.make_model("cma", hiden=3)
    with pytest.raises(ValueError, match="SMNAConfig"):
        M.make_model("smna", M.CMAConfig())
    with pytest.raises(ValueError, match="hidden must be even"):
        M.make_model("smna", hidden=7)
    # a plain AgentConfig keeps model-specific defaults and fixed fields
    cfg = M.model_config("cma", M.AgentConfig(hidden=32))
    assert cfg.hidden == 32 and cfg.action_space == "lowlevel" and cfg.attention == "general"
    # missing observation fields and over-long instructions: clear errors at trace time
    model = M.make_model("follower", **TINY)
    rng = np.random.default_rng(0)
    tokens, obs = make_tokens(rng, [3, 3, 3], 4), make_obs(rng)
    with pytest.raises(ValueError, match="obs.pano_feat"):
        jax.eval_shape(model.init, jax.random.key(0), tokens, obs.replace(pano_feat=None))
    with pytest.raises(ValueError, match="max_len"):
        jax.eval_shape(model.init, jax.random.key(0), jnp.ones((B, TINY["max_len"] + 1), jnp.int32), obs)
