"""Plain-Python reference shortest paths (float64 Dijkstra), the ground truth the jitted geodesics are tested on."""

from __future__ import annotations

import heapq
import math
from typing import Iterable, Sequence

import numpy as np


def dijkstra(neighbours: Sequence[Iterable[tuple[int, float]]], src: int) -> np.ndarray:
    """``neighbours[u]``: (v, edge length) pairs. Returns [n] float64 distances from ``src`` (inf: unreachable)."""
    dist = [math.inf] * len(neighbours)
    dist[src] = 0.0
    heap = [(0.0, src)]
    while heap:
        d, u = heapq.heappop(heap)
        if d > dist[u]:
            continue
        for v, w in neighbours[u]:
            if d + w < dist[v]:
                dist[v] = d + w
                heapq.heappush(heap, (d + w, v))
    return np.array(dist)


def padded_neighbours(nbr, mask, elen) -> list[list[tuple[int, float]]]:
    """The padded [V, K] neighbour table of ``Houses`` (one house) as adjacency lists."""
    return [[(int(nbr[u, k]), float(elen[u, k])) for k in range(nbr.shape[1]) if mask[u, k]]
            for u in range(nbr.shape[0])]


def edge_neighbours(pos, edges) -> list[list[tuple[int, float]]]:
    """Undirected ``edges`` [E, 2] between points ``pos`` [n, >=2], weighted by Euclidean length (float64)."""
    nb: list[list[tuple[int, float]]] = [[] for _ in range(len(pos))]
    for a, b in edges:
        w = float(np.linalg.norm(np.asarray(pos[a], np.float64) - np.asarray(pos[b], np.float64)))
        nb[a].append((int(b), w))
        nb[b].append((int(a), w))
    return nb
