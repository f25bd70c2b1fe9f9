"""The leaderboard scorer: a results file against task files, with the official metrics."""

from __future__ import annotations

import os
from typing import Mapping, Sequence

import jax
import numpy as np

from vlnjax.env import constants as C
from vlnjax.env import metrics as M
from vlnjax.env.r2r.common import (
    _MAX_LISTED,
    R2RFormatError,
    _listing,
)
from vlnjax.env.r2r.connectivity import R2RScans
from vlnjax.env.r2r.results import Trajectory, read_results
from vlnjax.env.r2r.tasks import R2RTasks, _pair_ok
from vlnjax.env.world import graph
from vlnjax.env.world.types import Episodes, Houses, take, to_numpy

# ----------------------------------------------------------------------------- scoring


def _pad_path(eps: Episodes, length: int) -> Episodes:
    p = np.asarray(eps.path)
    if p.shape[1] < length:
        p = np.concatenate([p, np.repeat(p[:, -1:], length - p.shape[1], 1)], 1)
    return eps.replace(path=p)


def geodesics64(houses: Houses, scans: R2RScans, house_ids: Sequence[int]) -> np.ndarray:
    """Exact float64 all-pairs geodesics [len(house_ids), V, V] of some houses, as the official evaluation
    computes them: edge weights are 3-D distances of the float64 positions of the connectivity files
    (``scans.positions``; ``vp_pos`` where the houses were not read from files), shortest paths summed in float64.
    Host side, on the CPU (``graph.all_pairs`` under ``jax.enable_x64``, ``tie_tol=0``)."""
    hs = to_numpy(houses)
    ids = np.asarray(house_ids, np.int64)
    v = hs.vp_mask.shape[1]
    pos = np.zeros((len(ids), v, 3), np.float64)
    for k, h in enumerate(ids):
        p = scans.positions[h] if len(scans.positions) == hs.vp_mask.shape[0] else hs.vp_pos[h, : hs.vp_mask[h].sum()]
        pos[k, : len(p)] = np.asarray(p, np.float64)
    nbr, mask = hs.nbr[ids], hs.nbr_mask[ids]
    rows = np.arange(len(ids))[:, None, None]
    elen = np.where(mask, np.linalg.norm(pos[rows, nbr] - pos[:, :, None, :], axis=-1), 0.0)
    cpu = jax.devices("cpu")[0]
    with jax.enable_x64(True), jax.default_device(cpu):
        dist, _ = graph.all_pairs(nbr, mask, elen, hs.vp_mask[ids], tie_tol=0.0)
        return np.asarray(dist, np.float64)


def _metrics64(hs: Houses, scans: R2RScans, eps: Episodes, traj: np.ndarray, tlen: np.ndarray,
               success_radius: float) -> dict[str, np.ndarray]:
    """``metrics.batch_metrics`` in float64 on the CPU, on the float64 geodesics of the houses used."""
    from vlnjax.env import metrics as M  # the metrics module is a separate component

    used, house = np.unique(np.asarray(eps.house), return_inverse=True)
    dist = geodesics64(hs, scans, used)
    cpu = jax.devices("cpu")[0]
    with jax.enable_x64(True), jax.default_device(cpu):
        sub = hs.replace(dist=dist)
        per = M.batch_metrics(sub, eps.replace(house=house.astype(np.int32)), traj, tlen,
                              success_radius=np.float64(success_radius))
        return {k: np.asarray(v, np.float64) for k, v in per.items()}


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

    The metrics are computed on the host in float64 (``_metrics64``): exact float64 geodesics of the file
    positions, success ``NE < success_radius`` decided in float64, as the official evaluation does.
    """

    if not (isinstance(success_radius, (int, float, np.floating)) and np.isfinite(success_radius)
            and success_radius > 0):
        raise ValueError(f"success_radius must be a finite number > 0 (metres), got {success_radius!r}")

    if isinstance(results, (str, os.PathLike)):
        results_file = results_file or str(results)
        results = read_results(results)
    rf = results_file or "results"
    hs = to_numpy(houses)
    splits = [t.split for t in tasks]
    if len(set(splits)) != len(splits):
        dup = next(s for s in splits if splits.count(s) > 1)
        files = [t.file for t in tasks if t.split == dup]
        raise R2RFormatError(f"task files {', '.join(files)} have the same split name {dup!r}; scores are reported "
                             f"per split, so rename one of them")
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
                f"({t.file}, path_id {t.path_ids[i]}, scan {scan!r}) starts at {scans.viewpoint_ids[int(t.episodes.house[i])][start]!r}"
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
        eps = take(cat, offs[ti_arr] + ei_arr)
        known = np.concatenate([t.goal_known for t in tasks])[offs[ti_arr] + ei_arr]
        # unknown goals are masked out; give them a valid goal so gathers stay in range
        eps = eps.replace(goal=np.where(known, eps.goal, eps.start).astype(np.int32))
        per = _metrics64(hs, scans, eps, traj, tlen, success_radius)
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
