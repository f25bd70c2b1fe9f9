"""Controllers: actions -> wheel speeds, run on the physics (``physics.drive``). All jittable, batched over B.

- VLN-CE low-level actions (the graph environment's ids): STOP 0, FORWARD 1 (0.25 m along the heading), LEFT 2 /
  RIGHT 3 (15 deg; R2R headings run clockwise, so LEFT lowers the heading). A feedback controller drives the
  remaining distance / angle to zero (proportional, saturated at the wheels' top speed) until it is within
  tolerance and at rest, or the substep budget ends; a FORWARD into a wall stops at it (``DriveInfo.collided``).
- Waypoint actions (the panoramic action space): action k < K drives to neighbour slot k of the viewpoint the
  robot is at (turn toward it, then drive with heading correction), K is STOP.
- Raw wheel speeds [B, 2] (rad/s, left, right), held for the substep budget.

Commands a user gives out of range (raw wheel speeds beyond ``model.MAX_WHEEL_SPEED``, action ids outside the
action space) are clipped and counted (``clipped``); the controllers' own outputs saturate by design (not counted).
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp

from vlnjax.env.graph_nav.dynamics import FORWARD, LEFT, RIGHT, STOP
from vlnjax.env.robot import model as M
from vlnjax.env.robot.physics import rel_angle, wrap

NUM_LOWLEVEL = 4  # STOP, FORWARD, LEFT, RIGHT


@dataclasses.dataclass(frozen=True)
class ControlConfig:
    """Gains and tolerances (metres, radians, seconds)."""

    forward_step: float = 0.25
    turn_deg: float = 15.0
    k_dist: float = 8.0  # 1/s: speed per metre left near the target ...
    decel: float = 2.0  # m/s^2: ... and at most sqrt(2 decel d) further out (brake in time, arrive fast)
    k_heading: float = 10.0  # 1/s: turn rate per radian of heading error
    pos_tol: float = 0.01  # a FORWARD is done within this (along the heading) ...
    heading_tol_deg: float = 0.5  # ... a TURN within this ...
    rest_speed: float = 0.03  # ... once slower than this (m/s, and rad/s for turning)
    arrive_tol: float = 0.1  # a waypoint is reached within this
    align_deg: float = 30.0  # waypoints: turn in place while the bearing is off by more than this
    lowlevel_substeps: int = 50  # budget per low-level action (1 s at 0.02 s)
    waypoint_substeps: int = 300  # budget per waypoint action (6 s: a 3.5 m edge at 0.5 m/s and the turn)

    def __post_init__(self):
        for f in ("forward_step", "turn_deg", "k_dist", "k_heading", "pos_tol", "heading_tol_deg", "arrive_tol"):
            if not getattr(self, f) > 0:
                raise ValueError(f"ControlConfig.{f} must be > 0, got {getattr(self, f)!r}")
        if self.lowlevel_substeps < 1 or self.waypoint_substeps < 1:
            raise ValueError("ControlConfig.lowlevel_substeps / waypoint_substeps must be >= 1, got "
                             f"{self.lowlevel_substeps}, {self.waypoint_substeps}")


def unit(heading):
    """Direction (dx, dy) of an R2R heading: [..., 2]."""
    return jnp.stack([jnp.sin(heading), jnp.cos(heading)], -1)


def wheel_speeds(v, rate):
    """Wheel speeds [..., 2] (left, right; rad/s) for forward speed v (m/s) and heading rate (rad/s, clockwise
    positive as R2R headings), both wheels scaled down together when one exceeds the top speed (the path's
    curvature is kept)."""
    # MuJoCo yaw rate = -heading rate = (w_r - w_l) r / track
    diff = -rate * M.TRACK / M.WHEEL_RADIUS
    mean = v / M.WHEEL_RADIUS
    w = jnp.stack([mean - diff / 2, mean + diff / 2], -1)
    scale = jnp.maximum(jnp.abs(w).max(-1, keepdims=True) / M.MAX_WHEEL_SPEED, 1.0)
    return w / scale


def clip_wheels(cmd):
    """Raw wheel commands [..., 2] -> (clipped to the actuator range, number of entries clipped [...])."""
    over = jnp.abs(cmd) > M.MAX_WHEEL_SPEED
    return jnp.clip(cmd, -M.MAX_WHEEL_SPEED, M.MAX_WHEEL_SPEED), over.sum(-1).astype(jnp.int32)


def clip_action(action, num_actions: int):
    """Integer actions outside [0, num_actions) -> (clipped, [B] int32 1 where clipped)."""
    bad = (action < 0) | (action >= num_actions)
    return jnp.clip(action, 0, num_actions - 1).astype(jnp.int32), bad.astype(jnp.int32)


def approach_speed(d, cfg: ControlConfig):
    """Speed command for d metres left (signed): proportional near the target, braking profile further out."""
    mag = jnp.minimum(cfg.k_dist * jnp.abs(d), jnp.sqrt(2 * cfg.decel * jnp.abs(d)))
    return jnp.sign(d) * mag


def lowlevel_controller(pose0, action, cfg: ControlConfig):
    """The feedback controller of one low-level action from poses pose0 [B, 3]. Returns ``ctrl(pose, qvel, i)``
    for ``physics.drive`` and the target heading [B]."""
    x0, h0 = pose0[:, :2], pose0[:, 2]
    turn = math.radians(cfg.turn_deg)
    h_target = wrap(h0 + jnp.where(action == LEFT, -turn, jnp.where(action == RIGHT, turn, 0.0)))
    fwd = action == FORWARD
    u0 = unit(h0)
    tol_h = math.radians(cfg.heading_tol_deg)

    def ctrl(pose, qvel, i):
        left = cfg.forward_step - jnp.sum((pose[:, :2] - x0) * u0, -1)  # metres still to go along the heading
        e_h = rel_angle(h_target - pose[:, 2])
        v = jnp.where(fwd, approach_speed(left, cfg), 0.0)
        speed = jnp.linalg.norm(qvel[:, :2], axis=-1)
        rate = jnp.abs(qvel[:, 5])
        done_f = (jnp.abs(left) < cfg.pos_tol) & (speed < cfg.rest_speed)
        done_t = (jnp.abs(e_h) < tol_h) & (rate < cfg.rest_speed)
        finished = jnp.where(fwd, done_f, done_t) | (action == STOP)
        return wheel_speeds(v, cfg.k_heading * e_h), finished

    return ctrl, h_target


def waypoint_controller(target_xy, cfg: ControlConfig):
    """Pose controller toward target_xy [B, 2]: turn in place while the bearing is off by more than
    ``align_deg``, else drive with speed ~ distance * cos(bearing error) and heading correction."""
    align = math.radians(cfg.align_deg)

    def ctrl(pose, qvel, i):
        d = target_xy - pose[:, :2]
        dist = jnp.linalg.norm(d, axis=-1)
        bearing = jnp.arctan2(d[:, 0], d[:, 1])  # R2R heading of the target
        e_h = rel_angle(bearing - pose[:, 2])
        v = jnp.where(jnp.abs(e_h) > align, 0.0, approach_speed(dist, cfg) * jnp.cos(e_h))
        rate = jnp.where(dist > cfg.arrive_tol, cfg.k_heading * e_h, 0.0)
        speed = jnp.linalg.norm(qvel[:, :2], axis=-1)
        finished = (dist < cfg.arrive_tol) & (speed < 5 * cfg.rest_speed)
        return wheel_speeds(v, rate), finished

    return ctrl


def raw_controller(cmd):
    """Hold wheel speeds cmd [B, 2] (already clipped) for the whole budget."""

    def ctrl(pose, qvel, i):
        return cmd, jnp.zeros(cmd.shape[:1], bool)

    return ctrl
