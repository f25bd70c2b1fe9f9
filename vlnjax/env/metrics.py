"""R2R evaluation metrics on padded trajectories (jittable, vmappable).

Formulas follow the official R2R ``eval.py`` (TL, NE, SR, OSR, oracle error, steps, SPL) and the
nDTW / SDTW / CLS definitions of Ilharco et al. 2019 and Jain et al. 2019, with every distance a
geodesic on the viewpoint graph (``dist`` [V, V]) and threshold d = ``SUCCESS_RADIUS`` (3 m).

Conventions:
  * ``traj`` [T] holds viewpoint indices; entries at or past ``traj_len`` are ignored (any value).
    ``traj_len`` is clipped to [1, T] (a trajectory always contains its start).
  * ``ref`` [L] is the reference path start..goal; entries past ``ref_len`` are ignored.
  * TL / NE / SR / OSR / oracle_error / steps / SPL use the raw trajectory, so heading-only moves
    (a viewpoint repeated) count as steps, like the official eval. nDTW / SDTW / CLS use the
    trajectory with consecutive repeats collapsed.
  * Outputs are scalars in the dtype of ``dist`` (SR / OSR as 0/1): float32 normally; float64 when ``dist`` is
    float64 under ``jax.enable_x64`` (the host-side leaderboard scorer ``r2r.score_results`` does this, so that
    success ``NE < 3 m`` is decided in float64 as the official evaluation does).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from vlnjax.env.constants import SUCCESS_RADIUS

METRIC_NAMES = ("TL", "NE", "SR", "OSR", "SPL", "oracle_error", "steps", "nDTW", "SDTW", "CLS")


def collapse_repeats(traj: jax.Array, traj_len: jax.Array):
    """Drop consecutive duplicate viewpoints. traj [T] int, traj_len scalar.

    Returns (traj2 [T], len2 scalar int32); traj2 is padded with its last kept node.
    One trajectory; vmap for batches.
    """
    t = traj.shape[-1]
    idx = jnp.arange(t)
    n = jnp.clip(traj_len, 1, t)
    prev = jnp.concatenate([traj[:1], traj[:-1]])
    keep = (idx < n) & ((idx == 0) | (traj != prev))
    # Kept entries go to their rank among kept ones; the rest target slot t and are dropped.
    tgt = jnp.where(keep, jnp.cumsum(keep) - 1, t)
    out = jnp.zeros_like(traj).at[tgt].set(traj, mode="drop")
    n2 = keep.sum().astype(jnp.int32)
    out = jnp.where(idx < n2, out, out[n2 - 1])
    return out, n2


def _minplus_combine(e1, e2):
    # Element (a, c) is the map x -> min(a, c + x); e1 is applied first, then e2.
    a1, c1 = e1
    a2, c2 = e2
    return jnp.minimum(a2, c2 + a1), c1 + c2


def _dtw(cost: jax.Array, n: jax.Array, m: jax.Array) -> jax.Array:
    """DTW of cost [T, L] (cost[i, j] = d(p_i, r_j)) over the first n rows and m columns."""
    t, l = cost.shape
    inf = jnp.array(jnp.inf, cost.dtype)
    row0 = jnp.concatenate([jnp.zeros((1,), cost.dtype), jnp.full((l,), inf)])  # D[0, :]

    def row(prev, xs):
        c, valid = xs
        # D[i,j] = c_j + min(D[i-1,j], D[i-1,j-1], D[i,j-1]). The first two terms are known from the
        # previous row; the left dependence x_j = min(a_j, c_j + x_{j-1}) with x_0 = D[i,0] = inf is a
        # (min, +) linear recurrence, solved by an associative scan (no subtraction, so inf-safe).
        a = c + jnp.minimum(prev[1:], prev[:-1])
        x, _ = jax.lax.associative_scan(_minplus_combine, (a, c))
        new = jnp.concatenate([inf[None], x])
        # Padded rows leave the carry as is; padded columns never feed columns < m.
        return jnp.where(valid, new, prev), None

    last, _ = jax.lax.scan(row, row0, (cost, jnp.arange(t) < n))
    return last[m]


def _metrics(lookup, num_nodes: int, traj, traj_len, ref, ref_len, radius, dtype, to_goal=None):
    """Core for one episode; lookup(a, b) -> geodesic distances (broadcasting int arrays) of ``dtype``.
    ``to_goal(a)``: the distance of nodes a to the goal where it differs from ``lookup(a, goal)`` (the robot's
    metrics: grid geodesics to the goal, Euclidean distances between path points)."""
    t, l = traj.shape[-1], ref.shape[-1]
    n = jnp.clip(traj_len, 1, t).astype(jnp.int32)
    m = jnp.clip(ref_len, 1, l).astype(jnp.int32)
    tmask = jnp.arange(t) < n
    rmask = jnp.arange(l) < m
    # Padding may hold any value: replace it with the last real node so every gather is in range.
    traj = jnp.clip(jnp.where(tmask, traj, traj[n - 1]), 0, num_nodes - 1).astype(jnp.int32)
    ref = jnp.clip(jnp.where(rmask, ref, ref[m - 1]), 0, num_nodes - 1).astype(jnp.int32)
    radius = jnp.asarray(radius, dtype)
    zero = jnp.zeros((), dtype)

    start, goal, final = ref[0], ref[m - 1], traj[n - 1]
    to_goal = (lambda a: lookup(a, goal)) if to_goal is None else to_goal

    def path_length(nodes, mask):
        return jnp.where(mask[1:], lookup(nodes[:-1], nodes[1:]), zero).sum()

    tl = path_length(traj, tmask)
    ne = to_goal(final)
    oracle = jnp.where(tmask, to_goal(traj), jnp.inf).min()
    success = ne < radius
    sr = success.astype(dtype)
    osr = (oracle < radius).astype(dtype)
    steps = (n - 1).astype(dtype)
    shortest = to_goal(start)
    # where() rather than S * l / ... so an unreachable goal gives 0, not 0 * inf = nan.
    spl = jnp.where(success, shortest / jnp.maximum(jnp.maximum(tl, shortest), 0.01), zero)

    p, pn = collapse_repeats(traj, n)
    pmask = jnp.arange(t) < pn
    dtw = _dtw(lookup(p[:, None], ref[None, :]), pn, m)
    ndtw = jnp.exp(-dtw / (m.astype(dtype) * radius))
    sdtw = sr * ndtw

    nearest = jnp.where(pmask[None, :], lookup(ref[:, None], p[None, :]), jnp.inf).min(axis=1)  # [L]
    pc = jnp.where(rmask, jnp.exp(-nearest / radius), zero).sum() / m.astype(dtype)
    epl = pc * path_length(ref, rmask)
    denom = epl + jnp.abs(epl - path_length(p, pmask))
    # 0/0 only when both paths have length 0 (start == goal and the agent never moved): LS = 1.
    ls = jnp.where(denom > 0, epl / jnp.where(denom > 0, denom, 1.0), 1.0)
    cls = pc * ls

    out = dict(TL=tl, NE=ne, SR=sr, OSR=osr, SPL=spl, oracle_error=oracle, steps=steps,
               nDTW=ndtw, SDTW=sdtw, CLS=cls)
    return {k: out[k].astype(dtype) for k in METRIC_NAMES}


def episode_metrics(dist, traj, traj_len, ref, ref_len, success_radius=SUCCESS_RADIUS) -> dict[str, jax.Array]:
    """Metrics of one episode. dist [V, V] float; traj [T] int; ref [L] int (start = ref[0],
    goal = ref[ref_len - 1]). Returns {name: scalar of dist's dtype} for METRIC_NAMES."""
    dist = jnp.asarray(dist)
    return _metrics(lambda a, b: dist[a, b], dist.shape[-1], jnp.asarray(traj), traj_len,
                    jnp.asarray(ref), ref_len, success_radius, dist.dtype)


@jax.jit
def _batch_metrics(dist_all, house, ref, ref_len, traj, traj_len, radius):
    num_nodes = dist_all.shape[-1]

    def one(h, tr, tr_len, rf, rf_len):
        # Index dist_all[h, a, b] element-wise so vmap gathers only the needed entries,
        # never an [N, V, V] stack of per-episode matrices.
        return _metrics(lambda a, b: dist_all[h, a, b], num_nodes, tr, tr_len, rf, rf_len, radius, dist_all.dtype)

    return jax.vmap(one)(house, traj, traj_len, ref, ref_len)


def batch_metrics(houses, episodes, traj, traj_len, success_radius=SUCCESS_RADIUS) -> dict[str, jax.Array]:
    """Metrics of N episodes. houses: Houses (dist [H, V, V]); episodes: Episodes (N, uses .house,
    .path [N, L], .path_len); traj [N, T] int; traj_len [N]. Returns {name: [N]} in the dtype of dist."""
    dist = jnp.asarray(houses.dist)
    out = _batch_metrics(dist, episodes.house, episodes.path, episodes.path_len,
                         traj, traj_len, jnp.asarray(success_radius, dist.dtype))
    return {k: out[k] for k in METRIC_NAMES}  # jit returns dicts key-sorted; restore METRIC_NAMES order


def summarize(metrics: dict, mask=None) -> dict:
    """Host-side means over episodes (rates as fractions in [0, 1]) plus "episodes": count.

    metrics: {name: [N]}; mask: optional [N] bool selecting episodes (e.g. drop padding).
    Means of an empty selection are nan.
    """
    arrs = {k: np.asarray(v, np.float64).reshape(-1) for k, v in metrics.items()}
    n = len(next(iter(arrs.values()))) if arrs else 0
    sel = np.ones(n, bool) if mask is None else np.asarray(mask, bool).reshape(-1)
    count = int(sel.sum())
    keys = [k for k in METRIC_NAMES if k in arrs] + [k for k in arrs if k not in METRIC_NAMES]
    out = {k: float(arrs[k][sel].mean()) if count else float("nan") for k in keys}
    out["episodes"] = count
    return out
