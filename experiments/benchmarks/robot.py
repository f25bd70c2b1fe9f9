"""``python -m experiments.bench robot``: MJX robot physics and robot env-steps, against plain MuJoCo in the same run.

Rows (``benchlib.row``):
- ``robot.physics.<layout>[.<impl>]``: physics substeps/s (robots x substeps per second) of B robots driving with
  held random wheel speeds through the houses, for each wall layout (``model.LAYOUTS``); ``compile_s`` is the first
  call's extra time; ``ratio_to_reference`` is against ``mujoco.rollout`` (MuJoCo's own multi-threaded CPU
  stepping, all cores) of the same robot with the same walls (the full-house model of the same geom type, or the
  whole house as one heightfield: MuJoCo has its own broadphase).
- ``robot.mujoco.rollout.<type>`` / ``robot.mujoco.mj_step.<type>``: the references (B robots; one thread for
  mj_step).
- ``robot.env.lowlevel``: ``RobotEnv`` low-level env-steps/s (random FORWARD / LEFT / RIGHT, the view feature
  rendered at every true pose) through the one rollout.
"""

from __future__ import annotations

import dataclasses
import os
import time

import jax
import jax.numpy as jnp
import mujoco
import mujoco.rollout as mj_rollout
import numpy as np

from experiments.benchmarks import lib as benchlib
from vlnjax.env import api
from vlnjax.env import rollout as rollout_lib
from vlnjax.env.graph_nav.dynamics import FORWARD, RIGHT
from vlnjax.env.perception import features as feat_lib
from vlnjax.env.robot import env as env_lib
from vlnjax.env.robot import model as M
from vlnjax.env.robot import physics as P
from vlnjax.env.world import dataset

SUBSTEPS = 50  # one low-level action's budget
REF_MAX_BATCH = 65536  # plain MuJoCo is timed at up to this many robots (its per-robot setup is a Python loop)


@dataclasses.dataclass(frozen=True)
class _Wander:
    """Uniform FORWARD / LEFT / RIGHT, never STOP (every step is a real action)."""

    privileged = False

    def init(self, params, key, instruction, obs):
        return None, ()

    def act(self, params, context, carry, obs, key):
        return jax.random.randint(key, obs.node.shape, FORWARD, RIGHT + 1).astype(jnp.int32), carry, {}

    def commit(self, params, context, carry, obs, action):
        return carry


def _starts(houses, b, key):
    """B (house, viewpoint, heading) starts drawn over the real viewpoints."""
    hv = np.argwhere(np.asarray(houses.vp_mask))
    rng = np.random.default_rng(key)
    pick = hv[rng.integers(0, len(hv), b)]
    pos = np.asarray(houses.vp_pos)[pick[:, 0], pick[:, 1]]
    return pick[:, 0], pos[:, :2], rng.uniform(0, 2 * np.pi, b).astype(np.float32), \
        rng.uniform(-M.MAX_WHEEL_SPEED, M.MAX_WHEEL_SPEED, (b, 2)).astype(np.float32)


def _mjx_runner(cfg: M.ModelConfig, houses):
    geoms_all = P.house_geoms(houses, cfg)

    @jax.jit
    def run(house, xy, heading, wheels):
        geoms = jax.tree_util.tree_map(lambda a: a[house], geoms_all)
        data = P.init_data(cfg, xy[:, 0], xy[:, 1], heading)
        data, info = P.drive(cfg, data, geoms, lambda pose, qvel, i: (wheels, jnp.zeros(wheels.shape[:1], bool)),
                             SUBSTEPS)
        return data.qpos[:, 0].sum() + info.collided.sum()

    return run


def _mujoco_rates(m: mujoco.MjModel, xy, heading, wheels, b: int):
    state_spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    d = mujoco.MjData(m)
    n_state = mujoco.mj_stateSize(m, state_spec)
    init = np.zeros((b, n_state))
    t0 = time.perf_counter()
    # every robot's qpos in one call, on the host: a per-robot jnp call here cost a device round trip each (minutes
    # at 65,536 robots on a GPU: the B = 131,072 rows of 2026-12-24 never printed)
    with jax.default_device(jax.devices("cpu")[0]):
        qpos = np.asarray(P.qpos_of_pose(jnp.asarray(xy[:b, 0]), jnp.asarray(xy[:b, 1]), jnp.asarray(heading[:b])))
    mujoco.mj_resetData(m, d)  # d is never stepped here: only qpos differs between the robots' initial states
    for i in range(b):
        d.qpos[:] = qpos[i]
        mujoco.mj_getState(m, d, init[i], state_spec)
    print(f"  mujoco reference: {b} initial states in {time.perf_counter() - t0:.1f} s")
    ctrl = np.repeat(wheels[:, None].astype(np.float64), SUBSTEPS, 1)
    threads = os.cpu_count() or 1
    datas = [mujoco.MjData(m) for _ in range(threads)]
    mj_rollout.rollout(m, datas, init[:2], ctrl[:2])  # warm the pool
    t0 = time.perf_counter()
    mj_rollout.rollout(m, datas, init, ctrl)
    roll = b * SUBSTEPS / (time.perf_counter() - t0)
    n = min(b, 16)
    t0 = time.perf_counter()
    for i in range(n):
        mujoco.mj_setState(m, d, init[i], state_spec)
        d.ctrl[:] = wheels[i]
        for _ in range(SUBSTEPS):
            mujoco.mj_step(m, d)
    step = n * SUBSTEPS / (time.perf_counter() - t0)
    return roll, step, threads


def run(sizes, dev, config: str = "small", layouts=M.LAYOUTS, env_sizes=(8,), repeats: int = 3, impl: str = "jax",
        rows=None):
    """The rows (``benchlib.RowLog``: written as each is measured). Each batch size prints its phases' times
    (inputs, compile + first call, timing, reference) so a stalled size shows where."""
    ds = dataset.build(dataset.get_config(config, with_language=False, with_features=False), progress=True)
    houses = jax.tree_util.tree_map(jnp.asarray, ds.houses)
    n_walls = int(np.asarray(houses.wall_mask).sum(-1).max())
    n_obst = int(np.asarray(M.obstacle_mask(houses)).sum(-1).max())
    rows = benchlib.RowLog() if rows is None else rows
    refs = {}
    for layout in layouts:
        cfg = M.ModelConfig(layout=layout, impl=impl, wall_budget=max(n_walls, 1), obstacle_budget=max(n_obst, 1))
        wtype = "hfield" if layout == "heightfield" else cfg.wall_type
        runner = _mjx_runner(cfg, houses)
        for b in sizes:
            t0 = time.perf_counter()
            house, xy, heading, wheels = _starts(houses, b, b)
            args = (jnp.asarray(house, jnp.int32), jnp.asarray(xy), jnp.asarray(heading), jnp.asarray(wheels))
            jax.block_until_ready(args)
            print(f"  {layout} B={b}: inputs {time.perf_counter() - t0:.1f} s", flush=True)
            t0 = time.perf_counter()
            jax.block_until_ready(runner(*args))
            first = time.perf_counter() - t0
            print(f"  {layout} B={b}: compile + first call {first:.1f} s", flush=True)
            sec = benchlib.time_fn(runner, *args, repeats=repeats)
            rate = b * SUBSTEPS / sec
            slots = (f"{cfg.hfield_vertices}^2-vertex heightfield window at {cfg.hfield_res} m from the "
                     f"{cfg.nearby_walls} + {cfg.nearby_obstacles} nearest" if layout == "heightfield"
                     else f"{cfg.wall_slots} wall + {cfg.obstacle_slots} obstacle slots")
            # the row is written before the reference runs (its ratio is filled in after), so nothing measured is lost
            mjx_row = rows.add(benchlib.row(
                f"robot.physics.{layout}" + ("" if impl == "jax" else f".{impl}"), dev, b, rate, "physics-steps/s",
                None, compile_s=round(first - sec, 2),
                notes=f"MJX {impl}, {slots}, {SUBSTEPS} substeps of 0.02 s, {config} houses, compile {first - sec:.0f} s"))
            print(f"robot.physics.{layout:8s} B={b:>7d} {rate:12.0f} steps/s  compile {first - sec:6.1f} s", flush=True)
            rb = min(b, REF_MAX_BATCH)  # the reference's rate is flat in B once every thread is busy
            if (wtype, rb) not in refs:
                m = P.plain_model(cfg, houses, int(house[0]))
                refs[(wtype, rb)] = _mujoco_rates(m, xy[:rb], heading[:rb], wheels[:rb], rb)
                roll, step, threads = refs[(wtype, rb)]
                rows.add(benchlib.row(f"robot.mujoco.rollout.{wtype}", dev, rb, roll, "physics-steps/s",
                                      notes=f"mujoco.rollout, {threads} threads, {n_walls} walls + {n_obst} obstacles"))
                if not any(r["name"] == f"robot.mujoco.mj_step.{wtype}" for r in rows):  # B-independent: once
                    rows.add(benchlib.row(f"robot.mujoco.mj_step.{wtype}", dev, min(b, 16), step,
                                          "physics-steps/s", notes="mj_step loop, 1 thread"))
            roll = refs[(wtype, rb)][0]
            mjx_row["ratio_to_reference"] = rate / roll
            rows.save()
            print(f"  mujoco.rollout {roll:10.0f}/s  ratio {rate / roll:.2f}", flush=True)
    # the environment: low-level actions on the physics + the view feature at the true pose
    no_tokens = api.Instruction(tokens=jnp.zeros((1, 1), jnp.int32))
    world = api.World(houses=houses, features=jnp.zeros((1, 1, 1, 1)), room_label=jnp.zeros(houses.vp_mask.shape,
                                                                                               jnp.int32))
    cfg = M.ModelConfig(layout="nearby", impl=impl)  # the default layout (the fastest above)
    steps = 5
    env = env_lib.RobotEnv(max_steps=steps, model=cfg, features=feat_lib.FeatureConfig())
    ep = jax.tree_util.tree_map(jnp.asarray, ds.split("train"))

    @jax.jit
    def roll_env(key, batch_ep):
        ro = rollout_lib.rollout(env, world, _Wander(), None, batch_ep, no_tokens, key,
                                 rollout_lib.RolloutConfig(labels=False))
        return ro.final.x.sum() + ro.final.collisions.sum()

    for b in env_sizes:
        idx = jax.random.randint(jax.random.PRNGKey(b), (b,), 0, ep.size)
        batch_ep = jax.tree_util.tree_map(lambda x: x[idx], ep)
        t0 = time.perf_counter()
        jax.block_until_ready(roll_env(jax.random.PRNGKey(0), batch_ep))
        first = time.perf_counter() - t0
        sec = benchlib.time_fn(roll_env, jax.random.PRNGKey(1), batch_ep, repeats=repeats)
        rate = b * steps / sec
        rows.add(benchlib.row("robot.env.lowlevel", dev, b, rate, "env-steps/s", compile_s=round(first - sec, 2),
                                 notes=f"RobotEnv {cfg.layout}, {SUBSTEPS} substeps/action, view_feat 16 px rendered, "
                                       f"T={steps}, {config} houses, compile {first - sec:.0f} s"))
        print(f"robot.env.lowlevel B={b:>5d} {rate:10.1f} env-steps/s  compile {first - sec:.1f} s")
    return rows
