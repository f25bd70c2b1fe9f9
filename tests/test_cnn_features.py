"""The view CNN of ``features="cnn"``: its pretraining step (loss falls on a fixed batch, compiles once, resumes
bit for bit), the feature table (shapes, dtype, determinism, padded viewpoints zero), the weights file's checksum,
and the v1 / semantic option reproducing the feature values of before appearance v2."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import chex
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from vlnjax.env import constants as C
from vlnjax.env.perception import cnn_features as CF
from vlnjax.env.world import dataset as D
from vlnjax.env.world import house as house_lib
from vlnjax.env.perception import view_cnn
from vlnjax.train import pretrain_cnn as P

# A small network (the real one is ViewCNNConfig()), the real 64 px views.
CFG = CF.CnnConfig(channels=(4, 8), feature_dim=16, train_houses=1, heldout_houses=1, batch=4, steps=6, log_every=3,
                   checkpoint_every=3, eval_viewpoints=2, warmup=1, lr=3e-3)
DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def ph():
    return P.pretraining_houses(CFG)


@pytest.fixture(scope="module")
def houses():
    """One v2 house with only its first 3 viewpoints real (the rest act as padding) and 2 extra padded slots."""
    raw = house_lib.generate_house((5, 0, 0), appearance="v2")
    sizes = house_lib.PadSizes.of([raw])
    hs = house_lib.pad_houses([raw], dataclasses.replace(sizes, viewpoints=sizes.viewpoints + 2))
    mask = np.zeros_like(hs.vp_mask)
    mask[0, :3] = True
    return hs.replace(vp_mask=mask)


def test_pretraining_step_lowers_loss_on_a_fixed_batch_and_compiles_once(ph):
    data = P.make_data(ph, "train")
    pixels, labels = jax.jit(lambda k: P.sample_batch(CFG, data, k))(jax.random.PRNGKey(0))
    chex.assert_shape(pixels, (CFG.batch, 64, 64, 4))
    assert labels.dtype == jnp.bool_ and labels.shape == (CFG.batch, C.NUM_OBJECT_CLASSES)
    model = view_cnn.ViewCNN(CFG.model)
    params = model.init(jax.random.PRNGKey(1), pixels[:1])["params"]
    tx = optax.adam(2e-2)

    @jax.jit
    @chex.assert_max_traces(n=1)
    def update(p, s):
        loss, g = jax.value_and_grad(lambda q: P.loss_fn(model, q, pixels, labels))(p)
        u, s = tx.update(g, s, p)
        return optax.apply_updates(p, u), s, loss

    state = tx.init(params)
    losses = []
    for _ in range(15):
        params, state, loss = update(params, state)
        losses.append(float(loss))
    assert losses[-1] < 0.6 * losses[0] and losses[-1] < min(losses[:5]), losses


def test_run_is_deterministic_resumes_bit_for_bit_and_compiles_once(ph, tmp_path):
    data = P.make_data(ph, "train")
    full, _ = P.train(CFG, data, tmp_path / "a", progress=False)
    P.train(CFG, data, tmp_path / "b", progress=False, until=3)  # interrupted after step 3 (a checkpoint) ...
    resumed, _ = P.train(CFG, data, tmp_path / "b", progress=False, log=lambda m: None)  # ... and goes on
    for a, b in zip(jax.tree_util.tree_leaves(full.params), jax.tree_util.tree_leaves(resumed.params)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert int(resumed.step) == CFG.steps
    # the run's own step: one executable for the fresh states of two runs, at most one more for restored arrays
    # (jit's cache keys their placement), never one per step
    assert P.make_fns(CFG)[1]._cache_size() <= 2


def test_missing_weights_are_an_error_in_the_env_and_pretrained_once_by_the_training_layer(tmp_path):
    """The environment never trains: weights neither bundled nor cached are a FileNotFoundError naming the command;
    ``pretrain_cnn.ensure_weights`` (called by ``train.data.build_dataset``) pretrains them once into the cache."""
    with pytest.raises(FileNotFoundError, match=r"experiments\.pretrain_cnn --workdir .*cnn-" + CFG.key()):
        CF.load_params(CFG, tmp_path)
    P.ensure_weights(CFG, tmp_path, progress=False)
    params = CF.load_params(CFG, tmp_path)
    stored = CF.run_dir(CFG, tmp_path) / CF.PARAMS_FILE
    mtime = stored.stat().st_mtime_ns
    P.ensure_weights(CFG, tmp_path, progress=False)  # found: nothing retrained or rewritten
    assert stored.stat().st_mtime_ns == mtime
    assert jax.tree_util.tree_structure(params) == jax.tree_util.tree_structure(CF.load_params(CFG, tmp_path))


def test_feature_table_shapes_dtype_determinism_padding(houses, tmp_path):
    model = view_cnn.ViewCNN(CFG.model)
    params = model.init(jax.random.PRNGKey(0), jnp.zeros((1, 64, 64, 4)))["params"]
    params = jax.tree_util.tree_map(lambda x: x + 0.05 * jnp.sign(x + 1e-3), params)  # nonzero residual branches
    t = CF.compute_features(houses, params, CFG, chunk=2, progress=False)
    h, v = houses.vp_mask.shape
    chex.assert_shape(t, (h, v, C.NUM_VIEWS, CFG.feature_dim))
    assert t.dtype == np.float16
    mask = np.asarray(houses.vp_mask)
    assert (t[~mask] == 0).all() and np.abs(t[mask]).max() > 0
    chex.assert_tree_all_finite(t.astype(np.float32))
    np.testing.assert_array_equal(CF.compute_features(houses, params, CFG, chunk=3, progress=False), t)  # any chunking
    direct = np.asarray(CF.panorama_features(houses, params, np.array([0]), np.array([1]), CFG))
    np.testing.assert_allclose(direct[0], t[0, 1].astype(np.float32), rtol=2e-3, atol=2e-3)
    assert np.abs(t[0, 0, 12].astype(np.float32) - t[0, 0, 18].astype(np.float32)).max() > 0  # views differ
    other = model.init(jax.random.PRNGKey(1), jnp.zeros((1, 64, 64, 4)))["params"]
    assert not np.array_equal(CF.compute_features(houses, other, CFG, chunk=2, progress=False), t)
    # the weights file round trip: float16 values, checksum checked
    path = tmp_path / "w.msgpack"
    CF.save_params(path, params, CFG)
    back, meta = CF.read_params(path)
    assert meta["key"] == CFG.key()
    for a, b in zip(jax.tree_util.tree_leaves(back), jax.tree_util.tree_leaves(CF.to_float16(params))):
        np.testing.assert_array_equal(a, b.astype(np.float32))
    path.write_bytes(path.read_bytes()[:-1] + b"\x00")
    with pytest.raises(ValueError, match="SHA-256"):
        CF.read_params(path)


def test_visible_classes_counts_pixels():
    obj = jnp.array([[[0, 0, 1], [-1, 1, 1]]])  # [1, 2, 3]: object 0 covers 2 pixels, object 1 covers 3
    cls = jnp.array([[C.OBJECT_INDEX["sofa"], C.OBJECT_INDEX["lamp"]]])
    out = np.asarray(CF.visible_classes(obj, cls, 3))[0]
    assert out[C.OBJECT_INDEX["lamp"]] and not out[C.OBJECT_INDEX["sofa"]] and out.sum() == 1


def test_bundled_weights_match_their_checksum_and_config():
    if not CF.BUNDLED.exists():
        pytest.skip("no bundled weights")
    params, meta = CF.read_params(CF.BUNDLED)
    assert meta["key"] == CF.CnnConfig.from_dict(meta["config"]).key()
    n = sum(np.size(x) for x in jax.tree_util.tree_leaves(params))
    assert CF.BUNDLED.stat().st_size < 4 * 2 ** 20 and n > 1e5


def test_v1_semantic_reproduces_the_features_of_before():
    """The tiny config (appearance v1, semantic features) gives the feature values the code before appearance v2
    gave (tests/data/v1_tiny_features.npz, written by that code)."""
    cfg = D.get_config("tiny")
    assert (cfg.appearance, cfg.features) == ("v1", "semantic")
    ds = D.build(cfg)
    with np.load(DATA / "v1_tiny_features.npz") as z:
        assert tuple(z["shape"]) == ds.features.shape
        np.testing.assert_array_equal(ds.features[:, :1, :, :64], z["features"])
        assert float(np.abs(ds.features.astype(np.float64)).sum()) == float(z["abs_total"])


def test_linear_probes():
    from vlnjax.report import probes

    rng = np.random.default_rng(0)
    x = rng.standard_normal((600, 5)).astype(np.float32)
    y = (x[:, 0] + 0.5 * x[:, 1] > 0).astype(np.int32) + 2 * (x[:, 2] > 1.0)
    lg = probes.fit_softmax(x[:400], y[:400], x[400:], 4)
    assert (lg.argmax(1) == y[400:]).mean() > 0.9
    multi = np.stack([x[:, 0] > 0, x[:, 3] < -0.5], 1)
    ml = probes.multilabel_scores(probes.fit_sigmoid(x[:400], multi[:400], x[400:]), multi[400:])
    assert ml["mAP"] > 0.9 and ml["micro_f1"] > 0.85 and ml["labels_scored"] == 2
    # AP by hand: ranking [+, -, +] -> precisions at the positives 1 and 2/3
    assert abs(probes.average_precision(np.array([3.0, 2.0, 1.0]), np.array([1, 0, 1])) - (1 + 2 / 3) / 2) < 1e-9
