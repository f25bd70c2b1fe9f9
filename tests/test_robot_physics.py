"""MJX robot physics, controllers and ``RobotEnv`` on hand-made rooms: one compiled program for the whole module.

Every physics case runs through ``run``: B = 6 robots reset by ``RobotEnv`` and placed at given poses, then T = 8
low-level actions by ``RobotEnv.step`` (each the feedback controller on the physics) as one jitted scan, compiled
once per wall layout (``chex.assert_max_traces``; "nearby", the default, and "heightfield" for the motion, wall and
pass-through cases).
"""

from __future__ import annotations

import math
import types
import warnings

import chex
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vlnjax.env import api
from vlnjax.env.graph_nav.dynamics import FORWARD, LEFT, RIGHT, STOP
from vlnjax.env.robot import control as ctl
from vlnjax.env.robot import env as robot_env
from vlnjax.env.robot import model as M
from vlnjax.env.robot import physics as P
from vlnjax.env.world import house as house_lib
from vlnjax.env.world.types import Episodes, to_device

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
# "nearby" (the default layout) with 2 wall slots for 4 walls: the per-substep selection is what keeps the robot out;
# "heightfield" raises the same 2 + 1 nearest in its window
CFGS = {"nearby": M.ModelConfig(layout="nearby", nearby_walls=2, nearby_obstacles=1, wall_budget=4, obstacle_budget=1),
        "heightfield": M.ModelConfig(layout="heightfield", nearby_walls=2, nearby_obstacles=1)}
MCFG = CFGS["nearby"]
CCFG = ctl.ControlConfig()
WORLD = api.World(houses=HOUSES, features=jnp.zeros((2, 2, 36, 1)), room_label=jnp.zeros((2, 2), jnp.int32))


def _make_run(mcfg: M.ModelConfig):
    """``run(house, pose0, actions, qvel0=None)`` on the physics of one model config (compiled once)."""
    env = robot_env.RobotEnv(action_space="lowlevel", max_steps=T, observe=(), model=mcfg, control=CCFG)

    @jax.jit
    @chex.assert_max_traces(n=len(CFGS))  # chex counts by the code, shared by the layouts' copies: one trace each
    def _run(house, pose0, qvel0, actions):
        """house [B], pose0 [B, 3], qvel0 [B, 8], actions [T, B] -> poses [T, B, 3], step infos [T, B]."""
        z = jnp.zeros(B, jnp.int32)
        episodes = Episodes(house=house, start=z, goal=z + 1, path=jnp.stack([z, z + 1], -1), path_len=z + 2,
                            heading=pose0[:, 2], distance=jnp.ones(B), path_id=z)
        _, state = env.reset(WORLD, episodes)
        data = P.init_data(mcfg, pose0[:, 0], pose0[:, 1], pose0[:, 2]).replace(qvel=qvel0)
        state = state.replace(data=data, x=pose0[:, 0], y=pose0[:, 1], heading=pose0[:, 2])

        def body(st, a):
            _, st, _, _, info = env.step(WORLD, st, a)
            return st, (jnp.stack([st.x, st.y, st.heading], -1), info)

        final, (poses, info) = jax.lax.scan(body, state, actions)
        return poses, info, final

    def run(house, pose0, actions, qvel0=None):
        qvel0 = np.zeros((B, 8), np.float32) if qvel0 is None else qvel0
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # the NaN case warns (host callback)
            poses, info, final = _run(jnp.asarray(house, jnp.int32), jnp.asarray(pose0, jnp.float32),
                                      jnp.asarray(qvel0), jnp.asarray(actions, jnp.int32))
        info = types.SimpleNamespace(**{k: np.asarray(v) for k, v in info.items()})
        info.final = jax.tree_util.tree_map(np.asarray, final)
        return np.asarray(poses), info

    return run


RUNS = {name: _make_run(c) for name, c in CFGS.items()}
run = RUNS["nearby"]


def _wrap_deg(a):
    return (np.degrees(a) + 180.0) % 360.0 - 180.0


@pytest.fixture(scope="module", params=sorted(CFGS))
def open_room(request):
    """Six robots in the open room at different headings: 4 FORWARD, then RIGHT, RIGHT, LEFT, FORWARD."""
    pose0 = np.array([[2.0, 2.0, h] for h in np.radians([0, 40, 90, 135, 200, 300])], np.float32)
    seq = [FORWARD] * 4 + [RIGHT, RIGHT, LEFT, FORWARD]
    actions = np.tile(np.array(seq)[:, None], (1, B))
    poses, info = RUNS[request.param](np.zeros(B), pose0, actions)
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


@pytest.mark.parametrize("layout", sorted(CFGS))
def test_blocked_forward_stops_at_the_wall_and_counts_a_collision(layout):
    # box room [0, 3] x [0, 1.5]: facing +x (heading 90 deg) from x = 2.3, the face is at x = 2.95; the chassis
    # touches at 2.95 - 0.105 = 2.845, after ~2.2 FORWARDs; facing the obstacle-free long side the same.
    pose0 = np.array([[2.3, 0.75, math.pi / 2]] * 3 + [[0.7, 0.75, 3 * math.pi / 2]] * 3, np.float32)
    actions = np.full((T, B), FORWARD)
    poses, info = RUNS[layout](np.ones(B), pose0, actions)
    stop_x = np.array([3.0 - E - M.CHASSIS_RADIUS] * 3 + [E + M.CHASSIS_RADIUS] * 3)
    assert info.collided[:, :].any(0).all()  # every robot ran into its wall
    assert (info.collided.sum(0) >= T - 3).all()  # ... and every later FORWARD is blocked too
    np.testing.assert_array_equal(info.final.collisions, info.collided.sum(0))  # RobotEnv counts them
    np.testing.assert_allclose(poses[-1, :, 0], stop_x, atol=PENETRATION_TOL)
    assert (info.min_clearance > -PENETRATION_TOL).all()


def test_same_seed_same_trajectory_and_batch_rows_are_independent():
    pose0 = np.array([[2.0, 2.0, h] for h in np.radians([0, 40, 90, 135, 200, 300])], np.float32)
    seq = np.tile(np.array([FORWARD] * 4 + [RIGHT, RIGHT, LEFT, FORWARD])[:, None], (1, B))
    poses, _ = run(np.zeros(B), pose0, seq)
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
    assert info.final.done[2] and int(info.final.t[2]) == 1  # the NaN ended that episode at its first step
    assert int(info.final.t[0]) == T and not info.final.nan[0]


@pytest.mark.parametrize("layout", sorted(CFGS))
@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.sampled_from([STOP, FORWARD, LEFT, RIGHT]), min_size=T * B, max_size=T * B),
       st.lists(st.floats(0.0, 2 * math.pi), min_size=B, max_size=B))
def test_never_passes_through_a_wall(layout, seq, headings):
    # the box room and the open room's chair corner: random commands, the chassis stays inside the faces
    house = np.array([1, 1, 1, 0, 0, 0])
    pose0 = np.array([[0.6, 0.5], [1.5, 0.75], [2.4, 1.0], [5.4, 5.6], [6.0, 5.4], [7.5, 7.5]], np.float32)
    pose0 = np.concatenate([pose0, np.asarray(headings, np.float32)[:, None]], -1)
    actions = np.asarray(seq).reshape(T, B)
    poses, info = RUNS[layout](house, pose0, actions)
    # a STOP ends the episode: RobotEnv freezes it (nothing moves after)
    first_stop = np.where((actions == STOP).any(0), (actions == STOP).argmax(0), T)
    for i in range(B):
        if first_stop[i] < T - 1:
            np.testing.assert_array_equal(poses[first_stop[i] + 1:, i], poses[first_stop[i], i][None].repeat(
                T - 1 - first_stop[i], 0))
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
        M.check_budget(big, M.ModelConfig(layout="capsule", wall_budget=3), names=["house_A", "house_B"])
    M.check_budget(big, M.ModelConfig(layout="box", wall_budget=4, obstacle_budget=1))  # fits
    M.check_budget(big, M.ModelConfig(layout="nearby", wall_budget=1))  # nearby slots have no house limit


def test_heightfield_lattice_coarser_than_its_ramp_allows_is_an_error():
    with pytest.raises(ValueError, match="hfield_res must be in"):
        M.ModelConfig(layout="heightfield", hfield_res=0.1)
    k, inset = P._ramp(M.HFIELD_MAX_RES)
    assert inset < E / 2 and k > 1.0  # the coarsest allowed lattice keeps a steep ramp near the face


def test_geoms_match_the_faces():
    g = P.house_geoms(HOUSES, MCFG)
    # the box room's faces: clearance of its centre (1.5, 0.75) is 0.75 - E - radius
    c = float(P.clearance(jax.tree_util.tree_map(lambda a: a[1], g), jnp.array([1.5, 0.75])))
    assert c == pytest.approx(0.75 - E - M.CHASSIS_RADIUS, abs=1e-5)


def test_heightfield_window_matches_plain_mujoco_on_the_whole_house_map():
    # the box room, driving at an angle into its right wall and sliding along it, wheels held: MJX with the moving
    # window against plain MuJoCo (float64) with the whole house as one heightfield on the same lattice
    cfg = CFGS["heightfield"]
    geoms = jax.tree_util.tree_map(lambda a: a[1:2], P.house_geoms(HOUSES, cfg))
    wheels = jnp.array([[12.0, 9.0]])  # right turn while driving: into the +x wall, then along it
    n = 150

    @jax.jit
    def mjx_path(data):
        def body(d, _):
            d = P.substep(cfg, d, geoms, wheels)
            return d, d.qpos[0, :2]

        return jax.lax.scan(body, data, None, length=n)[1]

    data = P.init_data(cfg, jnp.array([2.2]), jnp.array([0.5]), jnp.array([math.radians(70.0)]))
    ours = np.asarray(mjx_path(data))
    m = P.plain_model(cfg, HOUSES, 1)
    assert m.nhfield == 1 and m.hfield_ncol[0] > cfg.hfield_vertices  # the whole house, not a window
    d = mujoco.MjData(m)
    d.qpos[:] = np.asarray(data.qpos[0])
    ref = []
    for _ in range(n):
        d.ctrl[:] = np.asarray(wheels[0])
        mujoco.mj_step(m, d)
        ref.append(d.qpos[:2].copy())
    ref = np.array(ref)
    assert ref[:, 0].max() > 3.0 - E - M.CHASSIS_RADIUS - 0.02  # it did reach the wall ...
    assert ref[:, 0].max() < 3.0 - E - M.CHASSIS_RADIUS + PENETRATION_TOL  # ... and stayed out of it
    # the same motion, contact and slide included (MJX and MuJoCo differ by up to ~1.1 cm here before any contact,
    # as much with the capsule walls: integration, not the heightfield)
    np.testing.assert_allclose(ours, ref, atol=0.015)


@pytest.mark.skipif(P.mjx.warp.WARP_INSTALLED, reason="Warp is installed here")
def test_warp_without_warp_installed_says_how_to_get_it():
    with pytest.raises(ValueError, match=r"impl='warp' needs MJX's optional NVIDIA Warp backend.*mujoco-mjx\[warp\]"):
        P.mjx_model(M.ModelConfig(impl="warp"))
