"""Tests of the view-feature table (vlnjax.env.features): shapes, determinism, what the descriptor
records, and the pixels helper."""

from __future__ import annotations

import dataclasses
import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from render_scenes import scene, scene_stack

from tests.reference import render_ref
from vlnjax.env import constants as C
from vlnjax.env.perception import features as F
from vlnjax.env.perception import render as R
from vlnjax.env.world import house as house_lib

CFG = F.FeatureConfig(dim=64, resolution=8, hidden=64, chunk=16)
QUIET = dataclasses.replace(CFG, noise=0.0, house_noise=0.0)


@pytest.fixture(scope="module")
def houses():
    """Two copies of the same generated house (identical scenes under different house indices)."""
    raw = house_lib.generate_house((11, 0, 0))
    return house_lib.pad_houses([raw, raw])


@pytest.fixture(scope="module")
def table(houses):
    return F.compute_features(houses, CFG, progress=False)


@pytest.fixture(scope="module")
def quiet_table(houses):
    return F.compute_features(houses, QUIET, progress=False)


def test_shape_dtype_finite(houses, table):
    h, v = houses.vp_mask.shape
    chex.assert_shape(table, (h, v, C.NUM_VIEWS, CFG.dim))
    assert table.dtype == np.float16
    chex.assert_tree_all_finite(table.astype(np.float32))
    mask = np.asarray(houses.vp_mask)
    assert (table[~mask] == 0).all()  # padded viewpoints
    assert np.abs(table[mask]).max() > 0
    rms = np.sqrt((table[mask].astype(np.float32) ** 2).mean(-1))
    assert 0.9 < rms.mean() < 1.2  # unit-RMS encoder output plus a little noise


def test_deterministic_for_a_seed(houses, table):
    again = F.compute_features(houses, CFG, progress=False)
    np.testing.assert_array_equal(again, table)
    direct = np.asarray(F.panorama_features(houses, np.array([1, 1]), np.array([2, 5]), CFG))  # any batching
    np.testing.assert_allclose(direct, table[1, [2, 5]].astype(np.float32), atol=2e-3)
    other = F.compute_features(houses, dataclasses.replace(CFG, seed=1), progress=False)
    assert np.abs(other.astype(np.float32) - table.astype(np.float32)).max() > 0.1


def test_identical_scenes_close_without_noise(houses, table, quiet_table):
    m = np.asarray(houses.vp_mask[0])
    np.testing.assert_array_equal(quiet_table[0][m], quiet_table[1][m])  # same scene, other house index
    noisy = table.astype(np.float32)
    d = np.abs(noisy[0][m] - noisy[1][m]).mean()
    assert 0.01 < d < 0.5  # per-house noise makes them differ, but only a little


def test_views_that_see_different_things_differ(houses, quiet_table):
    t = quiet_table[0][np.asarray(houses.vp_mask[0])].astype(np.float32)  # [V, 36, F]
    n = t / np.linalg.norm(t, axis=-1, keepdims=True)
    cos_opposite = (n[:, 12] * n[:, 18]).sum(-1)  # level views looking opposite ways
    cos_down_up = (n[:, 0] * n[:, 24]).sum(-1)  # floor vs ceiling
    assert np.median(cos_opposite) < 0.98 and np.median(cos_down_up) < 0.9
    assert (np.abs(t[:, 12] - t[:, 18]).max(-1) > 0.05).mean() > 0.9


def test_descriptor_records_object_class_and_colour():
    cls, col = C.OBJECT_INDEX["sofa"], C.COLOUR_INDEX["blue"]
    room = [(0.0, 0.0, 10.0, 10.0, "living room")]
    stack = scene_stack([scene(room), scene(room, objects=[(5.0, 6.0, 0.8, 0.0, 0.9, "sofa", "blue")])])
    pose = np.array([[5.0, 2.0, 1.5, 0.0, 0.0]] * 2, np.float32)
    d = np.asarray(F.view_descriptors(stack, jnp.asarray([0, 1]), jnp.asarray(pose), QUIET))
    chex.assert_shape(d, (2, F.DESCRIPTOR_DIM))
    lay = F.descriptor_layout()
    k = F.obj_entry(cls, col)
    assert d[0, k] == 0 and d[1, k] > 0.02
    others = np.ones(F.DESCRIPTOR_DIM, bool)
    others[k] = False
    obj_part = np.zeros(F.DESCRIPTOR_DIM, bool)
    obj_part[lay["obj"]] = True
    assert (d[:, obj_part & others] == 0).all()  # no other (class, colour) entry
    assert d[1, lay["obj_class"].start + cls] == pytest.approx(d[1, k])
    assert d[1, lay["obj_colour"].start + col] == pytest.approx(d[1, k])
    # shares: objects + walls + floors + ceilings + sky cover the view; the histogram sums to 1
    total = d[:, lay["obj"]].sum(-1) + d[:, lay["wall"]].sum(-1) + d[:, lay["floor"]].sum(-1) + d[:, lay["ceiling"]].sum(-1) + d[:, lay["sky"]].sum(-1)
    np.testing.assert_allclose(total, 1.0, rtol=1e-5)
    np.testing.assert_allclose(d[:, lay["depth"]][:, 2:].sum(-1), 1.0, rtol=1e-5)
    lr = C.ROOM_INDEX["living room"]
    floor_share = d[:, lay["floor"].start + lr]
    assert floor_share[0] > floor_share[1] > 0  # the sofa hides some floor
    f = np.asarray(F.encode(F.encoder_params(QUIET), jnp.asarray(d)))
    assert np.abs(f[0] - f[1]).max() > 0.05  # and the feature sees it


def test_pixels_helper(houses):
    cfg = R.RenderConfig(height=6, width=8)
    hi, node, view = jnp.asarray([0, 1]), jnp.asarray([0, 3]), jnp.asarray([12, 29])
    px = np.asarray(F.pixels(houses, hi, node, view, cfg))
    chex.assert_shape(px, (2, 6, 8, 4))
    chex.assert_tree_all_finite(px)
    pose = np.asarray(F.view_pose(houses, hi, node, view))
    np.testing.assert_allclose(pose[1, 3:], [math.radians(150), math.radians(30)], atol=1e-6)
    for b in range(2):
        ref = render_ref.render_reference(jax.tree_util.tree_map(lambda x: x[int(hi[b])], houses), pose[b], cfg)
        np.testing.assert_allclose(px[b, ..., :3], ref.rgb, atol=1e-5)
        np.testing.assert_allclose(px[b, ..., 3], ref.depth, rtol=1e-4)


def test_config_validation():
    with pytest.raises(ValueError):
        F.FeatureConfig(dim=0)
    with pytest.raises(ValueError):
        F.FeatureConfig(resolution=0)
    with pytest.raises(ValueError):
        F.FeatureConfig(dtype="int8")
    hash(F.FeatureConfig())  # usable as a static jit argument / cache key part
    assert dataclasses.asdict(F.FeatureConfig())["dim"] == 512
