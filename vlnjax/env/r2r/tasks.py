"""R2R task files ``R2R_{split}.json``: ``R2RTasks`` (one Episodes row per path), loading against the graphs,
writing."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from vlnjax import fileio
from vlnjax.env.r2r.common import (
    _MAX_LISTED,
    R2RFormatError,
    _is_number,
    _listing,
    _load_json,
    _short,
    entry_id,
    nonempty_str,
    split_name,
)
from vlnjax.env.r2r.connectivity import R2RScans, connectivity_files, load_connectivity
from vlnjax.env.world.types import Episodes, Houses, take, to_numpy


@dataclasses.dataclass
class R2RTasks:
    """One R2R task file: one ``Episodes`` row per path (each with its list of instructions)."""

    episodes: Episodes  # [N] NumPy leaves; goal = -1 where unknown
    instr_ids: list[list[str]]  # [N][k] f"{path_id}_{k}"
    instructions: list[list[str]]  # [N][k]
    scans: list[str]  # [N]
    path_ids: list[Any]  # [N] as in the file (int, or str for non-integer ids)
    goal_known: np.ndarray  # [N] bool
    split: str
    file: str

    @property
    def size(self) -> int:
        return len(self.scans)

    @property
    def num_instructions(self) -> int:
        return sum(len(x) for x in self.instructions)

    def per_instruction(self):
        """Expand to one row per instruction.

        Returns ``(episodes [M], instr_ids [M], texts [M], episode_index [M])``.
        """
        rows = np.array([i for i, ids in enumerate(self.instr_ids) for _ in ids], np.int64)
        eps = take(self.episodes, rows)
        ids = [x for xs in self.instr_ids for x in xs]
        texts = [x for xs in self.instructions for x in xs]
        return eps, ids, texts, rows



# ----------------------------------------------------------------------------- tasks


@dataclasses.dataclass
class _TaskRecord:
    entry: int
    scan: str
    path_id: Any
    path: list[str]
    heading: float
    distance: float | None
    instructions: list[str]


def _path_id_ok(pid) -> bool:
    return not isinstance(pid, bool) and (isinstance(pid, int) or nonempty_str(pid))


def _parse_tasks(path: str | os.PathLike) -> list[_TaskRecord]:
    """Structure-only validation of an R2R task file (no graph needed)."""
    path = Path(path)
    data = _load_json(path, "R2R task file")
    if not isinstance(data, list):
        raise R2RFormatError(f"{path}: expected a JSON list of tasks, got {type(data).__name__}")
    if not data:
        raise R2RFormatError(f"{path}: the task list is empty")
    out: list[_TaskRecord] = []
    seen: dict[Any, int] = {}
    for i, item in enumerate(data):
        where, pid = entry_id(path, i, item, ("scan", "path_id", "path", "heading", "instructions"), "path_id", seen,
                              _path_id_ok, "an integer or a non-empty string", show=str,
                              dup_note=" (instr_ids would collide)")
        scan = item["scan"]
        if not isinstance(scan, str) or not scan:
            raise R2RFormatError(f"{where}: field 'scan': expected a non-empty string, got {_short(scan)}")
        p = item["path"]
        if not isinstance(p, list) or not p:
            raise R2RFormatError(f"{where}: field 'path': expected a non-empty list of viewpoint ids, got {_short(p)}")
        for k, vp in enumerate(p):
            if not isinstance(vp, str) or not vp:
                raise R2RFormatError(f"{where}: field 'path': element {k} is {_short(vp)}, expected a viewpoint id string")
        hd = item["heading"]
        if not _is_number(hd):
            raise R2RFormatError(f"{where}: field 'heading': expected a finite number (radians), got {_short(hd)}")
        dist = None
        if "distance" in item:
            dist = item["distance"]
            if not _is_number(dist) or dist < 0:
                raise R2RFormatError(
                    f"{where}: field 'distance': expected a non-negative number (metres), got {_short(dist)}"
                )
            dist = float(dist)
        ins = item["instructions"]
        if not isinstance(ins, list) or not ins:
            raise R2RFormatError(f"{where}: field 'instructions': expected a non-empty list of strings, got {_short(ins)}")
        for k, s in enumerate(ins):
            if not isinstance(s, str) or not s.strip():
                raise R2RFormatError(
                    f"{where}: field 'instructions': element {k} is {_short(s)}, expected a non-empty string"
                )
        out.append(_TaskRecord(i, scan, pid, list(p), float(hd), dist, list(ins)))
    return out


def task_scans(path: str | os.PathLike) -> list[str]:
    """Scan ids a task file uses (validates the file's structure)."""
    return list(dict.fromkeys(r.scan for r in _parse_tasks(path)))


def _pair_ok(houses_np: Houses, hidx: np.ndarray, seq: np.ndarray, length: np.ndarray, allow_stay: bool) -> np.ndarray:
    """[N, L-1] True where consecutive nodes are adjacent (or equal if allow_stay), or beyond length."""
    if seq.shape[1] < 2:
        return np.ones((seq.shape[0], 0), bool)
    a, b = seq[:, :-1], seq[:, 1:]
    nb = houses_np.nbr[hidx[:, None], a]  # [N, L-1, K]
    nm = houses_np.nbr_mask[hidx[:, None], a]
    adj = ((nb == b[..., None]) & nm).any(-1) & (a != b)
    if allow_stay:
        adj |= a == b
    valid = np.arange(seq.shape[1] - 1)[None, :] < (length[:, None] - 1)
    return adj | ~valid


def load_tasks(
    path: str | os.PathLike,
    houses: Houses,
    scans: R2RScans,
    *,
    split: str | None = None,
    max_path_len: int | None = None,
    fill_missing_distance: bool = False,
) -> R2RTasks:
    """Read an ``R2R_{split}.json`` against loaded houses.

    Checks every scan and viewpoint id, and that each consecutive pair of the path is an edge. A missing
    ``distance`` on an episode with a known goal raises, unless ``fill_missing_distance`` (then it is the
    geodesic start-goal distance). Paths are padded with their last node to ``max_path_len`` (default: the
    longest in the file).
    """
    path = Path(path)
    recs = _parse_tasks(path)
    hs = to_numpy(houses)
    n = len(recs)
    lens = [len(r.path) for r in recs]
    length = max(lens) if max_path_len is None else int(max_path_len)
    if length < max(lens):
        k = int(np.argmax(lens))
        raise R2RFormatError(
            f"{path}: entry {recs[k].entry} (path_id {recs[k].path_id}): field 'path' has {lens[k]} nodes, more than max_path_len={length}"
        )
    house = np.zeros(n, np.int32)
    pth = np.zeros((n, length), np.int32)
    plen = np.zeros(n, np.int32)
    heading = np.zeros(n, np.float32)
    distance = np.full(n, np.nan, np.float32)
    goal_known = np.zeros(n, bool)
    numeric_ids = all(isinstance(r.path_id, int) and -(2**31) <= r.path_id < 2**31 for r in recs)
    pid_arr = np.array([r.path_id if numeric_ids else i for i, r in enumerate(recs)], np.int32)
    for i, r in enumerate(recs):
        where = f"{path}: entry {r.entry} (path_id {r.path_id}): "
        h = scans.house_of(r.scan, where + "field 'scan': ")
        nodes = []
        for k, vp in enumerate(r.path):
            hh, v = scans.node_of(r.scan, vp, where + f"field 'path' element {k}: ")
            nodes.append(v)
        house[i] = h
        pth[i, : len(nodes)] = nodes
        pth[i, len(nodes) :] = nodes[-1]
        plen[i] = len(nodes)
        heading[i] = r.heading
        goal_known[i] = len(nodes) >= 2 or (r.distance is not None and r.distance <= 0.01)
        if goal_known[i]:
            if r.distance is None:
                if not fill_missing_distance:
                    raise R2RFormatError(
                        f"{where}missing field 'distance' (the path has a goal; pass fill_missing_distance=True / "
                        f"--fill-missing-distance to use the geodesic start-goal distance)"
                    )
                distance[i] = hs.dist[h, nodes[0], nodes[-1]]
            else:
                distance[i] = r.distance
    ok = _pair_ok(hs, house, pth, plen, allow_stay=False)
    bad = np.argwhere(~ok)
    if len(bad):
        msgs = []
        for i, t in bad[:_MAX_LISTED]:
            r = recs[i]
            msgs.append(
                f"entry {r.entry} (path_id {r.path_id}, scan {r.scan!r}): field 'path' steps {t}->{t + 1} "
                f"{r.path[t]!r} -> {r.path[t + 1]!r} is not an edge of the connectivity graph"
            )
        more = f" ... and {len(bad) - _MAX_LISTED} more" if len(bad) > _MAX_LISTED else ""
        raise R2RFormatError(f"{path}: {len(bad)} path step(s) are not edges: " + "; ".join(msgs) + more)
    goal = np.where(goal_known, pth[np.arange(n), plen - 1], -1).astype(np.int32)
    eps = Episodes(
        house=house,
        start=pth[:, 0].copy(),
        goal=goal,
        path=pth,
        path_len=plen,
        heading=heading,
        distance=distance,
        path_id=pid_arr,
    )
    return R2RTasks(
        episodes=eps,
        instr_ids=[[f"{r.path_id}_{k}" for k in range(len(r.instructions))] for r in recs],
        instructions=[r.instructions for r in recs],
        scans=[r.scan for r in recs],
        path_ids=[r.path_id for r in recs],
        goal_known=goal_known,
        split=split or split_name(path),
        file=str(path),
    )


def load_r2r(
    conn_dir: str | os.PathLike,
    task_files: Sequence[str | os.PathLike],
    *,
    only_used_scans: bool = False,
    max_viewpoints: int | None = None,
    max_neighbours: int | None = None,
    fill_missing_distance: bool = False,
    allow_asymmetric: bool = False,
) -> tuple[Houses, R2RScans, list[R2RTasks]]:
    """Connectivity folder + task files -> (houses, scans metadata, one ``R2RTasks`` per file).

    Loads every scan of the folder (or, with ``only_used_scans``, those the task files use). The task files must
    be distinct and have distinct split names (``R2R_<split>.json``): results are keyed by split. The task files
    are checked before the (slower) graphs are loaded.
    """
    check_task_files(task_files)
    for f in task_files:
        fileio.require_file(f, "R2R task file", error=R2RFormatError)
    scans = None
    if only_used_scans:
        have = connectivity_files(conn_dir)
        used = list(dict.fromkeys(s for f in task_files for s in task_scans(f)))
        # unknown scans are left to load_tasks, whose error names the task file and entry
        scans = [s for s in used if s in have] or list(have)[:1]
    houses, meta = load_connectivity(conn_dir, scans, max_viewpoints=max_viewpoints, max_neighbours=max_neighbours,
                                     allow_asymmetric=allow_asymmetric)
    tasks = [load_tasks(f, houses, meta, fill_missing_distance=fill_missing_distance) for f in task_files]
    return houses, meta, tasks


def check_task_files(task_files: Sequence[str | os.PathLike]) -> None:
    """``R2RFormatError`` if no file is given, a file is given twice, or two files map to one split name."""
    if isinstance(task_files, (str, bytes, os.PathLike)) or not task_files:
        raise R2RFormatError(f"expected a non-empty list of R2R_<split>.json task files, got {task_files!r}")
    seen: dict[str, str] = {}
    by_split: dict[str, str] = {}
    for f in task_files:
        key = os.path.realpath(f)
        if key in seen:
            raise R2RFormatError(f"{f}: task file given twice (also as {seen[key]}); give each task file once")
        seen[key] = str(f)
        split = split_name(f)
        if split in by_split:
            raise R2RFormatError(
                f"{by_split[split]} and {f} have the same split name {split!r} (from the file name R2R_<split>.json); "
                f"scores are reported per split, so rename one of them (e.g. R2R_{split}_2.json)")
        by_split[split] = str(f)


def write_tasks(
    path: str | os.PathLike,
    episodes: Episodes,
    scans: R2RScans,
    instructions: Sequence[Sequence[str] | str],
    *,
    path_ids: Sequence[Any] | None = None,
    include_goal: bool | Sequence[bool] = True,
    extra: Sequence[dict] | None = None,
) -> list[dict]:
    """Write episodes as an ``R2R_{split}.json`` task file (returns the written list).

    ``instructions[i]``: the instruction strings of episode i (a single string is one instruction).
    Episodes with ``goal == -1`` (or ``include_goal`` False) are written in the test-split form:
    ``path`` = [start] and no ``distance``. ``path_ids`` default to ``episodes.path_id``. ``extra[i]``: more
    fields for entry i (readers ignore fields they do not know; e.g. ``vlnjax.train.augment``'s
    ``feature_dropout``); they may not replace the standard ones.
    """
    ep = to_numpy(episodes)
    n = ep.house.shape[0]
    if len(instructions) != n:
        raise ValueError(f"write_tasks: {len(instructions)} instruction lists for {n} episodes")
    pids = [int(x) for x in ep.path_id] if path_ids is None else list(path_ids)
    if len(pids) != n:
        raise ValueError(f"write_tasks: {len(pids)} path_ids for {n} episodes")
    if len(set(pids)) != n:
        dup = sorted({str(p) for p in pids if pids.count(p) > 1})
        raise ValueError(f"write_tasks: duplicate path_ids {_listing(dup)} (instr_ids would collide)")
    inc = np.broadcast_to(np.asarray(include_goal, bool), (n,))
    if extra is not None and len(extra) != n:
        raise ValueError(f"write_tasks: {len(extra)} extra-field dicts for {n} episodes")
    out = []
    for i in range(n):
        h = int(ep.house[i])
        ids = scans.viewpoint_ids[h]
        ins = instructions[i]
        ins = [ins] if isinstance(ins, str) else [str(s) for s in ins]
        if not ins or any(not s.strip() for s in ins):
            raise ValueError(f"write_tasks: episode {i} (path_id {pids[i]}) has an empty instruction list or string")
        entry: dict[str, Any] = {}
        known = bool(inc[i]) and int(ep.goal[i]) >= 0
        if known:
            nodes = ep.path[i, : int(ep.path_len[i])]
            if not np.isfinite(ep.distance[i]):
                raise ValueError(f"write_tasks: episode {i} (path_id {pids[i]}) has a known goal but distance {ep.distance[i]}")
            entry["distance"] = float(ep.distance[i])
        else:
            nodes = ep.path[i, :1]
        entry.update(
            scan=scans.scans[h],
            path_id=pids[i],
            path=[ids[int(v)] for v in nodes],
            heading=float(ep.heading[i]),
            instructions=ins,
        )
        if extra is not None and extra[i]:
            clash = sorted(set(extra[i]) & set(entry))
            if clash:
                raise ValueError(f"write_tasks: episode {i} (path_id {pids[i]}): extra fields {clash} would replace "
                                 f"standard R2R fields")
            entry.update(extra[i])
        out.append(entry)
    fileio.write_json(path, out, "R2R task file", newline=False)
    return out
