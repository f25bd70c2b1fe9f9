"""MJX physics of the robot: poses <-> MuJoCo state, the per-house model, and the substep loop.

One MJX model (``model.ModelConfig``) serves every house: per substep each episode's model is the shared one with
its house's wall / obstacle slots written into ``geom_pos`` / ``geom_size`` / ``geom_quat`` / ``geom_rbound``
(``slots``), so the batch is ``vmap`` over (model fields, ``mjx.Data``). ``drive`` runs a controller for a fixed
number of substeps as one ``lax.scan``: each substep asks the controller for wheel speeds, steps the physics, and
watches the clearance to the walls (a motion into a wall ends it: the wheels are stopped and a collision counted)
and NaNs (the last finite state is kept and the episode flagged).

Poses are ``(x, y, heading)`` with the R2R heading (radians clockwise from +y, ``vlnjax.env.api``); MuJoCo's yaw
is counter-clockwise from +x, so ``yaw = pi/2 - heading``.
"""

from __future__ import annotations

import functools
import math

import flax.struct as struct
import jax
import jax.numpy as jnp
import mujoco.mjx as mjx

from vlnjax.env.robot import model as M
from vlnjax.env.world.house import WALL_HALF

TWO_PI = 2.0 * math.pi
CONTACT_TOL = 0.005  # metres: a chassis this close to a wall / obstacle surface touches it


@functools.lru_cache(maxsize=8)
def mjx_model(cfg: M.ModelConfig):
    """The (cached) MJX model of a config, with the slots' geom ids. Built concretely even when first asked for
    inside a trace (the cache outlives it)."""
    with jax.ensure_compile_time_eval():
        return mjx.put_model(M.mj_model(cfg), impl=cfg.impl), M.slot_ids(cfg)


@struct.dataclass
class DriveInfo:
    """What happened during one action (per episode): collided [B] bool (a motion was stopped by a wall or
    obstacle), nan [B] bool (the physics produced NaN; the state is the last finite one), substeps [B] int32
    (substeps the controller was active), min_clearance [B] float32 (metres to the nearest surface, <0 inside)."""

    collided: jax.Array
    nan: jax.Array
    substeps: jax.Array
    min_clearance: jax.Array


def wrap(a):
    return jnp.mod(a, TWO_PI)


def rel_angle(a):
    return a - TWO_PI * jnp.round(a / TWO_PI)


def qpos_of_pose(x, y, heading):
    """[..., 9] qpos: base at (x, y, axle height) with the given R2R heading, wheels at angle 0."""
    half = (math.pi / 2 - heading) / 2
    z = jnp.zeros_like(x)
    return jnp.stack([x, y, z + M.WHEEL_RADIUS, jnp.cos(half), z, z, jnp.sin(half), z, z], -1)


def pose_of(qpos):
    """[..., 3] (x, y, heading) of the base from qpos [..., 9] (the yaw of its quaternion)."""
    w, qx, qy, qz = qpos[..., 3], qpos[..., 4], qpos[..., 5], qpos[..., 6]
    yaw = jnp.arctan2(2 * (w * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    return jnp.stack([qpos[..., 0], qpos[..., 1], wrap(math.pi / 2 - yaw)], -1)


def velocity_of(qvel):
    """[..., 2] (forward speed m/s along the heading is not needed: planar speed, heading rate rad/s clockwise)."""
    return jnp.stack([jnp.linalg.norm(qvel[..., :2], axis=-1), -qvel[..., 5]], -1)


def init_data(cfg: M.ModelConfig, x, y, heading):
    """Batched ``mjx.Data`` [B] at rest at the given poses (x, y, heading [B])."""
    m, _ = mjx_model(cfg)
    with jax.ensure_compile_time_eval():
        d0 = mjx.make_data(m, impl=cfg.impl)
    qpos = qpos_of_pose(jnp.asarray(x, jnp.float32), jnp.asarray(y, jnp.float32),
                        jnp.asarray(heading, jnp.float32))
    data = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, qpos.shape[:1] + a.shape), d0)
    return data.replace(qpos=qpos)


def _seg_dist(p, seg):
    """Distance from points p [..., 2] to segments seg [..., N, 4]: [..., N]."""
    a, b = seg[..., :2], seg[..., 2:]
    ab = b - a
    t = jnp.clip(jnp.sum((p[..., None, :] - a) * ab, -1) / jnp.maximum(jnp.sum(ab * ab, -1), 1e-12), 0.0, 1.0)
    q = a + t[..., None] * ab
    return jnp.linalg.norm(p[..., None, :] - q, axis=-1)


def surface_distances(geoms: dict, xy):
    """Distances from the chassis surface at xy [..., 2] to every wall [..., W] and obstacle [..., O] surface
    (exact for the capsule geometry; parked entries are far). Negative: overlapping."""
    w, o = geoms["walls"], geoms["obstacles"]
    dw = _seg_dist(xy, w["seg"]) - WALL_HALF - M.CHASSIS_RADIUS
    do = jnp.linalg.norm(xy[..., None, :] - o["pos"][..., :2], axis=-1) - o["size"][..., 0] - M.CHASSIS_RADIUS
    return jnp.where(w["mask"], dw, jnp.inf), jnp.where(o["mask"], do, jnp.inf)


def clearance(geoms: dict, xy):
    """[...] metres from the chassis to the nearest wall or obstacle surface (negative when penetrating)."""
    dw, do = surface_distances(geoms, xy)
    return jnp.minimum(dw.min(-1), do.min(-1))


def house_geoms(houses, cfg: M.ModelConfig) -> dict:
    """``model.house_geoms`` plus each wall's capsule axis ``seg`` [..., W, 4] (for the clearance)."""
    g = M.house_geoms(houses, cfg)
    a, b, along_x = M.wall_lines(houses)
    # the capsule's axis is the centre line shortened by WALL_HALF at both ends (caps end at the face's ends)
    d = b - a
    n = jnp.linalg.norm(d, axis=-1, keepdims=True)
    u = d / jnp.maximum(n, 1e-9)
    cut = jnp.minimum(WALL_HALF, n / 2 - 1e-3)
    g["walls"]["seg"] = jnp.concatenate([a + cut * u, b - cut * u], -1)
    return g


def _take(part: dict, idx):
    """Rows ``idx`` [..., k] of a geometry part (leaves [..., N, ...])."""
    return {k: jnp.take_along_axis(v, idx.reshape(idx.shape + (1,) * (v.ndim - idx.ndim)), idx.ndim - 1)
            for k, v in part.items()}


def _fill(part: dict, n_slots: int, park_y: float):
    """Real entries first, then parked ones, to exactly ``n_slots`` rows (the caller checked the budget)."""
    n = part["mask"].shape[-1]
    order = jnp.argsort(~part["mask"], axis=-1, stable=True)
    part = _take(part, order[..., :min(n, n_slots)])
    if n < n_slots:
        k = n_slots - n
        lead = part["mask"].shape[:-1]
        park = jnp.stack([M.PARK + 3.0 * (n + jnp.arange(k)), jnp.full(k, park_y), jnp.zeros(k)], -1)
        extra = dict(pos=jnp.broadcast_to(park, lead + (k, 3)), size=jnp.full(lead + (k, 3), 0.05),
                     quat=jnp.broadcast_to(jnp.asarray([1.0, 0, 0, 0]), lead + (k, 4)),
                     rbound=jnp.full(lead + (k,), 0.1), mask=jnp.zeros(lead + (k,), bool))
        if "seg" in part:
            extra["seg"] = jnp.zeros(lead + (k, 4))
        part = {key: jnp.concatenate([part[key], extra[key]], -2 if part[key].ndim > len(lead) + 1 else -1)
                for key in part}
    return part


def slots(geoms: dict, cfg: M.ModelConfig, xy=None) -> dict:
    """The geometry written into the model's slots: all walls / obstacles ("capsule", "box"), or the nearest
    ``nearby_walls`` / ``nearby_obstacles`` to the robot at xy [..., 2] ("nearby")."""
    if cfg.layout != "nearby":
        return dict(walls=_fill(geoms["walls"], cfg.wall_slots, M.PARK),
                    obstacles=_fill(geoms["obstacles"], cfg.obstacle_slots, -M.PARK))
    dw, do = surface_distances(geoms, xy)
    out = {}
    for name, dist, k in (("walls", dw, cfg.nearby_walls), ("obstacles", do, cfg.nearby_obstacles)):
        part = geoms[name]
        if dist.shape[-1] < k:
            out[name] = _fill(part, k, M.PARK if name == "walls" else -M.PARK)
        else:
            _, idx = jax.lax.top_k(-dist, k)
            out[name] = _take(part, idx)
    return out


def model_with(cfg: M.ModelConfig, sl: dict):
    """The shared MJX model with one episode's slot geometry written in (``sl`` unbatched)."""
    m, (wid, oid) = mjx_model(cfg)
    ids = jnp.concatenate([jnp.asarray(wid), jnp.asarray(oid)])

    def put(field, key):
        vals = jnp.concatenate([sl["walls"][key], sl["obstacles"][key]], 0).astype(field.dtype)
        return field.at[ids].set(vals)

    return m.replace(geom_pos=put(m.geom_pos, "pos"), geom_size=put(m.geom_size, "size"),
                     geom_quat=put(m.geom_quat, "quat"), geom_rbound=put(m.geom_rbound, "rbound"))


def substep(cfg: M.ModelConfig, data, geoms: dict, ctrl):
    """One physics step of B episodes: data [B], geoms (per episode, leaves [B, ...]), ctrl [B, 2] wheel speeds."""
    xy = data.qpos[:, :2]
    sl = slots(geoms, cfg, xy)

    def one(d, s, c):
        return mjx.step(model_with(cfg, s), d.replace(ctrl=c))

    return jax.vmap(one)(data, sl, ctrl)


def drive(cfg: M.ModelConfig, data, geoms: dict, controller, n_substeps: int, active=None):
    """Run ``controller(pose [B, 3], qvel [B, 8], i) -> (wheel speeds [B, 2], finished [B] bool)`` for
    ``n_substeps`` physics substeps (one ``lax.scan``). An episode stops commanding once finished, once a motion
    brings the chassis into contact with a wall / obstacle (collided) or on NaN (the last finite state is kept).
    ``active`` [B] bool: episodes that move at all (others hold still, wheels commanded to 0).
    Returns (data, DriveInfo)."""
    b = data.qpos.shape[0]
    active = jnp.ones(b, bool) if active is None else active
    clear0 = clearance(geoms, data.qpos[:, :2])

    def body(c, i):
        d, going, collided, nan, used, clear, min_clear = c
        cmd, finished = controller(pose_of(d.qpos), d.qvel, i)
        going = going & ~finished
        cmd = jnp.where(going[:, None], cmd, 0.0)
        new = substep(cfg, d, geoms, cmd)
        bad = ~(jnp.isfinite(new.qpos).all(-1) & jnp.isfinite(new.qvel).all(-1))
        new = jax.tree_util.tree_map(
            lambda n, o: jnp.where(bad.reshape(bad.shape + (1,) * (n.ndim - 1)), o, n), new, d)
        c_new = clearance(geoms, new.qpos[:, :2])
        # a commanded motion that closes in on a surface it touches ends the action (turning in place does not:
        # the chassis is a sphere, so its clearance does not change)
        hit = going & (c_new < CONTACT_TOL) & (c_new < clear - 1e-4)
        used = used + going.astype(jnp.int32)
        return (new, going & ~hit & ~bad, collided | hit, nan | bad, used, c_new, jnp.minimum(min_clear, c_new)), None

    init = (data, active, jnp.zeros(b, bool), jnp.zeros(b, bool), jnp.zeros(b, jnp.int32), clear0, clear0)
    (data, _, collided, nan, used, _, min_clear), _ = jax.lax.scan(body, init, jnp.arange(n_substeps))
    return data, DriveInfo(collided=collided, nan=nan, substeps=used, min_clearance=min_clear)
