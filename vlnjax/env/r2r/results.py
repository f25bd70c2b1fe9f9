"""Leaderboard results files ``[{"instr_id", "trajectory": [[viewpoint_id, heading, elevation], ...]}]``:
reading, writing, and trajectories of node indices turned into results."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from vlnjax import fileio
from vlnjax.env.r2r.common import (
    R2RFormatError,
    _is_number,
    _load_json,
    _short,
    entry_id,
    nonempty_str,
)
from vlnjax.env.r2r.connectivity import R2RScans
from vlnjax.env.r2r.tasks import R2RTasks
from vlnjax.env.world import graph
from vlnjax.env.world.types import Episodes, Houses, take, to_numpy

# ----------------------------------------------------------------------------- results


Trajectory = list[tuple[str, float, float]]


def _parse_trajectory(traj: Any, where: str) -> Trajectory:
    if not isinstance(traj, (list, tuple)) or not traj:
        raise R2RFormatError(f"{where}: field 'trajectory': expected a non-empty list of [viewpoint_id, heading, elevation], got {_short(traj)}")
    out = []
    for k, e in enumerate(traj):
        if not isinstance(e, (list, tuple)) or len(e) != 3:
            raise R2RFormatError(
                f"{where}: field 'trajectory' element {k}: expected [viewpoint_id, heading, elevation], got {_short(e)}"
            )
        vp, hd, el = e
        if not isinstance(vp, str) or not vp:
            raise R2RFormatError(f"{where}: field 'trajectory' element {k}: viewpoint id {_short(vp)} is not a string")
        if not _is_number(hd) or not _is_number(el):
            raise R2RFormatError(
                f"{where}: field 'trajectory' element {k}: heading/elevation {_short(hd)}, {_short(el)} are not finite numbers"
            )
        out.append((vp, float(hd), float(el)))
    return out


def read_results(path: str | os.PathLike) -> dict[str, Trajectory]:
    """Read a leaderboard results file into ``{instr_id: [(viewpoint_id, heading, elevation), ...]}`` (file order)."""
    path = Path(path)
    data = _load_json(path, "results file")
    if not isinstance(data, list):
        raise R2RFormatError(f"{path}: expected a JSON list of {{instr_id, trajectory}} objects, got {type(data).__name__}")
    out: dict[str, Trajectory] = {}
    first: dict[str, int] = {}
    for i, item in enumerate(data):
        where, iid = entry_id(path, i, item, ("instr_id", "trajectory"), "instr_id", first, nonempty_str,
                              "a non-empty string")
        out[iid] = _parse_trajectory(item["trajectory"], where)
    return out


def write_results(path: str | os.PathLike, results: Mapping[str, Sequence] | Sequence[Mapping]) -> list[dict]:
    """Write ``{instr_id: trajectory}`` (or a list of ``{instr_id, trajectory}``) as a leaderboard JSON."""
    items = results.items() if isinstance(results, Mapping) else [(r["instr_id"], r["trajectory"]) for r in results]
    out = []
    for iid, traj in items:
        t = _parse_trajectory(list(traj), f"write_results: instr_id {iid!r}")
        out.append({"instr_id": str(iid), "trajectory": [[vp, hd, el] for vp, hd, el in t]})
    fileio.write_json(path, out, "results file", newline=False)
    return out


def trajectories_to_results(
    houses: Houses,
    scans: R2RScans,
    episodes: Episodes,
    instr_ids: Sequence[str],
    traj: np.ndarray,
    traj_len: np.ndarray,
) -> dict[str, Trajectory]:
    """Node trajectories ``[N, T]`` (first ``traj_len`` valid) -> leaderboard entries.

    Heading of each entry: the episode's start heading at the start, then the direction of the last move
    (``atan2(dx, dy)`` in [0, 2 pi)); a repeated node keeps the heading. Elevation 0.
    """
    hs, ep = to_numpy(houses), to_numpy(episodes)
    traj, traj_len = np.asarray(traj), np.asarray(traj_len)
    out: dict[str, Trajectory] = {}
    for i, iid in enumerate(instr_ids):
        h = int(ep.house[i])
        ids = scans.viewpoint_ids[h]
        hd = float(ep.heading[i])
        nodes = traj[i, : max(int(traj_len[i]), 1)]
        entries = []
        prev = None
        for v in nodes:
            v = int(v)
            if prev is not None and v != prev:
                dx, dy = hs.vp_pos[h, v, :2].astype(np.float64) - hs.vp_pos[h, prev, :2]
                hd = math.atan2(dx, dy) % (2 * math.pi)
            entries.append((ids[v], hd, 0.0))
            prev = v
        out[str(iid)] = entries
    return out


def shortest_path_results(houses: Houses, scans: R2RScans, tasks: R2RTasks) -> dict[str, Trajectory]:
    """The oracle: every instruction of every known-goal episode follows a shortest start-goal path."""
    hs = to_numpy(houses)
    ep = tasks.episodes
    ids, trajs = [], []
    for i in range(tasks.size):
        if not tasks.goal_known[i]:
            continue
        p = graph.shortest_path(hs.next_hop[int(ep.house[i])], int(ep.start[i]), int(ep.goal[i]))
        for iid in tasks.instr_ids[i]:
            ids.append((iid, i))
            trajs.append(p)
    if not ids:
        return {}
    t = max(len(p) for p in trajs)
    arr = np.array([p + [p[-1]] * (t - len(p)) for p in trajs], np.int32)
    rows = np.array([i for _, i in ids])
    return trajectories_to_results(hs, scans, take(ep, rows), [iid for iid, _ in ids], arr, np.array([len(p) for p in trajs]))
