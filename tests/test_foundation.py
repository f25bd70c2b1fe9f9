"""Houses, geodesics, datasets: determinism, R2R-like statistics, shortest paths vs a NumPy Dijkstra."""

import numpy as np
import pytest

from tests.reference.graph_ref import dijkstra, padded_neighbours
from vlnjax.env.world import dataset, graph, house


@pytest.fixture(scope="module")
def tiny():
    return dataset.build("tiny", cache=False)


def test_geodesics_equal_dijkstra_on_every_pair(tiny):
    hs = tiny.houses
    for h in range(hs.num_houses):
        nv = int(hs.vp_mask[h].sum())
        for s in range(nv):
            ref = dijkstra(padded_neighbours(hs.nbr[h], hs.nbr_mask[h], hs.edge_len[h]), s)
            np.testing.assert_allclose(hs.dist[h, s, :nv], ref[:nv], rtol=1e-5, atol=1e-4)
        assert np.isinf(hs.dist[h, :nv, nv:]).all()  # padded viewpoints unreachable


def test_next_hop_walks_a_shortest_path(tiny):
    hs = tiny.houses
    rng = np.random.default_rng(0)
    for h in range(hs.num_houses):
        nv = int(hs.vp_mask[h].sum())
        for _ in range(50):
            a, b = rng.integers(nv, size=2)
            p = graph.shortest_path(hs.next_hop[h], a, b)
            length = sum(hs.dist[h, x, y] for x, y in zip(p[:-1], p[1:]))
            assert p[0] == a and p[-1] == b
            np.testing.assert_allclose(length, hs.dist[h, a, b], rtol=1e-5, atol=1e-4)
            for x, y in zip(p[:-1], p[1:]):  # every hop is an edge
                assert y in hs.nbr[h, x][hs.nbr_mask[h, x]]


def test_geodesic_metric_properties(tiny):
    d = tiny.houses.dist[0]
    nv = int(tiny.houses.vp_mask[0].sum())
    d = d[:nv, :nv]
    np.testing.assert_allclose(d, d.T, atol=1e-4)  # symmetry
    assert np.all(np.diag(d) == 0)
    tri = d[:, :, None] + d[None, :, :]  # d(i,k) + d(k,j) >= d(i,j)
    assert np.all(tri.min(1) >= d - 1e-3)
    assert np.all(d[~np.eye(nv, dtype=bool)] > 0)


def test_house_is_deterministic_and_seed_sensitive():
    a = house.generate_house((3, 1))
    b = house.generate_house((3, 1))
    c = house.generate_house((3, 2))
    np.testing.assert_array_equal(a.vp_pos, b.vp_pos)
    np.testing.assert_array_equal(a.edges, b.edges)
    assert a.vp_pos.shape != c.vp_pos.shape or not np.array_equal(a.vp_pos, c.vp_pos)


def test_house_geometry_is_consistent():
    h = house.generate_house((7, 0))
    # every viewpoint lies in its room's box; edges are short, line-of-sight, within max_edge
    for p, r in zip(h.vp_pos, h.vp_room):
        x0, y0, x1, y1 = h.room_box[r]
        assert x0 - 1e-4 <= p[0] <= x1 + 1e-4 and y0 - 1e-4 <= p[1] <= y1 + 1e-4
    assert (h.edge_len <= house.HouseConfig().max_edge + 1e-5).all()
    a, b = h.vp_pos[h.edges[:, 0], :2], h.vp_pos[h.edges[:, 1], :2]
    los = house.line_of_sight(a, b, h.wall_seg, h.obj_pos, h.obj_radius, h.obj_z[:, 1])
    assert np.diag(los).all()
    np.testing.assert_allclose(h.edge_len, np.linalg.norm(a - b, axis=1), rtol=1e-5)
    rooms = [(bx, "x") for bx in h.room_box]
    doors = [(c, tuple(p)) for c, p in zip(h.door_pos, h.door_rooms)]
    assert house._walkable_segments(a, b, rooms, doors).all()  # no edge runs inside a wall
    # two doorways on one wall: the segment between them runs inside the wall, not walkable
    two = [(np.array([0.0, 0.0, 6.0, 3.0]), "x"), (np.array([0.0, 3.0, 6.0, 6.0]), "y")]
    dd = [(np.array([1.0, 3.0]), (0, 1)), (np.array([4.0, 3.0]), (0, 1))]
    got = house._walkable_segments(np.array([[1.0, 3.0], [1.0, 3.0]]), np.array([[4.0, 3.0], [1.0, 1.5]]), two, dd)
    np.testing.assert_array_equal(got, [False, True])
    # a wall between two rooms without a door blocks sight: test the primitive on a hand case
    wall = np.array([[0.0, -1.0, 0.0, 1.0]], np.float32)
    los2 = house.line_of_sight(np.array([[-1.0, 0.0]]), np.array([[1.0, 0.0], [-0.5, 0.5]]), wall,
                               np.zeros((0, 2)), np.zeros(0), np.zeros(0))
    assert not los2[0, 0] and los2[0, 1]
    # all 11 room names are valid; the hallway and lobby always exist
    names = set(h.room_type.tolist())
    assert {3, 6} <= names


def test_r2r_like_statistics():
    # ~25 houses is enough for the means to settle within these bands (R2R: degree ~4, edge ~2.2 m)
    cfg = dataset.get_config("small", train_houses=16, unseen_houses=4, test_houses=4, with_features=False,
                             train_episodes=400, val_seen_episodes=50, val_unseen_episodes=80, test_episodes=80)
    ds = dataset.build(cfg, cache=False)
    s = ds.stats()
    assert 3.5 <= s["mean_degree"] <= 4.8, s
    assert 1.9 <= s["mean_edge_m"] <= 2.6, s
    for name, sp in s["splits"].items():
        assert 4 <= sp["hops_min"] and sp["hops_max"] <= 7, (name, sp)
        assert 5.0 <= sp["metres_min"] and sp["metres_max"] <= 20.0, (name, sp)
        assert 8.5 <= sp["metres_mean"] <= 12.0, (name, sp)
    md = dataset.stats_markdown(s)
    assert "| val_unseen |" in md


def test_splits_disjoint_and_reference_paths_shortest(tiny):
    owner = tiny.house_split
    tr, vs, vu, te = (tiny.split(s) for s in dataset.SPLITS)
    assert set(owner[tr.house]) == {"train"} and set(owner[vs.house]) == {"train"}
    assert set(owner[vu.house]) == {"val_unseen"} and set(owner[te.house]) == {"test"}
    assert not set(vu.house) & set(tr.house) and not set(te.house) & set(vu.house)
    train_pairs = set(zip(tr.house, tr.start, tr.goal))
    assert not train_pairs & set(zip(vs.house, vs.start, vs.goal))  # val_seen: new episodes
    hs = tiny.houses
    for ep in (tr, vs, vu, te):
        for i in range(ep.size):
            p = ep.path[i, : ep.path_len[i]]
            h = ep.house[i]
            assert p[0] == ep.start[i] and p[-1] == ep.goal[i]
            assert (ep.path[i, ep.path_len[i]:] == ep.goal[i]).all()
            length = sum(hs.dist[h, a, b] for a, b in zip(p[:-1], p[1:]))
            # reference path length = geodesic start-goal distance
            np.testing.assert_allclose(length, ep.distance[i], rtol=1e-5)
            np.testing.assert_allclose(hs.dist[h, ep.start[i], ep.goal[i]], ep.distance[i], rtol=1e-6)
    assert len(np.unique(np.concatenate([e.path_id for e in (tr, vs, vu, te)]))) == sum(e.size for e in (tr, vs, vu, te))


def test_dataset_cache_roundtrip_and_determinism(tmp_path):
    cfg = dataset.get_config("tiny")
    a = dataset.build(cfg, cache_dir=tmp_path)
    files = list(tmp_path.glob("tiny-*.npz"))
    assert len(files) == 1 and cfg.key() in files[0].name
    b = dataset.build(cfg, cache_dir=tmp_path)  # from the cache
    c = dataset.build(cfg, cache=False)  # regenerated
    for x, y in ((a, b), (a, c)):
        np.testing.assert_array_equal(x.houses.dist, y.houses.dist)
        np.testing.assert_array_equal(x.split("val_unseen").path, y.split("val_unseen").path)
    other = dataset.get_config("tiny", seed=1)
    assert other.key() != cfg.key()
    with pytest.raises(ValueError, match="unknown dataset config 'nope'"):
        dataset.get_config("nope")
    with pytest.raises(KeyError, match="unknown split"):
        a.split("val")
