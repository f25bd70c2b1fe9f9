"""Results on the robot (issue 16 item 6): the graph agent on the graph, the same agent on the MJX robot by
waypoints (the graph-to-continuous gap), and the low-level agents imitation-trained on the robot.

    python -m experiments.robot_results [dataset=small] [seeds=5] [graph_iterations=200] [robot_iterations=10] \\
        [robot_batch=8] [episodes=50] [eval_batch=50] [layout=nearby] [workdir=runs/robot_results] \\
        [out=docs/results_robot.md] [maps=1] [overrides="model.hidden=128;model.word_embed=64"]

1. ``seq2seq`` (the best graph agent of docs/results.md: panoramic Seq2Seq + attention) trained on the graph,
   ``seeds`` seeds vmapped (``train.train_and_evaluate``; mixed forcing, lr 1e-3 as docs/results.md).
2. The low-level robot configs ``seq2seq_robot`` and ``cma_robot`` (VLN-CE's setting: 0.25 m / 15 deg actions
   executed by the controller on the MJX physics, imitation of the continuous teacher with mixed = DAgger-like
   forcing), ``seeds`` seeds each.
3. Every model decoded greedily (the one rollout, seeds vmapped) on the first ``episodes`` val_unseen instructions:
   the graph agent on the graph (``GraphNavEnv``) and on the robot (``RobotEnv(action_space="panoramic")``: each
   decision drives to the chosen neighbour viewpoint with the pose controller, observations rendered at the true
   pose), the low-level agents on the robot.
4. Every trajectory scored twice: the official graph metrics (``vlnjax.env.metrics``; the robot's trajectory as its
   nearest viewpoints) and the continuous metrics (``vlnjax.env.robot.metrics``: driven positions, grid geodesics,
   nDTW against the reference densified on the grid, collisions; a graph trajectory's positions are its viewpoints,
   0 collisions). The gap is robot-by-waypoints minus graph per seed (the same seed's model), mean ± std.

Everything at a CPU scale stated on the page (iterations, batch, episodes); nothing here is the reference scale.
"""

from __future__ import annotations

import dataclasses
import os
import platform
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from experiments import robot_teacher as RT
from experiments.report import cell, stats
from vlnjax import cli, fileio
from vlnjax.agents.policy import FlaxPolicy
from vlnjax.env import api
from vlnjax.env import metrics as GM
from vlnjax.env import rollout as R
from vlnjax.env.robot import env as E
from vlnjax.env.robot import grid as G
from vlnjax.env.robot import metrics as RM
from vlnjax.env.robot import model as M
from vlnjax.env.world import types
from vlnjax.report import maps as maps_lib
from vlnjax.train import configs
from vlnjax.train import train as T

COLS = (("TL", "TL (m)", False), ("NE", "NE (m)", False), ("SR", "SR (%)", True), ("OSR", "OSR (%)", True),
        ("SPL", "SPL (%)", True), ("nDTW", "nDTW (%)", True), ("SDTW", "SDTW (%)", True), ("steps", "steps", False),
        ("collisions", "collisions / ep.", False))
GAP_KEYS = ("NE", "SR", "SPL", "nDTW", "SDTW")


@dataclasses.dataclass(frozen=True)
class Config:
    dataset: str = "small"
    seeds: int = 5
    graph_model: str = "seq2seq"
    graph_iterations: int = 200
    robot_models: str = "seq2seq_robot,cma_robot"
    robot_iterations: int = 10
    robot_batch: int = 8
    episodes: int = 50
    eval_batch: int = 50
    layout: str = "nearby"
    workdir: str = "runs/robot_results"
    out: str = "docs/results_robot.md"
    maps: int = 1
    stages: str = "graph,robot"  # which parts run: "graph" (the graph agent, both executions), "robot" (low-level)
    merge: str = ""  # comma-separated JSONs of earlier runs of this script whose rows, gap and maps to include
    overrides: str = ""  # ";"-separated key=value config overrides for every agent (e.g. "model.hidden=128")

    def __post_init__(self):
        for k in ("seeds", "graph_iterations", "robot_iterations", "robot_batch", "episodes", "eval_batch"):
            if getattr(self, k) < 1:
                raise ValueError(f"robot_results: {k} must be >= 1, got {getattr(self, k)}")
        if self.layout not in M.LAYOUTS:
            raise ValueError(f"robot_results: layout={self.layout!r} not in {M.LAYOUTS}")
        for name in [self.graph_model] + self.robot_list:
            if name not in configs.CONFIGS:
                raise ValueError(f"robot_results: unknown config {name!r}")
        bad = set(self.stage_list) - {"graph", "robot"}
        if bad:
            raise ValueError(f"robot_results: stages={self.stages!r}: unknown stage(s) {sorted(bad)} (graph, robot)")

    @property
    def stage_list(self) -> list[str]:
        return [m for m in self.stages.split(",") if m]

    @property
    def robot_list(self) -> list[str]:
        return [m for m in self.robot_models.split(",") if m]


def parse(argv) -> Config:
    """key=value arguments -> Config (tuples comma-separated; vlnjax.cli.dataclass_overrides)."""
    return Config(**cli.dataclass_overrides(Config, argv, "robot_results", __doc__))


# ----------------------------------------------------------------------------- decoding and scoring


def decode(env, world, policy, params, episodes: types.Episodes, tokens: np.ndarray, batch: int):
    """Greedy trajectories of every seed: the env's records stacked [S, N, T + 1, ...], traj_len [S, N] and the
    final states' collision counts [S, N] (zeros for the graph)."""
    s = jax.tree_util.tree_leaves(params)[0].shape[0]
    keys = jax.random.split(jax.random.PRNGKey(0), s)

    @jax.jit
    def run(params, world, ep, tok, keys):
        def one(p, k):
            ro = R.rollout(env, world, policy, p, ep, api.Instruction(tokens=tok), k,
                           R.RolloutConfig(mode="policy", labels=False))
            coll = getattr(ro.final, "collisions", jnp.zeros_like(ro.traj_len))
            return ro.traj, ro.traj_len, coll

        return jax.vmap(one)(params, keys)

    n = episodes.size
    trajs, lens, colls = [], [], []
    for idx, rows, keep in RT._batches(n, batch):
        ep = jax.tree_util.tree_map(jnp.asarray, types.take(episodes, rows))
        tr, tl, co = run(params, world, ep, jnp.asarray(tokens[rows]), keys)
        trajs.append(jax.tree_util.tree_map(lambda a: np.asarray(a)[:, keep], tr))
        lens.append(np.asarray(tl)[:, keep])
        colls.append(np.asarray(co)[:, keep])
    traj = jax.tree_util.tree_map(lambda *a: np.concatenate(a, 1), *trajs)
    return traj, np.concatenate(lens, 1), np.concatenate(colls, 1)


def score_graph(houses, episodes, nodes, traj_len) -> list[dict]:
    """Official graph metrics per seed (``metrics.summarize``). nodes [S, N, T + 1]."""
    return [GM.summarize(GM.batch_metrics(houses, episodes, jnp.asarray(nodes[i]), jnp.asarray(traj_len[i])))
            for i in range(nodes.shape[0])]


def score_continuous(sp: RT.Split, xy, traj_len, collisions) -> list[dict]:
    """Continuous metrics per seed. xy [S, N, T + 1, 2] positions."""
    out = []
    for i in range(xy.shape[0]):
        m = RM.batch_metrics(sp.world.robot.grids, sp.episodes.house, xy[i], traj_len[i], sp.ref, sp.ref_count,
                             sp.goal_fields, collisions[i])
        out.append({k: float(np.mean(np.asarray(v))) for k, v in m.items()})
    return out


def over_seeds(per_seed: list[dict]) -> dict:
    return {k: stats([d[k] for d in per_seed]) for k in per_seed[0] if k != "episodes"}


def table(rows: list[tuple[str, int, str, dict, int]]) -> list[str]:
    head = "| agent | execution | seeds | episodes | " + " | ".join(c[1] for c in COLS) + " |"
    lines = [head, "|" + "---|" * (len(COLS) + 4)]
    for label, seeds, how, st, n in rows:
        cells = [cell(*st[k], rate) if k in st else "-" for k, _, rate in COLS]
        lines.append(f"| {label} | {how} | {seeds} | {n} | " + " | ".join(cells) + " |")
    return lines


# ----------------------------------------------------------------------------- the study


def write_page(cfg: Config, report: dict, sp: RT.Split, n: int, graph_batch: int, waypoints=None, low=None,
               final: bool = False) -> None:
    """The Markdown page (+ JSON, maps) of what is done so far (called after every stage)."""
    low = low or {}
    out = Path(cfg.out)
    fileio.make_dirs(out.parent)
    rows_c, rows_o = [], []
    hows = {"graph_on_graph": "graph (viewpoints)", "graph_on_robot": "robot, waypoints (MJX)"}
    for key, row in report["rows"].items():
        how = hows.get(key, "robot, low-level (MJX)")
        ne = row.get("episodes", n)
        rows_c.append((row["label"], len(row["continuous"]), how, over_seeds(row["continuous"]), ne))
        rows_o.append((row["label"], len(row["official"]), how, over_seeds(row["official"]), ne))
    gap_txt = (", ".join(f"{k} {cell(*report['gap'][k], k != 'NE')}" for k in GAP_KEYS) if "gap" in report
               else "not measured yet")
    lines = [
        "# Results on the robot (continuous mode, the VLN-CE analog)", "",
        f"**Scale of this run: {_device()}; not the reference scale.** Dataset `{cfg.dataset}`; the first val_unseen "
        f"instructions (the `episodes` column; {n} here, {len(np.unique(sp.episodes.house))} houses); "
        f"{cfg.seeds} seeds per agent (vmapped), "
        f"greedy decoding; cells are mean ± sample std over seeds (rates in %). The graph agent "
        f"`{cfg.graph_model}` trained {report.get('graph_iterations', cfg.graph_iterations)} iterations at batch "
        f"{graph_batch} on the graph "
        f"(docs/results.md trains 1,000); the low-level robot agents {cfg.robot_iterations} iterations at batch "
        f"{cfg.robot_batch} on the MJX physics ({cfg.layout} walls), each iteration {cfg.robot_batch} x "
        "max_steps low-level actions x 50 physics substeps"
        + ("; so few that they are barely trained: their rows measure the pipeline, not the method."
           if cfg.robot_iterations < 100 else ".")
        + (f" Config overrides for every agent: `{cfg.overrides}`." if cfg.overrides else ""), "",
        "## Continuous metrics (driven positions; grid geodesics; nDTW vs the reference densified on the grid)", ""]
    lines += table(rows_c)
    lines += ["", f"**Graph-to-continuous gap** (the same `{cfg.graph_model}` models, robot by waypoints minus "
                  f"graph, per seed, continuous metrics): {gap_txt}.", "",
              "## Official graph metrics (robot trajectories as their nearest viewpoints)", ""]
    lines += table(rows_o)
    lines += ["", "Notes: on the robot the views are rendered at the true pose (`RobotEnv` observations, noise-free "
                  "frozen-encoder features), not read from the per-viewpoint table the graph agent trained on; a "
                  "waypoint action drives to the chosen neighbour with the pose controller and the robot's current "
                  "viewpoint is the nearest one. Collisions: actions stopped by a wall or obstacle."]
    wtraj, wlen = waypoints if waypoints is not None else (None, None)
    names = []
    if cfg.maps and (wtraj is not None or low):
        for i in range(min(cfg.maps, n)):
            h = int(sp.episodes.house[i])
            tracks = [(sp.ref[i, : int(sp.ref_count[i])], "tab:olive", "reference densified on the grid")]
            if wtraj is not None:
                ln = int(wlen[0, i])
                tracks.append((wtraj["pose"][0, i, :ln, :2], "tab:red", "graph agent on the robot (seed 0)",
                               wtraj["collided"][0, i, :ln]))
            for name, (lt, ll, _) in low.items():
                tracks.append((lt["pose"][0, i, : int(ll[0, i]), :2], "tab:blue" if "seq" in name else "tab:purple",
                               f"{name} (seed 0)", lt["collided"][0, i, : int(ll[0, i])]))
            ref_nodes = np.asarray(sp.episodes.path[i, : int(sp.episodes.path_len[i])])
            fig = maps_lib.top_down_map(sp.houses.index(h), path=[(ref_nodes, "tab:green", "reference path")],
                                        tracks=tracks, title=f"val_unseen instruction {i}")
            name = f"{out.stem}_map{i}.png"
            fileio.save_figure(fig, out.parent / name, "map", dpi=100)
            names.append(name)
    report["maps"] = names
    all_maps = list(report.get("merged_maps", [])) + names
    lines += [""] + [f"![map {i}]({nm})" for i, nm in enumerate(all_maps)]
    if final:
        report["seconds"]["total"] = sum(v for k, v in report["seconds"].items() if k != "total")
    else:
        lines += ["", "**Partial page: the run is still going (later stages not yet done).**"]
    lines += ["", f"Device: {_device()}, jax {jax.__version__}, "
                  f"{time.strftime('%Y-%m-%d %H:%M')}; seconds: "
                  + ", ".join(f"{k} {v:.0f}" for k, v in report["seconds"].items()) + ".", ""]
    fileio.write_text(out, "\n".join(lines), "robot results page")
    fileio.write_json(out.with_suffix(".json"), report, "robot results JSON", indent=1)
    if final:
        print("\n".join(lines))


def _device() -> str:
    d = jax.devices()[0]
    return f"CPU ({platform.machine()}, {os.cpu_count()} cores)" if d.platform == "cpu" else d.device_kind


def study(cfg: Config) -> dict:
    seeds = ",".join(str(s) for s in range(cfg.seeds))
    workdir = Path(cfg.workdir)
    report = {"config": dataclasses.asdict(cfg), "seconds": {}, "rows": {}}
    shared = ["forcing=mixed", "lr=1e-3", "eval_every=0", f"seeds={seeds}", f"dataset={cfg.dataset}"]
    shared += [o.strip() for o in cfg.overrides.split(";") if o.strip()]
    gcfg = configs.get_config(cfg.graph_model, shared + [f"iterations={cfg.graph_iterations}"])
    data = T.build_data(gcfg)
    arrays = data.arrays("val_unseen")
    n = min(cfg.episodes, arrays.size)
    episodes = types.to_numpy(types.take(arrays.episodes, jnp.arange(n)))
    tokens = np.asarray(arrays.tokens)[:n]
    grid_cfg = G.GridConfig(robot_radius=M.CHASSIS_RADIUS)
    sp = RT.split_world(data.houses, episodes, grid_cfg)
    report["seconds"].update(sp.seconds)
    for f in [m for m in cfg.merge.split(",") if m]:
        got = fileio.read_json(f, "robot results JSON (merge)")
        if not isinstance(got, dict) or not isinstance(got.get("rows"), dict):
            raise ValueError(f"{f}: not a robot results JSON (expected an object with 'rows')")
        for row in got["rows"].values():  # runs before the per-row count: the run's own episode count
            row.setdefault("episodes", int(got.get("config", {}).get("episodes", 0)) or None)
        report["rows"].update(got["rows"])
        if "graph_on_graph" in got["rows"]:  # the header states the merged graph agent's training
            report["graph_iterations"] = int(got.get("config", {}).get("graph_iterations", cfg.graph_iterations))
        for k in ("gap", "gap_per_seed"):
            if k in got:
                report[k] = got[k]
        report["merged_maps"] = report.get("merged_maps", []) + list(got.get("maps", []))
        report["seconds"].update({f"{k} (merged {Path(f).name})": v for k, v in got.get("seconds", {}).items()})
    wtraj = wlen = None
    low = {}
    if "graph" in cfg.stage_list:
        wtraj, wlen = graph_stage(cfg, report, data, gcfg, sp, episodes, tokens, n, workdir)
    if "robot" in cfg.stage_list:
        robot_stage(cfg, report, data, gcfg, sp, tokens, n, workdir, shared, (wtraj, wlen), low)
    write_page(cfg, report, sp, n, gcfg.batch_size, waypoints=(wtraj, wlen), low=low, final=True)
    return report


def graph_stage(cfg, report, data, gcfg, sp, episodes, tokens, n, workdir):
    """The graph agent: train, then decode on the graph and on the robot by waypoints; rows and the gap."""
    t = time.time()
    res = T.train_and_evaluate(gcfg, workdir / cfg.graph_model, data=data, progress=True)
    report["seconds"][f"train {cfg.graph_model}"] = time.time() - t
    fns, agent_cfg = T.make_agent(gcfg, data)
    policy = FlaxPolicy(fns)
    params = res["state"].params
    genv = T.make_env(gcfg, agent_cfg)
    gworld = T.make_world(gcfg, data, agent_cfg)
    t = time.time()
    nodes, glen, _ = decode(genv, gworld, policy, params, types.take(episodes, np.arange(n)), tokens,
                            cfg.eval_batch)
    report["seconds"]["decode graph"] = time.time() - t
    graph_xy = np.asarray(data.houses.vp_pos)[np.asarray(episodes.house)[None, :, None], nodes][..., :2]
    g_off = score_graph(data.houses, episodes, nodes, glen)
    g_cont = score_continuous(sp, graph_xy, glen, np.zeros_like(glen))
    wenv = E.RobotEnv(action_space="panoramic", max_steps=gcfg.max_steps, observe=agent_cfg.required_obs(),
                      record_pose=True, model=M.ModelConfig(layout=cfg.layout))
    t = time.time()
    wtraj, wlen, wcoll = decode(wenv, sp.world, policy, params, sp.episodes, tokens, cfg.eval_batch)
    report["seconds"]["decode robot waypoints"] = time.time() - t
    w_nodes = wtraj["node"]
    # the nearest-viewpoint trajectory indexes the split's houses: map back to the full stack for graph metrics
    w_off = score_graph(sp.houses, sp.episodes, w_nodes, wlen)
    w_cont = score_continuous(sp, wtraj["pose"][..., :2], wlen, wcoll)
    label = f"{cfg.graph_model} (graph agent, {cfg.graph_iterations} it.)"
    report["rows"]["graph_on_graph"] = {"label": label, "official": g_off, "continuous": g_cont, "episodes": n}
    report["rows"]["graph_on_robot"] = {"label": label, "official": w_off, "continuous": w_cont, "episodes": n}
    gap = [{k: w[k] - g[k] for k in GAP_KEYS} for w, g in zip(w_cont, g_cont)]
    report["gap"] = {k: stats([d[k] for d in gap]) for k in GAP_KEYS}
    report["gap_per_seed"] = gap
    write_page(cfg, report, sp, n, gcfg.batch_size, waypoints=(wtraj, wlen))
    return wtraj, wlen


def robot_stage(cfg, report, data, gcfg, sp, tokens, n, workdir, shared, waypoints, low):
    """The low-level agents: train on the robot, decode on the robot; one row each."""
    wtraj, wlen = waypoints
    for name in cfg.robot_list:
        rcfg = configs.get_config(name, shared + [f"iterations={cfg.robot_iterations}",
                                                  f"batch_size={cfg.robot_batch}", f"robot_layout={cfg.layout}"])
        t = time.time()
        rres = T.train_and_evaluate(rcfg, workdir / name, data=data, progress=True)
        report["seconds"][f"train {name}"] = time.time() - t
        rfns, ragent = T.make_agent(rcfg, data)
        renv = dataclasses.replace(T.make_env(rcfg, ragent), record_pose=True)
        t = time.time()
        ltraj, llen, lcoll = decode(renv, sp.world, FlaxPolicy(rfns), rres["state"].params, sp.episodes, tokens,
                                    cfg.eval_batch)
        report["seconds"][f"decode {name}"] = time.time() - t
        low[name] = (ltraj, llen, lcoll)
        report["rows"][name] = {"label": f"{name} (low-level, {cfg.robot_iterations} it. x batch {cfg.robot_batch})",
                                "official": score_graph(sp.houses, sp.episodes, ltraj["node"], llen),
                                "continuous": score_continuous(sp, ltraj["pose"][..., :2], llen, lcoll),
                                "episodes": n}
        write_page(cfg, report, sp, n, gcfg.batch_size, waypoints=(wtraj, wlen), low=low)


def _main(argv) -> int:
    study(parse(argv))
    return 0


def main(argv=None) -> int:
    return cli.run_main(_main, sys.argv[1:] if argv is None else argv)


if __name__ == "__main__":
    raise SystemExit(main())
