"""Matterport3D connectivity graphs: ``connectivity/{scan}_connectivity.json`` readers and writers, and
``R2RScans`` (which scan is house h, which viewpoint id is node v)."""

from __future__ import annotations

import dataclasses
import os
import sys
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from vlnjax import fileio
from vlnjax.env.r2r.common import (
    R2RFormatError,
    _is_number,
    _listing,
    _load_json,
    _short,
    entry_id,
    nonempty_str,
)
from vlnjax.env.world import graph
from vlnjax.env.world.appearance import APPEARANCE_FIELDS
from vlnjax.env.world.types import Houses, to_numpy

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
    positions: list[np.ndarray] = dataclasses.field(default_factory=list)  # [H][V_h, 3] float64 (as in the file)
    asymmetric: list[int] = dataclasses.field(default_factory=list)  # [H] one-sided 'unobstructed' pairs accepted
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
    asymmetric: int = 0  # one-sided 'unobstructed' pairs accepted as edges (only with allow_asymmetric)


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


def _asymmetric_pairs(unob: np.ndarray, included: np.ndarray) -> np.ndarray:
    """[P, 2] (i, j) with unobstructed[i][j] true, unobstructed[j][i] false, both included (what the official
    loader asserts against)."""
    one_sided = unob & ~unob.T & included[:, None] & included[None, :]
    np.fill_diagonal(one_sided, False)
    return np.argwhere(one_sided)


def read_connectivity_file(path: str | os.PathLike, scan: str | None = None, *,
                           allow_asymmetric: bool = False) -> ScanGraph:
    """Parse and validate one ``{scan}_connectivity.json``.

    ``unobstructed`` must be symmetric between included viewpoints (the official R2R loader asserts it); a
    one-sided entry is an ``R2RFormatError`` naming both viewpoints, unless ``allow_asymmetric``: then the pair is
    an (undirected) edge and the count is kept in ``ScanGraph.asymmetric``."""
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
        where, vid = entry_id(path, i, item, ("image_id", "pose", "included", "unobstructed"), "image_id", seen,
                              nonempty_str, "a non-empty string")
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
    one_sided = _asymmetric_pairs(unob, included)
    if len(one_sided) and not allow_asymmetric:
        shown = "; ".join(
            f"entry {i} ({ids[i]!r}) has unobstructed[{j}] = true but entry {j} ({ids[j]!r}) has unobstructed[{i}] "
            f"= false" for i, j in one_sided[:3])
        more = f" (and {len(one_sided) - 3} more such pairs)" if len(one_sided) > 3 else ""
        raise R2RFormatError(
            f"{path}: field 'unobstructed' is not symmetric: {shown}{more}. The official R2R loader rejects such a "
            f"graph (it must be undirected). Fix the file, or accept one-sided entries as edges with "
            f"--allow-asymmetric (r2r_eval / r2r_check), r2r_allow_asymmetric=true (train) or allow_asymmetric=True")
    new = -np.ones(n, np.int64)
    new[keep] = np.arange(len(keep))
    adj = unob | unob.T  # undirected (symmetric already, unless allow_asymmetric accepted one-sided entries)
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
        asymmetric=len(one_sided),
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
        **{k: np.zeros((hn, 1) + shape, dt) for k, (dt, shape) in APPEARANCE_FIELDS.items()},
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
    conn_dir = fileio.require_dir(conn_dir, "connectivity folder", error=R2RFormatError)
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
    allow_asymmetric: bool = False,
) -> tuple[Houses, R2RScans]:
    """Read a connectivity folder (all scans in it, or the named ones) into graph-only ``Houses``.

    Node v of house h is the v-th *included* entry of that scan's file (file order). ``allow_asymmetric``: see
    ``read_connectivity_file`` (the number of one-sided entries accepted is printed to stderr).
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
    graphs = [read_connectivity_file(files[s], s, allow_asymmetric=allow_asymmetric) for s in names]
    n_asym = sum(g.asymmetric for g in graphs)
    if n_asym:
        n_files = sum(g.asymmetric > 0 for g in graphs)
        print(f"note: {conn_dir}: accepted {n_asym} one-sided 'unobstructed' pair(s) in {n_files} connectivity "
              f"file(s) as undirected edges (allow_asymmetric)", file=sys.stderr)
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
        positions=[g.pos for g in graphs],
        asymmetric=[g.asymmetric for g in graphs],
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
    out = fileio.make_dirs(out_dir, "connectivity folder")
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
        fileio.write_json(out / f"{scan}_connectivity.json", entries, "connectivity file", newline=False)
    return meta
