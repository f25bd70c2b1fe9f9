"""The safety monitor on the MJX robot (issue 27): a robot driven straight at a wall is stopped before contact
(and the same drive unmonitored collides, counted); the monitor's rule on hand-made clearances; a voice plan run
on the robot by waypoints. One driver (one compile of the control tick) for the module, the tiny dataset."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vlnjax.env.robot import model as M
from vlnjax.env.robot import physics as PH
from vlnjax.voice import monitor as Mon


def test_monitor_rule_by_hand():
    cfg = Mon.MonitorConfig(threshold=0.1, lookahead_s=0.3)
    # closing at 0.5 m/s from 0.30 m: predicted 0.30 - 0.15 = 0.15 > 0.1 -> go on; from 0.24: 0.09 < 0.1 -> halt
    assert Mon.decide(0.30, 0.35, 0.1, False, "wall", cfg) is None
    h = Mon.decide(0.24, 0.29, 0.1, False, "wall", cfg)
    assert h is not None and h.reason == "clearance" and h.surface == "wall"
    # parallel to a wall (clearance constant) or moving away: never halted, however close
    assert Mon.decide(0.05, 0.05, 0.1, False, "wall", cfg) is None
    assert Mon.decide(0.05, 0.04, 0.1, False, "obstacle", cfg) is None
    # a counted collision halts at once; a disabled monitor never halts
    assert Mon.decide(0.5, 0.5, 0.1, True, "obstacle", cfg).reason == "collision"
    assert Mon.decide(0.01, 0.2, 0.1, True, "wall", Mon.MonitorConfig(enabled=False)) is None
    assert Mon.blocked_message(0.123, "wall") == "blocked: stopped 0.12 m from a wall"


@pytest.fixture(scope="module")
def setup():
    from vlnjax.train import data as data_lib
    from vlnjax.voice import agents as AG
    from vlnjax.voice import robot as R

    nd = data_lib.from_synthetic("tiny", features="none")
    houses = nd.houses
    agent = AG.tier1(houses, "tiny")
    drv = R.RobotDriver(agent.world)
    return nd, houses, agent, drv


def _wall_approach(houses, h, node):
    """Heading from viewpoint ``node`` to its nearest wall face point, and a target 1.5 m behind that wall."""
    g = PH.house_geoms(jax.tree_util.tree_map(jnp.asarray, houses), M.ModelConfig())
    p = np.asarray(houses.vp_pos[h, node, :2])
    seg, mask = np.asarray(g["walls"]["seg"][h]), np.asarray(g["walls"]["mask"][h])
    a, b = seg[:, :2], seg[:, 2:]
    ab = b - a
    t = np.clip(((p - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-9), 0, 1)
    q = a + t[:, None] * ab
    d = np.where(mask, np.linalg.norm(q - p, axis=-1), np.inf)
    i = int(np.argmin(d))
    u = (q[i] - p) / d[i]
    return float(np.arctan2(u[0], u[1]) % (2 * np.pi)), p + u * (d[i] + 1.5)


def test_monitor_stops_a_robot_driven_at_a_wall_before_contact(setup):
    from vlnjax.voice import executor as EX

    nd, houses, agent, drv = setup
    h, node = 0, 0
    heading, target = _wall_approach(houses, h, node)
    st = drv.reset(EX.one_episode(h, node, heading))
    c0, surface0 = drv.nearest_surface(st)
    assert surface0 == "wall" and c0 > 0.2
    st1, rep = drv.drive(st, target, max_ticks=60, guided=False)
    assert rep.outcome == "blocked" and rep.surface == "wall"
    assert 0.0 < rep.min_clearance and 0.0 < rep.clearance <= drv.monitor.threshold + 0.1
    assert rep.collisions == 0 and int(st1.collisions[0]) == 0
    x0, y0, _ = drv.pose(st)
    x1, y1, _ = drv.pose(st1)
    assert np.hypot(x1 - x0, y1 - y0) > 0.05  # it did drive toward the wall
    # the same drive without the monitor reaches the wall: the physics ends the motion on contact and counts it
    st2, rep2 = drv.drive(st, target, max_ticks=60, guided=False, monitor=Mon.MonitorConfig(enabled=False))
    assert rep2.collisions > 0 and rep2.min_clearance < 0.01


def test_a_voice_plan_on_the_robot_by_waypoints(setup):
    from vlnjax.voice import executor as EX
    from vlnjax.voice import intent as I
    from vlnjax.env import constants as C

    nd, houses, agent, drv = setup
    h = 0
    rooms = sorted({int(houses.room_type[h, r]) for r in np.asarray(houses.vp_room[h])[np.asarray(houses.vp_mask[h])]})
    plan = I.plan_command(f"go to the {C.ROOM_TYPES[rooms[0]]}")
    events = []
    res = EX.Executor(agent, houses, robot=drv, budget=Mon.Budget(steps=6),
                      feedback=events.append).run(plan, h, 0, 0.0)
    r = res.subtasks[0]
    assert r.outcome in ("arrived", "gave_up", "blocked")
    assert len(r.poses) > 1 and len(r.nodes) == r.steps + 1
    # the graph executor on the same plan picks the same viewpoints while the robot tracks them
    g = EX.Executor(agent, houses).run(plan, h, 0, 0.0).subtasks[0]
    if r.outcome == "arrived":
        assert r.nodes == g.nodes
    assert [e.kind for e in events][:2] == ["plan", "start"]
