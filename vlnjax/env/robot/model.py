"""The robot's MuJoCo model and the per-house collision geometry (static structure, batched house data).

A TurtleBot3-like differential drive: a free-floating base (1 kg, centre of mass at the axle), two driven wheels
(hinge joints with velocity actuators, radius 0.033 m, track 0.16 m) and two frictionless ball casters (front and
back; with one caster the base tipped over under braking), all of them spheres against the floor plane (the
cheapest MJX pair). The chassis is a sphere of radius 0.105 m (the robot's footprint) that touches only walls and
obstacles; the wheels and casters touch only the floor (``contype`` / ``conaffinity`` bits), so MJX builds exactly
those pairs. The floor and casters are frictionless (``condim`` 1: a contact takes the larger condim of its two
geoms), the wheels have friction 1; walls are frictionless (the robot slides along them, as in VLN-CE).

The house is data, not structure: the model has a fixed budget of wall and obstacle slots and every house fills
them through ``geom_pos`` / ``geom_size`` / ``geom_quat`` / ``geom_rbound`` (``house_geoms``, jittable), unused
slots parked far away, so one compiled program serves any stack of houses. Wall geom types (``layout``):

- ``"capsule"``: each wall face is a horizontal capsule of the half wall thickness whose surface is the face (its
  axis on the wall's centre line at the chassis' height): sphere-capsule is a closed-form distance in MJX.
- ``"box"``: each face as a box of the wall's thickness (MJX collides sphere-box with its general convex routine).
- ``"nearby"``: capsules, but only ``nearby_walls`` / ``nearby_obstacles`` slots, refilled before every physics
  substep with the walls / obstacles nearest the robot (``physics.nearby``): the physics then sees a few pairs
  instead of the whole house.
- ``"heightfield"``: the house as one elevation map on a lattice of ``hfield_res`` metres (walls and obstacles
  raised, ``elevation``), of which MJX sees the ``hfield_vertices``-square window around the robot, rewritten before
  every substep from the nearest walls / obstacles (one sphere-heightfield pair; the window moves by whole cells,
  so the surface is the whole-house map's). The ramps are linear in the signed distance to the footprints, so at
  the chassis' height the surface is the exact face (see ``elevation``).

Obstacles (large furniture: ``grid.obstacle_mask``'s rule, objects starting below 0.3 m and taller than 0.05 m) are
vertical cylinders (sphere-cylinder is a MJX primitive). Lengths in metres, the houses' x / y frame, z up.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax.numpy as jnp
import mujoco
import numpy as np

from vlnjax.env.world.house import WALL_HALF

WHEEL_RADIUS = 0.033
TRACK = 0.16  # distance between the wheel contact points
CHASSIS_RADIUS = 0.105  # the robot's footprint radius (the occupancy grid's robot_radius)
CHASSIS_Z = 0.08  # chassis sphere centre above the axle; its centre is at WHEEL_RADIUS + CHASSIS_Z above the floor
CASTER_RADIUS = 0.015
CASTER_X = 0.08
MAX_WHEEL_SPEED = 15.0  # rad/s: 0.5 m/s top speed (a TurtleBot3 Burger's motors give 0.22 m/s; faster = fewer steps)
OBSTACLE_HEIGHT = 0.3  # objects starting below this height block the robot ...
MIN_OBSTACLE_TOP = 0.05  # ... unless flatter than this (rugs)
WALL_TOP = 1.0  # box walls span z 0..WALL_TOP (only the chassis height matters)
PARK = 1.0e4  # unused slots sit here, far from every house and from each other
HFIELD_TOP = 0.3  # metres: the elevation map's ceiling (above the chassis' top, 0.218 m)
HFIELD_MAX_RES = 0.05  # metres: the coarsest elevation lattice (ramp inset 0.017 m < WALL_HALF / 2)
LAYOUTS = ("capsule", "box", "nearby", "heightfield")
IMPLS = ("jax", "warp")  # MJX implementations (warp: NVIDIA GPUs, ``mujoco-mjx[warp]``)
WALL_GROUP, ROBOT_GROUP = 2, 1  # contype/conaffinity bits: walls/obstacles <-> chassis, floor <-> wheels/casters


class WallBudgetError(ValueError):
    """A house has more walls or obstacles than the model's padded geom budget (names the house and the budget)."""


@dataclasses.dataclass(frozen=True)
class ModelConfig:
    """Static structure of the robot model (hashable: one compiled program per config)."""

    layout: str = "nearby"  # fastest measured (docs/benchmarks.md: CPU B=64, 4.9 k vs capsule 1.3 k, box 0.7 k steps/s)
    impl: str = "jax"  # MJX implementation; "warp" is untested here (no GPU this session)
    wall_budget: int = 96  # wall slots ("capsule" / "box"); the houses' wall faces must fit (r2r: up to 74)
    obstacle_budget: int = 48  # obstacle slots (r2r houses: up to 41)
    nearby_walls: int = 8  # slots refilled per substep ("nearby")
    nearby_obstacles: int = 4
    timestep: float = 0.02  # seconds per physics substep
    iterations: int = 4  # constraint solver iterations (Newton)
    ls_iterations: int = 6
    wheel_kv: float = 0.05  # velocity actuator gain (N m per rad/s)
    wheel_armature: float = 0.001  # kg m^2: the geared motor's reflected rotor inertia (steadies the wheel DOF)
    wheel_torque: float = 0.2  # N m motor limit: more only spins the wheel and pitches the base up (a wheelie)
    hfield_res: float = 0.05  # "heightfield": metres between elevation samples

    def __post_init__(self):
        if self.layout not in LAYOUTS:
            raise ValueError(f"ModelConfig.layout must be one of {LAYOUTS}, got {self.layout!r}")
        if self.impl not in IMPLS:
            raise ValueError(f"ModelConfig.impl must be one of {IMPLS}, got {self.impl!r}")
        for f in ("wall_budget", "obstacle_budget", "nearby_walls", "nearby_obstacles", "iterations"):
            if int(getattr(self, f)) < 1:
                raise ValueError(f"ModelConfig.{f} must be >= 1, got {getattr(self, f)!r}")
        # coarser lattices need shallower ramps whose inset grows past the wall's half thickness (0.03 m at 0.06 m,
        # 0.15 m at 0.1 m: physics._ramp), so a thin wall's crest sinks below the chassis' contact height
        if not 0.01 <= self.hfield_res <= HFIELD_MAX_RES:
            raise ValueError(f"ModelConfig.hfield_res must be in [0.01, {HFIELD_MAX_RES}] m, got {self.hfield_res!r}")
        if not 0 < self.timestep <= 0.05:
            raise ValueError(f"ModelConfig.timestep must be in (0, 0.05] s, got {self.timestep!r}")

    @property
    def per_substep(self) -> bool:
        """Whether the house geometry in the model follows the robot (rewritten before every substep)."""
        return self.layout in ("nearby", "heightfield")

    @property
    def wall_slots(self) -> int:
        """Wall geoms in the model (the heightfield layout has none: its walls are in the elevation map)."""
        return {"nearby": self.nearby_walls, "heightfield": 0}.get(self.layout, self.wall_budget)

    @property
    def obstacle_slots(self) -> int:
        return {"nearby": self.nearby_obstacles, "heightfield": 0}.get(self.layout, self.obstacle_budget)

    @property
    def hfield_vertices(self) -> int:
        """Vertices per side of the window MJX sees: it covers the chassis plus 1.5 cells each side (the window's
        centre is the lattice point nearest the robot, and MJX tests the cells under the sphere's bounding box)."""
        return 2 * math.ceil((CHASSIS_RADIUS + 1.5 * self.hfield_res) / self.hfield_res) + 1

    @property
    def wall_type(self) -> str:
        return "box" if self.layout == "box" else "capsule"


def mjcf(cfg: ModelConfig, hfield_map=None) -> str:
    """The MJCF text of the model: floor, robot, ``wall_slots`` walls and ``obstacle_slots`` cylinders (parked);
    "heightfield": the window's heightfield, or with ``hfield_map = (nrow, ncol, half_x, half_y)`` a whole-house
    map of that shape (plain MuJoCo's reference model)."""
    wall_geom = (f'type="{cfg.wall_type}" contype="{WALL_GROUP}" conaffinity="0" condim="1" '
                 f'size="{WALL_HALF} {WALL_HALF} {WALL_HALF}"')
    walls = "".join(f'<geom name="wall{i}" {wall_geom} pos="{PARK + 3 * i} {PARK} 0"/>' for i in range(cfg.wall_slots))
    obst = "".join(f'<geom name="obst{i}" type="cylinder" contype="{WALL_GROUP}" conaffinity="0" condim="1" '
                   f'size="0.1 0.1" pos="{PARK + 3 * i} {-PARK} 0"/>' for i in range(cfg.obstacle_slots))
    asset, hfield = "", ""
    if cfg.layout == "heightfield":
        n, half = cfg.hfield_vertices, (cfg.hfield_vertices - 1) / 2 * cfg.hfield_res
        nrow, ncol, hx, hy = hfield_map or (n, n, half, half)
        asset = f'<asset><hfield name="house" nrow="{nrow}" ncol="{ncol}" size="{hx} {hy} {HFIELD_TOP} 0.05"/></asset>'
        hfield = (f'<geom name="hfield" type="hfield" hfield="house" contype="{WALL_GROUP}" conaffinity="0" '
                  f'condim="1" pos="{PARK} {PARK} 0"/>')
    floor_pair = f'contype="0" conaffinity="{ROBOT_GROUP}"'
    wheel = (f'<geom type="sphere" size="{WHEEL_RADIUS}" mass="0.1" {floor_pair} condim="3" '
             f'friction="1 0.005 0.0001"/>')
    half = TRACK / 2
    return f"""<mujoco model="vlnjax_robot">
  <option timestep="{cfg.timestep}" integrator="implicitfast" cone="pyramidal" solver="Newton"
          iterations="{cfg.iterations}" ls_iterations="{cfg.ls_iterations}"/>
  {asset}
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1" contype="{ROBOT_GROUP}" conaffinity="0" condim="1"/>
    <body name="base" pos="0 0 {WHEEL_RADIUS}">
      <freejoint name="base"/>
      <inertial pos="0 0 0" mass="1.0" diaginertia="0.006 0.006 0.008"/>
      <geom name="chassis" type="sphere" size="{CHASSIS_RADIUS}" pos="0 0 {CHASSIS_Z}" contype="0"
            conaffinity="{WALL_GROUP}" condim="1"/>
      <geom name="caster_back" type="sphere" size="{CASTER_RADIUS}" pos="{-CASTER_X} 0 {CASTER_RADIUS - WHEEL_RADIUS}"
            {floor_pair} condim="1"/>
      <geom name="caster_front" type="sphere" size="{CASTER_RADIUS}" pos="{CASTER_X} 0 {CASTER_RADIUS - WHEEL_RADIUS}"
            {floor_pair} condim="1"/>
      <body name="wheel_left" pos="0 {half} 0"><joint name="left" type="hinge" axis="0 1 0" armature="{cfg.wheel_armature}"/>{wheel}</body>
      <body name="wheel_right" pos="0 {-half} 0"><joint name="right" type="hinge" axis="0 1 0" armature="{cfg.wheel_armature}"/>{wheel}</body>
    </body>
    {walls}{obst}{hfield}
  </worldbody>
  <actuator>
    <velocity name="left" joint="left" kv="{cfg.wheel_kv}" ctrllimited="true"
              ctrlrange="{-MAX_WHEEL_SPEED} {MAX_WHEEL_SPEED}" forcelimited="true"
              forcerange="{-cfg.wheel_torque} {cfg.wheel_torque}"/>
    <velocity name="right" joint="right" kv="{cfg.wheel_kv}" ctrllimited="true"
              ctrlrange="{-MAX_WHEEL_SPEED} {MAX_WHEEL_SPEED}" forcelimited="true"
              forcerange="{-cfg.wheel_torque} {cfg.wheel_torque}"/>
  </actuator>
</mujoco>"""


@functools.lru_cache(maxsize=8)
def mj_model(cfg: ModelConfig) -> mujoco.MjModel:
    """The (cached) MuJoCo model of a config."""
    return mujoco.MjModel.from_xml_string(mjcf(cfg))


def slot_ids(cfg: ModelConfig) -> tuple[np.ndarray, np.ndarray]:
    """Geom ids of the wall slots [Ws] and obstacle slots [Os] in the model."""
    m = mj_model(cfg)
    walls = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"wall{i}") for i in range(cfg.wall_slots)],
                     np.int32)
    obst = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"obst{i}")
                     for i in range(cfg.obstacle_slots)], np.int32)
    return walls, obst


def hfield_geom(cfg: ModelConfig) -> int:
    """Geom id of the heightfield ("heightfield" layout)."""
    return mujoco.mj_name2id(mj_model(cfg), mujoco.mjtObj.mjOBJ_GEOM, "hfield")


def chassis_height() -> float:
    """Height of the chassis sphere's centre above the floor (where the capsule walls' axes are)."""
    return WHEEL_RADIUS + CHASSIS_Z


def obstacle_mask(houses) -> jnp.ndarray:
    """[..., O] bool: objects the robot collides with (the occupancy grid uses the same rule)."""
    z = houses.obj_z
    return houses.obj_mask & (z[..., 0] < OBSTACLE_HEIGHT) & (z[..., 1] > MIN_OBSTACLE_TOP)


_Q_ALONG_X = (math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0)  # local z -> world x
_Q_ALONG_Y = (math.cos(math.pi / 4), -math.sin(math.pi / 4), 0.0, 0.0)  # local z -> world y


def wall_lines(houses):
    """Each wall face as the centre line of its wall: (a [..., W, 2], b [..., W, 2], along_x [..., W] bool).

    A face is inset WALL_HALF from its room's boundary, so the line one WALL_HALF behind the face (away from the
    room's centre) is the wall's centre line; a capsule of radius WALL_HALF on it has the face as its surface."""
    seg = houses.wall_seg
    room = jnp.take_along_axis(houses.room_box, houses.wall_room[..., None], -2)  # [..., W, 4]
    centre = jnp.stack([(room[..., 0] + room[..., 2]) / 2, (room[..., 1] + room[..., 3]) / 2], -1)
    along_x = jnp.abs(seg[..., 3] - seg[..., 1]) < 1e-6
    mid = (seg[..., :2] + seg[..., 2:]) / 2
    out = jnp.sign(mid - centre) * jnp.stack([~along_x, along_x], -1)  # outward normal (axis-aligned)
    shift = WALL_HALF * out
    return seg[..., :2] + shift, seg[..., 2:] + shift, along_x


def house_geoms(houses, cfg: ModelConfig) -> dict:
    """Per-house collision geometry of every wall face and obstacle: ``walls`` and ``obstacles`` dicts of
    pos [..., N, 3], size [..., N, 3], quat [..., N, 4], rbound [..., N] and mask [..., N] (N = the houses' padded
    W or O; masked entries parked). ``"capsule"`` / ``"box"`` fill the model's slots with them directly
    (``check_budget`` first); ``"nearby"`` picks slots from them every substep. Jittable (NumPy houses too)."""
    a, b, along_x = wall_lines(houses)
    wmask = houses.wall_mask
    mid = (a + b) / 2
    length = jnp.linalg.norm(b - a, axis=-1)
    zc = chassis_height()
    n_w = wmask.shape[-1]
    park_w = jnp.stack([PARK + 3.0 * jnp.arange(n_w), jnp.full(n_w, PARK), jnp.zeros(n_w)], -1)
    if cfg.wall_type == "capsule":
        half = jnp.maximum(length / 2 - WALL_HALF, 1e-3)  # caps end at the segment's ends (door edges exact)
        size = jnp.stack([jnp.full_like(half, WALL_HALF), half, jnp.zeros_like(half)], -1)
        pos = jnp.concatenate([mid, jnp.full(mid.shape[:-1] + (1,), zc)], -1)
        quat = jnp.where(along_x[..., None], jnp.asarray(_Q_ALONG_X), jnp.asarray(_Q_ALONG_Y))
        rbound = WALL_HALF + half
    else:
        hx = jnp.where(along_x, length / 2, WALL_HALF)
        hy = jnp.where(along_x, WALL_HALF, length / 2)
        size = jnp.stack([hx, hy, jnp.full_like(hx, WALL_TOP / 2)], -1)
        pos = jnp.concatenate([mid, jnp.full(mid.shape[:-1] + (1,), WALL_TOP / 2)], -1)
        quat = jnp.broadcast_to(jnp.asarray([1.0, 0, 0, 0]), size.shape[:-1] + (4,))
        rbound = jnp.linalg.norm(size, axis=-1)
    walls = dict(pos=jnp.where(wmask[..., None], pos, park_w), size=size, quat=quat,
                 rbound=jnp.where(wmask, rbound, WALL_HALF), mask=wmask)
    omask = obstacle_mask(houses)
    n_o = omask.shape[-1]
    park_o = jnp.stack([PARK + 3.0 * jnp.arange(n_o), jnp.full(n_o, -PARK), jnp.zeros(n_o)], -1)
    r = houses.obj_radius
    z0, z1 = houses.obj_z[..., 0], houses.obj_z[..., 1]
    opos = jnp.concatenate([houses.obj_pos, ((z0 + z1) / 2)[..., None]], -1)
    osize = jnp.stack([r, jnp.maximum((z1 - z0) / 2, 1e-3), jnp.zeros_like(r)], -1)
    obstacles = dict(pos=jnp.where(omask[..., None], opos, park_o), size=osize,
                     quat=jnp.broadcast_to(jnp.asarray([1.0, 0, 0, 0]), osize.shape[:-1] + (4,)),
                     rbound=jnp.where(omask, jnp.linalg.norm(osize, axis=-1), 0.1), mask=omask)
    return dict(walls=walls, obstacles=obstacles)


def check_budget(houses, cfg: ModelConfig, names=None) -> None:
    """Host-side: raise ``WallBudgetError`` naming the first house whose walls (or obstacles) exceed the model's
    slots ("capsule" / "box": every wall is a slot; "nearby" / "heightfield" have no house-size limit)."""
    if cfg.per_substep:
        return
    n_walls = np.asarray(houses.wall_mask).sum(-1)
    n_obst = np.asarray(obstacle_mask(houses)).sum(-1)
    for what, counts, budget, field in (("walls", n_walls, cfg.wall_budget, "wall_budget"),
                                        ("obstacles", n_obst, cfg.obstacle_budget, "obstacle_budget")):
        over = np.nonzero(counts > budget)[0]
        if len(over):
            h = int(over[0])
            name = names[h] if names is not None else f"house {h}"
            raise WallBudgetError(f"{name} has {int(counts[h])} {what}, more than the robot model's budget "
                                  f"ModelConfig.{field}={budget}; raise it (one compile per budget)")
