"""Tier 1's learned detector: the training recipe for weak features (standardised inputs, weighted positives)."""

from __future__ import annotations

import jax
import numpy as np
import pytest
from conftest import make_graph_houses

from vlnjax.agents.modular import detectors as Det

F = 8


@pytest.fixture(scope="module")
def problem():
    """One 6-viewpoint house; sparse ground-truth keys; features that carry them weakly, off-centre and scaled."""
    pos = np.stack([np.arange(6.0), np.zeros(6), np.zeros(6)], 1)
    houses = make_graph_houses([(pos, [(i, i + 1) for i in range(5)])])
    rng = np.random.default_rng(0)
    lab = rng.random((1, 6, 36, Det.KEYS)) < 0.02
    proj = rng.normal(size=(Det.KEYS, F))
    feats = 5.0 + 3.0 * (0.5 * lab.astype(np.float32) @ proj + rng.normal(size=(1, 6, 36, F)))
    gt = Det.DetectionMaps(near=np.zeros((1, 6, Det.KEYS), np.float16), present=(255 * lab).astype(np.uint8),
                           room=np.zeros((1, 6, 11), np.float32))
    tables = {"ground_truth": gt, "labels_near_view": (255 * lab).astype(np.uint8)}
    return houses, feats.astype(np.float16), tables, lab


def _train(problem, **kw):
    houses, feats, tables, _ = problem
    cfg = Det.LearnedConfig(hidden=16, steps=200, batch=4, seeds=(0,), **kw)
    params, losses = Det.train_learned(feats, tables, houses, np.ones((1, 6), bool), cfg, progress=False)
    return jax.tree_util.tree_map(lambda x: x[0], params), cfg, losses


def test_standardised_features_and_weighted_positives(problem):
    houses, feats, tables, lab = problem
    p_std, cfg, losses = _train(problem, standardise=True, pos_weight=8.0)
    assert np.isfinite(losses).all() and losses.shape == (200, 1)
    x = feats.reshape(-1, F).astype(np.float64)  # the statistics of the training views, kept with the parameters
    np.testing.assert_allclose(p_std["feature_stats"]["mean"], x.mean(0), rtol=1e-4)
    np.testing.assert_allclose(p_std["feature_stats"]["std"], x.std(0), rtol=1e-4)
    got = Det.learned(p_std, feats[0], cfg).present  # = the network on the standardised features
    z = (feats[0].astype(np.float32) - x.mean(0)) / x.std(0)
    net = {k: v for k, v in p_std.items() if k != "feature_stats"}
    want = jax.nn.sigmoid(Det.ViewDetector(cfg.hidden).apply(net, z)["key"])
    np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-5, atol=1e-6)
    # weighting the positives raises what the detector says where a key is present (same data, seed and steps)
    p_one, cfg1, _ = _train(problem, standardise=True, pos_weight=1.0)
    on = lambda p, c: float(np.asarray(Det.learned(p, feats[0], c).present)[lab[0]].mean())  # noqa: E731
    assert on(p_std, cfg) > on(p_one, cfg1) + 0.05
    assert "feature_stats" not in _train(problem)[0]  # the earlier recipe (defaults) is unchanged
    assert Det.LearnedConfig.for_features("semantic") == Det.LearnedConfig()
    assert Det.LearnedConfig.for_features("cnn").standardise
