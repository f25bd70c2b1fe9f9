"""The MJX robot under the voice executor: waypoints driven in short monitored control ticks.

``RobotDriver`` holds two views of the same ``RobotEnv`` state (``RobotState``): a waypoint (``"panoramic"``)
environment whose observations the agent decides on (the viewpoint nearest the robot, its neighbours seen from the
true pose, rendered views when the agent needs them), and a ``"wheels"`` environment that steps the physics for
``tick_substeps`` substeps per call, so the monitor (``monitor.decide``) sees the robot every tick. Each tick the
wheel speeds come from the project's waypoint controller (``control.waypoint_controller``, steering at the carrot
on the target's grid distance field, as ``RobotEnv``'s waypoint actions do). Everything per tick is one jitted call
(compiled once per driver).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from vlnjax.env import api
from vlnjax.env.robot import control as ctl
from vlnjax.env.robot import env as E
from vlnjax.env.robot import grid as G
from vlnjax.env.robot import model as M
from vlnjax.env.robot import physics as PH
from vlnjax.voice import monitor as Mon

SUBSTEP_S = 0.02  # the MJX model's timestep


@dataclasses.dataclass
class DriveReport:
    outcome: str  # "arrived" | "blocked" | "collision" | "budget"
    clearance: float  # metres to the nearest surface at the end
    surface: str  # the nearest surface's kind at the end ("wall" / "obstacle")
    ticks: int
    poses: list  # [(x, y, heading)] after every tick
    min_clearance: float
    collisions: int  # the state's collision count at the end


class RobotDriver:
    """Drive B=1 robot by waypoints with the monitor (see the module doc)."""

    def __init__(self, world: api.World, observe: tuple = (), model: M.ModelConfig = M.ModelConfig(),
                 control: ctl.ControlConfig = ctl.ControlConfig(), tick_substeps: int = 5,
                 monitor: Mon.MonitorConfig = Mon.MonitorConfig()):
        if world.robot is None:
            world = E.robot_world(world, G.GridConfig(robot_radius=M.CHASSIS_RADIUS), model_cfg=model)
        self.world = world
        self.monitor = monitor
        self.control = control
        self.tick_s = tick_substeps * SUBSTEP_S
        self.max_ticks = max(1, control.waypoint_substeps // tick_substeps)
        self.pano = E.RobotEnv(action_space="panoramic", max_steps=10**9, observe=observe, model=model,
                               control=control)
        self.wheels = E.RobotEnv(action_space="wheels", max_steps=10**9, observe=(), model=model,
                                 control=dataclasses.replace(control, lowlevel_substeps=tick_substeps))
        geoms = PH.house_geoms(world.houses, model)
        grids = world.robot.grids

        def tick(world, state, target, field, guided):
            pose = jnp.stack([state.x, state.y, state.heading], -1)
            g = (field, grids.origin[state.house], grids.resolution, control.carrot_cells)
            cmd_g, fin_g = ctl.waypoint_controller(target, control, g)(pose, state.data.qvel, 0)
            cmd_s, fin_s = ctl.waypoint_controller(target, control, None)(pose, state.data.qvel, 0)
            cmd, finished = jnp.where(guided, cmd_g, cmd_s), jnp.where(guided, fin_g, fin_s)  # one compile for both
            _, new, _, _, info = self.wheels.step(world, state, cmd)
            return new, finished, info["collided"]

        def hold(world, state):
            _, new, _, _, _ = self.wheels.step(world, state, jnp.zeros((state.x.shape[0], 2), jnp.float32))
            return new

        def clearance(state):
            gh = jax.tree_util.tree_map(lambda a: a[state.house], geoms)
            dw, do = PH.surface_distances(gh, jnp.stack([state.x, state.y], -1))
            return dw.min(-1), do.min(-1)

        self._tick = jax.jit(tick)
        self._hold = jax.jit(hold)
        self._clearance = jax.jit(clearance)
        self._field = jax.jit(lambda house, xy: G.distance_fields(grids, house, xy))
        self._reset = jax.jit(lambda world, ep: self.pano.reset(world, ep))
        self._observe = jax.jit(lambda world, state: self.pano.observation(world, state))

    def reset(self, episodes):
        return self._reset(self.world, episodes)[1]

    def observe(self, state):
        return self._observe(self.world, state)

    def pose(self, state) -> tuple[float, float, float]:
        return float(state.x[0]), float(state.y[0]), float(state.heading[0])

    def nearest_surface(self, state) -> tuple[float, str]:
        w, o = (float(np.asarray(a)[0]) for a in self._clearance(state))
        return (w, "wall") if w <= o else (o, "obstacle")

    def drive(self, state, target_xy, max_ticks: int | None = None, monitor: Mon.MonitorConfig | None = None,
              guided: bool = True):
        """Drive toward ``target_xy`` (2,) until the controller reports arrival, the monitor halts it, or
        ``max_ticks``; ``guided``: steer along the grid geodesic (False: straight at the target). ``monitor``
        overrides the driver's. Returns (state, DriveReport)."""
        monitor = monitor or self.monitor
        target = jnp.asarray(np.asarray(target_xy, np.float32)[None])
        field = self._field(state.house, target)
        prev, _ = self.nearest_surface(state)
        low = prev
        poses = []
        max_ticks = max_ticks or self.max_ticks
        outcome, t = "budget", 0
        for t in range(1, max_ticks + 1):
            state, finished, collided = self._tick(self.world, state, target, field, jnp.asarray(guided))
            poses.append(self.pose(state))
            clear, surface = self.nearest_surface(state)
            low = min(low, clear)
            halt = Mon.decide(clear, prev, self.tick_s, bool(np.asarray(collided)[0]), surface, monitor)
            prev = clear
            if halt is not None:
                for _ in range(monitor.settle_ticks):
                    state = self._hold(self.world, state)
                    poses.append(self.pose(state))
                outcome = "collision" if halt.reason == "collision" else "blocked"
                break
            if bool(np.asarray(finished)[0]):
                outcome = "arrived"
                break
        clear, surface = self.nearest_surface(state)
        return state, DriveReport(outcome, clear, surface, t, poses, min(low, clear), int(np.asarray(state.collisions)[0]))
