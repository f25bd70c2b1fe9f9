"""Viewpoint graphs: padded adjacency from edge lists, jitted all-pairs geodesics and next hops."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np


def pad_adjacency(num_nodes: int, edges: np.ndarray, lengths: np.ndarray, max_nodes: int, max_nbrs: int):
    """Padded neighbour lists of an undirected graph.

    Args:
      num_nodes: real nodes (<= max_nodes).
      edges: [E, 2] int node pairs, each undirected edge once.
      lengths: [E] float metres.
    Returns:
      nbr [max_nodes, max_nbrs] int32 (self where padded), nbr_mask bool, edge_len float32.
      Neighbours of a node are sorted by index, so the layout is deterministic.
    """
    edges = np.asarray(edges, np.int64).reshape(-1, 2)
    lengths = np.asarray(lengths, np.float32).reshape(-1)
    nbr = np.tile(np.arange(max_nodes, dtype=np.int32)[:, None], (1, max_nbrs))
    mask = np.zeros((max_nodes, max_nbrs), bool)
    elen = np.zeros((max_nodes, max_nbrs), np.float32)
    lists: list[list[tuple[int, float]]] = [[] for _ in range(num_nodes)]
    for (a, b), w in zip(edges, lengths):
        if a == b:
            continue
        lists[a].append((int(b), float(w)))
        lists[b].append((int(a), float(w)))
    for i, lst in enumerate(lists):
        lst = sorted(set(lst))
        if len(lst) > max_nbrs:
            raise ValueError(f"node {i} has {len(lst)} neighbours, more than max_nbrs={max_nbrs}")
        for k, (j, w) in enumerate(lst):
            nbr[i, k] = j
            mask[i, k] = True
            elen[i, k] = w
    return nbr, mask, elen


def max_degree(num_nodes: int, edges: np.ndarray) -> int:
    edges = np.asarray(edges, np.int64).reshape(-1, 2)
    edges = edges[edges[:, 0] != edges[:, 1]]
    if len(edges) == 0:
        return 1
    und = np.unique(np.sort(edges, axis=1), axis=0)
    deg = np.bincount(und.ravel(), minlength=num_nodes)
    return int(max(deg.max(), 1))


def _weight_matrix(nbr, nbr_mask, edge_len):
    """[V, V] edge weights (inf where no edge, 0 on the diagonal)."""
    v = nbr.shape[0]
    w = jnp.full((v, v), jnp.inf, edge_len.dtype)
    rows = jnp.broadcast_to(jnp.arange(v)[:, None], nbr.shape)
    vals = jnp.where(nbr_mask, edge_len, jnp.inf)
    w = w.at[rows, nbr].min(vals)
    return jnp.where(jnp.eye(v, dtype=bool), 0.0, w)


def _floyd_warshall(nbr, nbr_mask, edge_len, vp_mask, tie_tol=1e-6):
    """All-pairs shortest paths of one graph. Returns dist [V, V] (edge_len's dtype) and next_hop [V, V].

    A route replaces the current one only if shorter by more than ``tie_tol`` metres, so near-ties keep the
    earlier (fewer-hop) route: deterministic next hops, distances within ``tie_tol`` per relaxation of the exact
    ones. ``tie_tol=0``: exact shortest distances (the leaderboard scorer, in float64)."""
    v = nbr.shape[0]
    w = _weight_matrix(nbr, nbr_mask, edge_len)
    real = vp_mask[:, None] & vp_mask[None, :]
    w = jnp.where(real | jnp.eye(v, dtype=bool), w, jnp.inf)
    cols = jnp.broadcast_to(jnp.arange(v)[None, :], (v, v))
    nxt = jnp.where(jnp.isfinite(w), cols, -1).astype(jnp.int32)

    def body(k, carry):
        d, n = carry
        via = d[:, k, None] + d[None, k, :]
        better = via < d - tie_tol  # strict improvement keeps ties on the earlier (fewer-hop) route
        d = jnp.where(better, via, d)
        n = jnp.where(better, n[:, k, None], n)
        return d, n

    d, n = jax.lax.fori_loop(0, v, body, (w, nxt))
    return d, n


@functools.partial(jax.jit, static_argnames=("tie_tol",))
def all_pairs(nbr, nbr_mask, edge_len, vp_mask, tie_tol: float = 1e-6):
    """Batched over houses: inputs [H, V, K] / [H, V]; returns dist [H, V, V], next_hop [H, V, V]
    (``tie_tol``: see ``_floyd_warshall``)."""
    return jax.vmap(lambda *a: _floyd_warshall(*a, tie_tol=tie_tol))(nbr, nbr_mask, edge_len, vp_mask)


def all_pairs_chunked(nbr, nbr_mask, edge_len, vp_mask, chunk: int = 64):
    """Host helper: all_pairs in chunks of houses (bounded memory, one compile per chunk shape)."""
    h = nbr.shape[0]
    ds, ns = [], []
    for s in range(0, h, chunk):
        sl = slice(s, min(s + chunk, h))
        pad = chunk - (sl.stop - sl.start) if h > chunk else 0
        args = [np.asarray(a[sl]) for a in (nbr, nbr_mask, edge_len, vp_mask)]
        if pad:
            args = [np.concatenate([a, np.repeat(a[-1:], pad, 0)]) for a in args]
        d, n = all_pairs(*args)
        ds.append(np.asarray(d)[: sl.stop - sl.start])
        ns.append(np.asarray(n)[: sl.stop - sl.start])
    return np.concatenate(ds), np.concatenate(ns)


def shortest_path(next_hop: np.ndarray, a: int, b: int) -> list[int]:
    """Node list a..b following a next-hop table (host side)."""
    if next_hop[a, b] < 0:
        raise ValueError(f"no path from {a} to {b}")
    path = [a]
    while path[-1] != b:
        path.append(int(next_hop[path[-1], b]))
        if len(path) > next_hop.shape[0] + 1:
            raise RuntimeError("next-hop table has a cycle")
    return path
