"""Replays and the walk-it-yourself state as JSON, with the official metrics (``vlnjax.env.metrics``) of every step.

A replay is a list of positions (what the page steps through) and, at each position where the agent decided, its
decision: ``{"steps": [{node, id, room, pose [x, y, heading, elevation], collided, metrics, decision}], ...}``.

- From a results file (``from_results``): the positions are exactly the file's entries, in order (viewpoint,
  heading, elevation; a repeated viewpoint is a turn), and there are no decisions (a results file holds none).
- From a rollout (``from_rollout``, one episode of ``vlnjax.env.rollout.rollout`` through ``trace``): the positions
  are the recorded trajectory ``traj[:traj_len]`` (start, then the pose after every action other than STOP, as a
  results file lists them) and at position t the decision of step t: the action, the candidates' probabilities
  (softmax of ``logits``) or scores (tiers 1 / 3), textual attention, progress monitor and room prediction where the
  agent has them, tier 1/3's sub-goal pointer and tier 3's memory graph.

``metrics`` at position t are the official metrics (TL NE SR OSR SPL nDTW SDTW CLS) of the trajectory up to t against
the episode's reference path: ``metrics.batch_metrics`` on the prefixes, as the one evaluator scores a trajectory.
On the robot the trajectory is the nearest viewpoint of each driven pose (as ``experiments.robot_results`` scores it
with the graph metrics); collisions are counted beside.
"""

from __future__ import annotations

import numpy as np

from vlnjax.env import constants as C
from vlnjax.env import metrics as metrics_lib
from vlnjax.env.graph_nav import dynamics
from vlnjax.env.world.types import take
from vlnjax.viewer import scene
from vlnjax.viewer.catalog import RequestError

MASKED = -1e8  # tier 1 / 3 scores at or below this are masked candidates (their NEG is -1e9)
SHOWN = ("TL", "NE", "SR", "OSR", "SPL", "nDTW", "SDTW", "CLS")
LOWLEVEL_NAMES = ("stop", "forward", "turn left", "turn right", "look up", "look down")
assert (dynamics.STOP, dynamics.FORWARD, dynamics.LEFT, dynamics.RIGHT, dynamics.UP, dynamics.DOWN) == tuple(range(6))


def _bucket(n: int) -> int:
    """Pad sizes to powers of two (>= 16) so the jitted metrics compile a few shapes only."""
    b = 16
    while b < n:
        b *= 2
    return b


def prefix_metrics(ds, split: str, row: int, nodes) -> list[dict | None]:
    """The official metrics of every prefix ``nodes[: t + 1]`` (t = 0 .. n - 1); None where the goal is unknown."""
    nodes = [int(v) for v in nodes]
    n = len(nodes)
    sp = ds.data.split(split)
    if not bool(sp.goal_known[row]):
        return [None] * n
    t = _bucket(n)
    m = _bucket(n)
    traj = np.full((m, t), nodes[-1], np.int32)
    traj[:n, :n] = np.array(nodes, np.int32)[None, :].repeat(n, 0)
    lens = np.ones(m, np.int32)
    lens[:n] = np.arange(1, n + 1)
    eps = take(sp.episodes, np.full(m, row))
    out = metrics_lib.batch_metrics(ds.houses_dev, eps, traj, lens)
    out = {k: np.asarray(v, np.float64) for k, v in out.items()}
    return [{k: round(float(out[k][i]), 4) for k in SHOWN} for i in range(n)]


def neighbours_json(ds, h: int, node: int) -> list[dict]:
    hs = ds.houses
    out = []
    for slot, j in scene.neighbours(hs, h, node):
        d = float(np.linalg.norm(np.asarray(hs.vp_pos[h, j, :2], np.float64) - np.asarray(hs.vp_pos[h, node, :2])))
        out.append({"slot": slot, "node": j, "id": ds.data.scans.viewpoint_ids[h][j],
                    "room": scene.room_name_of(hs, h, j), "heading": round(scene.heading_to(hs, h, node, j), 5),
                    "distance": round(d, 3)})
    return out


def walk_json(ds, split: str, row: int, path: list[int]) -> dict:
    """The state after walking ``path`` (viewpoint indices from the episode's start, each a neighbour of the
    previous one): the official metrics of the walk and the neighbours of where it ends."""
    sp = ds.data.split(split)
    h, start = int(sp.episodes.house[row]), int(sp.episodes.start[row])
    if path[0] != start:
        raise RequestError(400, f"a walk starts at the episode's start viewpoint {start}, not {path[0]}")
    for a, b in zip(path[:-1], path[1:]):
        if b != a and b not in [j for _, j in scene.neighbours(ds.houses, h, a)]:
            raise RequestError(400, f"viewpoint {b} is not a neighbour of viewpoint {a}: a walk moves along the "
                                    "graph's edges")
    node = path[-1]
    return {"path": path, "node": node, "id": ds.data.scans.viewpoint_ids[h][node],
            "room": scene.room_name_of(ds.houses, h, node), "metrics": prefix_metrics(ds, split, row, path)[-1],
            "neighbours": neighbours_json(ds, h, node)}


def _position(ds, h: int, node: int, pose, collided: bool = False) -> dict:
    return {"node": int(node), "id": ds.data.scans.viewpoint_ids[h][int(node)],
            "room": scene.room_name_of(ds.houses, h, int(node)),
            "pose": [round(float(v), 4) for v in pose], "collided": bool(collided)}


def from_results(ds, split: str, row: int, entries, label: str) -> dict:
    """A results file's trajectory (``[(viewpoint_id, heading, elevation)]``, already validated by
    ``r2r.score_results``) as a replay."""
    sp = ds.data.split(split)
    h = int(sp.episodes.house[row])
    scan = ds.data.scans.scans[h]
    steps = []
    for k, (vp, hd, el) in enumerate(entries):
        _, v = ds.data.scans.node_of(scan, vp, f"results entry {k}: ")
        x, y = (float(c) for c in ds.houses.vp_pos[h, v, :2])
        steps.append(_position(ds, h, v, (x, y, hd, el)))
    for s, m in zip(steps, prefix_metrics(ds, split, row, [s["node"] for s in steps])):
        s["metrics"] = m
    return {"source": "results", "label": label, "env": "graph", "action_space": None, "steps": steps,
            "outputs": [], "notes": "A results file holds the viewpoints, headings and elevations only: no per-step "
                                    "agent outputs to show.", "parse": None, "collisions": None}


def _softmax(x):
    x = np.asarray(x, np.float64)
    e = np.exp(x - x.max())
    return e / e.sum()


def _decision(ds, h: int, node: int, t: int, ro: dict, action_space: str, words: int) -> dict:
    ex, lab = ro["extras"], ro["labels"]
    a = int(ro["action"][t])
    hs = ds.houses
    k_max = hs.nbr.shape[2]
    d: dict = {"action": a}
    nb = [(slot, j) for slot, j in scene.neighbours(hs, h, node)]
    if action_space == "panoramic":
        if a >= k_max:
            d["action_name"] = "STOP"
        else:
            tgt = int(hs.nbr[h, node, a])
            d["action_name"] = f"move to {ds.data.scans.viewpoint_ids[h][tgt]}"
            d["target"] = tgt
    else:
        d["action_name"] = LOWLEVEL_NAMES[a] if 0 <= a < len(LOWLEVEL_NAMES) else str(a)
    if "logits" in ex:
        p = _softmax(ex["logits"][t])
        if action_space == "panoramic":
            d["candidates"] = [{"slot": s, "node": j, "id": ds.data.scans.viewpoint_ids[h][j], "p": round(float(p[s]), 4)}
                               for s, j in nb] + [{"slot": k_max, "node": None, "id": "STOP", "p": round(float(p[k_max]), 4)}]
        else:
            d["candidates"] = [{"slot": i, "node": None, "id": LOWLEVEL_NAMES[i], "p": round(float(p[i]), 4)}
                               for i in range(len(p))]
        d["kind"] = "probability"
    elif "scores" in ex:
        s = np.asarray(ex["scores"][t], np.float64)
        sc = lambda k: None if s[k] <= MASKED else round(float(s[k]), 4)  # noqa: E731  (masked: not an option)
        d["candidates"] = [{"slot": k, "node": j, "id": ds.data.scans.viewpoint_ids[h][j], "p": sc(k)}
                           for k, j in nb] + [{"slot": k_max, "node": None, "id": "STOP", "p": sc(k_max)}]
        d["kind"] = "score"
    if "text_attn" in ex:
        d["text_attn"] = [round(float(v), 4) for v in np.asarray(ex["text_attn"][t])[:words]]
    if "progress" in ex:
        d["progress"] = round(float(ex["progress"][t]), 4)
        if "progress_target" in lab:
            d["progress_target"] = round(float(lab["progress_target"][t]), 4)
    if "room_logits" in ex:
        p = _softmax(ex["room_logits"][t])
        top = np.argsort(-p)[:3]
        d["room"] = [{"name": C.ROOM_TYPES[i], "p": round(float(p[i]), 4)} for i in top]
        if "room_target" in lab and int(lab["room_target"][t]) >= 0:
            d["room_true"] = C.ROOM_TYPES[int(lab["room_target"][t])]
    if "subgoal" in ex:
        d["subgoal"] = int(ex["subgoal"][t])
    if "mem_visited" in ex:
        mem = {"visited": [int(v) for v in np.nonzero(ex["mem_visited"][t])[0]]}
        if "mem_frontier" in ex:
            fr = np.nonzero(ex["mem_frontier"][t])[0]
            mem["frontier"] = [{"node": int(v), "score": round(float(ex["mem_fscore"][t][v]), 4)} for v in fr]
            mem["target"] = int(ex["mem_target"][t])
        d["memory"] = mem
    if "backtracks" in ex:
        d["backtrack"] = bool(ex["backtracks"][t] > 0)
    return d


def from_rollout(ds, split: str, row: int, ro: dict, *, label: str, source: str, env_kind: str, action_space: str,
                 words: int, outputs: list[str], notes: str, parse=None) -> dict:
    """One episode of a rollout (NumPy leaves of batch row 0, time-major records ``[T, ...]``) as a replay."""
    sp = ds.data.split(split)
    h = int(sp.episodes.house[row])
    n = int(ro["traj_len"])
    live = int(np.asarray(ro["live"]).sum())
    nodes = np.asarray(ro["traj"]["node"])[:n]
    poses = np.asarray(ro["traj"]["pose"])[:n]
    collided = np.asarray(ro["traj"]["collided"])[:n]
    steps = [_position(ds, h, nodes[i], poses[i], collided[i]) for i in range(n)]
    for i, s in enumerate(steps):
        if i < live:
            s["decision"] = _decision(ds, h, int(nodes[i]), i, ro, action_space, words)
    for s, m in zip(steps, prefix_metrics(ds, split, row, nodes)):
        s["metrics"] = m
    collisions = int(ro["collisions"]) if ro.get("collisions") is not None else None
    return {"source": source, "label": label, "env": env_kind, "action_space": action_space, "steps": steps,
            "outputs": outputs, "notes": notes, "parse": parse, "collisions": collisions,
            "stopped": bool(ro["stopped"])}

