"""Shared test helpers."""

from __future__ import annotations

import gc

import jax
import numpy as np
import pytest

from vlnjax.env.world import graph, types
from vlnjax.env.world.appearance import APPEARANCE_FIELDS


@pytest.fixture(scope="module", autouse=True)
def _release_compiled_programs():
    """After each test module: drop JAX's in-memory compilation caches (every jitted function's executables) and
    collect garbage. Without it one pytest process accumulates the executables of ~500 tests (6+ GB by three
    quarters of the suite, measured), more than a 2-core CI runner has; a later module that needs a program again
    gets it back from the persistent compilation cache (``trainlib.enable_compile_cache``) or recompiles."""
    yield
    jax.clear_caches()
    gc.collect()


def make_graph_houses(graphs, max_nodes: int | None = None, max_nbrs: int | None = None) -> types.Houses:
    """A stacked Houses (numpy) holding only navigation graphs.

    graphs: list of (pos [V_h, 3] float, edges [E_h, 2] int); edge length = 3-D Euclidean distance of
    the end points (as R2R). Nodes are padded to max_nodes (default: largest V_h), neighbours to
    max_nbrs (default: largest degree). nbr / dist / next_hop come from graph.pad_adjacency and
    graph.all_pairs; rooms, walls, doors and objects are single masked-out dummies.
    """
    graphs = [(np.asarray(p, np.float32).reshape(-1, 3), np.asarray(e, np.int64).reshape(-1, 2)) for p, e in graphs]
    v = max_nodes or max(len(p) for p, _ in graphs)
    k = max_nbrs or max(graph.max_degree(len(p), e) for p, e in graphs)
    nbrs, masks, lens, vp_pos, vp_mask = [], [], [], [], []
    for pos, edges in graphs:
        lengths = np.linalg.norm(pos[edges[:, 0]] - pos[edges[:, 1]], axis=-1) if len(edges) else np.zeros(0)
        nbr, mask, elen = graph.pad_adjacency(len(pos), edges, lengths, v, k)
        nbrs.append(nbr)
        masks.append(mask)
        lens.append(elen)
        vp_pos.append(np.concatenate([pos, np.zeros((v - len(pos), 3), np.float32)]))
        vp_mask.append(np.arange(v) < len(pos))
    nbr, nbr_mask, edge_len, vp_mask = map(np.stack, (nbrs, masks, lens, vp_mask))
    dist, next_hop = graph.all_pairs(nbr, nbr_mask, edge_len, vp_mask)
    h = len(graphs)
    f32, i32 = np.float32, np.int32
    return types.Houses(
        room_box=np.zeros((h, 1, 4), f32),
        room_type=np.zeros((h, 1), i32),
        room_mask=np.zeros((h, 1), bool),
        **{k: np.zeros((h, 1) + shape, dt) for k, (dt, shape) in APPEARANCE_FIELDS.items()},
        wall_seg=np.zeros((h, 1, 4), f32),
        wall_room=np.zeros((h, 1), i32),
        wall_mask=np.zeros((h, 1), bool),
        door_pos=np.zeros((h, 1, 2), f32),
        door_rooms=np.zeros((h, 1, 2), i32),
        door_mask=np.zeros((h, 1), bool),
        obj_pos=np.zeros((h, 1, 2), f32),
        obj_radius=np.zeros((h, 1), f32),
        obj_z=np.zeros((h, 1, 2), f32),
        obj_class=np.zeros((h, 1), i32),
        obj_colour=np.zeros((h, 1), i32),
        obj_room=np.zeros((h, 1), i32),
        obj_mask=np.zeros((h, 1), bool),
        vp_pos=np.stack(vp_pos).astype(f32),
        vp_room=np.full((h, v), -1, i32),
        vp_mask=vp_mask,
        nbr=nbr,
        nbr_mask=nbr_mask,
        edge_len=edge_len,
        dist=np.asarray(dist),
        next_hop=np.asarray(next_hop),
    )
