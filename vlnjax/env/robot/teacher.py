"""The continuous teacher: the VLN-CE low-level action that follows the grid geodesic to the goal, and a pure
kinematic simulator of those actions (no physics) to check it.

Actions are the graph environment's low-level ids (``vlnjax.env.graph_nav.dynamics``): STOP 0, FORWARD 1 (0.25 m
along the heading), LEFT 2 and RIGHT 3 (15 deg; R2R headings run clockwise from +y, so LEFT lowers the heading).
Poses are (x, y, heading) in metres / radians, the convention of ``Observation.pose``.

The rule, per episode: STOP once the geodesic distance to the goal (``grid.lookup`` on the goal's field) is below
``stop_radius`` (or when the goal cannot be reached from here). Otherwise look at the 24 headings h + k * 15 deg
(k = -11 .. 12) the robot can face by turning: the point one FORWARD ahead on each, scored by its geodesic
distance to the goal; a heading whose probe (FORWARD plus the robot's radius) crosses a wall face is ruled out,
so a point behind a thin wall is never chosen, and so is one whose step passes closer than ``clearance`` to a wall
or obstacle (exact geometry, ``grid.clearance``), so the quantised 0.25 m / 15 deg motion does not clip corners
that the grid's cell-centre test lets through. The best k (ties and near-ties within ``slack`` go to the smaller
turn) gives FORWARD when k = 0, else LEFT for k < 0 and RIGHT for k > 0. While the robot turns in place the
candidates are the same absolute directions, so the choice does not move and turning converges. On the physics a
turn is 15 deg only to within the controller's tolerance, so the headings are snapped to the lattice
``anchor + n * 15 deg`` (``anchor``: the episode's start heading) before the candidates are laid out: otherwise a
candidate whose step passes exactly at the clearance limit can be ruled in from one heading and out from the one
15.0x deg away, and the teacher turns LEFT, RIGHT, LEFT, ... forever (small val_unseen episodes 136 and 242 did).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp

from vlnjax.env.constants import SUCCESS_RADIUS
from vlnjax.env.graph_nav.dynamics import FORWARD, LEFT, RIGHT, STOP
from vlnjax.env.robot import grid as G
from vlnjax.env.world.types import Houses

TWO_PI = 2.0 * math.pi
NUM_ACTIONS = 4  # STOP, FORWARD, LEFT, RIGHT


class TeacherError(ValueError):
    """A teacher / kinematics configuration that cannot work (names the field and the value)."""


@dataclasses.dataclass(frozen=True)
class TeacherConfig:
    """Lengths in metres, angles in degrees."""

    forward_step: float = 0.25
    turn_deg: float = 15.0
    stop_radius: float = 0.5  # STOP below this geodesic distance to the goal (inside the 3 m success radius)
    robot_radius: float = 0.105  # a heading is ruled out when FORWARD + this crosses a wall face
    clearance: float = 0.13  # ... or when the step comes closer than this to a wall / obstacle (exact geometry)
    samples: int = 3  # points along the step checked for clearance
    slack: float = 0.01  # near-ties (metres) go to the smaller turn: no zig-zag for millimetres

    def __post_init__(self):
        if not 0 < self.stop_radius < SUCCESS_RADIUS:
            raise TeacherError(f"TeacherConfig.stop_radius must be in (0, {SUCCESS_RADIUS}), got {self.stop_radius}")
        if not self.forward_step > 0:
            raise TeacherError(f"TeacherConfig.forward_step must be > 0, got {self.forward_step}")
        turns = 360.0 / self.turn_deg
        if not self.turn_deg > 0 or abs(turns - round(turns)) > 1e-6:
            raise TeacherError(f"TeacherConfig.turn_deg must divide 360, got {self.turn_deg}")

    @property
    def num_headings(self) -> int:
        return int(round(360.0 / self.turn_deg))

    def offsets(self) -> jax.Array:
        """Turn counts k of the candidate headings, -(n/2 - 1) .. n/2 (e.g. -11 .. 12 for 15 deg)."""
        n = self.num_headings
        return jnp.arange(-(n // 2 - 1), n // 2 + 1)


def unit(heading):
    """Direction (dx, dy) of an R2R heading (clockwise from +y): [..., 2]."""
    return jnp.stack([jnp.sin(heading), jnp.cos(heading)], -1)


def teacher_action(houses: Houses, grids: G.Grids, house, field, pose, cfg: TeacherConfig = TeacherConfig(),
                   anchor=None):
    """Low-level teacher actions. house [B] int; field [B, ny, nx] (each episode's goal field, ``grid.distance_field``
    or a row of ``grid.viewpoint_fields``); pose [B, >=3] (x, y, heading, ...); anchor [B] the heading lattice's
    origin (the start heading; default: each heading itself, i.e. no snapping). Returns [B] int32 in
    {STOP, FORWARD, LEFT, RIGHT}. Jittable."""
    anchor = pose[:, 2] if anchor is None else anchor
    return jax.vmap(lambda h, f, p, a: _one(houses, grids, h, f, p, a, cfg))(house, field, pose, anchor)


def snap_heading(heading, anchor, turn_deg: float):
    """The heading of the lattice ``anchor + n * turn_deg`` nearest ``heading`` (radians)."""
    step = math.radians(turn_deg)
    return anchor + step * jnp.round(((heading - anchor + math.pi) % TWO_PI - math.pi) / step)


def _one(houses, grids, h, field, pose, anchor, cfg):
    xy, heading = pose[:2], snap_heading(pose[2], anchor, cfg.turn_deg)
    origin, res, win = grids.origin[h], grids.resolution, grids.window
    here = G.lookup(field, origin, res, xy, win)
    ks = cfg.offsets()
    dirs = unit(heading + ks * math.radians(cfg.turn_deg))  # [n, 2]
    ahead = xy + cfg.forward_step * dirs
    probe = xy + (cfg.forward_step + cfg.robot_radius) * dirs
    blocked = G.crosses_wall(houses, h, jnp.broadcast_to(xy, probe.shape), probe)
    # Exact clearance along the step; a robot already closer than ``clearance`` may move without getting closer.
    frac = jnp.arange(1, cfg.samples + 1) / cfg.samples
    pts = xy + cfg.forward_step * frac[:, None, None] * dirs  # [S, n, 2]
    need = jnp.minimum(cfg.clearance, G.clearance(houses, h, xy) - 1e-3)
    tight = (G.clearance(houses, h, pts) < need).any(0)
    value = G.lookup(field, origin, res, ahead, win)
    score = jnp.where(blocked | tight, jnp.inf, value)
    # With every heading tight (wedged in a corner), fall back to the wall rule alone.
    score = jnp.where(jnp.isfinite(score).any(), score, jnp.where(blocked, jnp.inf, value))
    best = score.min()
    near = score <= best + cfg.slack
    k = ks[jnp.argmin(jnp.where(near, jnp.abs(ks), 10 * len(ks)))]
    act = jnp.where(k == 0, FORWARD, jnp.where(k < 0, LEFT, RIGHT))
    stop = (here < cfg.stop_radius) | ~jnp.isfinite(here) | ~jnp.isfinite(best)
    return jnp.where(stop, STOP, act).astype(jnp.int32)


# ----------------------------------------------------------------------------- kinematic check


def kinematic_step(houses: Houses, house, pose, action, cfg: TeacherConfig = TeacherConfig(),
                   robot_radius: float = 0.105, substeps: int = 5):
    """Ideal execution of low-level actions (no physics): turns are exact; FORWARD advances in ``substeps`` equal
    parts and halts at the last part that keeps ``grid.clearance >= robot_radius`` and crosses no wall (a halted
    FORWARD is a collision). house [B]; pose [B, 3]; action [B]. Returns (pose [B, 3], collided [B] bool)."""
    xy, heading = pose[:, :2], pose[:, 2]
    turn = jnp.where(action == LEFT, -1.0, jnp.where(action == RIGHT, 1.0, 0.0)) * math.radians(cfg.turn_deg)
    new_heading = jnp.mod(heading + turn, TWO_PI)
    fwd = action == FORWARD
    step = unit(heading) * (cfg.forward_step / substeps)

    def part(carry, _):
        p, ok = carry
        q = p + step
        good = ok & fwd & (G.clearance(houses, house, q) >= robot_radius) & ~G.crosses_wall(houses, house, p, q)
        return (jnp.where(good[:, None], q, p), good), None

    (new_xy, went), _ = jax.lax.scan(part, (xy, jnp.ones_like(fwd)), None, length=substeps)
    collided = fwd & ~went
    return jnp.concatenate([new_xy, new_heading[:, None]], -1), collided


def kinematic_rollout(houses: Houses, grids: G.Grids, house, field, pose0, max_steps: int,
                      cfg: TeacherConfig = TeacherConfig(), robot_radius: float = 0.105):
    """The teacher driven by ``kinematic_step`` for ``max_steps`` actions (one ``lax.scan``).

    house [B]; field [B, ny, nx] goal fields; pose0 [B, 3]. Returns dict: ``pose`` [B, T + 1, 3] (entry 0 the start;
    after STOP the pose repeats), ``action`` [T, B], ``live`` [T, B] (the action was taken), ``collisions`` [B]
    int32, ``steps`` [B] int32 (actions taken, the STOP included), ``stopped`` [B] bool."""
    b = pose0.shape[0]

    def body(carry, _):
        pose, done, coll, steps = carry
        a = teacher_action(houses, grids, house, field, pose, cfg)
        new, hit = kinematic_step(houses, house, pose, a, cfg, robot_radius)
        live = ~done
        pose = jnp.where(live[:, None], new, pose)
        coll = coll + (live & hit).astype(jnp.int32)
        steps = steps + live.astype(jnp.int32)
        done = done | (a == STOP)
        return (pose, done, coll, steps), (pose, a, live)

    init = (pose0.astype(jnp.float32), jnp.zeros(b, bool), jnp.zeros(b, jnp.int32), jnp.zeros(b, jnp.int32))
    (_, done, coll, steps), (poses, actions, live) = jax.lax.scan(body, init, None, length=max_steps)
    traj = jnp.concatenate([pose0[None].astype(jnp.float32), poses], 0).transpose(1, 0, 2)
    return dict(pose=traj, action=actions, live=live, collisions=coll, steps=steps, stopped=done)
