"""MJX physics of the robot: poses <-> MuJoCo state, the per-house model, and the substep loop.

One MJX model (``model.ModelConfig``) serves every house: per substep each episode's model is the shared one with
its house's wall / obstacle slots written into ``geom_pos`` / ``geom_size`` / ``geom_quat`` / ``geom_rbound``
(``slots``, ``geom_fields``), so the batch is ``vmap`` over (those model fields, ``mjx.Data``). ``drive`` runs a controller for a fixed
number of substeps as one ``lax.scan``: each substep asks the controller for wheel speeds, steps the physics, and
watches the clearance to the walls (a motion into a wall ends it: the wheels are stopped and a collision counted)
and NaNs (the last finite state is kept and the episode flagged).

Poses are ``(x, y, heading)`` with the R2R heading (radians clockwise from +y, ``vlnjax.env.api``); MuJoCo's yaw
is counter-clockwise from +x, so ``yaw = pi/2 - heading``.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import contextlib
import io

import flax.struct as struct
import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from vlnjax.env.robot import model as M
from vlnjax.env.world.house import WALL_HALF


def _import_mjx():
    """``mujoco.mjx``, imported without the notice it prints to stdout when its optional NVIDIA Warp backend
    (``mujoco-mjx[warp]``) is not installed ("Failed to import warp: ..." and "... mujoco_warp: ..."); any other
    output of the import passes through. Whether Warp is there is checked where it is asked for (``mjx_model``)."""
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        import mujoco.mjx as mjx_module
    for line in buf.getvalue().splitlines():
        if not line.startswith(("Failed to import warp:", "Failed to import mujoco_warp:")):
            print(line)
    return mjx_module


mjx = _import_mjx()

TWO_PI = 2.0 * math.pi
CONTACT_TOL = 0.005  # metres: a chassis this close to a wall / obstacle surface touches it


@functools.lru_cache(maxsize=8)
def mjx_model(cfg: M.ModelConfig):
    """The (cached) MJX model of a config, with the slots' geom ids. Built concretely even when first asked for
    inside a trace (the cache outlives it)."""
    if cfg.impl == "warp" and not mjx.warp.WARP_INSTALLED:
        raise ValueError("robot impl='warp' needs MJX's optional NVIDIA Warp backend, which is not installed: "
                         "pip install 'mujoco-mjx[warp]' (NVIDIA GPUs), or use impl='jax'")
    with jax.ensure_compile_time_eval():
        return mjx.put_model(M.mj_model(cfg), impl=cfg.impl), M.slot_ids(cfg)


@functools.lru_cache(maxsize=8)
def _ramp(res: float) -> tuple[float, float]:
    """(slope k, inset d) of the elevation ramp ``z = zc + k * (sd - d)`` (sd: signed distance into a footprint).

    A sphere of radius R with its centre at height zc touches the plane of slope k when its centre is
    R * sqrt(1 + k^2) / k from the plane's zc-line, so the line sits d = R * (sqrt(1 + k^2) / k - 1) inside the
    footprint and the sphere stops R from the exact face. k is the steepest slope that keeps the vertex just
    outside a face (sd >= -res) above the floor: zc - k * (res + d) = 0 (solved by fixed point)."""
    zc, r = M.chassis_height(), M.CHASSIS_RADIUS
    k = zc / res
    for _ in range(50):
        d = r * (math.sqrt(1 + k * k) / k - 1)
        k = zc / (res + d)
    return k, r * (math.sqrt(1 + k * k) / k - 1)


def elevation(parts: dict, pts, res: float):
    """Heights [..., P] (metres) of the house's elevation map at points pts [..., P, 2]: walls are the capsules'
    footprints (``seg`` with radius WALL_HALF, the same shapes as the clearance), obstacles their discs; the ramp
    (``_ramp``) is linear in the signed distance into the nearest footprint, clipped to [0, HFIELD_TOP]. ``parts``:
    the walls / obstacles to raise (leaves [..., N, ...], masked entries ignored)."""
    w, o = parts["walls"], parts["obstacles"]
    sd_w = WALL_HALF - _seg_dist(pts, w["seg"][..., None, :, :])
    sd_o = o["size"][..., None, :, 0] - jnp.linalg.norm(pts[..., :, None, :] - o["pos"][..., None, :, :2], axis=-1)
    sd = jnp.maximum(jnp.where(w["mask"][..., None, :], sd_w, -jnp.inf).max(-1),
                     jnp.where(o["mask"][..., None, :], sd_o, -jnp.inf).max(-1))
    k, d = _ramp(res)
    return jnp.clip(M.chassis_height() + k * (sd - d), 0.0, M.HFIELD_TOP)


def house_map(geoms: dict, cfg: M.ModelConfig, margin: float = 0.5):
    """One house's whole elevation map on the same lattice as the windows (NumPy; plain MuJoCo's reference and
    the tests): (centre [2], nrow, ncol, half_x, half_y, heights [nrow * ncol] in MuJoCo's order). ``geoms``: one
    house's ``house_geoms``."""
    res = cfg.hfield_res
    seg = np.asarray(geoms["walls"]["seg"])[np.asarray(geoms["walls"]["mask"])]
    lo, hi = seg.reshape(-1, 2).min(0) - margin, seg.reshape(-1, 2).max(0) + margin
    centre = np.round((lo + hi) / 2 / res) * res
    half_cells = np.ceil((hi - lo) / 2 / res).astype(int)
    ncol, nrow = 2 * half_cells + 1
    xs = centre[0] + (np.arange(ncol) - half_cells[0]) * res
    ys = centre[1] + (np.arange(nrow) - half_cells[1]) * res
    gx, gy = np.meshgrid(xs, ys)
    pts = np.stack([gx.ravel(), gy.ravel()], -1).astype(np.float32)
    f = jax.jit(lambda p: elevation(geoms, p, res))
    h = np.concatenate([np.asarray(f(jnp.asarray(c))) for c in np.array_split(pts, max(1, len(pts) // 8192))])
    return centre, int(nrow), int(ncol), float(half_cells[0] * res), float(half_cells[1] * res), h


def plain_model(cfg: M.ModelConfig, houses, h: int) -> mujoco.MjModel:
    """Plain MuJoCo's model of house h (the reference of the benchmark and the tests): its walls / obstacles in the
    slots of the full-house model of the same geom type, or ("heightfield") the whole house as one heightfield on
    the windows' lattice (``house_map``). Built through ``MjSpec`` so that the compiled collision bounds (MuJoCo's
    per-body geom BVH) hold the house; moving a static geom in a compiled ``MjModel`` leaves them stale."""
    if cfg.layout == "heightfield":
        geoms = jax.tree_util.tree_map(lambda a: a[h], house_geoms(houses, cfg))
        centre, nrow, ncol, hx, hy, heights = house_map(geoms, cfg)
        spec = mujoco.MjSpec.from_string(M.mjcf(cfg, (nrow, ncol, hx, hy)))
        spec.geom("hfield").pos = [float(centre[0]), float(centre[1]), 0.0]
        m = spec.compile()
        m.hfield_data[:] = heights / M.HFIELD_TOP  # after compiling: MJCF elevation data would be renormalised
        return m
    full = dataclasses.replace(cfg, layout="box" if cfg.layout == "box" else "capsule", impl="jax")
    g = slots(jax.tree_util.tree_map(lambda a: a[h], house_geoms(houses, full)), full)
    spec = mujoco.MjSpec.from_string(M.mjcf(full))
    for part, prefix in (("walls", "wall"), ("obstacles", "obst")):
        pos, size, quat = (np.asarray(g[part][f], np.float64) for f in ("pos", "size", "quat"))
        for i in np.nonzero(np.asarray(g[part]["mask"]))[0]:  # the padding stays parked as the MJCF has it
            geom = spec.geom(f"{prefix}{i}")
            geom.pos, geom.size, geom.quat = pos[i], size[i], quat[i]
    return spec.compile()


def hfield_window(cfg: M.ModelConfig, xy):
    """The elevation window around a robot at xy [..., 2]: its centre [..., 2] (the lattice point nearest xy) and
    its vertices [..., n * n, 2] in MuJoCo's order (row r = y, column c = x, flat index r * n + c)."""
    n, res = cfg.hfield_vertices, cfg.hfield_res
    centre = jnp.round(xy / res) * res
    off = (jnp.arange(n) - (n - 1) / 2) * res
    gx, gy = jnp.meshgrid(off, off)  # [n (y), n (x)]
    return centre, centre[..., None, :] + jnp.stack([gx.ravel(), gy.ravel()], -1)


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
    ``nearby_walls`` / ``nearby_obstacles`` to the robot at xy [..., 2] ("nearby"; "heightfield" raises them in its
    window, and adds ``xy``)."""
    if not cfg.per_substep:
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
    if cfg.layout == "heightfield":
        out["xy"] = xy
    return out


def geom_fields(cfg: M.ModelConfig, sl: dict) -> dict:
    """One episode's model fields (``sl`` unbatched): geom_pos / geom_size / geom_quat / geom_rbound of every geom,
    the slots written in (the rest of the model is shared, unbatched); "heightfield": geom_pos with the window's
    centre and hfield_data, its elevations."""
    m, (wid, oid) = mjx_model(cfg)
    if cfg.layout == "heightfield":
        centre, pts = hfield_window(cfg, sl["xy"])
        h = elevation(sl, pts, cfg.hfield_res)
        gid = M.hfield_geom(cfg)
        return dict(geom_pos=m.geom_pos.at[gid].set(jnp.concatenate([centre, jnp.zeros(1)]).astype(m.geom_pos.dtype)),
                    hfield_data=(h / M.HFIELD_TOP).astype(m.hfield_data.dtype))
    ids = jnp.concatenate([jnp.asarray(wid), jnp.asarray(oid)])

    def put(field, key):
        vals = jnp.concatenate([sl["walls"][key], sl["obstacles"][key]], 0).astype(field.dtype)
        return field.at[ids].set(vals)

    return dict(geom_pos=put(m.geom_pos, "pos"), geom_size=put(m.geom_size, "size"),
                geom_quat=put(m.geom_quat, "quat"), geom_rbound=put(m.geom_rbound, "rbound"))


def episode_fields(cfg: M.ModelConfig, geoms: dict, xy=None) -> dict:
    """The batched per-episode model fields [B, G, ...] of ``geom_fields``."""
    return jax.vmap(lambda s: geom_fields(cfg, s))(slots(geoms, cfg, xy))


def substep(cfg: M.ModelConfig, data, geoms: dict, ctrl, fields=None):
    """One physics step of B episodes: data [B], geoms (per episode, leaves [B, ...]), ctrl [B, 2] wheel speeds.
    ``fields``: the episodes' model fields (``episode_fields``) when they do not change between substeps (the
    layouts other than "nearby" / "heightfield"); computed here otherwise."""
    if fields is None:
        fields = episode_fields(cfg, geoms, data.qpos[:, :2])
    m, _ = mjx_model(cfg)
    return jax.vmap(lambda f, d, c: mjx.step(m.replace(**f), d.replace(ctrl=c)))(fields, data, ctrl)


def drive(cfg: M.ModelConfig, data, geoms: dict, controller, n_substeps: int, active=None):
    """Run ``controller(pose [B, 3], qvel [B, 8], i) -> (wheel speeds [B, 2], finished [B] bool)`` for
    ``n_substeps`` physics substeps (one ``lax.scan``). An episode stops commanding once finished, once a motion
    brings the chassis into contact with a wall / obstacle (collided) or on NaN (the last finite state is kept).
    ``active`` [B] bool: episodes that move at all (others hold still, wheels commanded to 0).
    Returns (data, DriveInfo)."""
    b = data.qpos.shape[0]
    active = jnp.ones(b, bool) if active is None else active
    clear0 = clearance(geoms, data.qpos[:, :2])
    # the house geometry of "capsule" / "box" is fixed: write the models once, not every substep
    fields = None if cfg.per_substep else episode_fields(cfg, geoms)

    def body(c, i):
        d, going, collided, nan, used, clear, min_clear = c
        cmd, finished = controller(pose_of(d.qpos), d.qvel, i)
        going = going & ~finished
        cmd = jnp.where(going[:, None], cmd, 0.0)
        new = substep(cfg, d, geoms, cmd, fields)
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
