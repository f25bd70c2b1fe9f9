"""MJX robot physics and controllers on hand-made rooms: one compiled program for the whole module.

Every physics case runs through ``RUN`` (B = 6 robots, T = 8 low-level actions as one jitted scan over actions,
each action a ``physics.drive`` of the feedback controller), compiled once (``chex.assert_max_traces``).
"""

from __future__ import annotations

import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vlnjax.env.graph_nav.dynamics import FORWARD, LEFT, RIGHT, STOP
from vlnjax.env.robot import control as ctl
from vlnjax.env.robot import model as M
from vlnjax.env.robot import physics as P
from vlnjax.env.world import house as house_lib
from vlnjax.env.world.types import to_device

B, T = 6, 8
E = house_lib.WALL_HALF
FWD_TOL = 0.02  # metres: a FORWARD moves 0.25 +- this along its heading
TURN_TOL = 1.0  # degrees: a TURN changes the heading by 15 +- this
DRIFT_TOL = 0.01  # metres across the heading per FORWARD; metres of translation per TURN
PENETRATION_TOL = 0.02  # metres the soft contact may sink into a wall


def _room(w: float, h: float, obstacle=None):
    """One rectangular room [0, w] x [0, h] (walls inset by the half thickness), two viewpoints, optionally one
    chair-sized obstacle (x, y, radius)."""
    box = np.array([[0.0, 0.0, w, h]], np.float32)
    walls = [[E, E, w - E, E], [w - E, E, w - E, h - E], [w - E, h - E, E, h - E], [E, h - E, E, E]]
    obj = [] if obstacle is None else [obstacle]
    return house_lib.RawHouse(
        room_box=box, room_type=np.zeros(1, np.int32), wall_seg=np.array(walls, np.float32),
        wall_room=np.zeros(4, np.int32), door_pos=np.zeros((0, 2), np.float32), door_rooms=np.zeros((0, 2), np.int32),
        obj_pos=np.array([o[:2] for o in obj], np.float32).reshape(-1, 2),
        obj_radius=np.array([o[2] for o in obj], np.float32), obj_z=np.array([[0.0, 0.9]] * len(obj), np.float32).reshape(-1, 2),
        obj_class=np.zeros(len(obj), np.int32), obj_colour=np.zeros(len(obj), np.int32),
        obj_room=np.zeros(len(obj), np.int32),
        vp_pos=np.array([[1.0, 1.0, 1.5], [2.0, 1.0, 1.5]], np.float32), vp_room=np.zeros(2, np.int32),
        edges=np.array([[0, 1]]), edge_len=np.array([1.0], np.float32))


# house 0: an open 8 x 8 m room with a chair at (6, 6); house 1: a 3 x 1.5 m box room
HOUSES = to_device(house_lib.pad_houses([_room(8.0, 8.0, (6.0, 6.0, 0.3)), _room(3.0, 1.5)]))
MCFG = M.ModelConfig(layout="capsule", wall_budget=4, obstacle_budget=1)
CCFG = ctl.ControlConfig()
GEOMS = P.house_geoms(HOUSES, MCFG)


@jax.jit
@chex.assert_max_traces(n=1)
def _run(house, pose0, qvel0, actions):
    """house [B], pose0 [B, 3], qvel0 [B, 8], actions [T, B] -> poses [T, B, 3], DriveInfo [T, B]."""
    geoms = jax.tree_util.tree_map(lambda a: a[house], GEOMS)
    data = P.init_data(MCFG, pose0[:, 0], pose0[:, 1], pose0[:, 2]).replace(qvel=qvel0)

    def body(d, a):
        ctrl, _ = ctl.lowlevel_controller(P.pose_of(d.qpos), a, CCFG)
        d, info = P.drive(MCFG, d, geoms, ctrl, CCFG.lowlevel_substeps, active=a != STOP)
        return d, (P.pose_of(d.qpos), info)

    _, out = jax.lax.scan(body, data, actions)
    return out


def run(house, pose0, actions, qvel0=None):
    qvel0 = np.zeros((B, 8), np.float32) if qvel0 is None else qvel0
    poses, info = _run(jnp.asarray(house, jnp.int32), jnp.asarray(pose0, jnp.float32), jnp.asarray(qvel0),
                       jnp.asarray(actions, jnp.int32))
    return np.asarray(poses), jax.tree_util.tree_map(np.asarray, info)


def _wrap_deg(a):
    return (np.degrees(a) + 180.0) % 360.0 - 180.0


@pytest.fixture(scope="module")
def open_room():
    """Six robots in the open room at different headings: 4 FORWARD, then RIGHT, RIGHT, LEFT, FORWARD."""
    pose0 = np.array([[2.0, 2.0, h] for h in np.radians([0, 40, 90, 135, 200, 300])], np.float32)
    seq = [FORWARD] * 4 + [RIGHT, RIGHT, LEFT, FORWARD]
    actions = np.tile(np.array(seq)[:, None], (1, B))
    poses, info = run(np.zeros(B), pose0, actions)
    return pose0, poses, info


def test_forward_moves_a_quarter_metre_along_the_heading(open_room):
    pose0, poses, info = open_room
    prev = np.concatenate([pose0[None], poses[:-1]], 0)
    for t in (0, 1, 2, 3, 7):
        d = poses[t, :, :2] - prev[t, :, :2]
        h = prev[t, :, 2]
        along = d[:, 0] * np.sin(h) + d[:, 1] * np.cos(h)
        across = d[:, 0] * np.cos(h) - d[:, 1] * np.sin(h)
        np.testing.assert_allclose(along, 0.25, atol=FWD_TOL)
        assert np.abs(across).max() < DRIFT_TOL
        assert np.abs(_wrap_deg(poses[t, :, 2] - h)).max() < TURN_TOL
    assert not info.collided.any() and not info.nan.any()


def test_turns_change_the_heading_by_15_degrees_in_place(open_room):
    _, poses, _ = open_room
    for t, sign in ((4, 1.0), (5, 1.0), (6, -1.0)):  # RIGHT raises the R2R (clockwise) heading, LEFT lowers it
        dh = _wrap_deg(poses[t, :, 2] - poses[t - 1, :, 2])
        np.testing.assert_allclose(dh, 15.0 * sign, atol=TURN_TOL)
        assert np.linalg.norm(poses[t, :, :2] - poses[t - 1, :, :2], axis=-1).max() < DRIFT_TOL


def test_blocked_forward_stops_at_the_wall_and_counts_a_collision():
    # box room [0, 3] x [0, 1.5]: facing +x (heading 90 deg) from x = 2.3, the face is at x = 2.95; the chassis
    # touches at 2.95 - 0.105 = 2.845, after ~2.2 FORWARDs; facing the obstacle-free long side the same.
    pose0 = np.array([[2.3, 0.75, math.pi / 2]] * 3 + [[0.7, 0.75, 3 * math.pi / 2]] * 3, np.float32)
    actions = np.full((T, B), FORWARD)
    poses, info = run(np.ones(B), pose0, actions)
    stop_x = np.array([3.0 - E - M.CHASSIS_RADIUS] * 3 + [E + M.CHASSIS_RADIUS] * 3)
    assert info.collided[:, :].any(0).all()  # every robot ran into its wall
    assert (info.collided.sum(0) >= T - 3).all()  # ... and every later FORWARD is blocked too
    np.testing.assert_allclose(poses[-1, :, 0], stop_x, atol=PENETRATION_TOL)
    assert (info.min_clearance > -PENETRATION_TOL).all()


def test_same_seed_same_trajectory_and_batch_rows_are_independent(open_room):
    pose0, poses, _ = open_room
    seq = np.tile(np.array([FORWARD] * 4 + [RIGHT, RIGHT, LEFT, FORWARD])[:, None], (1, B))
    again, _ = run(np.zeros(B), pose0, seq)
    np.testing.assert_array_equal(again, poses)  # deterministic
    # mixed houses in one batch == each robot alone in a batch of copies of itself (one house at a time)
    mixed_house = np.array([0, 1, 0, 1, 0, 1])
    mixed_pose = np.array([[2.0, 2.0, 0.0], [1.0, 0.75, math.pi / 2]] * 3, np.float32)
    mixed, _ = run(mixed_house, mixed_pose, seq)
    for i in (0, 1):
        alone, _ = run(np.full(B, mixed_house[i]), np.repeat(mixed_pose[i:i + 1], B, 0), seq)
        np.testing.assert_allclose(mixed[:, i], alone[:, 0], atol=1e-5)


def test_nan_in_the_physics_is_flagged_and_the_state_kept_finite():
    pose0 = np.array([[2.0, 2.0, 0.0]] * B, np.float32)
    qvel0 = np.zeros((B, 8), np.float32)
    qvel0[2, 0] = np.nan
    poses, info = run(np.zeros(B), pose0, np.full((T, B), FORWARD), qvel0)
    assert info.nan[:, 2].all() and not info.nan[:, [0, 1, 3, 4, 5]].any()
    assert np.isfinite(poses).all()
    np.testing.assert_allclose(poses[-1, 2], pose0[2], atol=1e-6)  # held at the last finite state


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.sampled_from([STOP, FORWARD, LEFT, RIGHT]), min_size=T * B, max_size=T * B),
       st.lists(st.floats(0.0, 2 * math.pi), min_size=B, max_size=B))
def test_never_passes_through_a_wall(seq, headings):
    # the box room and the open room's chair corner: random commands, the chassis stays inside the faces
    house = np.array([1, 1, 1, 0, 0, 0])
    pose0 = np.array([[0.6, 0.5], [1.5, 0.75], [2.4, 1.0], [5.4, 5.6], [6.0, 5.4], [7.5, 7.5]], np.float32)
    pose0 = np.concatenate([pose0, np.asarray(headings, np.float32)[:, None]], -1)
    poses, info = run(house, pose0, np.asarray(seq).reshape(T, B))
    w = np.where(house == 1, 3.0, 8.0)[None]
    h = np.where(house == 1, 1.5, 8.0)[None]
    r = E + M.CHASSIS_RADIUS - PENETRATION_TOL
    x, y = poses[..., 0], poses[..., 1]
    assert ((x > r) & (x < w - r) & (y > r) & (y < h - r)).all()
    assert (info.min_clearance > -PENETRATION_TOL).all()  # nor through the chair
    chair = np.linalg.norm(poses[:, 3:, :2] - np.array([6.0, 6.0]), axis=-1)
    assert (chair > 0.3 + M.CHASSIS_RADIUS - PENETRATION_TOL).all()


def test_out_of_range_commands_are_clipped_and_counted():
    cmd, n = ctl.clip_wheels(jnp.array([[1.0, -2.0], [99.0, 3.0], [-40.0, 40.0]]))
    np.testing.assert_array_equal(np.asarray(n), [0, 1, 2])
    assert float(jnp.abs(cmd).max()) == M.MAX_WHEEL_SPEED
    a, bad = ctl.clip_action(jnp.array([0, 3, 6, -1]), 6)
    np.testing.assert_array_equal(np.asarray(a), [0, 3, 5, 0])
    np.testing.assert_array_equal(np.asarray(bad), [0, 0, 1, 1])
    # the controllers saturate by design, keeping the curvature: both wheels scaled together
    w = np.asarray(ctl.wheel_speeds(jnp.array([2.0]), jnp.array([1.0])))[0]
    assert np.abs(w).max() == pytest.approx(M.MAX_WHEEL_SPEED)
    v, rate = (w.sum() / 2) * M.WHEEL_RADIUS, -(w[1] - w[0]) * M.WHEEL_RADIUS / M.TRACK
    assert rate / v == pytest.approx(0.5, rel=1e-5)


def test_a_house_over_the_wall_budget_is_an_error_naming_it():
    big = to_device(house_lib.pad_houses([_room(3.0, 1.5), _room(8.0, 8.0, (6.0, 6.0, 0.3))]))
    with pytest.raises(M.WallBudgetError, match="house_A has 4 walls.*wall_budget=3"):
        M.check_budget(big, M.ModelConfig(wall_budget=3), names=["house_A", "house_B"])
    M.check_budget(big, MCFG)  # fits
    M.check_budget(big, M.ModelConfig(layout="nearby", wall_budget=1))  # nearby slots have no house limit


def test_geoms_match_the_faces():
    g = P.house_geoms(HOUSES, MCFG)
    # the box room's faces: clearance of its centre (1.5, 0.75) is 0.75 - E - radius
    c = float(P.clearance(jax.tree_util.tree_map(lambda a: a[1], g), jnp.array([1.5, 0.75])))
    assert c == pytest.approx(0.75 - E - M.CHASSIS_RADIUS, abs=1e-5)
