"""``RobotEnv``: the MJX robot behind the ``vlnjax.env.api`` interface (the VLN-CE analog of ``GraphNavEnv``).

    world = robot_world(data.world(), houses_np)        # + the occupancy grids (and optional goal-field table)
    env = RobotEnv(action_space="lowlevel", max_steps=60, observe=("view_feat",))
    obs, state = env.reset(world, episodes, key)
    obs, state, reward, done, info = env.step(world, state, action, key)

Action spaces:
- ``"lowlevel"``: the graph environment's low-level ids (6 logits, as its models): STOP 0, FORWARD 1 (0.25 m),
  LEFT 2 / RIGHT 3 (15 deg, VLN-CE), UP 4 / DOWN 5 tilt the camera 30 deg (no motion). Each action runs the
  feedback controller on the physics for ``control.lowlevel_substeps`` substeps.
- ``"panoramic"`` (waypoints): action k < K drives to neighbour slot k of the robot's current viewpoint (the
  viewpoint nearest its true position), K is STOP (the graph agents run on the robot unchanged).
- ``"wheels"``: the action is [B, 2] wheel speeds (rad/s) held for ``control.lowlevel_substeps`` substeps; STOP is
  not an action here (episodes end at ``max_steps``).

Observations are taken at the robot's TRUE pose (x, y, heading from the physics, camera at ``CAMERA_HEIGHT``):
``view_feat`` by the renderer + frozen encoder (``features.view_features``, noise-free); ``pano_feat`` the 36 views
rendered there; ``cand_feat`` / ``cand_angle`` of each neighbour of the current viewpoint as seen from the true
position. ``node`` is the viewpoint nearest the robot (graph agents and the graph metrics use it); ``pose`` the
true (x, y, heading, elevation).

Privileged signals: ``teacher_action`` is the continuous teacher (``teacher.teacher_action`` on the goal's grid
distance field; low-level only), ``labels`` the progress on the grid geodesic and the room of the nearest
viewpoint. ``record`` is the nearest viewpoint by default (so the one evaluator scores the robot with the graph
metrics unchanged) or, with ``record_pose=True``, a dict of node, pose [3] and collided for ``metrics`` on the
driven path. Collisions, clipped commands and NaN are counted in the state; a NaN ends the episode (``nan`` flag and
a RuntimeWarning from the step naming the batch rows; ``RobotEnv.check`` names them by episode id). The reward is the geodesic distance gained (+ the success bonus at
STOP), as the graph environment's.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from typing import Any, Optional

import flax.struct as struct
import jax
import jax.numpy as jnp
import numpy as np

from vlnjax.env import constants as C
from vlnjax.env.api import Observation, World, freeze
from vlnjax.env.graph_nav.dynamics import DOWN, STOP, UP
from vlnjax.env.graph_nav.geometry import angle_feature, view_angles, view_index
from vlnjax.env.perception import features as feat_lib
from vlnjax.env.perception import render as render_lib
from vlnjax.env.robot import control as ctl
from vlnjax.env.robot import grid as G
from vlnjax.env.robot import model as M
from vlnjax.env.robot import physics as P
from vlnjax.env.robot import teacher as T
from vlnjax.env.world.types import Episodes

ACTION_SPACES = ("lowlevel", "panoramic", "wheels")
OBS_FIELDS = ("view_feat", "pano_feat", "pano_angle", "cand_feat", "cand_angle", "cand_mask")
TILT = math.radians(C.HEADING_STEP)


@struct.dataclass
class RobotTables:
    """What the robot needs besides the World: the occupancy grids and, optionally, the goal-field table
    ``vp_fields [H, V, ny, nx]`` (``grid.viewpoint_fields``; without it the goal's field is computed at reset)."""

    grids: G.Grids
    vp_fields: Optional[Any] = None


def robot_world(world: World, grid_cfg: G.GridConfig = G.GridConfig(), vp_fields: bool = False,
                model_cfg: Optional[M.ModelConfig] = None, names=None) -> World:
    """``world`` with ``world.robot`` = RobotTables (grids of its houses; the goal-field table with
    ``vp_fields``). Host-side; checks the wall budget of ``model_cfg`` when given (error naming the house)."""
    if model_cfg is not None:
        M.check_budget(world.houses, model_cfg, names)
    grids = G.build_grids(world.houses, grid_cfg)
    table = None
    if vp_fields:
        table = G.viewpoint_fields(grids, world.houses, jnp.arange(world.houses.num_houses))
    return world.replace(robot=RobotTables(grids=grids, vp_fields=table))


@struct.dataclass
class RobotState:
    """B robots. Pose fields as ``GraphState`` (so code reading x / y / heading / node works on both)."""

    house: jax.Array  # [B] int32
    node: jax.Array  # [B] int32 viewpoint nearest the robot
    start: jax.Array  # [B] int32
    goal: jax.Array  # [B] int32
    x: jax.Array  # [B] float32
    y: jax.Array
    heading: jax.Array  # [B] R2R radians
    heading0: jax.Array  # [B] the start heading (the teacher's heading lattice: start + n * 15 deg)
    elevation: jax.Array  # [B] camera tilt
    t: jax.Array  # [B] int32 actions taken
    done: jax.Array  # [B] bool
    stopped: jax.Array  # [B] bool
    data: Any  # mjx.Data [B]
    goal_field: Any  # [B, ny, nx] goal geodesic field (None without grids)
    d0: jax.Array  # [B] geodesic start-goal distance on the grid (graph distance without grids)
    collisions: jax.Array  # [B] int32 actions stopped by a wall / obstacle
    collided: jax.Array  # [B] bool the last action collided
    clipped: jax.Array  # [B] int32 out-of-range commands clipped
    nan: jax.Array  # [B] bool the physics produced NaN (episode ended)


@dataclasses.dataclass(frozen=True)
class RobotEnv:
    action_space: str = "lowlevel"
    max_steps: int = 60
    observe: tuple = ("view_feat",)
    model: M.ModelConfig = M.ModelConfig()
    control: ctl.ControlConfig = ctl.ControlConfig()
    features: feat_lib.FeatureConfig = feat_lib.FeatureConfig()
    teacher: T.TeacherConfig = T.TeacherConfig(robot_radius=M.CHASSIS_RADIUS)
    success_reward: float = 3.0
    record_pose: bool = False

    def __post_init__(self):
        if self.action_space not in ACTION_SPACES:
            raise ValueError(f"RobotEnv.action_space must be one of {ACTION_SPACES}, got {self.action_space!r}")
        if not isinstance(self.max_steps, int) or self.max_steps < 1:
            raise ValueError(f"RobotEnv.max_steps must be a positive int, got {self.max_steps!r}")
        object.__setattr__(self, "observe", tuple(self.observe))
        bad = set(self.observe) - set(OBS_FIELDS)
        if bad:
            raise ValueError(f"RobotEnv.observe: unsupported field(s) {sorted(bad)}; supported: {OBS_FIELDS}")

    @property
    def substeps(self) -> int:
        return self.control.waypoint_substeps if self.action_space == "panoramic" else self.control.lowlevel_substeps

    # -- the interface ---------------------------------------------------------------------------

    def num_actions(self, world: World) -> int:
        if self.action_space == "panoramic":
            return world.houses.max_neighbours + 1
        return C.NUM_LOWLEVEL_ACTIONS

    def reset(self, world: World, episodes: Episodes, key=None):
        houses = world.houses
        h, s = episodes.house, episodes.start
        pos = houses.vp_pos[h, s]
        heading = P.wrap(episodes.heading.astype(jnp.float32))
        data = P.init_data(self.model, pos[:, 0], pos[:, 1], heading)
        field, d0 = None, houses.dist[h, s, episodes.goal]
        tables = world.robot
        if tables is not None:
            if tables.vp_fields is not None:
                field = tables.vp_fields[h, episodes.goal]
            else:
                field = G.distance_fields(tables.grids, h, houses.vp_pos[h, episodes.goal, :2])
            d0 = self._geodesic(tables.grids, h, field, pos[:, :2])
        b = h.shape[0]
        zi, zb = jnp.zeros(b, jnp.int32), jnp.zeros(b, bool)
        state = RobotState(house=h, node=s, start=s, goal=episodes.goal, x=pos[:, 0], y=pos[:, 1], heading=heading,
                           heading0=heading, elevation=jnp.zeros(b, jnp.float32), t=zi, done=zb, stopped=zb, data=data,
                           goal_field=field, d0=d0, collisions=zi, collided=zb, clipped=zi, nan=zb)
        return self.observation(world, state), state

    def step(self, world: World, state: RobotState, action, key=None):
        houses = world.houses
        geoms = jax.tree_util.tree_map(lambda a: a[state.house], P.house_geoms(houses, self.model))
        pose0 = jnp.stack([state.x, state.y, state.heading], -1)
        live = ~state.done
        cfg = self.control
        if self.action_space == "wheels":
            cmd, n_clip = ctl.clip_wheels(jnp.asarray(action, jnp.float32))
            controller, stop, tilt = ctl.raw_controller(cmd), jnp.zeros_like(live), 0.0
        else:
            action, n_clip = ctl.clip_action(jnp.asarray(action), self.num_actions(world))
            if self.action_space == "lowlevel":
                stop = action == STOP
                controller, _ = ctl.lowlevel_controller(pose0, action, cfg)
                tilt = jnp.where(action == UP, TILT, jnp.where(action == DOWN, -TILT, 0.0))
            else:
                k_max = houses.max_neighbours
                stop = action >= k_max
                slot = jnp.clip(action, 0, k_max - 1)
                valid = houses.nbr_mask[state.house, state.node, slot] & ~stop
                target = houses.vp_pos[state.house, houses.nbr[state.house, state.node, slot]][:, :2]
                target = jnp.where(valid[:, None], target, pose0[:, :2])  # a padded slot: stay
                controller, tilt = ctl.waypoint_controller(target, cfg, self._guide(world, state, target)), 0.0
        moving = live & ~stop
        data, info = P.drive(self.model, state.data, geoms, controller, self.substeps, active=moving)
        pose = P.pose_of(data.qpos)
        t = state.t + live.astype(jnp.int32)
        nan = state.nan | (live & info.nan)
        done = state.done | (live & stop) | (t >= self.max_steps) | nan
        new = state.replace(
            data=data, x=pose[:, 0], y=pose[:, 1], heading=pose[:, 2],
            elevation=jnp.clip(state.elevation + jnp.where(live, tilt, 0.0), -TILT, TILT),
            node=nearest_viewpoint(houses, state.house, pose[:, :2]), t=t, done=done,
            stopped=state.stopped | (live & stop), collisions=state.collisions + (live & info.collided),
            collided=live & info.collided, clipped=state.clipped + jnp.where(live, n_clip, 0), nan=nan)
        new = freeze(live, new, state)  # finished episodes change nothing (their physics step is discarded)
        reward = self._reward(world, state, new)
        jax.debug.callback(_warn_nan, live & info.nan, state.house, state.t)  # never silent, even under jit
        info = {"stopped": new.stopped, "collided": new.collided, "nan": new.nan,
                "min_clearance": jnp.where(live, info.min_clearance, jnp.inf)}  # metres to a surface in the action
        return self.observation(world, new), new, reward, new.done, info

    def teacher_action(self, world: World, state: RobotState) -> jnp.ndarray:
        """The continuous teacher's low-level action (needs ``world.robot``); waypoint mode: the graph teacher's
        next hop from the current viewpoint (STOP at the goal viewpoint)."""
        houses = world.houses
        if self.action_space == "panoramic":
            nxt = houses.next_hop[state.house, state.node, state.goal]
            is_next = (houses.nbr[state.house, state.node] == nxt[:, None]) & houses.nbr_mask[state.house, state.node]
            k = jnp.argmax(is_next, -1).astype(jnp.int32)
            return jnp.where(state.node == state.goal, houses.max_neighbours, k).astype(jnp.int32)
        if world.robot is None:
            raise ValueError("RobotEnv.teacher_action needs world.robot (the occupancy grids): build the world with "
                             "vlnjax.env.robot.env.robot_world(world)")
        pose = jnp.stack([state.x, state.y, state.heading], -1)
        return T.teacher_action(houses, world.robot.grids, state.house, state.goal_field, pose, self.teacher,
                                anchor=state.heading0)

    def labels(self, world: World, state: RobotState) -> dict:
        """progress_target = clip(1 - d(x_t) / d(x_0), -1, 1) on the grid geodesic (graph distance of the nearest
        viewpoint without grids); room_target = the room category of the nearest viewpoint."""
        d_t = self._goal_distance(world, state)
        d0 = state.d0
        progress = jnp.where(d0 > 0, jnp.clip(1.0 - d_t / jnp.where(d0 > 0, d0, 1.0), -1.0, 1.0), 1.0)
        return {"progress_target": progress, "room_target": world.room_label[state.house, state.node]}

    def record(self, state: RobotState):
        if not self.record_pose:
            return state.node
        return {"node": state.node, "pose": jnp.stack([state.x, state.y, state.heading], -1),
                "collided": state.collided}

    # -- helpers ---------------------------------------------------------------------------------

    def _guide(self, world: World, state: RobotState, target_xy):
        """The targets' grid distance fields for the waypoint controller (None without grids: straight lines).
        From the ``vp_fields`` table when the world has it, else computed here (one field per episode)."""
        tables = world.robot
        if tables is None:
            return None
        g = tables.grids
        if tables.vp_fields is not None:
            k = jnp.clip(jnp.asarray(state.node), 0, None)
            nxt = world.houses.nbr[state.house, k]  # [B, K]; the target is one of them (or the robot's own spot)
            d = jnp.sum((world.houses.vp_pos[state.house[:, None], nxt][..., :2] - target_xy[:, None]) ** 2, -1)
            field = tables.vp_fields[state.house, jnp.take_along_axis(nxt, jnp.argmin(d, -1)[:, None], 1)[:, 0]]
        else:
            field = G.distance_fields(g, state.house, target_xy)
        return field, g.origin[state.house], g.resolution, self.control.carrot_cells

    def _geodesic(self, grids, house, field, xy):
        return jax.vmap(lambda h, f, p: G.lookup(f, grids.origin[h], grids.resolution, p, grids.window))(
            house, field, xy)

    def _goal_distance(self, world: World, state: RobotState):
        if world.robot is None or state.goal_field is None:
            return world.houses.dist[state.house, state.node, state.goal]
        xy = jnp.stack([state.x, state.y], -1)
        d = self._geodesic(world.robot.grids, state.house, state.goal_field, xy)
        return jnp.where(jnp.isfinite(d), d, world.houses.dist[state.house, state.node, state.goal])

    def _reward(self, world: World, prev: RobotState, new: RobotState):
        d_prev, d_new = self._goal_distance(world, prev), self._goal_distance(world, new)
        stopped_now = new.stopped & ~prev.stopped
        bonus = jnp.where(d_prev < C.SUCCESS_RADIUS, self.success_reward, -self.success_reward)
        r = jnp.where(stopped_now, bonus, d_prev - d_new)
        return jnp.where(prev.done, 0.0, r).astype(jnp.float32)

    def camera_poses(self, state: RobotState):
        """[B, 5] camera pose (x, y, z, heading, elevation) at the robot's true pose."""
        z = jnp.full_like(state.x, C.CAMERA_HEIGHT)
        return jnp.stack([state.x, state.y, z, state.heading, state.elevation], -1)

    def observation(self, world: World, state: RobotState) -> Observation:
        houses = world.houses
        need = set(self.observe)
        b = state.x.shape[0]
        out = dict(node=state.node, t=state.t, pose=jnp.stack([state.x, state.y, state.heading, state.elevation], -1))
        if self.action_space == "panoramic":
            m = houses.nbr_mask[state.house, state.node]
            out["action_mask"] = jnp.concatenate([m, jnp.ones((b, 1), bool)], -1)
            out["cand_node"] = houses.nbr[state.house, state.node]
        else:
            out["action_mask"] = jnp.ones((b, C.NUM_LOWLEVEL_ACTIONS), bool)
        cam = self.camera_poses(state)
        if "view_feat" in need:
            out["view_feat"] = feat_lib.view_features(houses, state.house, cam, self.features)
        if need & {"pano_feat", "pano_angle", "cand_feat", "cand_angle", "cand_mask"}:
            vh, ve = view_angles()
            rel = P.rel_angle(vh - state.heading[:, None])
            out["pano_angle"] = angle_feature(rel, ve - state.elevation[:, None])
            if need & {"pano_feat", "cand_feat"}:
                poses = render_lib.panorama_poses(cam[:, :3])  # [B, 36, 5]
                hh = jnp.repeat(state.house, C.NUM_VIEWS)
                pano = feat_lib.view_features(houses, hh, poses.reshape(b * C.NUM_VIEWS, 5), self.features)
                pano = pano.reshape(b, C.NUM_VIEWS, -1)
                out["pano_feat"] = pano
            # each neighbour of the current viewpoint as seen from the TRUE position
            nb = houses.nbr[state.house, state.node]
            p1 = houses.vp_pos[state.house[:, None], nb]
            d = p1[..., :2] - jnp.stack([state.x, state.y], -1)[:, None]
            hd = P.wrap(jnp.arctan2(d[..., 0], d[..., 1]))
            el = jnp.arctan2(p1[..., 2] - C.CAMERA_HEIGHT, jnp.maximum(jnp.linalg.norm(d, axis=-1), 1e-6))
            out["cand_angle"] = angle_feature(P.rel_angle(hd - state.heading[:, None]), el - state.elevation[:, None])
            out["cand_mask"] = houses.nbr_mask[state.house, state.node]
            if "cand_feat" in need:
                out["cand_feat"] = jnp.take_along_axis(out["pano_feat"], view_index(hd, el)[..., None], 1)
        return Observation(**out)

    def check(self, state: RobotState, episode_ids=None) -> None:
        """Host-side: warn naming the episodes whose physics produced NaN (they were ended, never silently)."""
        bad = np.nonzero(np.asarray(state.nan))[0]
        if len(bad):
            names = [str(episode_ids[i]) if episode_ids is not None else f"episode {i}" for i in bad]
            warnings.warn(f"RobotEnv: the physics produced NaN in {', '.join(names)}; those episodes were ended "
                          "(state.nan) at their last finite state", RuntimeWarning, stacklevel=2)


def _warn_nan(fresh, house, t):
    """Host callback: warn naming the batch rows (episodes) whose physics produced NaN at this step."""
    bad = np.nonzero(np.asarray(fresh).reshape(-1))[0]
    if len(bad):
        h, tt = np.asarray(house).reshape(-1), np.asarray(t).reshape(-1)
        rows = ", ".join(f"row {i} (house {h[i]}, step {tt[i]})" for i in bad)
        warnings.warn(f"RobotEnv: the physics produced NaN in batch {rows}; those episodes were ended at their last "
                      "finite state (state.nan)", RuntimeWarning, stacklevel=2)


def nearest_viewpoint(houses, house, xy):
    """[B] index of the real viewpoint of each house nearest xy [B, 2] (planar distance)."""
    p = houses.vp_pos[house][..., :2]
    d = jnp.sum((p - xy[:, None]) ** 2, -1)
    return jnp.argmin(jnp.where(houses.vp_mask[house], d, jnp.inf), -1).astype(jnp.int32)


__all__ = ["RobotEnv", "RobotState", "RobotTables", "robot_world", "nearest_viewpoint"]
