"""The continuous teacher on the robot (issue 16 item 4): does following the grid geodesic with VLN-CE low-level
actions reach the goal, both in an ideal kinematic execution and on the MJX physics?

    python -m experiments.robot_teacher [dataset=small] [split=val_unseen] [episodes=300] [batch=50] \\
        [max_steps=120] [layout=nearby] [maps=2] [out=docs/robot_teacher.md] [skip_physics=0]

For every episode of the split (the first ``episodes``): the goal's grid distance field (``grid.viewpoint_fields``
of the split's houses), the reference path densified on the grid, then

- **kinematic**: ``teacher.kinematic_rollout`` (turns exact, FORWARD 0.25 m unless it would touch something);
- **physics**: ``RobotEnv(action_space="lowlevel")`` driven by the privileged ``ShortestPathOracle`` (it plays the
  environment's ``teacher_action``) through the one rollout, the robot's wheels and controller doing the motion;

both scored on the driven positions by ``vlnjax.env.robot.metrics`` (official metrics with grid geodesics, nDTW
against the densified reference, collisions). The Markdown page ``out`` (+ ``.json`` and PNG maps of the first
``maps`` physics episodes beside it) states the pass criterion of the issue: SR (NE < 3 m) >= 95 %.
"""

from __future__ import annotations

import dataclasses
import platform
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from vlnjax import cli, fileio
from vlnjax.agents.baselines import ShortestPathOracle
from vlnjax.env import api
from vlnjax.env import rollout as R
from vlnjax.env.robot import env as E
from vlnjax.env.robot import grid as G
from vlnjax.env.robot import metrics as RM
from vlnjax.env.robot import model as M
from vlnjax.env.robot import teacher as T
from vlnjax.env.world import dataset as D
from vlnjax.env.world import types
from vlnjax.report import maps as maps_lib

COLS = (("TL", "TL (m)", False), ("NE", "NE (m)", False), ("SR", "SR (%)", True), ("OSR", "OSR (%)", True),
        ("SPL", "SPL (%)", True), ("nDTW", "nDTW (%)", True), ("SDTW", "SDTW (%)", True), ("steps", "steps", False),
        ("collisions", "collisions / ep.", False))


@dataclasses.dataclass(frozen=True)
class Config:
    dataset: str = "small"
    split: str = "val_unseen"
    episodes: int = 300
    batch: int = 50
    max_steps: int = 120
    layout: str = "nearby"
    maps: int = 2
    out: str = "docs/robot_teacher.md"
    skip_physics: bool = False

    def __post_init__(self):
        if self.dataset not in D.CONFIGS:
            raise ValueError(f"robot_teacher: dataset={self.dataset!r} not in {sorted(D.CONFIGS)}")
        if self.split not in D.SPLITS:
            raise ValueError(f"robot_teacher: split={self.split!r} not in {D.SPLITS}")
        for k in ("episodes", "batch", "max_steps"):
            if getattr(self, k) < 1:
                raise ValueError(f"robot_teacher: {k} must be >= 1, got {getattr(self, k)}")
        if self.layout not in M.LAYOUTS:
            raise ValueError(f"robot_teacher: layout={self.layout!r} not in {M.LAYOUTS}")


def parse(argv) -> Config:
    """key=value arguments -> Config (tuples comma-separated; vlnjax.cli.dataclass_overrides)."""
    return Config(**cli.dataclass_overrides(Config, argv, "robot_teacher", __doc__))


# ----------------------------------------------------------------------------- the split's robot world


@dataclasses.dataclass
class Split:
    houses: types.Houses  # NumPy, only the split's houses
    episodes: types.Episodes  # NumPy, house re-indexed into ``houses``
    world: api.World  # device, with world.robot = RobotTables(grids, vp_fields)
    ref: np.ndarray  # [N, M, 2] dense reference
    ref_count: np.ndarray  # [N]
    ref_length: np.ndarray  # [N]
    goal_fields: np.ndarray  # [N, ny, nx]
    seconds: dict


def split_world(houses: types.Houses, episodes: types.Episodes, grid_cfg: G.GridConfig) -> Split:
    """The houses of ``episodes`` only (so the [H, V, ny, nx] field table stays small), their grids and goal-field
    table, and every episode's densified reference and goal field."""
    t0 = time.time()
    used = np.unique(np.asarray(episodes.house))
    row = np.full(houses.vp_pos.shape[0], -1, np.int32)
    row[used] = np.arange(len(used))
    hs = types.take(houses, used)
    ep = episodes.replace(house=row[np.asarray(episodes.house)])
    grids = G.build_grids(hs, grid_cfg)
    vpf = G.viewpoint_fields(grids, hs, np.arange(len(used)))
    vpf.block_until_ready()
    t1 = time.time()
    ref, count, length = RM.reference_paths(grids, vpf, np.arange(len(used)), hs, ep)
    t2 = time.time()
    dh = jax.tree_util.tree_map(jnp.asarray, hs)
    world = api.World(houses=dh, features=jnp.zeros(hs.vp_mask.shape + (36, 1), jnp.float16),
                      room_label=jnp.zeros(hs.vp_mask.shape, jnp.int32))
    world = world.replace(robot=E.RobotTables(grids=grids, vp_fields=vpf))
    goal = np.asarray(vpf)[ep.house, ep.goal]
    return Split(hs, ep, world, np.asarray(ref), np.asarray(count), np.asarray(length), goal,
                 {"grids_and_fields": t1 - t0, "dense_reference": t2 - t1})


def _batches(n: int, b: int):
    for i in range(0, n, b):
        idx = np.arange(i, i + b)
        yield idx, np.minimum(idx, n - 1), idx < n  # padded rows repeat the last episode and are dropped


def kinematic(sp: Split, cfg: Config, tcfg: T.TeacherConfig):
    """Teacher + ideal execution: {xy [N, T+1, 2], traj_len [N], collisions [N]}."""
    grids, dh = sp.world.robot.grids, sp.world.houses
    run = jax.jit(lambda h, f, p: T.kinematic_rollout(dh, grids, h, f, p, cfg.max_steps, tcfg,
                                                      tcfg.robot_radius))
    n = sp.episodes.size
    xy, tl, coll = [], [], []
    for idx, rows, keep in _batches(n, cfg.batch):
        ep = types.take(sp.episodes, rows)
        pose0 = np.concatenate([sp.houses.vp_pos[ep.house, ep.start, :2], ep.heading[:, None]], 1)
        out = run(jnp.asarray(ep.house), jnp.asarray(sp.goal_fields[rows]), jnp.asarray(pose0, jnp.float32))
        steps, stopped = np.asarray(out["steps"]), np.asarray(out["stopped"])
        xy.append(np.asarray(out["pose"])[keep, :, :2])
        tl.append((steps - stopped + 1)[keep])
        coll.append(np.asarray(out["collisions"])[keep])
    return dict(xy=np.concatenate(xy), traj_len=np.concatenate(tl), collisions=np.concatenate(coll))


def physics(sp: Split, cfg: Config, tcfg: T.TeacherConfig, progress: bool = True):
    """The teacher on the MJX robot through the one rollout: {xy, traj_len, collisions, collided [N, T+1],
    clipped [N], nan [N]}."""
    env = E.RobotEnv(action_space="lowlevel", max_steps=cfg.max_steps, observe=(), record_pose=True,
                     model=M.ModelConfig(layout=cfg.layout), teacher=tcfg)
    policy = ShortestPathOracle()

    @jax.jit
    def run(world, ep, key):
        instr = api.Instruction(tokens=jnp.zeros((ep.house.shape[0], 1), jnp.int32))
        return R.rollout(env, world, policy, None, ep, instr, key, R.RolloutConfig(mode="policy", labels=False))

    n = sp.episodes.size
    keys = ("xy", "traj_len", "collisions", "collided", "clipped", "nan")
    acc = {k: [] for k in keys}
    for b, (idx, rows, keep) in enumerate(_batches(n, cfg.batch)):
        t0 = time.time()
        ep = jax.tree_util.tree_map(jnp.asarray, types.take(sp.episodes, rows))
        out = run(sp.world, ep, jax.random.PRNGKey(0))
        env.check(out.final, [f"episode {int(i)}" for i in idx])
        acc["xy"].append(np.asarray(out.traj["pose"])[keep, :, :2])
        acc["collided"].append(np.asarray(out.traj["collided"])[keep])
        acc["traj_len"].append(np.asarray(out.traj_len)[keep])
        acc["collisions"].append(np.asarray(out.final.collisions)[keep])
        acc["clipped"].append(np.asarray(out.final.clipped)[keep])
        acc["nan"].append(np.asarray(out.final.nan)[keep])
        if progress:
            print(f"physics batch {b + 1}/{-(-n // cfg.batch)}: {time.time() - t0:.0f} s", file=sys.stderr, flush=True)
    return {k: np.concatenate(v) for k, v in acc.items()}


def score(sp: Split, run: dict) -> dict:
    m = RM.batch_metrics(sp.world.robot.grids, sp.episodes.house, run["xy"], run["traj_len"], sp.ref, sp.ref_count,
                         sp.goal_fields, run["collisions"])
    return {k: np.asarray(v) for k, v in m.items()}


def summary(m: dict) -> dict:
    return {k: float(np.mean(v)) for k, v in m.items()}


def table(rows: dict) -> list[str]:
    head = "| execution | episodes | " + " | ".join(c[1] for c in COLS) + " |"
    lines = [head, "|" + "---|" * (len(COLS) + 2)]
    for name, (n, s) in rows.items():
        cells = [f"{100 * s[k]:.1f}" if rate else f"{s[k]:.2f}" for k, _, rate in COLS]
        lines.append(f"| {name} | {n} | " + " | ".join(cells) + " |")
    return lines


def draw_maps(sp: Split, run: dict, which, out: Path) -> list[str]:
    """Maps of the episodes ``which`` (indices) of a physics run."""
    names = []
    for i in [int(j) for j in which if j < sp.episodes.size]:
        h = int(sp.episodes.house[i])
        n = int(run["traj_len"][i])
        ref_nodes = np.asarray(sp.episodes.path[i, : int(sp.episodes.path_len[i])])
        fig = maps_lib.top_down_map(
            sp.houses.index(h), path=[(ref_nodes, "tab:green", "reference path (viewpoints)")],
            tracks=[(sp.ref[i, : int(sp.ref_count[i])], "tab:olive", "reference densified on the grid"),
                    (run["xy"][i, :n], "tab:red", "robot (MJX physics)", run["collided"][i, :n])],
            title=f"episode {i}: the teacher on the physics")
        name = f"{out.stem}_map{i}.png"
        fileio.save_figure(fig, out.parent / name, "map", dpi=110)
        names.append(name)
    return names


def study(cfg: Config, progress: bool = True) -> dict:
    t0 = time.time()
    ds = D.build(cfg.dataset)
    ep = types.take(ds.split(cfg.split), np.arange(min(cfg.episodes, ds.split(cfg.split).size)))
    grid_cfg = G.GridConfig(robot_radius=M.CHASSIS_RADIUS)
    tcfg = T.TeacherConfig(robot_radius=M.CHASSIS_RADIUS)
    sp = split_world(ds.houses, ep, grid_cfg)
    rows, report = {}, {"config": dataclasses.asdict(cfg), "seconds": dict(sp.seconds)}
    t = time.time()
    kin = kinematic(sp, cfg, tcfg)
    report["seconds"]["kinematic"] = time.time() - t
    mk = score(sp, kin)
    rows["kinematic (ideal execution)"] = (sp.episodes.size, summary(mk))
    report["kinematic"] = summary(mk)
    phys = None
    if not cfg.skip_physics:
        t = time.time()
        phys = physics(sp, cfg, tcfg, progress)
        report["seconds"]["physics"] = time.time() - t
        mp = score(sp, phys)
        rows[f"MJX physics ({cfg.layout} walls)"] = (sp.episodes.size, summary(mp))
        report["physics"] = summary(mp)
        report["physics_clipped"] = int(phys["clipped"].sum())
        report["physics_nan"] = int(phys["nan"].sum())
        report["physics_failures"] = [int(i) for i in np.nonzero(mp["SR"] < 1)[0]]
        # per failed episode: where it ended, how many actions, whether it stopped (max_steps hit otherwise)
        report["physics_failure_detail"] = [
            {"episode": i, "NE": float(mp["NE"][i]), "actions": int(phys["traj_len"][i]),
             "collisions": int(phys["collisions"][i])} for i in report["physics_failures"]]
    out = Path(cfg.out)
    fileio.make_dirs(out.parent)
    lines = [f"# The continuous teacher on the robot ({cfg.dataset} {cfg.split})", "",
             f"{sp.episodes.size} episodes of `{cfg.dataset}` {cfg.split} ({len(np.unique(sp.episodes.house))} "
             f"houses), at most {cfg.max_steps} low-level actions (STOP, FORWARD 0.25 m, LEFT / RIGHT 15 deg). "
             "The teacher (`vlnjax.env.robot.teacher`) follows the 16-connected grid geodesic "
             f"({grid_cfg.resolution} m cells, walls and obstacles inflated by the chassis radius "
             f"{grid_cfg.robot_radius} m + {grid_cfg.margin} m) and stops {tcfg.stop_radius} m from the goal. "
             "Metrics: `vlnjax.env.robot.metrics` on the driven positions (NE / SR / OSR / SPL with grid geodesics, "
             "nDTW / SDTW against the reference path densified on the grid, collisions = actions that hit "
             "something).", ""]
    lines += table(rows)
    if phys is not None:
        sr = report["physics"]["SR"]
        verdict = "passes" if sr >= 0.95 else "does NOT pass"
        lines += ["", f"**Issue criterion (teacher on the physics reaches NE < 3 m on >= 95 % of episodes): "
                      f"SR = {100 * sr:.1f} %, {verdict}.** Commands clipped: {report['physics_clipped']}; "
                      f"episodes ended by NaN: {report['physics_nan']}; failed episodes: "
                      f"{report['physics_failures'][:20]}."]
        names = draw_maps(sp, phys, list(range(cfg.maps)) + report["physics_failures"][:2], out)
        lines += [""] + [f"![map {i}]({n})" for i, n in enumerate(names)]
    lines += ["", f"Device: CPU ({platform.processor() or platform.machine()}, shared 2-core machine), "
                  f"jax {jax.__version__}; seconds: "
                  + ", ".join(f"{k} {v:.0f}" for k, v in report["seconds"].items())
                  + f"; whole run {time.time() - t0:.0f} s (compilation included).", ""]
    fileio.write_text(out, "\n".join(lines), "robot teacher page")
    fileio.write_json(out.with_suffix(".json"), report, "robot teacher JSON", indent=1)
    print("\n".join(lines))
    return report


def _main(argv) -> int:
    study(parse(argv))
    return 0


def main(argv=None) -> int:
    return cli.run_main(_main, sys.argv[1:] if argv is None else argv)


if __name__ == "__main__":
    raise SystemExit(main())
