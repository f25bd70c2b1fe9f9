"""Tests of vlnjax.env.r2r (real R2R file formats) and the r2r_check / r2r_eval command-line tools.

Every fixture is written here: random geometric graphs exported as connectivity JSON, episodes with
shortest-path references as R2R task files, features TSV and leaderboard results.
"""

from __future__ import annotations

import base64
import json
import math
import shutil
from pathlib import Path

import jax
import numpy as np
import pytest
from conftest import make_graph_houses

from experiments import r2r_check, r2r_eval
from tests.reference.graph_ref import dijkstra, edge_neighbours
from vlnjax.env import metrics, r2r
from vlnjax.env.r2r import R2RFormatError
from vlnjax.env.world import graph
from vlnjax.env.world.types import Episodes
from vlnjax.report import tables as tables_lib

SCANS = ["scanA", "scanB", "scanC"]
SIZES = [13, 18, 9]


# ----------------------------------------------------------------------------- fixture builders


def random_geometric_graph(rng, n, radius=3.5, extent=9.0):
    """Points in a box (z varies a little, so weights are truly 3-D) joined within `radius`, made connected."""
    pos = np.concatenate([rng.uniform(0, extent, (n, 2)), 1.5 + rng.uniform(-0.3, 0.3, (n, 1))], 1).astype(np.float32)
    d = np.linalg.norm(pos[:, None].astype(np.float64) - pos[None], axis=-1)
    adj = (d <= radius) & ~np.eye(n, dtype=bool)
    # connect components through their closest pair
    while True:
        comp = -np.ones(n, int)
        c = 0
        for s in range(n):
            if comp[s] >= 0:
                continue
            stack = [s]
            comp[s] = c
            while stack:
                a = stack.pop()
                for b in np.nonzero(adj[a])[0]:
                    if comp[b] < 0:
                        comp[b] = c
                        stack.append(b)
            c += 1
        if c == 1:
            break
        inside, outside = np.nonzero(comp == 0)[0], np.nonzero(comp != 0)[0]
        sub = d[np.ix_(inside, outside)]
        a, b = np.unravel_index(np.argmin(sub), sub.shape)
        adj[inside[a], outside[b]] = adj[outside[b], inside[a]] = True
    i, j = np.nonzero(np.triu(adj, 1))
    return pos, np.stack([i, j], 1)


def make_episodes(houses, rng, per_house=4, first_id=100):
    hs = houses
    rows = []
    pid = first_id
    for h in range(hs.num_houses):
        nv = int(hs.vp_mask[h].sum())
        for _ in range(per_house):
            while True:
                s, g = rng.integers(0, nv, 2)
                if s != g:
                    break
            p = graph.shortest_path(np.asarray(hs.next_hop[h]), int(s), int(g))
            rows.append((h, p, float(rng.uniform(0, 2 * np.pi)), float(hs.dist[h, s, g]), pid))
            pid += 7
    length = max(len(r[1]) for r in rows)
    path = np.array([p + [p[-1]] * (length - len(p)) for _, p, _, _, _ in rows], np.int32)
    return Episodes(
        house=np.array([r[0] for r in rows], np.int32),
        start=path[:, 0].copy(),
        goal=np.array([r[1][-1] for r in rows], np.int32),
        path=path,
        path_len=np.array([len(r[1]) for r in rows], np.int32),
        heading=np.array([r[2] for r in rows], np.float32),
        distance=np.array([r[3] for r in rows], np.float32),
        path_id=np.array([r[4] for r in rows], np.int32),
    )


class Data:
    pass


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("r2r")
    rng = np.random.default_rng(0)
    graphs = [random_geometric_graph(rng, n) for n in SIZES]
    houses = make_graph_houses(graphs)
    conn = root / "connectivity"
    meta = r2r.export_connectivity(houses, conn, SCANS)
    eps = make_episodes(houses, rng)
    instr = [[f"walk to place {i} now", f"go to {i}", f"head toward spot {i} and stop"] for i in range(eps.size)]
    r2r.write_tasks(root / "R2R_val_seen.json", eps, meta, instr)
    eps_test = make_episodes(houses, rng, per_house=2, first_id=9000)
    r2r.write_tasks(root / "R2R_test.json", eps_test, meta, [["find it"]] * eps_test.size, include_goal=False)
    loaded, lmeta = r2r.load_connectivity(conn)
    d = Data()
    d.root, d.conn, d.graphs, d.houses, d.meta, d.eps, d.instr = root, conn, graphs, houses, meta, eps, instr
    d.eps_test, d.loaded, d.lmeta = eps_test, loaded, lmeta
    d.val = root / "R2R_val_seen.json"
    d.test = root / "R2R_test.json"
    return d


def copy_conn(data, tmp_path):
    dst = tmp_path / "conn"
    shutil.copytree(data.conn, dst)
    return dst


def edit_json(src, dst, fn):
    obj = json.loads(Path(src).read_text())
    fn(obj)
    Path(dst).write_text(json.dumps(obj))
    return dst


# ----------------------------------------------------------------------------- round trips


def test_connectivity_round_trip(data):
    h, meta = data.loaded, data.lmeta
    assert meta.scans == SCANS and meta.num_viewpoints == SIZES
    assert meta.viewpoint_ids == data.meta.viewpoint_ids
    assert h.max_viewpoints == max(SIZES)
    assert h.max_neighbours == max(graph.max_degree(len(p), e) for p, e in data.graphs)
    for k, (pos, edges) in enumerate(data.graphs):
        n = len(pos)
        assert meta.num_edges[k] == len(edges)
        np.testing.assert_array_equal(h.vp_pos[k, :n], pos)  # bit-exact through JSON
        ref = np.stack([dijkstra(edge_neighbours(pos, edges), s) for s in range(n)])
        np.testing.assert_allclose(h.dist[k, :n, :n], ref, rtol=1e-5, atol=1e-4)
        assert np.isinf(h.dist[k, :n, n:]).all()
        # identical to the geodesics of the exported house
        np.testing.assert_allclose(h.dist[k], data.houses.dist[k], rtol=1e-6, atol=1e-5)
    np.testing.assert_array_equal(h.nbr, data.houses.nbr)
    np.testing.assert_array_equal(h.nbr_mask, data.houses.nbr_mask)
    np.testing.assert_array_equal(h.vp_mask, data.houses.vp_mask)
    assert (h.vp_room == -1).all() and not h.room_mask.any() and not h.obj_mask.any()
    assert not h.wall_mask.any() and not h.door_mask.any()
    assert meta.index[("scanB", meta.viewpoint_ids[1][5])] == (1, 5)


def test_connectivity_excluded_and_asymmetric(data, tmp_path):
    conn = copy_conn(data, tmp_path)
    f = conn / "scanC_connectivity.json"
    entries = json.loads(f.read_text())
    n = len(entries)
    pos, edges = data.graphs[2]
    # an extra non-included viewpoint, 'unobstructed' to everything: it must be dropped with its edges
    for e in entries:
        e["unobstructed"].insert(0, True)
        e["visible"].insert(0, True)
    ghost = {"image_id": "ghost", "pose": entries[0]["pose"], "included": False, "height": 1.5,
             "visible": [True] * (n + 1), "unobstructed": [False] + [True] * n}
    entries.insert(0, ghost)
    # a one-sided 'unobstructed' flag: an error naming both viewpoints and entries (the official loader asserts);
    # with allow_asymmetric the edge exists (either end suffices) and is counted
    a, b = next((a, b) for a in range(n) for b in range(a + 1, n) if not entries[a + 1]["unobstructed"][b + 1])
    entries[a + 1]["unobstructed"][b + 1] = True
    f.write_text(json.dumps(entries))
    ida, idb = data.meta.viewpoint_ids[2][a], data.meta.viewpoint_ids[2][b]
    with pytest.raises(R2RFormatError, match=rf"scanC_connectivity.json: field 'unobstructed' is not symmetric: "
                                             rf"entry {a + 1} \('{ida}'\) has unobstructed\[{b + 1}\] = true but "
                                             rf"entry {b + 1} \('{idb}'\) has unobstructed\[{a + 1}\] = false"):
        r2r.read_connectivity_file(f)
    g = r2r.read_connectivity_file(f, allow_asymmetric=True)
    assert g.asymmetric == 1
    assert g.excluded == ["ghost"] and g.viewpoint_ids == data.meta.viewpoint_ids[2]
    got = {tuple(e) for e in g.edges.tolist()}
    want = {tuple(sorted(e)) for e in edges.tolist()} | {(a, b)}
    assert got == want
    np.testing.assert_allclose(g.lengths[sorted(got).index((a, b))], np.linalg.norm(pos[a].astype(float) - pos[b]), rtol=1e-6)
    h, meta = r2r.load_connectivity(conn, ["scanC"], allow_asymmetric=True)
    assert meta.asymmetric == [1]
    ref = np.stack([dijkstra(edge_neighbours(pos, np.array(sorted(want))), s) for s in range(len(pos))])
    np.testing.assert_allclose(h.dist[0, : len(pos), : len(pos)], ref, rtol=1e-5, atol=1e-4)
    with pytest.raises(R2RFormatError, match=r"'ghost'.*included=false"):
        meta.node_of("scanC", "ghost")


def test_tasks_round_trip(data, tmp_path):
    t = r2r.load_tasks(data.val, data.loaded, data.lmeta)
    assert t.split == "val_seen" and t.size == data.eps.size and t.goal_known.all()
    for name in ("house", "start", "goal", "path", "path_len", "heading", "distance", "path_id"):
        np.testing.assert_array_equal(getattr(t.episodes, name), getattr(data.eps, name), err_msg=name)
    assert t.instructions == data.instr
    assert t.instr_ids[1] == [f"{int(data.eps.path_id[1])}_{k}" for k in range(3)]
    assert t.scans == [SCANS[h] for h in data.eps.house]
    # writing it back gives the same file
    out = tmp_path / "R2R_again.json"
    r2r.write_tasks(out, t.episodes, data.lmeta, t.instructions)
    assert json.loads(out.read_text()) == json.loads(data.val.read_text())
    eps, ids, texts, rows = t.per_instruction()
    assert eps.size == t.num_instructions == 3 * t.size and ids[4] == t.instr_ids[1][1] and texts[4] == data.instr[1][1]
    np.testing.assert_array_equal(eps.start, np.repeat(data.eps.start, 3))


def test_test_split_unknown_goal(data):
    t = r2r.load_tasks(data.test, data.loaded, data.lmeta)
    assert t.split == "test" and not t.goal_known.any()
    assert (t.episodes.goal == -1).all() and (t.episodes.path_len == 1).all() and np.isnan(t.episodes.distance).all()
    np.testing.assert_array_equal(t.episodes.start, data.eps_test.start)
    raw = json.loads(data.test.read_text())
    assert all("distance" not in e and len(e["path"]) == 1 for e in raw)


def test_results_round_trip(data, tmp_path):
    t = r2r.load_tasks(data.val, data.loaded, data.lmeta)
    res = r2r.shortest_path_results(data.loaded, data.lmeta, t)
    assert len(res) == t.num_instructions
    out = tmp_path / "res.json"
    r2r.write_results(out, res)
    back = r2r.read_results(out)
    assert back == res and list(back) == list(res)
    # headings follow the move direction atan2(dx, dy); the first entry keeps the start heading
    i = 0
    traj = back[t.instr_ids[i][0]]
    assert traj[0][1] == pytest.approx(float(t.episodes.heading[i]))
    ids = data.lmeta.viewpoint_ids[int(t.episodes.house[i])]
    p = [ids.index(vp) for vp, _, _ in traj]
    np.testing.assert_array_equal(p, t.episodes.path[i, : t.episodes.path_len[i]])
    pos = data.loaded.vp_pos[int(t.episodes.house[i])]
    dx, dy = pos[p[1], :2].astype(float) - pos[p[0], :2]
    assert traj[1][1] == pytest.approx(math.atan2(dx, dy) % (2 * math.pi))
    assert all(e == 0.0 for _, _, e in traj)


def test_features_tsv_round_trip(data, tmp_path):
    rng = np.random.default_rng(1)
    v = data.loaded.max_viewpoints
    feats = rng.standard_normal((3, v, 36, 5)).astype(np.float32)
    feats[0, 0, 0, :3] = [np.inf, -0.0, np.float32(1e-42)]  # specials and a subnormal survive bit-exactly
    feats[~np.asarray(data.loaded.vp_mask)] = 0.0
    path = tmp_path / "feats.tsv"
    assert r2r.write_features_tsv(path, feats, data.lmeta) == sum(SIZES)
    # a row of a scan that is not loaded is skipped, not an error
    with open(path, "a") as f:
        f.write("otherScan\tvp\t640\t480\t60\t" + base64.b64encode(np.zeros((36, 5), "<f4").tobytes()).decode() + "\n")
    back, rep = r2r.read_features_tsv(path, data.lmeta)
    assert back.shape == feats.shape and back.dtype == np.float32
    np.testing.assert_array_equal(back.view(np.uint32), feats.view(np.uint32))
    assert rep["used"] == sum(SIZES) and rep["skipped"] == [("otherScan", "vp")] and rep["dim"] == 5 and not rep["missing"]
    # a missing viewpoint: error naming it, or zero-fill on request
    lines = path.read_text().splitlines(keepends=True)
    drop = lines[3].split("\t")[:2]
    cut = tmp_path / "cut.tsv"
    cut.write_text("".join(lines[:3] + lines[4:]))
    with pytest.raises(R2RFormatError, match=rf"cut.tsv.*1 loaded viewpoint.*{drop[0]}/{drop[1]}"):
        r2r.read_features_tsv(cut, data.lmeta)
    z, rep = r2r.read_features_tsv(cut, data.lmeta, missing="zero")
    assert rep["missing"] == [tuple(drop)]
    h, vi = data.lmeta.index[tuple(drop)]
    assert (z[h, vi] == 0).all() and (z[0, 0].view(np.uint32) == feats[0, 0].view(np.uint32)).all()


# ----------------------------------------------------------------------------- bad input


def test_bad_connectivity_inputs(data, tmp_path):
    with pytest.raises(R2RFormatError, match=r"nowhere.*connectivity folder does not exist"):
        r2r.load_connectivity(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(R2RFormatError, match=r"empty.*no \*_connectivity.json"):
        r2r.load_connectivity(tmp_path / "empty")
    with pytest.raises(R2RFormatError, match=r"unknown scan id 'scanZ'.*scanZ_connectivity.json"):
        r2r.load_connectivity(data.conn, ["scanA", "scanZ"])
    src = data.conn / "scanA_connectivity.json"

    def case(fn, pattern, name="scanX_connectivity.json"):
        f = tmp_path / name
        if callable(fn):
            edit_json(src, f, fn)
        else:
            f.write_text(fn)
        with pytest.raises(R2RFormatError, match=pattern):
            r2r.read_connectivity_file(f)

    case('[{"image_id": "a", ', r"scanX_connectivity.json: malformed JSON")
    case("{}", r"scanX_connectivity.json: expected a JSON list")
    case(lambda o: o[2].pop("pose"), r"scanX_connectivity.json: entry 2 \(image_id 'scanA_vp002'\): missing field 'pose'")
    case(lambda o: o[1].pop("unobstructed"), r"entry 1 \(image_id 'scanA_vp001'\): missing field 'unobstructed'")
    case(lambda o: o[1].pop("image_id"), r"entry 1: missing field 'image_id'")
    case(lambda o: o[3]["pose"].pop(), r"entry 3 \(image_id 'scanA_vp003'\): field 'pose': expected 16 numbers.*got 15")
    case(lambda o: o[3]["pose"].__setitem__(7, "1.0"), r"entry 3 .*field 'pose': element 7 is '1.0'")
    case(lambda o: o[0].__setitem__("included", "yes"), r"entry 0 .*field 'included'.*'yes'")
    case(lambda o: o[4]["unobstructed"].pop(), r"entry 4 .*field 'unobstructed': expected 13 booleans.*got 12")
    case(lambda o: o[4]["unobstructed"].__setitem__(2, 1), r"entry 4 .*field 'unobstructed': element 2 is 1")
    case(lambda o: o[5].__setitem__("image_id", o[1]["image_id"]), r"entry 5 .*'scanA_vp001'.*duplicate of entry 1")
    case(lambda o: [e.__setitem__("included", False) for e in o], r"no viewpoint has included=true")


def test_bad_task_inputs(data, tmp_path):
    h, meta = data.loaded, data.lmeta
    with pytest.raises(R2RFormatError, match=r"R2R_nope.json: R2R task file does not exist"):
        r2r.load_tasks(tmp_path / "R2R_nope.json", h, meta)
    raw = json.loads(data.val.read_text())
    e0 = raw[0]
    pid = e0["path_id"]

    def case(fn, pattern, **kw):
        f = tmp_path / "R2R_bad.json"
        if callable(fn):
            edit_json(data.val, f, fn)
        else:
            f.write_text(fn)
        with pytest.raises(R2RFormatError, match=pattern):
            r2r.load_tasks(f, h, meta, **kw)

    case('[{"scan": ]', r"R2R_bad.json: malformed JSON .*line 1")
    case(lambda o: o[0].pop("scan"), rf"R2R_bad.json: entry 0 \(path_id {pid}\): missing field 'scan'")
    case(lambda o: o[0].pop("instructions"), rf"entry 0 \(path_id {pid}\): missing field 'instructions'")
    case(lambda o: o[0].pop("path_id"), r"R2R_bad.json: entry 0: missing field 'path_id'")
    case(lambda o: o[0].__setitem__("scan", "scanQ"), rf"entry 0 \(path_id {pid}\): field 'scan': unknown scan id 'scanQ'.*{data.conn}")
    case(lambda o: o[0]["path"].__setitem__(1, "vpX"), rf"entry 0 \(path_id {pid}\): field 'path' element 1: unknown viewpoint id 'vpX' in scan '{e0['scan']}'")
    case(lambda o: o[0].pop("distance"), rf"entry 0 \(path_id {pid}\): missing field 'distance'")
    case(lambda o: o[0].__setitem__("distance", "12.5"), rf"entry 0 \(path_id {pid}\): field 'distance'.*got '12.5'")
    case(lambda o: o[0].__setitem__("distance", None), r"field 'distance'.*got None")
    case(lambda o: o[0].__setitem__("heading", "north"), r"field 'heading'.*'north'")
    case(lambda o: o[0].__setitem__("instructions", ["go", ""]), r"field 'instructions': element 1 is ''")
    case(lambda o: o[3].__setitem__("path_id", o[1]["path_id"]), r"entry 3 .*field 'path_id': duplicate of entry 1")
    # a path that skips a node uses a non-edge (in these fixtures consecutive shortest-path nodes are
    # adjacent; a jump from the first to the last of a >= 3-node path is not, or it would be shorter)
    i = next(k for k, e in enumerate(raw) if len(e["path"]) >= 3 and not _adjacent(data, e["scan"], e["path"][0], e["path"][-1]))
    e = raw[i]
    case(lambda o: o[i].__setitem__("path", [e["path"][0], e["path"][-1]]),
         rf"entry {i} \(path_id {e['path_id']}, scan '{e['scan']}'\): field 'path' steps 0->1 '{e['path'][0]}' -> '{e['path'][-1]}' is not an edge")
    case(lambda o: o[i].__setitem__("path", [e["path"][0], e["path"][0]]), r"is not an edge")
    # fill_missing_distance turns the missing distance into the geodesic
    f = edit_json(data.val, tmp_path / "R2R_fill.json", lambda o: o[0].pop("distance"))
    t = r2r.load_tasks(f, h, meta, fill_missing_distance=True)
    assert t.episodes.distance[0] == pytest.approx(float(h.dist[t.episodes.house[0], t.episodes.start[0], t.episodes.goal[0]]))


def _adjacent(data, scan, a, b):
    h, va = data.lmeta.index[(scan, a)]
    _, vb = data.lmeta.index[(scan, b)]
    return bool(((data.loaded.nbr[h, va] == vb) & data.loaded.nbr_mask[h, va]).any())


def test_bad_results_inputs(data, tmp_path):
    h, meta = data.loaded, data.lmeta
    t = r2r.load_tasks(data.val, h, meta)
    good = r2r.shortest_path_results(h, meta, t)
    ids = list(good)

    def read_case(text, pattern):
        f = tmp_path / "res_bad.json"
        f.write_text(text)
        with pytest.raises(R2RFormatError, match=pattern):
            r2r.read_results(f)

    read_case("[{", r"res_bad.json: malformed JSON")
    read_case('[{"instr_id": "1_0"}]', r"res_bad.json: entry 0 \(instr_id '1_0'\): missing field 'trajectory'")
    read_case('[{"trajectory": [["a", 0, 0]]}]', r"entry 0: missing field 'instr_id'")
    read_case('[{"instr_id": "1_0", "trajectory": [["a", 0]]}]', r"entry 0 \(instr_id '1_0'\): field 'trajectory' element 0: expected \[viewpoint_id")
    read_case('[{"instr_id": "1_0", "trajectory": [["a", "up", 0]]}]', r"element 0: heading/elevation 'up'")
    read_case('[{"instr_id": "1_0", "trajectory": []}]', r"field 'trajectory': expected a non-empty list")
    read_case('[{"instr_id": "1_0", "trajectory": [["a", 0, 0]]}, {"instr_id": "1_0", "trajectory": [["a", 0, 0]]}]',
              r"entry 1 \(instr_id '1_0'\): field 'instr_id': duplicate of entry 0")

    def score_case(mutate, pattern, **kw):
        res = {k: list(v) for k, v in good.items()}
        mutate(res)
        f = tmp_path / "res_case.json"
        r2r.write_results(f, res)
        with pytest.raises(R2RFormatError, match=pattern):
            r2r.score_results(f, [t], h, meta, **kw)

    score_case(lambda r: r.pop(ids[5]), rf"res_case.json: missing 1 of {len(ids)} instr_ids of split 'val_seen'.*{ids[5]}")
    score_case(lambda r: r.__setitem__("77777_0", r[ids[0]]), r"res_case.json: 1 instr_id\(s\) are in no task file.*77777_0")
    other = next(v for v in meta.viewpoint_ids[int(t.episodes.house[0])] if v != good[ids[0]][0][0])
    score_case(lambda r: r[ids[0]].insert(0, (other, 0.0, 0.0)),
               rf"instr_id '{ids[0]}': field 'trajectory' starts at '{other}', but the episode .* starts at '{good[ids[0]][0][0]}'")
    score_case(lambda r: r[ids[0]].append(("vpNope", 0.0, 0.0)), rf"instr_id '{ids[0]}': field 'trajectory' element \d+: unknown viewpoint id 'vpNope'")
    # a jump between non-adjacent viewpoints
    def scan_of(iid):
        return t.scans[t.path_ids.index(int(iid.rsplit("_", 1)[0]))]

    k = next(k for k in ids if len(good[k]) >= 3 and not _adjacent(data, scan_of(k), good[k][0][0], good[k][-1][0]))
    score_case(lambda r: r.__setitem__(k, [r[k][0], r[k][-1]]),
               rf"neither the same nor adjacent: instr_id '{k}' entries 0->1 '{good[k][0][0]}' -> '{good[k][-1][0]}'")
    # allow_missing / allow_extra: reported, not dropped silently
    res = dict(good)
    res.pop(ids[2])
    res["55555_1"] = good[ids[0]]
    per, rep = r2r.score_results(res, [t], h, meta, allow_missing=True, allow_extra=True)
    assert rep["missing"] == {"val_seen": [ids[2]]} and rep["extra"] == ["55555_1"]
    assert per["val_seen"]["episodes"] == len(ids) - 1 == rep["scored"]["val_seen"]


def test_bad_tsv_inputs(data, tmp_path):
    with pytest.raises(R2RFormatError, match=r"none.tsv: features TSV does not exist"):
        r2r.read_features_tsv(tmp_path / "none.tsv", data.lmeta)
    vp = data.lmeta.viewpoint_ids[0][0]
    f = tmp_path / "bad.tsv"
    f.write_text(f"scanA\t{vp}\t640\t480\n")
    with pytest.raises(R2RFormatError, match=r"bad.tsv: line 1: expected 6 tab-separated columns.*got 4"):
        r2r.read_features_tsv(f, data.lmeta)
    f.write_text(f"scanA\t{vp}\t640\t480\t60\t@@notbase64@@\n")
    with pytest.raises(R2RFormatError, match=rf"bad.tsv: line 1 \(scanId 'scanA', viewpointId '{vp}'\): field 'features': not valid base64"):
        r2r.read_features_tsv(f, data.lmeta)
    f.write_text(f"scanA\t{vp}\t640\t480\t60\t" + base64.b64encode(b"\0" * 40).decode() + "\n")
    with pytest.raises(R2RFormatError, match=r"field 'features': 40 bytes is not float32 \[36, D\]"):
        r2r.read_features_tsv(f, data.lmeta)


def test_export_rejects_non_euclidean_weights(data, tmp_path):
    h = data.houses.replace(edge_len=np.asarray(data.houses.edge_len) * 1.5)
    with pytest.raises(ValueError, match=r"house 0 \(scanA\): edge .* edge_len .* 3-D distance"):
        r2r.export_connectivity(h, tmp_path / "c", SCANS)


# ----------------------------------------------------------------------------- scoring and CLIs


def test_score_matches_episode_metrics(data):
    """A random walk with heading-only repeats, scored via the results path == metrics.episode_metrics."""
    h, meta = data.loaded, data.lmeta
    t = r2r.load_tasks(data.val, h, meta)
    rng = np.random.default_rng(3)
    res, trajs = {}, {}
    for i in range(t.size):
        hh, node = int(t.episodes.house[i]), int(t.episodes.start[i])
        nodes = [node]
        for _ in range(int(rng.integers(0, 8))):
            nb = h.nbr[hh, node][h.nbr_mask[hh, node]]
            node = int(rng.choice(nb)) if rng.random() < 0.8 else node  # sometimes turn in place
            nodes.append(node)
        for iid in t.instr_ids[i]:
            trajs[iid] = (i, nodes)
            res[iid] = [(meta.viewpoint_ids[hh][v], 0.0, 0.0) for v in nodes]
    per, rep = r2r.score_results(res, [t], h, meta)
    want = {k: [] for k in metrics.METRIC_NAMES}
    one = jax.jit(metrics.episode_metrics)  # fixed shapes below: one compile
    for iid, (i, nodes) in trajs.items():
        padded = np.array(nodes + [99] * (8 - len(nodes)))  # padding values must be ignored
        m = one(h.dist[int(t.episodes.house[i])], padded, len(nodes), t.episodes.path[i], t.episodes.path_len[i])
        for k in want:
            want[k].append(float(m[k]))
    for k in metrics.METRIC_NAMES:
        assert per["val_seen"][k] == pytest.approx(np.mean(want[k]), rel=1e-5, abs=1e-6), k
    assert per["val_seen"]["episodes"] == t.num_instructions


def test_markdown_table():
    s = tables_lib.markdown_table({"val_seen": {"TL": 10.0, "NE": 1.5, "SR": 0.5, "SPL": 0.25, "episodes": 4},
                            "test": {"TL": float("nan"), "NE": float("nan"), "SR": float("nan"), "SPL": float("nan"), "episodes": 0}})
    lines = s.splitlines()
    assert lines[0].startswith("| split | instructions | TL (m) | NE (m) | SR (%) | SPL (%)")
    assert lines[2] == "| val_seen | 4 | 10.00 | 1.50 | 50.0 | 25.0 |"
    assert lines[3] == "| test | 0 | - | - | - | - |"


def test_r2r_check_cli(data, tmp_path, capsys):
    # one episode's 'distance' is off by 0.5 m: listed as a mismatch
    bad = edit_json(data.val, tmp_path / "R2R_val_unseen.json", lambda o: o[2].__setitem__("distance", o[2]["distance"] + 0.5))
    raw = json.loads(bad.read_text())
    rc = r2r_check.main(["--connectivity", str(data.conn), "--tasks", str(data.val), str(bad), str(data.test)])
    out = capsys.readouterr().out
    assert rc == 0
    n_edges = sum(len(e) for _, e in data.graphs)
    assert "scans: 3\n" in out and f"viewpoints: {sum(SIZES)} " in out and f"edges: {n_edges} " in out
    n = data.eps.size
    assert f"tasks {data.val} (split val_seen)\n  episodes: {n}, instructions: {3 * n}," in out
    assert f"(within 0.01 m): {n} / {n}\n" in out
    assert (f"(within 0.01 m): {n - 1} / {n}\n    {bad}: entry 2 (path_id {raw[2]['path_id']}, scan {raw[2]['scan']}): "
            f"distance") in out
    assert (f"episodes with unknown goal (start-only path, not scored): {data.eps_test.size} (every one: a test "
            f"split, whose paths hold only the start)\n") in out
    assert not [ln for ln in out.splitlines() if ln.startswith(f"    {data.test}: entry ")]
    # in a split with goals, a one-viewpoint path is named by file, entry and path_id
    def one_vp(o):
        o[5]["path"] = o[5]["path"][:1]
        o[5].pop("distance")
    odd = edit_json(data.val, tmp_path / "R2R_val_odd.json", one_vp)
    e5 = json.loads(odd.read_text())[5]
    assert r2r_check.main(["--connectivity", str(data.conn), "--tasks", str(odd)]) == 0
    out = capsys.readouterr().out
    assert (f"episodes with unknown goal (start-only path, not scored): 1\n    {odd}: entry 5 (path_id "
            f"{e5['path_id']}, scan {e5['scan']}): 'path' has one viewpoint and no 'distance': goal unknown\n") in out
    assert r2r_check.main(["--connectivity", str(data.conn), "--tasks", str(bad), "--strict"]) == 1
    capsys.readouterr()
    # --only-used-scans loads just the scans the task files name
    only_a = edit_json(data.val, tmp_path / "R2R_a.json", lambda o: o.__setitem__(slice(None), [e for e in o if e["scan"] == "scanA"]))
    assert r2r_check.main(["--connectivity", str(data.conn), "--tasks", str(only_a), "--only-used-scans"]) == 0
    out = capsys.readouterr().out
    assert "scans: 1\n" in out and f"viewpoints: {SIZES[0]} " in out
    # bad input: exit status 2, the message names the file
    assert r2r_check.main(["--connectivity", str(tmp_path / "missing"), "--tasks", str(data.val)]) == 2
    assert "missing: connectivity folder does not exist" in capsys.readouterr().err


def test_r2r_eval_cli(data, tmp_path, capsys):
    t = r2r.load_tasks(data.val, data.loaded, data.lmeta)
    res = r2r.shortest_path_results(data.loaded, data.lmeta, t)
    # test-split trajectories (unknown goal): checked, not scored
    tt = r2r.load_tasks(data.test, data.loaded, data.lmeta)
    for i in range(tt.size):
        hh = int(tt.episodes.house[i])
        res[tt.instr_ids[i][0]] = [(data.lmeta.viewpoint_ids[hh][int(tt.episodes.start[i])], 0.0, 0.0)]
    rfile = tmp_path / "submission.json"
    r2r.write_results(rfile, res)
    out_json = tmp_path / "metrics.json"
    argv = ["--connectivity", str(data.conn), "--tasks", str(data.val), str(data.test), "--results", str(rfile), "--out", str(out_json)]
    assert r2r_eval.main(argv) == 0
    out = capsys.readouterr().out
    m = json.loads(out_json.read_text())
    assert set(m) == {"val_seen", "test"}
    keys = {"TL", "NE", "SR", "OSR", "SPL", "oracle_error", "steps", "nDTW", "SDTW", "CLS", "episodes"}
    assert set(m["val_seen"]) == keys
    v = m["val_seen"]
    assert v["episodes"] == t.num_instructions
    assert v["SR"] == v["SPL"] == v["OSR"] == 1.0 and v["NE"] == 0.0 and v["oracle_error"] == 0.0
    assert v["nDTW"] == pytest.approx(1.0) and v["SDTW"] == pytest.approx(1.0) and v["CLS"] == pytest.approx(1.0)
    assert v["TL"] == pytest.approx(float(np.mean(np.repeat(data.eps.distance, 3))), rel=1e-5)
    assert v["steps"] == pytest.approx(float(np.mean(np.repeat(data.eps.path_len - 1, 3))))
    assert m["test"]["episodes"] == 0 and m["test"]["SR"] is None
    assert "| val_seen | " in out and "| 100.0 | 100.0 | 100.0 |" in out
    assert f"test: 0 of {tt.size} instructions scored; {tt.size} with unknown goal not scored" in out
    # one instr_id missing: an error naming it; with --allow-missing, scored without it and reported
    gone = t.instr_ids[1][2]
    res.pop(gone)
    r2r.write_results(rfile, res)
    assert r2r_eval.main(argv[:5] + ["--results", str(rfile)]) == 2
    err = capsys.readouterr().err
    assert "submission.json: missing 1 of" in err and gone in err
    assert r2r_eval.main(argv[:5] + ["--results", str(rfile), "--allow-missing", "--out", str(out_json)]) == 0
    out = capsys.readouterr().out
    assert f"val_seen: {t.num_instructions - 1} of {t.num_instructions} instructions scored; missing 1 instr_id(s): {gone}" in out
    assert json.loads(out_json.read_text())["val_seen"]["episodes"] == t.num_instructions - 1
