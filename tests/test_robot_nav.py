"""Robot geometry: occupancy grids, distance fields, the continuous teacher and the driven-trajectory metrics, on
hand-made houses (a straight corridor, an L-turn, a door blocked by a cabinet, the same door with a rug and a
painting) whose answers are computed by hand or by a NumPy Dijkstra. One module fixture, one compile per function."""

from __future__ import annotations

import heapq
import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from experiments import robot_teacher
from vlnjax.env import constants as C
from vlnjax.env.graph_nav.dynamics import FORWARD, LEFT, RIGHT, STOP
from vlnjax.env.robot import grid as G
from vlnjax.env.robot import metrics as RM
from vlnjax.env.robot import teacher as T
from vlnjax.env.world import house as house_lib
from vlnjax.env.world.types import Episodes
from vlnjax.report import maps

CORRIDOR, L_TURN, BLOCKED, RUG = range(4)


def _raw(rooms, doors, vps, edges, objects=(), door_width=house_lib.DOOR_WIDTH):
    """A RawHouse from rooms [(box, type)], doors [(centre, (ra, rb))], viewpoints [(x, y)], edges and objects
    [(name, x, y, radius, z0, z1)], with the generator's own wall builder."""
    rooms = [(np.array(b, np.float64), t) for b, t in rooms]
    doors = [(np.array(c, np.float64), p) for c, p in doors]
    walls, wall_room = house_lib._walls(rooms, doors, door_width)
    vp = np.array([[x, y, C.CAMERA_HEIGHT] for x, y in vps], np.float32)
    e = np.array(edges, np.int32).reshape(-1, 2)
    obj = list(objects) or [("chair", -50.0, -50.0, 0.1, 0.0, 0.0)]  # one far-away flat dummy when none
    return house_lib.RawHouse(
        room_box=np.array([b for b, _ in rooms], np.float32),
        room_type=np.array([C.ROOM_INDEX[t] for _, t in rooms], np.int32),
        wall_seg=walls, wall_room=wall_room,
        door_pos=np.array([c for c, _ in doors], np.float32).reshape(-1, 2),
        door_rooms=np.array([p for _, p in doors], np.int32).reshape(-1, 2),
        obj_pos=np.array([[o[1], o[2]] for o in obj], np.float32),
        obj_radius=np.array([o[3] for o in obj], np.float32),
        obj_z=np.array([[o[4], o[5]] for o in obj], np.float32),
        obj_class=np.array([C.OBJECT_INDEX[o[0]] for o in obj], np.int32),
        obj_colour=np.zeros(len(obj), np.int32), obj_room=np.zeros(len(obj), np.int32),
        vp_pos=vp, vp_room=np.zeros(len(vp), np.int32), edges=e,
        edge_len=np.linalg.norm(vp[e[:, 0], :2] - vp[e[:, 1], :2], axis=-1).astype(np.float32),
    )


def _houses():
    corridor = _raw([([0, 0, 10, 4], "hallway")], [], [(1, 1), (5, 1), (9, 1)], [(0, 1), (1, 2)])
    # L: a 6 x 2 m arm and a 2 x 6 m arm joined by a 2 m wide opening (the whole end of the second arm).
    l_turn = _raw([([0, 0, 6, 2], "hallway"), ([4, 2, 6, 8], "hallway")], [((5, 2), (1, 0))],
                  [(1, 1), (5, 1), (5, 7)], [(0, 1), (1, 2)], door_width=2.0)
    two = [([0, 0, 4, 4], "bedroom"), ([4, 0, 8, 4], "office")]
    door = [((4, 2), (0, 1))]
    blocked = _raw(two, door, [(2, 2), (6, 2)], [(0, 1)], [("cabinet", 4.0, 2.0, 0.3, 0.0, 1.0)])
    rug = _raw(two, door, [(2, 2), (6, 2)], [(0, 1)],
               [("rug", 4.0, 2.0, 0.3, 0.0, 0.02), ("painting", 4.0, 2.2, 0.3, 1.2, 1.9)])
    return house_lib.pad_houses([corridor, l_turn, blocked, rug])


def _dijkstra(free, src, res, connectivity):
    """NumPy/heapq reference: shortest 8/16-connected paths from the cells of ``src`` (dict cell -> start value)."""
    ny, nx = free.shape
    d = np.full(free.shape, np.inf)
    pq = []
    for (i, j), v in src.items():
        d[i, j] = v
        heapq.heappush(pq, (v, i, j))
    inside = lambda a, b: 0 <= a < ny and 0 <= b < nx and free[a, b]  # noqa: E731
    while pq:
        v, i, j = heapq.heappop(pq)
        if v > d[i, j]:
            continue
        for di, dj in G.OFFSETS[:connectivity]:
            if not inside(i + di, j + dj) or not all(inside(i + a, j + b) for a, b in G.via_cells(di, dj)):
                continue
            nv = v + math.hypot(di, dj) * res
            if nv < d[i + di, j + dj] - 1e-12:
                d[i + di, j + dj] = nv
                heapq.heappush(pq, (nv, i + di, j + dj))
    return d


@pytest.fixture(scope="module")
def world():
    houses = _houses()
    grids = G.build_grids(houses)
    dh = jax.tree_util.tree_map(jnp.asarray, houses)
    # Fields to every viewpoint of every house (the table the teacher and the metrics read).
    vpf = G.viewpoint_fields(grids, houses, np.arange(4))
    return dict(houses=houses, dh=dh, grids=grids, vpf=np.asarray(vpf), rows=np.arange(4))


def _look(world, h, field, xy):
    g = world["grids"]
    return float(G.lookup(jnp.asarray(field), g.origin[h], g.resolution, jnp.asarray(xy, jnp.float32), g.window))


def test_occupancy_walls_exterior_obstacles_and_what_is_driven_over(world):
    g, dh = world["grids"], world["dh"]
    free = lambda h, x, y: bool(G.is_free(g, h, jnp.array([x, y], jnp.float32)))  # noqa: E731
    assert free(CORRIDOR, 5.0, 2.0) and free(CORRIDOR, 5.0, 0.3)
    assert not free(CORRIDOR, 5.0, 0.15)  # 0.10 m from the face at y = 0.05: inside robot radius + margin
    assert not free(CORRIDOR, 5.0, -0.5)  # exterior
    assert not free(BLOCKED, 4.0, 2.0) and not free(BLOCKED, 4.0, 1.6)  # the cabinet fills the doorway
    assert free(RUG, 4.0, 2.0)  # rugs are driven over; the painting hangs above the robot
    assert not free(RUG, 4.0, 1.45)  # the door jamb (face end at y = 1.5) is inflated
    obst = np.asarray(G.obstacle_mask(dh))
    assert obst[BLOCKED, 0] and not obst[RUG, :2].any()


def test_distance_fields_equal_numpy_dijkstra_8_and_16_connected(world):
    g = world["grids"]
    for h, xy in ((L_TURN, (5.0, 7.0)), (RUG, (6.0, 2.0)), (BLOCKED, (6.0, 2.0))):
        free = g.free[h]
        seed = G.seed_field(free, g.origin[h], g.resolution, jnp.asarray(xy, jnp.float32))
        s = np.asarray(seed)
        src = {(int(i), int(j)): float(s[i, j]) for i, j in zip(*np.nonzero(np.isfinite(s)))}
        for conn in (8, 16):
            d, sweeps = jax.jit(G.relax, static_argnames=("res", "connectivity"))(free, seed, res=g.resolution,
                                                                                   connectivity=conn)
            ref = _dijkstra(np.asarray(free), src, g.resolution, conn)
            d = np.asarray(d)
            np.testing.assert_array_equal(np.isfinite(d), np.isfinite(ref))
            np.testing.assert_allclose(d[np.isfinite(d)], ref[np.isfinite(ref)], atol=2e-4)
            assert int(sweeps) < 4 * sum(free.shape)  # converged, not stopped by the cap
    # The viewpoint table holds the same fields.
    np.testing.assert_allclose(world["vpf"][RUG, 1][np.isfinite(world["vpf"][RUG, 1])],
                               np.asarray(G.distance_field(g, RUG, jnp.array([6.0, 2.0])))[
                                   np.isfinite(world["vpf"][RUG, 1])], atol=1e-5)


def test_corridor_straight_l_turn_round_the_corner_blocked_door_unreachable(world):
    vpf = world["vpf"]
    assert _look(world, CORRIDOR, vpf[CORRIDOR, 2], (1.0, 1.0)) == pytest.approx(8.0, abs=1e-3)
    # (8, 2) m on the 16-connected grid: 4 straight cells-rows of 1 m and 2 knight runs of sqrt 5 m (Euclid 8.25).
    assert _look(world, CORRIDOR, vpf[CORRIDOR, 2], (1.0, 3.0)) == pytest.approx(4 + 2 * math.sqrt(5), abs=1e-3)
    # L: the straight line from (1, 1) to (5, 7) (7.21 m) crosses the second arm's wall. Lower bound: the path must
    # cross y = 1.95 at x >= 4.155 (0.155 m off the face end (4.0, 1.95)): 3.295 + 5.120 = 8.415 m. Upper bound: the
    # clear polyline via (4.3, 1.7) (>= 0.25 m off every face): 3.373 + 5.346 = 8.719 m, times the 16-connected
    # grid's worst detour 1.0275, plus a cell of slack.
    geo = _look(world, L_TURN, vpf[L_TURN, 2], (1.0, 1.0))
    assert 8.415 < geo < 8.719 * 1.0275 + 0.1
    assert _look(world, BLOCKED, vpf[BLOCKED, 1], (2.0, 2.0)) == np.inf
    assert _look(world, RUG, vpf[RUG, 1], (2.0, 2.0)) == pytest.approx(4.0, abs=1e-3)


def test_geodesics_are_symmetric_and_satisfy_the_triangle_inequality(world):
    g = world["grids"]
    h = L_TURN
    rng = np.random.default_rng(0)
    cells = np.argwhere(np.asarray(g.free[h]))
    pick = cells[rng.choice(len(cells), 6, replace=False)]
    xy = np.asarray(g.origin[h]) + pick[:, ::-1] * g.resolution  # cell centres
    f = np.asarray(G.distance_fields(g, jnp.full(6, h), jnp.asarray(xy, jnp.float32)))
    d = f[:, pick[:, 0], pick[:, 1]]  # d[a, b]: from source a to cell b
    assert np.isfinite(d).all()
    np.testing.assert_allclose(d, d.T, atol=1e-4)
    assert (d[:, None, :] <= d[:, :, None] + d[None, :, :] + 1e-4).all()  # d(a, c) <= d(a, b) + d(b, c)
    euclid = np.linalg.norm(xy[:, None] - xy[None], axis=-1)
    assert (d >= euclid - 1e-4).all()


def test_teacher_actions_by_hand(world):
    dh, g, vpf = world["dh"], world["grids"], world["vpf"]
    fields = jnp.asarray(np.stack([vpf[CORRIDOR, 2]] * 5 + [vpf[BLOCKED, 1]]))
    pose = jnp.array([[1, 1, math.pi / 2], [1, 1, 0.0], [1, 1, math.pi], [9, 1, 0.0], [8.8, 1.0, 1.0], [2, 2, 1.0]],
                     jnp.float32)
    house = jnp.array([CORRIDOR] * 5 + [BLOCKED])
    act = np.asarray(jax.jit(T.teacher_action)(dh, g, house, fields, pose))
    # Facing +x (the goal): forward; facing +y: turn right (clockwise); facing -y: left; at / near the goal: stop;
    # the goal behind the blocked door is unreachable: stop.
    np.testing.assert_array_equal(act, [FORWARD, RIGHT, LEFT, STOP, STOP, STOP])


def test_teacher_snaps_headings_to_the_start_lattice():
    # a turn on the physics is 15 deg only to within the controller's tolerance: headings a fraction of a degree off
    # the lattice start + n * 15 deg are laid out as the lattice heading (so a candidate cannot flip in and out)
    a0 = 0.3
    h = a0 + np.radians([15.0 * 3 + 0.4, -15.0 * 2 - 0.7, 15.0 * 11 + 0.2, 0.05])
    got = np.asarray(T.snap_heading(jnp.asarray(h), a0, 15.0))
    want = a0 + np.radians([45.0, -30.0, 165.0, 0.0])
    np.testing.assert_allclose(np.cos(got), np.cos(want), atol=1e-6)
    np.testing.assert_allclose(np.sin(got), np.sin(want), atol=1e-6)


def test_teacher_action_ignores_turn_errors_with_an_anchor(world):
    dh, g, vpf = world["dh"], world["grids"], world["vpf"]
    field = jnp.asarray(np.stack([vpf[CORRIDOR, 2]] * 4))
    house = jnp.array([CORRIDOR] * 4)
    base = np.array([[1, 1, math.pi / 2 + 0.1], [1, 1, 0.1], [1, 1, math.pi + 0.1], [3, 1.2, 1.2]], np.float32)
    anchor = jnp.asarray(base[:, 2] - np.radians(15.0) * np.array([0, 2, 5, 1]))  # the lattice through each heading
    act = jax.jit(lambda pose: T.teacher_action(dh, g, house, field, pose, anchor=anchor))  # one compile
    exact = np.asarray(act(jnp.asarray(base)))
    for err in (-0.6, 0.4):  # degrees of turn error
        off = base.copy()
        off[:, 2] += np.radians(err)
        np.testing.assert_array_equal(np.asarray(act(jnp.asarray(off))), exact)


def test_kinematic_forward_into_a_wall_halts_and_counts_collisions(world):
    dh = world["dh"]
    pose = jnp.array([[1.0, 1.0, math.pi]])  # facing -y, the face at y = 0.05 is 0.95 m away
    step = jax.jit(lambda p: T.kinematic_step(dh, jnp.array([CORRIDOR]), p, jnp.array([FORWARD])))
    coll = 0
    for _ in range(5):
        pose, hit = step(pose)
        coll += int(hit[0])
    # 0.75, 0.5, 0.25, then a halted step at 0.2 (0.15 from the face; the next 0.05 would leave 0.1 < 0.105).
    assert float(pose[0, 1]) == pytest.approx(0.2, abs=1e-5) and coll == 2


@pytest.fixture(scope="module")
def teacher_runs(world):
    dh, g, vpf = world["dh"], world["grids"], world["vpf"]
    house = jnp.array([CORRIDOR, L_TURN, L_TURN, RUG, BLOCKED])
    goal = [(CORRIDOR, 2), (L_TURN, 2), (L_TURN, 0), (RUG, 1), (BLOCKED, 1)]
    fields = jnp.asarray(np.stack([vpf[h, v] for h, v in goal]))
    pose0 = jnp.array([[1, 1, 0.0], [1, 1, 0.0], [5, 7, 2.0], [2, 2, 4.0], [2, 2, 0.0]], jnp.float32)
    run = chex.assert_max_traces(n=1)(lambda f, p: T.kinematic_rollout(dh, g, house, f, p, 120))
    run = jax.jit(run)
    out = run(fields, pose0)
    out2 = run(fields, pose0 + jnp.array([0.0, 0.0, 0.3]))  # other data, same program
    return dict(out=out, out2=out2, house=house, fields=fields, goal=goal)


def test_teacher_reaches_the_goal_without_collisions(world, teacher_runs):
    for key in ("out", "out2"):
        out = teacher_runs[key]
        n = np.asarray(out["steps"])
        fin = np.asarray(out["pose"])[np.arange(5), n, :2]
        goal_xy = np.asarray(world["houses"].vp_pos)[[h for h, _ in teacher_runs["goal"]],
                                                     [v for _, v in teacher_runs["goal"]], :2]
        dist = np.linalg.norm(fin - goal_xy, axis=-1)
        assert np.asarray(out["stopped"]).all()
        assert (dist[:4] < 0.5 + 0.05).all(), dist  # stop_radius 0.5 (geodesic ~ Euclid here)
        assert np.asarray(out["collisions"]).sum() == 0
        assert n[4] == 1  # the blocked door: STOP at once
    # The L-turn run went round the corner: its poses never cross a wall.
    p = np.asarray(teacher_runs["out"]["pose"][1, :, :2])
    assert not np.asarray(G.crosses_wall(world["dh"], L_TURN, jnp.asarray(p[:-1]), jnp.asarray(p[1:]))).any()


def test_dense_reference_paths(world):
    houses = world["houses"]
    ep = Episodes(house=np.array([CORRIDOR, L_TURN, BLOCKED], np.int32), start=np.zeros(3, np.int32),
                  goal=np.array([2, 2, 1], np.int32), path=np.array([[0, 1, 2], [0, 1, 2], [0, 1, 1]], np.int32),
                  path_len=np.array([3, 3, 2], np.int32), heading=np.zeros(3, np.float32),
                  distance=np.zeros(3, np.float32), path_id=np.array([10, 11, 12], np.int32))
    with pytest.raises(RM.ReferenceError_, match="episode 2 .*path_id 12"):
        RM.reference_paths(world["grids"], world["vpf"], world["rows"], houses, ep)
    pts, count, length = RM.reference_paths(world["grids"], world["vpf"], world["rows"], houses, ep, check=False)
    pts, count, length = np.asarray(pts), np.asarray(count), np.asarray(length)
    assert count[0] == 33 and length[0] == pytest.approx(8.0, abs=1e-3)
    np.testing.assert_allclose(pts[0, :33], np.stack([1 + 0.25 * np.arange(33), np.ones(33)], -1), atol=1e-3)
    # L: (1, 1) -> (5, 1) -> (5, 7), straight through the 2 m opening: 4 + 6 m, passing the middle viewpoint.
    assert length[1] == pytest.approx(10.0, abs=0.03)
    assert np.linalg.norm(pts[1, : count[1]] - [5.0, 1.0], axis=-1).min() < 0.13


def test_metrics_of_driven_trajectories_by_hand(world):
    g, vpf = world["grids"], world["vpf"]
    def line(x0, x1, y):  # points every 0.25 m from x0 to x1 at height y
        x = np.arange(x0, x1 + 1e-6, 0.25)
        return np.stack([x, np.full(len(x), y)], -1)

    trajs = [
        line(1, 9, 1),  # along the reference to the goal
        line(1, 5, 1),  # stops halfway: NE 4
        np.concatenate([line(1, 9, 1), line(5.5, 8.75, 1)[::-1]]),  # to the goal, then 3.5 m back
        line(1, 9, 2),  # 1 m beside the reference all the way: DTW = 33 x 1 m
    ]
    t = max(len(p) for p in trajs) + 3
    xy = np.stack([np.concatenate([p, np.repeat(p[-1:], t - len(p), 0)]) for p in trajs]).astype(np.float32)
    tl = np.array([len(p) for p in trajs])
    ref = np.repeat(np.stack([1 + 0.25 * np.arange(40), np.ones(40)], -1)[None], 4, 0).astype(np.float32)
    ref_count = np.full(4, 33)
    fields = np.repeat(vpf[CORRIDOR, 2][None], 4, 0)
    m = RM.batch_metrics(g, np.zeros(4, np.int32), xy, tl, ref, ref_count, fields, np.array([0, 0, 0, 2]))
    m = {k: np.asarray(v) for k, v in m.items()}
    np.testing.assert_allclose(m["TL"], [8.0, 4.0, 11.5, 8.0], atol=1e-3)
    np.testing.assert_allclose(m["NE"], [0.0, 4.0, 3.5, 1.0], atol=0.02)
    np.testing.assert_array_equal(m["SR"], [1, 0, 0, 1])
    np.testing.assert_array_equal(m["OSR"], [1, 0, 1, 1])
    np.testing.assert_allclose(m["oracle_error"], [0.0, 4.0, 0.0, 1.0], atol=0.02)
    np.testing.assert_allclose(m["SPL"], [1.0, 0.0, 0.0, 1.0], atol=1e-3)
    assert m["nDTW"][0] > 0.999 and m["nDTW"][1] < m["nDTW"][0] and m["nDTW"][2] < m["nDTW"][0]
    assert m["nDTW"][3] == pytest.approx(math.exp(-1 / 3), abs=1e-3)
    np.testing.assert_allclose(m["SDTW"], m["SR"] * m["nDTW"], atol=1e-6)
    np.testing.assert_array_equal(m["collisions"], [0, 0, 0, 2])
    assert set(RM.METRIC_NAMES) == set(m)


def test_map_draws_the_driven_track_its_collisions_and_the_reference(world, teacher_runs):
    xy = np.asarray(teacher_runs["out"]["pose"][1, :, :2])
    hit = np.zeros(len(xy), bool)
    hit[[3, 7]] = True  # marks drawn where told (the teacher itself never collides)
    ref = np.array([0, 1, 2])
    fig = maps.top_down_map(world["houses"].index(L_TURN), path=[(ref, "tab:green", "reference")],
                            tracks=[(xy, "tab:red", "robot", hit)])
    ax = fig.axes[0]
    lines = {ln.get_label(): np.asarray(ln.get_xydata()) for ln in ax.lines}
    np.testing.assert_allclose(lines["robot"], xy, atol=1e-6)
    np.testing.assert_allclose(lines["reference"], np.asarray(world["houses"].vp_pos[L_TURN])[ref, :2], atol=1e-6)
    crosses = [c for c in ax.collections if c.get_label() == "collision"]
    assert len(crosses) == 1
    np.testing.assert_allclose(np.asarray(crosses[0].get_offsets()), xy[[3, 7]], atol=1e-6)


def test_robot_teacher_cli_rejects_bad_options(capsys):
    assert robot_teacher.main(["bogus=1"]) == 2
    assert "unknown key 'bogus'" in capsys.readouterr().err
    assert robot_teacher.main(["episodes=0"]) == 2
    assert robot_teacher.main(["layout=cylinder"]) == 2
    assert "layout" in capsys.readouterr().err


def test_robot_results_cli_options():
    from experiments import robot_results

    cfg = robot_results.parse(["layout=heightfield", "overrides=model.hidden=64; model.word_embed=32"])
    assert cfg.layout == "heightfield" and cfg.overrides.count("=") == 2
    assert robot_results.main(["layout=cylinder"]) == 2
    assert robot_results.main(["robot_models=seq2seq_robot,bogus"]) == 2
