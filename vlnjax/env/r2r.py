"""Real Room-to-Room (R2R) files: readers, writers and the leaderboard scorer.

Formats (DESIGN 3.6):

* ``connectivity/{scan}_connectivity.json`` - a JSON list with one entry per viewpoint
  ``{image_id, pose[16], included, visible[N], unobstructed[N], height}``. ``pose`` is a row-major
  4x4 camera-to-world matrix; the position is ``(pose[3], pose[7], pose[11])``. Viewpoints with
  ``included: false`` are dropped (their ids are kept in :attr:`R2RScans.excluded`). An edge (i, j)
  needs both ends included and ``unobstructed`` true; the graph is undirected and an edge exists if
  *either* ``unobstructed[i][j]`` or ``unobstructed[j][i]`` says so (this is what the official
  Matterport3D/R2R code does when it adds each true entry to an undirected ``networkx.Graph``).
  The weight is the 3-D Euclidean distance of the two positions (computed in float64, stored float32).
  Required fields: ``image_id``, ``pose``, ``included``, ``unobstructed``; ``visible`` and ``height``
  are validated when present but not needed.
* ``R2R_{split}.json`` - a list of ``{distance, scan, path_id, path, heading, instructions}``;
  ``instr_id = f"{path_id}_{k}"``. A one-node ``path`` (the test-split form: start only) means the goal
  is unknown, unless ``distance`` is given and is 0 (a trivial start == goal episode). Such episodes get
  ``goal = -1``, ``distance = nan`` and ``goal_known = False`` and are excluded from metrics (reported).
* Features TSV - tab-separated ``scanId, viewpointId, image_w, image_h, vfov, features`` with
  ``features = base64(float32 [36, D])``, read into a ``[H, V, 36, D]`` table aligned with the houses.
  (HDF5 is not supported: h5py is not a dependency of this project.)
* Results (leaderboard) JSON - ``[{"instr_id": str, "trajectory": [[viewpoint_id, heading, elevation], ...]}]``.

Headings are radians clockwise from +y (the heading from a to b is ``atan2(dx, dy)``); elevation is
radians above the horizon.

Everything that reads a file raises :class:`R2RFormatError` (a ``ValueError``) naming the file, the
entry, the field and the offending value.
"""

from __future__ import annotations

import base64
import binascii
import csv
import dataclasses
import json
import math
import os
import re
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

import jax
import numpy as np

from vlnjax.env import constants as C
from vlnjax.env import graph
from vlnjax.env.types import Episodes, Houses, to_numpy

TSV_FIELDS = ("scanId", "viewpointId", "image_w", "image_h", "vfov", "features")
RATE_METRICS = ("SR", "OSR", "SPL", "nDTW", "SDTW", "CLS")
_MAX_LISTED = 10  # how many offending items an error message lists


class R2RFormatError(ValueError):
    """Bad R2R input: the message names the file, the entry, the field and the value."""


# ----------------------------------------------------------------------------- helpers


def _short(value: Any, n: int = 80) -> str:
    s = repr(value)
    return s if len(s) <= n else s[: n - 3] + "..."


def _listing(items: Sequence[Any], n: int = _MAX_LISTED) -> str:
    shown = ", ".join(str(x) for x in items[:n])
    more = f" ... and {len(items) - n} more" if len(items) > n else ""
    return shown + more


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _load_json(path: str | os.PathLike, what: str) -> Any:
    path = Path(path)
    if not path.exists():
        raise R2RFormatError(f"{path}: {what} does not exist")
    if path.is_dir():
        raise R2RFormatError(f"{path}: expected a {what}, found a folder")
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except json.JSONDecodeError as e:
        raise R2RFormatError(f"{path}: malformed JSON ({what}): {e.msg} at line {e.lineno} column {e.colno}") from None
    except UnicodeDecodeError as e:
        raise R2RFormatError(f"{path}: {what} is not UTF-8 text ({e})") from None


def split_name(path: str | os.PathLike) -> str:
    """``R2R_val_seen.json`` -> ``val_seen``; any other file name -> its stem."""
    stem = Path(path).stem
    m = re.fullmatch(r"R2R_(.+)", stem)
    return m.group(1) if m else stem


# ----------------------------------------------------------------------------- metadata


@dataclasses.dataclass
class R2RScans:
    """Host-side names of a stack of houses: which scan is house h, which viewpoint id is node v."""

    scans: list[str]
    viewpoint_ids: list[list[str]]  # [H][V_h] ids of the included viewpoints, in node order
    index: dict[tuple[str, str], tuple[int, int]]  # (scan, viewpoint id) -> (house, node)
    heights: list[np.ndarray] = dataclasses.field(default_factory=list)  # [H][V_h] 'height' (nan if absent)
    excluded: list[list[str]] = dataclasses.field(default_factory=list)  # [H] ids with included=false
    num_edges: list[int] = dataclasses.field(default_factory=list)  # [H] undirected edges
    files: list[str] = dataclasses.field(default_factory=list)  # [H] connectivity file (or "" if built)
    source: str = ""  # the connectivity folder

    @staticmethod
    def build(scans: Sequence[str], viewpoint_ids: Sequence[Sequence[str]], **kw) -> "R2RScans":
        scans = list(scans)
        vids = [list(v) for v in viewpoint_ids]
        if len(set(scans)) != len(scans):
            dup = sorted({s for s in scans if scans.count(s) > 1})
            raise ValueError(f"duplicate scan names: {_listing(dup)}")
        index: dict[tuple[str, str], tuple[int, int]] = {}
        for h, (s, ids) in enumerate(zip(scans, vids)):
            for v, vp in enumerate(ids):
                if (s, vp) in index:
                    raise ValueError(f"scan {s!r}: duplicate viewpoint id {vp!r}")
                index[(s, vp)] = (h, v)
        return R2RScans(scans=scans, viewpoint_ids=vids, index=index, **kw)

    @property
    def num_viewpoints(self) -> list[int]:
        return [len(v) for v in self.viewpoint_ids]

    def house_of(self, scan: str, where: str = "") -> int:
        try:
            return self._scan_index()[scan]
        except KeyError:
            src = f" in connectivity folder {self.source}" if self.source else ""
            raise R2RFormatError(
                f"{where}unknown scan id {scan!r}: no such scan{src} ({len(self.scans)} loaded: {_listing(self.scans, 5)})"
            ) from None

    def node_of(self, scan: str, vp: str, where: str = "") -> tuple[int, int]:
        key = (scan, vp)
        if key in self.index:
            return self.index[key]
        h = self.house_of(scan, where)
        hint = ""
        if self.excluded and vp in self.excluded[h]:
            hint = " (it is marked included=false in the connectivity file, so it is not on the graph)"
        raise R2RFormatError(f"{where}unknown viewpoint id {vp!r} in scan {scan!r}{hint}")

    def _scan_index(self) -> dict[str, int]:
        cache = self.__dict__.get("_scan_cache")
        if cache is None or len(cache) != len(self.scans):
            cache = {s: h for h, s in enumerate(self.scans)}
            self.__dict__["_scan_cache"] = cache
        return cache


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
        eps = _take(self.episodes, rows)
        ids = [x for xs in self.instr_ids for x in xs]
        texts = [x for xs in self.instructions for x in xs]
        return eps, ids, texts, rows


def _take(eps: Episodes, rows: np.ndarray) -> Episodes:
    return jax.tree_util.tree_map(lambda x: np.asarray(x)[rows], eps)


# ----------------------------------------------------------------------------- connectivity


@dataclasses.dataclass
class ScanGraph:
    """One parsed connectivity file (included viewpoints only)."""

    scan: str
    viewpoint_ids: list[str]
    pos: np.ndarray  # [V, 3] float64
    heights: np.ndarray  # [V] float64, nan where absent
    edges: np.ndarray  # [E, 2] int64, i < j
    lengths: np.ndarray  # [E] float32
    excluded: list[str]
    file: str


def _bool_list(value: Any, n: int, where: str, field: str) -> np.ndarray:
    if not isinstance(value, list):
        raise R2RFormatError(f"{where}: field {field!r}: expected a list of {n} booleans, got {_short(value)}")
    if len(value) != n:
        raise R2RFormatError(
            f"{where}: field {field!r}: expected {n} booleans (one per entry of the file), got {len(value)}"
        )
    try:
        arr = np.asarray(value)
    except ValueError:  # ragged nested lists
        arr = np.asarray(value, dtype=object)
    if arr.dtype == bool and arr.shape == (n,):  # only a list of true/false gives a bool array
        return arr
    k = next(k for k, x in enumerate(value) if type(x) is not bool)
    raise R2RFormatError(f"{where}: field {field!r}: element {k} is {_short(value[k])}, expected true/false")


def read_connectivity_file(path: str | os.PathLike, scan: str | None = None) -> ScanGraph:
    """Parse and validate one ``{scan}_connectivity.json``."""
    path = Path(path)
    if scan is None:
        scan = path.name[: -len("_connectivity.json")] if path.name.endswith("_connectivity.json") else path.stem
    data = _load_json(path, "connectivity file")
    if not isinstance(data, list):
        raise R2RFormatError(f"{path}: expected a JSON list of viewpoint entries, got {type(data).__name__}")
    if not data:
        raise R2RFormatError(f"{path}: the connectivity list is empty (scan {scan!r} has no viewpoints)")
    n = len(data)
    ids: list[str] = []
    pos = np.zeros((n, 3), np.float64)
    heights = np.full(n, np.nan)
    included = np.zeros(n, bool)
    unob = np.zeros((n, n), bool)
    seen: dict[str, int] = {}
    for i, item in enumerate(data):
        where = f"{path}: entry {i}"
        if not isinstance(item, dict):
            raise R2RFormatError(f"{where}: expected an object, got {_short(item)}")
        for field in ("image_id", "pose", "included", "unobstructed"):
            if field not in item:
                raise R2RFormatError(f"{where}: missing field {field!r}")
        vid = item["image_id"]
        if not isinstance(vid, str) or not vid:
            raise R2RFormatError(f"{where}: field 'image_id': expected a non-empty string, got {_short(vid)}")
        where = f"{path}: entry {i} (image_id {vid!r})"
        if vid in seen:
            raise R2RFormatError(f"{where}: field 'image_id': duplicate of entry {seen[vid]}")
        seen[vid] = i
        pose = item["pose"]
        if not isinstance(pose, list) or len(pose) != 16:
            got = f"{len(pose)} values" if isinstance(pose, list) else _short(pose)
            raise R2RFormatError(f"{where}: field 'pose': expected 16 numbers (row-major 4x4 matrix), got {got}")
        bad = [k for k, x in enumerate(pose) if not _is_number(x)]
        if bad:
            raise R2RFormatError(
                f"{where}: field 'pose': element {bad[0]} is {_short(pose[bad[0]])}, expected a finite number"
            )
        pos[i] = (pose[3], pose[7], pose[11])
        inc = item["included"]
        if type(inc) is not bool:
            raise R2RFormatError(f"{where}: field 'included': expected true/false, got {_short(inc)}")
        included[i] = inc
        unob[i] = _bool_list(item["unobstructed"], n, where, "unobstructed")
        if "visible" in item:
            _bool_list(item["visible"], n, where, "visible")
        if "height" in item:
            if not _is_number(item["height"]):
                raise R2RFormatError(f"{where}: field 'height': expected a number, got {_short(item['height'])}")
            heights[i] = item["height"]
        ids.append(vid)
    keep = np.nonzero(included)[0]
    if len(keep) == 0:
        raise R2RFormatError(f"{path}: no viewpoint has included=true (scan {scan!r} would be empty)")
    new = -np.ones(n, np.int64)
    new[keep] = np.arange(len(keep))
    adj = unob | unob.T  # undirected: an edge if either end says unobstructed
    adj &= included[:, None] & included[None, :]
    np.fill_diagonal(adj, False)
    i, j = np.nonzero(np.triu(adj, 1))
    lengths = np.linalg.norm(pos[i] - pos[j], axis=-1).astype(np.float32)
    edges = np.stack([new[i], new[j]], 1) if len(i) else np.zeros((0, 2), np.int64)
    return ScanGraph(
        scan=scan,
        viewpoint_ids=[ids[k] for k in keep],
        pos=pos[keep],
        heights=heights[keep],
        edges=edges,
        lengths=lengths,
        excluded=[ids[k] for k in range(n) if not included[k]],
        file=str(path),
    )


def build_graph_houses(
    positions: Sequence[np.ndarray],
    edges: Sequence[np.ndarray],
    lengths: Sequence[np.ndarray],
    max_viewpoints: int | None = None,
    max_neighbours: int | None = None,
    chunk: int | None = None,
) -> Houses:
    """Graph-only ``Houses`` (no rooms/walls/doors/objects: size-1 arrays, masks False, vp_room = -1).

    ``positions[h]`` [V_h, 3], ``edges[h]`` [E_h, 2] undirected pairs, ``lengths[h]`` [E_h] metres.
    Padding sizes default to the data (max viewpoints, max degree); geodesics by ``graph.all_pairs_chunked``.
    """
    hn = len(positions)
    if hn == 0:
        raise ValueError("build_graph_houses: no houses")
    nvs = [len(p) for p in positions]
    need_v = max(nvs)
    need_k = max(graph.max_degree(nv, e) for nv, e in zip(nvs, edges))
    v = need_v if max_viewpoints is None else int(max_viewpoints)
    k = need_k if max_neighbours is None else int(max_neighbours)
    if v < need_v:
        raise ValueError(f"max_viewpoints={v} is smaller than the largest scan ({need_v} viewpoints)")
    if k < need_k:
        raise ValueError(f"max_neighbours={k} is smaller than the largest degree in the data ({need_k})")
    nbr = np.zeros((hn, v, k), np.int32)
    nmask = np.zeros((hn, v, k), bool)
    elen = np.zeros((hn, v, k), np.float32)
    vp_pos = np.zeros((hn, v, 3), np.float32)
    vp_mask = np.zeros((hn, v), bool)
    for h in range(hn):
        nbr[h], nmask[h], elen[h] = graph.pad_adjacency(nvs[h], edges[h], lengths[h], v, k)
        vp_pos[h, : nvs[h]] = np.asarray(positions[h], np.float64).reshape(-1, 3)
        vp_mask[h, : nvs[h]] = True
    if chunk is None:  # as many houses per call as keep one [chunk, V, V] array near 128 MiB
        chunk = max(1, min(hn, (1 << 25) // (v * v)))
    dist, nxt = graph.all_pairs_chunked(nbr, nmask, elen, vp_mask, chunk=chunk)
    f32, i32 = np.float32, np.int32
    return Houses(
        room_box=np.zeros((hn, 1, 4), f32),
        room_type=np.zeros((hn, 1), i32),
        room_mask=np.zeros((hn, 1), bool),
        wall_seg=np.zeros((hn, 1, 4), f32),
        wall_room=np.zeros((hn, 1), i32),
        wall_mask=np.zeros((hn, 1), bool),
        door_pos=np.zeros((hn, 1, 2), f32),
        door_rooms=np.zeros((hn, 1, 2), i32),
        door_mask=np.zeros((hn, 1), bool),
        obj_pos=np.zeros((hn, 1, 2), f32),
        obj_radius=np.zeros((hn, 1), f32),
        obj_z=np.zeros((hn, 1, 2), f32),
        obj_class=np.zeros((hn, 1), i32),
        obj_colour=np.zeros((hn, 1), i32),
        obj_room=np.zeros((hn, 1), i32),
        obj_mask=np.zeros((hn, 1), bool),
        vp_pos=vp_pos,
        vp_room=np.full((hn, v), -1, i32),
        vp_mask=vp_mask,
        nbr=nbr,
        nbr_mask=nmask,
        edge_len=elen,
        dist=np.asarray(dist, f32),
        next_hop=np.asarray(nxt, i32),
    )


def connectivity_files(conn_dir: str | os.PathLike) -> dict[str, Path]:
    """``{scan: path}`` of every ``*_connectivity.json`` in a folder (sorted by scan)."""
    conn_dir = Path(conn_dir)
    if not conn_dir.exists():
        raise R2RFormatError(f"{conn_dir}: connectivity folder does not exist")
    if not conn_dir.is_dir():
        raise R2RFormatError(f"{conn_dir}: expected a connectivity folder, found a file")
    files = {p.name[: -len("_connectivity.json")]: p for p in conn_dir.glob("*_connectivity.json")}
    if not files:
        raise R2RFormatError(f"{conn_dir}: no *_connectivity.json files in the connectivity folder")
    return dict(sorted(files.items()))


def load_connectivity(
    conn_dir: str | os.PathLike,
    scans: Sequence[str] | None = None,
    *,
    max_viewpoints: int | None = None,
    max_neighbours: int | None = None,
    chunk: int | None = None,
) -> tuple[Houses, R2RScans]:
    """Read a connectivity folder (all scans in it, or the named ones) into graph-only ``Houses``.

    Node v of house h is the v-th *included* entry of that scan's file (file order).
    """
    files = connectivity_files(conn_dir)
    if scans is None:
        names = list(files)
    else:
        names = list(dict.fromkeys(scans))
        missing = [s for s in names if s not in files]
        if missing:
            raise R2RFormatError(
                f"{conn_dir}: unknown scan id {missing[0]!r}: no file {Path(conn_dir) / (missing[0] + '_connectivity.json')}"
                + (f" (also missing: {_listing(missing[1:])})" if len(missing) > 1 else "")
            )
    graphs = [read_connectivity_file(files[s], s) for s in names]
    houses = build_graph_houses(
        [g.pos for g in graphs],
        [g.edges for g in graphs],
        [g.lengths for g in graphs],
        max_viewpoints=max_viewpoints,
        max_neighbours=max_neighbours,
        chunk=chunk,
    )
    meta = R2RScans.build(
        names,
        [g.viewpoint_ids for g in graphs],
        heights=[g.heights for g in graphs],
        excluded=[g.excluded for g in graphs],
        num_edges=[len(g.edges) for g in graphs],
        files=[g.file for g in graphs],
        source=str(conn_dir),
    )
    return houses, meta


def _synthetic_scans(houses: Houses, scans: R2RScans | Sequence[str] | None) -> R2RScans:
    vp_mask = np.asarray(houses.vp_mask)
    hn = vp_mask.shape[0]
    nreal = vp_mask.sum(1)
    if isinstance(scans, R2RScans):
        if len(scans.scans) != hn:
            raise ValueError(f"scans metadata names {len(scans.scans)} scans but houses has {hn}")
        for h in range(hn):
            if len(scans.viewpoint_ids[h]) != nreal[h]:
                raise ValueError(
                    f"scan {scans.scans[h]!r}: metadata has {len(scans.viewpoint_ids[h])} viewpoint ids, house {h} has {nreal[h]} viewpoints"
                )
        return scans
    names = [f"synth{h:05d}" for h in range(hn)] if scans is None else [str(s) for s in scans]
    if len(names) != hn:
        raise ValueError(f"{len(names)} scan names given for {hn} houses")
    return R2RScans.build(names, [[f"{names[h]}_vp{v:03d}" for v in range(nreal[h])] for h in range(hn)])


def export_connectivity(
    houses: Houses,
    out_dir: str | os.PathLike,
    scans: R2RScans | Sequence[str] | None = None,
    *,
    check_lengths: bool = True,
    rtol: float = 1e-5,
    atol: float = 1e-5,
) -> R2RScans:
    """Write any ``Houses`` as ``{scan}_connectivity.json`` files; returns the names used.

    ``scans``: an ``R2RScans`` (names and viewpoint ids), a list of scan names (viewpoint ids become
    ``{scan}_vpNNN``) or None (scans ``synthNNNNN``). Real viewpoints (``vp_mask``) are written in node
    order with an identity rotation and the translation ``vp_pos``; ``unobstructed`` (and ``visible``,
    which we do not model, set equal to it) is the symmetric neighbour relation; ``height`` = ``vp_pos`` z.
    The format stores no edge weights (readers recompute 3-D pose distances), so with ``check_lengths``
    an edge whose ``edge_len`` differs from that distance raises ``ValueError``.
    """
    hs = to_numpy(houses)
    meta = _synthetic_scans(hs, scans)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for h, scan in enumerate(meta.scans):
        real = np.nonzero(hs.vp_mask[h])[0]
        pos_of = {int(v): k for k, v in enumerate(real)}
        n = len(real)
        adj = np.zeros((n, n), bool)
        for a_new, a in enumerate(real):
            for b, m, w in zip(hs.nbr[h, a], hs.nbr_mask[h, a], hs.edge_len[h, a]):
                if not m or b == a:
                    continue
                if int(b) not in pos_of:
                    raise ValueError(f"house {h} ({scan}): viewpoint {a} has a neighbour {b} outside vp_mask")
                b_new = pos_of[int(b)]
                adj[a_new, b_new] = adj[b_new, a_new] = True
                if check_lengths:
                    d = np.float32(np.linalg.norm(hs.vp_pos[h, a].astype(np.float64) - hs.vp_pos[h, b]))
                    if not np.isclose(w, d, rtol=rtol, atol=atol):
                        raise ValueError(
                            f"house {h} ({scan}): edge {a}-{b} has edge_len {float(w):.6f} m but the 3-D distance of "
                            f"vp_pos is {float(d):.6f} m; connectivity files store no weights (readers use pose distances)"
                        )
        entries = []
        for k, v in enumerate(real):
            x, y, z = (float(c) for c in hs.vp_pos[h, v])
            row = adj[k].tolist()
            entries.append(
                {
                    "image_id": meta.viewpoint_ids[h][k],
                    "pose": [1.0, 0.0, 0.0, x, 0.0, 1.0, 0.0, y, 0.0, 0.0, 1.0, z, 0.0, 0.0, 0.0, 1.0],
                    "included": True,
                    "visible": row,
                    "unobstructed": row,
                    "height": z,
                }
            )
        with open(out / f"{scan}_connectivity.json", "w", encoding="utf-8") as f:
            json.dump(entries, f)
    return meta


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
        where = f"{path}: entry {i}"
        if not isinstance(item, dict):
            raise R2RFormatError(f"{where}: expected an object, got {_short(item)}")
        for field in ("scan", "path_id", "path", "heading", "instructions"):
            if field not in item:
                raise R2RFormatError(f"{where}: missing field {field!r}")
        pid = item["path_id"]
        if isinstance(pid, bool) or not isinstance(pid, (int, str)) or (isinstance(pid, str) and not pid):
            raise R2RFormatError(f"{where}: field 'path_id': expected an integer or a non-empty string, got {_short(pid)}")
        where = f"{path}: entry {i} (path_id {pid})"
        if pid in seen:
            raise R2RFormatError(f"{where}: field 'path_id': duplicate of entry {seen[pid]} (instr_ids would collide)")
        seen[pid] = i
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
) -> tuple[Houses, R2RScans, list[R2RTasks]]:
    """Connectivity folder + task files -> (houses, scans metadata, one ``R2RTasks`` per file).

    Loads every scan of the folder (or, with ``only_used_scans``, those the task files use).
    """
    scans = None
    if only_used_scans:
        have = connectivity_files(conn_dir)
        used = list(dict.fromkeys(s for f in task_files for s in task_scans(f)))
        # unknown scans are left to load_tasks, whose error names the task file and entry
        scans = [s for s in used if s in have] or list(have)[:1]
    houses, meta = load_connectivity(conn_dir, scans, max_viewpoints=max_viewpoints, max_neighbours=max_neighbours)
    tasks = [load_tasks(f, houses, meta, fill_missing_distance=fill_missing_distance) for f in task_files]
    return houses, meta, tasks


def write_tasks(
    path: str | os.PathLike,
    episodes: Episodes,
    scans: R2RScans,
    instructions: Sequence[Sequence[str] | str],
    *,
    path_ids: Sequence[Any] | None = None,
    include_goal: bool | Sequence[bool] = True,
) -> list[dict]:
    """Write episodes as an ``R2R_{split}.json`` task file (returns the written list).

    ``instructions[i]``: the instruction strings of episode i (a single string is one instruction).
    Episodes with ``goal == -1`` (or ``include_goal`` False) are written in the test-split form:
    ``path`` = [start] and no ``distance``. ``path_ids`` default to ``episodes.path_id``.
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
        out.append(entry)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", encoding="utf-8") as f:
        json.dump(out, f)
    return out


# ----------------------------------------------------------------------------- features TSV


def _raise_csv_limit() -> None:
    limit = sys.maxsize
    while True:
        try:
            csv.field_size_limit(limit)
            return
        except OverflowError:
            limit //= 10


def read_features_tsv(
    path: str | os.PathLike,
    scans: R2RScans,
    *,
    max_viewpoints: int | None = None,
    missing: str = "error",
    num_views: int = C.NUM_VIEWS,
    feature_dim: int | None = None,
    dtype=np.float32,
) -> tuple[np.ndarray, dict]:
    """Read a features TSV into ``[H, V, num_views, D]`` aligned with ``scans`` (padded nodes zero).

    Rows of scans/viewpoints not loaded are skipped and counted. Loaded viewpoints without a row raise
    (naming them) unless ``missing="zero"``, which zero-fills and lists them in the report.
    Returns ``(features, report)`` with report keys ``rows``, ``used``, ``skipped``, ``missing``, ``dim``.
    """
    if missing not in ("error", "zero"):
        raise ValueError(f"missing must be 'error' or 'zero', got {missing!r}")
    path = Path(path)
    if not path.exists():
        raise R2RFormatError(f"{path}: features TSV does not exist")
    if path.is_dir():
        raise R2RFormatError(f"{path}: expected a features TSV file, found a folder")
    v_pad = max(scans.num_viewpoints) if max_viewpoints is None else int(max_viewpoints)
    if v_pad < max(scans.num_viewpoints):
        raise ValueError(f"max_viewpoints={v_pad} is smaller than the largest scan ({max(scans.num_viewpoints)})")
    _raise_csv_limit()
    feats: np.ndarray | None = None
    dim = feature_dim
    filled = np.zeros((len(scans.scans), v_pad), bool)
    rows = used = 0
    skipped: list[tuple[str, str]] = []
    with open(path, newline="", encoding="utf-8") as f:
        reader = csv.reader(f, delimiter="\t")
        for line_no, row in enumerate(reader, 1):
            if not row:
                continue
            if line_no == 1 and row[:2] == list(TSV_FIELDS[:2]):
                continue  # a header line
            rows += 1
            where = f"{path}: line {line_no}"
            if len(row) != len(TSV_FIELDS):
                raise R2RFormatError(
                    f"{where}: expected {len(TSV_FIELDS)} tab-separated columns {', '.join(TSV_FIELDS)}, got {len(row)}"
                )
            scan, vp = row[0], row[1]
            where = f"{path}: line {line_no} (scanId {scan!r}, viewpointId {vp!r})"
            key = (scan, vp)
            if key not in scans.index:
                skipped.append(key)
                continue
            h, v = scans.index[key]
            if filled[h, v]:
                raise R2RFormatError(f"{where}: duplicate row for this viewpoint")
            try:
                raw = base64.b64decode(row[5], validate=True)
            except (binascii.Error, ValueError) as e:
                raise R2RFormatError(f"{where}: field 'features': not valid base64 ({e})") from None
            if len(raw) % (4 * num_views):
                raise R2RFormatError(
                    f"{where}: field 'features': {len(raw)} bytes is not float32 [{num_views}, D] for any D"
                )
            d = len(raw) // (4 * num_views)
            if dim is None:
                dim = d
            if d != dim:
                raise R2RFormatError(f"{where}: field 'features': feature size D={d}, expected D={dim} (as earlier rows)")
            if feats is None:
                feats = np.zeros((len(scans.scans), v_pad, num_views, dim), dtype)
            feats[h, v] = np.frombuffer(raw, dtype="<f4").reshape(num_views, dim)
            filled[h, v] = True
            used += 1
    if dim is None:
        raise R2RFormatError(f"{path}: no row matches a loaded viewpoint ({rows} rows read), so D is unknown")
    if feats is None:
        feats = np.zeros((len(scans.scans), v_pad, num_views, dim), dtype)
    miss = [(s, vp) for h, s in enumerate(scans.scans) for v, vp in enumerate(scans.viewpoint_ids[h]) if not filled[h, v]]
    if miss and missing == "error":
        raise R2RFormatError(
            f"{path}: {len(miss)} loaded viewpoint(s) have no features row: "
            + _listing([f"{s}/{vp}" for s, vp in miss])
            + " (pass missing='zero' to zero-fill them)"
        )
    report = {"rows": rows, "used": used, "skipped": skipped, "missing": miss, "dim": dim}
    return feats, report


def write_features_tsv(
    path: str | os.PathLike,
    features: np.ndarray,
    scans: R2RScans,
    *,
    image_w: int = 640,
    image_h: int = 480,
    vfov: float = 60.0,
) -> int:
    """Write ``[H, V, views, D]`` features of the real viewpoints as a TSV (no header). Returns rows written."""
    feats = np.asarray(features)
    if feats.ndim != 4 or feats.shape[0] != len(scans.scans):
        raise ValueError(f"features must be [H={len(scans.scans)}, V, views, D], got shape {feats.shape}")
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    n = 0
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, delimiter="\t", lineterminator="\n")
        for h, scan in enumerate(scans.scans):
            for v, vp in enumerate(scans.viewpoint_ids[h]):
                blob = base64.b64encode(np.ascontiguousarray(feats[h, v], dtype="<f4").tobytes()).decode("ascii")
                w.writerow([scan, vp, image_w, image_h, vfov, blob])
                n += 1
    return n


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
        where = f"{path}: entry {i}"
        if not isinstance(item, dict):
            raise R2RFormatError(f"{where}: expected an object, got {_short(item)}")
        for field in ("instr_id", "trajectory"):
            if field not in item:
                raise R2RFormatError(f"{where}: missing field {field!r}")
        iid = item["instr_id"]
        if not isinstance(iid, str) or not iid:
            raise R2RFormatError(f"{where}: field 'instr_id': expected a non-empty string, got {_short(iid)}")
        where = f"{path}: entry {i} (instr_id {iid!r})"
        if iid in out:
            raise R2RFormatError(f"{where}: field 'instr_id': duplicate of entry {first[iid]}")
        first[iid] = i
        out[iid] = _parse_trajectory(item["trajectory"], where)
    return out


def write_results(path: str | os.PathLike, results: Mapping[str, Sequence] | Sequence[Mapping]) -> list[dict]:
    """Write ``{instr_id: trajectory}`` (or a list of ``{instr_id, trajectory}``) as a leaderboard JSON."""
    items = results.items() if isinstance(results, Mapping) else [(r["instr_id"], r["trajectory"]) for r in results]
    out = []
    for iid, traj in items:
        t = _parse_trajectory(list(traj), f"write_results: instr_id {iid!r}")
        out.append({"instr_id": str(iid), "trajectory": [[vp, hd, el] for vp, hd, el in t]})
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", encoding="utf-8") as f:
        json.dump(out, f)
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
    return trajectories_to_results(hs, scans, _take(ep, rows), [iid for iid, _ in ids], arr, np.array([len(p) for p in trajs]))


# ----------------------------------------------------------------------------- scoring


def _pad_path(eps: Episodes, length: int) -> Episodes:
    p = np.asarray(eps.path)
    if p.shape[1] < length:
        p = np.concatenate([p, np.repeat(p[:, -1:], length - p.shape[1], 1)], 1)
    return eps.replace(path=p)


def score_results(
    results: Mapping[str, Trajectory] | str | os.PathLike,
    tasks: Sequence[R2RTasks],
    houses: Houses,
    scans: R2RScans,
    *,
    success_radius: float = C.SUCCESS_RADIUS,
    allow_missing: bool = False,
    allow_extra: bool = False,
    results_file: str | None = None,
) -> tuple[dict[str, dict[str, float]], dict]:
    """Score a leaderboard results file per split, as the official R2R evaluation.

    Every instruction of every task file must have a trajectory (else ``R2RFormatError`` listing the
    missing ids, unless ``allow_missing``: then only the present ones are scored); every results entry
    must belong to some task file (else error, unless ``allow_extra``: then they are ignored). Each
    trajectory must start at the episode's start and move only between adjacent viewpoints (an entry
    repeating the previous viewpoint is a turn). Episodes with an unknown goal (test split) are checked
    but not scored. Trajectories are padded to the longest in the file, and all splits are scored in one
    ``metrics.batch_metrics`` call.

    Returns ``(per_split, report)``: ``per_split[split]`` = ``metrics.summarize`` (+ ``episodes``; NaN
    metrics where no episode is scorable); ``report`` has ``missing`` {split: [ids]}, ``extra`` [ids],
    ``unknown_goal`` {split: count of instructions}, ``scored`` {split: count}.
    """
    from vlnjax.env import metrics as M  # the metrics module is a separate component

    if isinstance(results, (str, os.PathLike)):
        results_file = results_file or str(results)
        results = read_results(results)
    rf = results_file or "results"
    hs = to_numpy(houses)
    splits = [t.split for t in tasks]
    if len(set(splits)) != len(splits):
        raise ValueError(f"two task files have the same split name: {splits}")
    known_ids: set[str] = set()
    missing: dict[str, list[str]] = {}
    rows: list[tuple[int, int, str]] = []  # (task index, episode index, instr_id)
    for ti, t in enumerate(tasks):
        miss = []
        for i, ids in enumerate(t.instr_ids):
            for iid in ids:
                known_ids.add(iid)
                if iid in results:
                    rows.append((ti, i, iid))
                else:
                    miss.append(iid)
        missing[t.split] = miss
        if miss and not allow_missing:
            raise R2RFormatError(
                f"{rf}: missing {len(miss)} of {t.num_instructions} instr_ids of split {t.split!r} ({t.file}): "
                f"{_listing(miss)} (allow_missing / --allow-missing scores only the ones present)"
            )
    extra = [iid for iid in results if iid not in known_ids]
    if extra and not allow_extra:
        raise R2RFormatError(
            f"{rf}: {len(extra)} instr_id(s) are in no task file ({', '.join(t.file for t in tasks)}): "
            f"{_listing(extra)} (allow_extra / --allow-extra ignores them)"
        )
    m = len(rows)
    t_max = max((len(results[iid]) for _, _, iid in rows), default=1)
    traj = np.zeros((m, t_max), np.int32)
    tlen = np.zeros(m, np.int32)
    hidx = np.zeros(m, np.int32)
    for r, (ti, i, iid) in enumerate(rows):
        t = tasks[ti]
        scan = t.scans[i]
        nodes = []
        for k, (vp, _, _) in enumerate(results[iid]):
            nodes.append(scans.node_of(scan, vp, f"{rf}: instr_id {iid!r}: field 'trajectory' element {k}: ")[1])
        start = int(t.episodes.start[i])
        if nodes[0] != start:
            raise R2RFormatError(
                f"{rf}: instr_id {iid!r}: field 'trajectory' starts at {results[iid][0][0]!r}, but the episode "
                f"({t.file}, scan {scan!r}) starts at {scans.viewpoint_ids[int(t.episodes.house[i])][start]!r}"
            )
        traj[r, : len(nodes)] = nodes
        traj[r, len(nodes) :] = nodes[-1]
        tlen[r] = len(nodes)
        hidx[r] = t.episodes.house[i]
    ok = _pair_ok(hs, hidx, traj, tlen, allow_stay=True)
    bad = np.argwhere(~ok)
    if len(bad):
        msgs = []
        for r, k in bad[:_MAX_LISTED]:
            iid = rows[r][2]
            msgs.append(
                f"instr_id {iid!r} entries {k}->{k + 1} {results[iid][k][0]!r} -> {results[iid][k + 1][0]!r}"
            )
        raise R2RFormatError(
            f"{rf}: field 'trajectory': {len(bad)} move(s) between viewpoints that are neither the same nor adjacent: "
            + "; ".join(msgs)
            + (f" ... and {len(bad) - _MAX_LISTED} more" if len(bad) > _MAX_LISTED else "")
        )
    report = {
        "results_file": rf,
        "missing": missing,
        "extra": extra,
        "unknown_goal": {t.split: 0 for t in tasks},
        "scored": {t.split: 0 for t in tasks},
    }
    per_split: dict[str, dict[str, float]] = {}
    if m:
        lmax = max(np.asarray(t.episodes.path).shape[1] for t in tasks)
        eps_all = [_pad_path(t.episodes, lmax) for t in tasks]
        ti_arr = np.array([ti for ti, _, _ in rows])
        ei_arr = np.array([i for _, i, _ in rows])
        cat = jax.tree_util.tree_map(lambda *xs: np.concatenate(xs), *eps_all)
        offs = np.cumsum([0] + [t.size for t in tasks])
        eps = _take(cat, offs[ti_arr] + ei_arr)
        known = np.concatenate([t.goal_known for t in tasks])[offs[ti_arr] + ei_arr]
        # unknown goals are masked out; give them a valid goal so gathers stay in range
        eps = eps.replace(goal=np.where(known, eps.goal, eps.start).astype(np.int32))
        per = M.batch_metrics(hs, eps, traj, tlen, success_radius=success_radius)
        per = {k: np.asarray(v) for k, v in per.items()}
    for ti, t in enumerate(tasks):
        if m:
            sel = ti_arr == ti
            mask = sel & known
            report["unknown_goal"][t.split] = int((sel & ~known).sum())
            report["scored"][t.split] = int(mask.sum())
        else:
            mask = np.zeros(0, bool)
        if mask.any():
            s = {k: float(v) for k, v in M.summarize(per, mask=mask).items()}
            s["episodes"] = int(mask.sum())
        else:
            s = {k: float("nan") for k in M.METRIC_NAMES}
            s["episodes"] = 0
        per_split[t.split] = s
    return per_split, report


def markdown_table(per_split: Mapping[str, Mapping[str, float]], digits: int = 2) -> str:
    """A Markdown table of per-split metrics; rates (SR OSR SPL nDTW SDTW CLS) shown in percent."""
    cols = [
        ("episodes", "episodes", False),
        ("TL", "TL (m)", False),
        ("NE", "NE (m)", False),
        ("oracle_error", "oracle err (m)", False),
        ("SR", "SR (%)", True),
        ("OSR", "OSR (%)", True),
        ("SPL", "SPL (%)", True),
        ("nDTW", "nDTW (%)", True),
        ("SDTW", "SDTW (%)", True),
        ("CLS", "CLS (%)", True),
        ("steps", "steps", False),
    ]
    present = [c for c in cols if any(c[0] in d for d in per_split.values())]
    lines = ["| split | " + " | ".join(c[1] for c in present) + " |", "|---|" + "---:|" * len(present)]
    for split, d in per_split.items():
        cells = []
        for key, _, rate in present:
            v = d.get(key, float("nan"))
            if key == "episodes":
                cells.append(str(int(v)))
            elif v is None or not math.isfinite(float(v)):
                cells.append("-")
            else:
                cells.append(f"{100 * v:.{max(digits - 1, 1)}f}" if rate else f"{v:.{digits}f}")
        lines.append(f"| {split} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def metrics_json(per_split: Mapping[str, Mapping[str, float]]) -> dict:
    """JSON-safe copy (NaN -> null, ints kept)."""

    def clean(v):
        if isinstance(v, (int, np.integer)) and not isinstance(v, bool):
            return int(v)
        v = float(v)
        return v if math.isfinite(v) else None

    return {s: {k: clean(v) for k, v in d.items()} for s, d in per_split.items()}


def write_metrics_json(path: str | os.PathLike, per_split: Mapping[str, Mapping[str, float]]) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", encoding="utf-8") as f:
        json.dump(metrics_json(per_split), f, indent=2)
        f.write("\n")
