"""Tests of the jitted raycaster (vlnjax.env.render) against hand-made scenes, analytic geometry and the
plain NumPy reference raycaster (vlnjax.env.render_ref).

Every jitted call goes through ``_render`` with a fixed batch size, so each (house shapes, config) pair
compiles once.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from render_scenes import scene, scene_stack

from tests.reference import render_ref
from vlnjax.env import constants as C
from vlnjax.env.perception import render as R
from vlnjax.env.world import house as house_lib

BATCH = 16
CFG = R.RenderConfig(height=9, width=9)  # odd: the centre pixel looks along the optical axis (method "auto")
ROOM = C.ROOM_INDEX["bedroom"]
RED, BLUE, GREEN = (C.COLOUR_INDEX[c] for c in ("red", "blue", "green"))


def _render(houses, idx, poses, cfg=CFG):
    """render_batch padded to BATCH poses (one compile per houses shape and cfg); NumPy View."""
    poses = np.asarray(poses, np.float32).reshape(-1, 5)
    idx = np.broadcast_to(np.asarray(idx, np.int32), (len(poses),))
    n = len(poses)
    assert n <= BATCH
    pp = np.concatenate([poses, np.repeat(poses[:1], BATCH - n, 0)])
    ii = np.concatenate([idx, np.repeat(idx[:1], BATCH - n)])
    out = R.render_batch(R.scene_of(houses), jnp.asarray(ii), jnp.asarray(pp), cfg)
    return jax.tree_util.tree_map(lambda x: np.asarray(x)[:n], out)


@pytest.fixture(scope="module")
def scenes():
    """0: empty 10x10 bedroom. 1: bedroom with a red object ahead. 2: occlusion (blue near, green far).
    3: bedroom with a floating painting on the far wall. 4: two rooms joined by a door (bedroom | kitchen).
    5: outdoors."""
    room = [(0.0, 0.0, 10.0, 10.0, "bedroom")]
    s = [
        scene(room),
        scene(room, objects=[(5.0, 5.0, 0.5, 0.5, 1.2, "table", "red")]),
        scene(room, objects=[(5.0, 4.0, 0.3, 0.0, 1.0, "chair", "blue"), (5.0, 7.0, 0.8, 0.0, 2.0, "sofa", "green")]),
        scene(room, objects=[(5.0, 9.8, 0.4, 1.2, 1.9, "painting", "yellow")]),
        scene([(0.0, 0.0, 5.0, 10.0, "bedroom"), (5.0, 0.0, 10.0, 10.0, "kitchen")], doors=[((5.0, 5.0), (0, 1))]),
        scene([(0.0, 0.0, 10.0, 10.0, "outdoors")]),
    ]
    return scene_stack(s)


@pytest.fixture(scope="module")
def generated():
    """One procedurally generated house (no dataset build needed)."""
    return house_lib.pad_houses([house_lib.generate_house((7, 0, 0))])


def _pose(x, y, z=1.5, heading=0.0, elev=0.0):
    return np.array([x, y, z, heading, elev], np.float32)


def _pixel_dirs(cfg, heading, elev):
    """World ray directions d = f + x r + y u for every pixel: [h, w, 3] (unit forward component)."""
    xs, ys = R.pixel_grid(cfg)
    h = np.array([math.sin(heading), math.cos(heading), 0.0])
    r = np.array([math.cos(heading), -math.sin(heading), 0.0])
    z = np.array([0.0, 0.0, 1.0])
    f = math.cos(elev) * h + math.sin(elev) * z
    u = -math.sin(elev) * h + math.cos(elev) * z
    return f + xs[None, :, None] * r + ys[:, None, None] * u


# ----------------------------------------------------------------------------- config / validation


def test_config_validation():
    with pytest.raises(ValueError, match="zero-size"):
        R.RenderConfig(height=0, width=8)
    with pytest.raises(ValueError, match="zero-size"):
        R.RenderConfig(height=8, width=0)
    with pytest.raises(ValueError):
        R.RenderConfig(vfov_deg=0.0)
    assert abs(R.RenderConfig(32, 32).hfov_deg - 60.0) < 1e-9
    assert R.RenderConfig(24, 32).hfov_deg > 60.0


def test_invalid_poses(scenes):
    s = R.scene_of(scenes)
    with pytest.raises(ValueError, match="outside every room"):
        R.render(s, 0, _pose(12.0, 5.0), CFG)  # x beyond the room
    with pytest.raises(ValueError, match="outside every room"):
        R.render(s, 0, _pose(5.0, 5.0, z=3.0), CFG)  # above the ceiling
    with pytest.raises(ValueError, match="outside every room"):
        R.render(s, [0, 0], [_pose(5, 5), _pose(5, 5, elev=1.2)], CFG)  # top rows would pass vertical
    with pytest.raises(ValueError, match="house index"):
        R.render(s, 9, _pose(5.0, 5.0), CFG)
    one = jax.tree_util.tree_map(lambda x: jnp.asarray(x[0]), s)
    valid = jax.jit(jax.vmap(lambda p: R.pose_valid(one, p, CFG)))(
        jnp.asarray(np.stack([_pose(5, 5), _pose(-1, 5), _pose(5, 5, z=0.0), _pose(5, 5, elev=-0.5)]))
    )
    assert np.asarray(valid).tolist() == [True, False, False, True]
    v = R.render(s, 0, _pose(5.0, 5.0), CFG)  # host wrapper, single pose
    assert v.rgb.shape == (9, 9, 3) and v.depth.shape == (9, 9)


# ----------------------------------------------------------------------------- analytic geometry


def test_wall_depth_known_distance(scenes):
    # Camera at y=2 looking -y: the inset wall face is at y = 0.05, a fronto-parallel plane, so every
    # wall pixel has z-depth 1.95. Looking +x from (5, 5): face at x = 9.95, z-depth 4.95.
    v = _render(scenes, 0, [_pose(5, 2, heading=math.pi), _pose(5, 5, heading=math.pi / 2)])
    for k, d in enumerate([2.0 - house_lib.WALL_HALF, 5.0 - house_lib.WALL_HALF]):
        wall = v.kind[k] == R.WALL
        assert wall[3:6].all()  # the middle rows are all wall (higher ones reach the ceiling at 4.95 m)
        np.testing.assert_allclose(v.depth[k][wall], d, rtol=1e-5)
        assert (v.room[k][wall] == ROOM).all()
        np.testing.assert_allclose(v.rgb[k][wall].max(-1), np.max(C.ROOM_RGB[ROOM]) * np.array([1.0, R.WALL_SHADE_X])[k], rtol=1e-5)
    assert (v.obj == -1).all()


def test_floor_depth_known_elevation(scenes):
    e = -math.radians(30)
    v = _render(scenes, 0, [_pose(5, 5, heading=0.3, elev=e)])
    assert v.kind[0, 4, 4] == R.FLOOR
    np.testing.assert_allclose(v.depth[0, 4, 4], 1.5 / math.sin(math.radians(30)), rtol=1e-5)  # centre: z-depth = range
    _, ys = R.pixel_grid(CFG)
    vz = math.sin(e) + ys * math.cos(e)
    floor = v.kind[0] == R.FLOOR
    assert floor[4:].all()  # lower half sees floor
    expect = np.broadcast_to((-1.5 / vz)[:, None], (9, 9))
    np.testing.assert_allclose(v.depth[0][floor], expect[floor], rtol=1e-5)
    assert (v.room[0][floor] == ROOM).all()
    np.testing.assert_allclose(v.rgb[0][floor], np.broadcast_to(np.array(C.ROOM_RGB[ROOM]) * R.FLOOR_SHADE, (floor.sum(), 3)), rtol=1e-5)
    # looking up: ceiling
    up = _render(scenes, 0, [_pose(5, 5, elev=-e)])
    assert up.kind[0, 4, 4] == R.CEILING
    np.testing.assert_allclose(up.depth[0, 4, 4], (C.CEILING_HEIGHT - 1.5) / math.sin(math.radians(30)), rtol=1e-5)


def _cylinder_mask(cfg, cam, heading, obj):
    """Analytic hit mask and z-depth of one cylinder for a level camera (side or caps)."""
    ox, oy, rad, z0, z1 = obj
    d = _pixel_dirs(cfg, heading, 0.0)
    q = np.array([ox - cam[0], oy - cam[1]])
    a = d[..., 0] ** 2 + d[..., 1] ** 2
    b = d[..., 0] * q[0] + d[..., 1] * q[1]
    c = q @ q - rad * rad
    disc = b * b - a * c
    lam = np.where(disc >= 0, (b - np.sqrt(np.maximum(disc, 0))) / a, np.inf)
    z = cam[2] + np.where(np.isfinite(lam), lam, 0.0) * d[..., 2]
    side = np.isfinite(lam) & (z >= z0) & (z <= z1)
    cap = np.zeros_like(side)
    lam_cap = np.full(side.shape, np.inf)
    for zc in (z0, z1):
        with np.errstate(divide="ignore", invalid="ignore"):
            lc = (zc - cam[2]) / d[..., 2]
            px, py = cam[0] + lc * d[..., 0], cam[1] + lc * d[..., 1]
        inside = (lc > 0) & ((px - ox) ** 2 + (py - oy) ** 2 <= rad * rad)
        lam_cap = np.where(inside & (lc < lam_cap), lc, lam_cap)
        cap |= inside
    return side | cap, np.where(side, lam, lam_cap)


def test_coloured_object_in_right_pixels(scenes):
    cam = (5.0, 2.0, 1.5)
    cfg = CFG
    v = _render(scenes, 1, [_pose(*cam)])
    mask, lam = _cylinder_mask(cfg, cam, 0.0, (5.0, 5.0, 0.5, 0.5, 1.2))
    assert 3 <= mask.sum() < mask.size / 2
    got = v.kind[0] == R.OBJECT
    np.testing.assert_array_equal(got, mask)
    assert (v.obj[0][got] == 0).all() and (v.obj[0][~got] == -1).all()
    np.testing.assert_allclose(v.depth[0][got], lam[got], rtol=1e-5)
    red = np.array(C.COLOUR_RGB[RED])
    assert all(np.allclose(p, red) or np.allclose(p, red * R.CAP_SHADE) for p in v.rgb[0][got])
    # the object floats (z0 = 0.5): directly below it in its columns the far wall / floor show
    cols = np.nonzero(got.any(0))[0]
    below = v.kind[0][-1, cols]
    assert set(below.tolist()) <= {R.WALL, R.FLOOR}


def test_occlusion_by_nearer_object(scenes):
    cam = (5.0, 2.0, 1.5)
    v = _render(scenes, 2, [_pose(*cam)])
    near_mask, near_lam = _cylinder_mask(CFG, cam, 0.0, (5.0, 4.0, 0.3, 0.0, 1.0))
    far_mask, far_lam = _cylinder_mask(CFG, cam, 0.0, (5.0, 7.0, 0.8, 0.0, 2.0))
    assert (near_mask & far_mask).any() and (far_mask & ~near_mask).any()
    np.testing.assert_array_equal(v.obj[0][near_mask], 0)  # the nearer (blue) hides the farther
    np.testing.assert_array_equal(v.obj[0][far_mask & ~near_mask], 1)  # seen above the near one
    np.testing.assert_array_equal(v.kind[0] == R.OBJECT, near_mask | far_mask)
    assert np.allclose(v.rgb[0, 8, 4], C.COLOUR_RGB[BLUE]) or np.allclose(v.rgb[0, 8, 4], np.array(C.COLOUR_RGB[BLUE]) * R.CAP_SHADE)
    assert far_mask[4, 4] and not near_mask[4, 4]  # the centre ray passes over the near one
    assert np.allclose(v.rgb[0, 4, 4], C.COLOUR_RGB[GREEN])
    assert v.depth[0, 8, 4] < v.depth[0, 4, 4]


def test_painting_shows_wall_beneath(scenes):
    v = _render(scenes, 3, [_pose(5.0, 6.0)])
    col = v.kind[0][:, 4]
    assert R.OBJECT in col.tolist()  # the painting at the centre column
    rows = np.nonzero(col == R.OBJECT)[0]
    assert col[rows.max() + 1] == R.WALL  # wall beneath the painting (z0 = 1.2 above the floor)


def test_door_sees_through(scenes):
    # From the bedroom looking +x through the door at (5, 5): the kitchen's far wall (x = 9.95) is visible.
    v = _render(scenes, 4, [_pose(2.0, 5.0, heading=math.pi / 2)])
    centre = v.kind[0, 4, 4], v.room[0, 4, 4], v.depth[0, 4, 4]
    assert centre[0] == R.WALL and centre[1] == C.ROOM_INDEX["kitchen"]
    np.testing.assert_allclose(centre[2], 9.95 - 2.0, rtol=1e-5)
    assert (v.room[0][v.kind[0] == R.WALL] == ROOM).any()  # the bedroom wall around the door
    # floor seen through the door belongs to the kitchen
    fl = (v.kind[0] == R.FLOOR) & (v.room[0] == C.ROOM_INDEX["kitchen"])
    assert fl.any()


def test_outdoors_sky(scenes):
    v = _render(scenes, 5, [_pose(5, 5, elev=math.radians(30))])
    assert v.kind[0, 0, 4] == R.SKY and v.depth[0, 0, 4] == CFG.far
    assert np.allclose(v.rgb[0, 0, 4], R.SKY_RGB)


# ----------------------------------------------------------------------------- consistency


def test_headings_agree_where_rays_match(generated):
    """A pixel of view A and the centre pixel of a view B aimed along that pixel's ray see the same thing
    (kind, object, room, colour, and range = z-depth * |d|), at random headings and elevations."""
    rng = np.random.default_rng(3)
    hs = generated
    vps = np.nonzero(hs.vp_mask[0])[0]
    poses_a, poses_b, pix = [], [], []
    for n in range(BATCH // 2):
        p = hs.vp_pos[0, rng.choice(vps)]
        head = 0.0 if n == 0 else rng.uniform(0, 2 * math.pi)
        elev = 0.0 if n == 0 else rng.uniform(-0.5, 0.5)
        d = _pixel_dirs(CFG, head, elev)
        i, j = (4, 7) if n == 0 else (int(rng.integers(9)), int(rng.integers(9)))
        dd = d[i, j]
        hb = math.atan2(dd[0], dd[1])
        eb = math.atan2(dd[2], math.hypot(dd[0], dd[1]))
        poses_a.append(_pose(*p, heading=head, elev=elev))
        poses_b.append(_pose(*p, heading=hb, elev=eb))
        pix.append((i, j, float(np.linalg.norm(dd))))
    va = _render(hs, 0, poses_a)
    vb = _render(hs, 0, poses_b)
    for n, (i, j, norm) in enumerate(pix):
        assert va.kind[n, i, j] == vb.kind[n, 4, 4]
        assert va.obj[n, i, j] == vb.obj[n, 4, 4]
        assert va.room[n, i, j] == vb.room[n, 4, 4]
        np.testing.assert_allclose(va.rgb[n, i, j], vb.rgb[n, 4, 4], atol=1e-5)
        if va.kind[n, i, j] != R.SKY:
            np.testing.assert_allclose(va.depth[n, i, j] * norm, vb.depth[n, 4, 4], rtol=1e-4)


def test_level_views_30_degrees_apart_overlap(generated):
    """Level views at heading h and h + 30 deg overlap. With width 9 and tan(hfov/2) = 9/8 tan 30, A's last
    column looks exactly 30 deg right, along B's optical axis; B rendered with its rows scaled by cos 30
    (a smaller vertical FOV) has a centre column whose every ray matches that column's."""
    t30 = math.tan(math.radians(30.0))
    ty = t30 * 9 / 8
    cfg_a = R.RenderConfig(height=9, width=9, vfov_deg=math.degrees(2 * math.atan(ty)))
    cfg_b = R.RenderConfig(height=9, width=9, vfov_deg=math.degrees(2 * math.atan(ty * math.cos(math.radians(30)))))
    xs, _ = R.pixel_grid(cfg_a)
    assert abs(xs[8] - t30) < 1e-6
    hs = generated
    vps = np.nonzero(hs.vp_mask[0])[0][:8]
    pa = [_pose(*hs.vp_pos[0, v], heading=0.3 + 0.7 * k) for k, v in enumerate(vps)]
    pb = [p + np.array([0, 0, 0, math.radians(30), 0], np.float32) for p in pa]
    va, vb = _render(hs, 0, pa, cfg_a), _render(hs, 0, pb, cfg_b)
    np.testing.assert_array_equal(va.kind[:, :, 8], vb.kind[:, :, 4])
    np.testing.assert_array_equal(va.obj[:, :, 8], vb.obj[:, :, 4])
    np.testing.assert_array_equal(va.room[:, :, 8], vb.room[:, :, 4])
    np.testing.assert_allclose(va.rgb[:, :, 8], vb.rgb[:, :, 4], atol=1e-5)
    seen = va.kind[:, :, 8] != R.SKY
    np.testing.assert_allclose((va.depth[:, :, 8] / math.cos(math.radians(30)))[seen], vb.depth[:, :, 4][seen], rtol=1e-4)
    # and the two views share more than that column: A's right half and B's left half see the same surfaces
    assert (va.kind[:, :, 5:] == R.WALL).any() and (vb.kind[:, :, :4] == R.WALL).any()


def _random_poses(hs, rng, n):
    one = jax.tree_util.tree_map(lambda x: x[0], hs)
    vps = np.nonzero(hs.vp_mask[0])[0]
    out = []
    while len(out) < n:
        p = hs.vp_pos[0, rng.choice(vps)] + np.r_[rng.uniform(-1, 1, 2), rng.uniform(-1.2, 0.9)]
        pose = np.r_[p, rng.uniform(0, 2 * math.pi), rng.uniform(-0.8, 0.8)].astype(np.float32)
        if bool(R.pose_valid(one, pose, CFG)):
            out.append(pose)
    return np.array(out)


def _compare(a, b):
    bad = (a.kind != b.kind) | (a.obj != b.obj) | (a.room != b.room)
    bad |= np.abs(a.depth - b.depth) > 1e-3 * np.maximum(1.0, b.depth)
    bad |= np.abs(a.rgb - b.rgb).max(-1) > 1e-4
    return bad


@pytest.mark.parametrize("method", ["cells", "brute", "scan"])
def test_matches_numpy_reference(generated, method):
    cfg = R.RenderConfig(height=9, width=9, method=method)
    rng = np.random.default_rng(0)
    hs = generated
    one = jax.tree_util.tree_map(lambda x: x[0], hs)
    poses = _random_poses(hs, rng, BATCH)
    v = _render(hs, 0, poses, cfg)
    if method == "cells":
        stats = jax.jit(jax.vmap(lambda p: R.render_stats(R.scene_of(one), p, cfg)))(jnp.asarray(poses))
        assert int(stats["unresolved"].max()) == 0
    bad = 0
    for n in range(len(poses)):
        ref = render_ref.render_reference(one, poses[n], cfg)
        bad += _compare(jax.tree_util.tree_map(lambda x: x[n], v), ref).sum()
    assert bad == 0, f"{bad} of {v.kind.size} pixels differ from the reference"


@pytest.mark.parametrize("method", ["cells", "scan"])
def test_v2_appearance_matches_numpy_reference(method):
    """Appearance v2 (colours per room instance, striped / panelled walls, plank / tile floors) against the
    reference's own pattern code; "scan" is brute force as running minima."""
    hs = house_lib.pad_houses([house_lib.generate_house((7, 0, 1), appearance="v2")])
    assert set(np.asarray(hs.room_wall_pattern[0])[np.asarray(hs.room_mask[0])]) != {0}
    cfg = R.RenderConfig(height=12, width=12, method=method)
    one = jax.tree_util.tree_map(lambda x: x[0], hs)
    poses = _random_poses(hs, np.random.default_rng(2), BATCH)
    v = _render(hs, 0, poses, cfg)
    bad = 0
    for n in range(len(poses)):
        ref = render_ref.render_reference(one, poses[n], cfg)
        bad += _compare(jax.tree_util.tree_map(lambda x: x[n], v), ref).sum()
    assert bad == 0, f"{bad} of {v.kind.size} pixels differ from the reference"
    assert len(np.unique(v.rgb[v.kind == R.WALL].round(3), axis=0)) > 4  # several colours and pattern shades


def test_fallback_exact_with_one_candidate(generated):
    """With one candidate per cell most cells overflow; pixels the cell pass cannot prove are redone
    against everything, so views whose unproven pixels fit the budget still match the reference."""
    cfg = R.RenderConfig(height=9, width=9, wall_candidates=1, object_candidates=1, method="cells")
    rng = np.random.default_rng(1)
    hs = generated
    one = jax.tree_util.tree_map(lambda x: x[0], hs)
    poses = _random_poses(hs, rng, BATCH)
    v = _render(hs, 0, poses, cfg)
    stats = jax.jit(jax.vmap(lambda p: R.render_stats(R.scene_of(one), p, cfg)))(jnp.asarray(poses))
    assert int(stats["unproven"].sum()) > 0  # the fallback did work
    checked = 0
    for n in np.nonzero(np.asarray(stats["unresolved"]) == 0)[0][:6]:
        ref = render_ref.render_reference(one, poses[n], cfg)
        assert _compare(jax.tree_util.tree_map(lambda x: x[n], v), ref).sum() == 0
        checked += 1
    assert checked >= 3


def test_panorama_and_batches(scenes):
    s = R.scene_of(scenes)
    xyz = jnp.asarray([[5.0, 2.0, 1.5], [5.0, 2.0, 1.5]])
    pb = R.render_panorama_batch(s, jnp.asarray([2, 0]), xyz, CFG)
    assert pb.rgb.shape == (2, 36, 9, 9, 3) and pb.depth.shape == (2, 36, 9, 9)
    pano = jax.tree_util.tree_map(lambda x: np.asarray(x[0]), pb)
    poses = np.asarray(R.panorama_poses(xyz[0]))
    np.testing.assert_allclose(poses[12], [5.0, 2.0, 1.5, 0.0, 0.0], atol=1e-6)  # level, heading 0
    np.testing.assert_allclose(poses[3, 3:], [math.radians(90), math.radians(-30)], atol=1e-6)
    np.testing.assert_allclose(poses[27, 3:], [math.radians(90), math.radians(30)], atol=1e-6)
    ref = _render(scenes, 2, poses[[0, 12, 24]])  # the same views through render_batch
    for k, view in enumerate([0, 12, 24]):
        np.testing.assert_array_equal(pano.kind[view], ref.kind[k])
        np.testing.assert_array_equal(pano.obj[view], ref.obj[k])
        np.testing.assert_allclose(pano.depth[view], ref.depth[k], rtol=1e-6)
    floor = (pano.kind == R.FLOOR).sum((1, 2))
    assert floor[:12].sum() > floor[12:24].sum() > floor[24:].sum()  # down, level, up
    assert (pano.obj >= 0).any() and (np.asarray(pb.obj[1]) == -1).all()  # house 0 has no objects
