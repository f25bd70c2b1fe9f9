"""The viewer's server without a browser: request validation (4xx JSON errors, never a traceback), no path from a
request reaching the file system, the walk and replay JSON against ``vlnjax.env.metrics`` and the results file, and
a bad results file refused with the same message as ``experiments.r2r_eval``. One server per module (tiny dataset)."""

from __future__ import annotations

import http.client
import json

import jax
import numpy as np
import pytest

from experiments import r2r_eval
from tests import viewerlib
from experiments import viewer as viewer_cli
from vlnjax import fileio
from vlnjax.env import metrics as metrics_lib
from vlnjax.env import r2r
from vlnjax.viewer import scene
from vlnjax.viewer import server as server_lib

SPLIT = "val_seen"
EPISODE_METRICS = jax.jit(metrics_lib.episode_metrics)


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("viewer")
    app, ds, results, _, path = viewerlib.results_app(tmp, SPLIT, 0)  # row 0: a detour, a turn, the shortest path
    srv = viewerlib.serve(app)
    yield {"app": app, "ds": ds, "port": srv.server_address[1], "results": results, "path": path, "tmp": tmp}
    srv.shutdown()
    srv.server_close()


def request(port, path, method="GET", host=None):
    c = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
    headers = {"Host": host} if host else {}
    c.request(method, path, headers=headers)
    r = c.getresponse()
    body = r.read()
    c.close()
    return r.status, r.getheader("Content-Type") or "", body


def get_json(port, path):
    status, ctype, body = request(port, path)
    assert ctype.startswith("application/json"), (path, ctype)
    return status, json.loads(body)


EP = "dataset=tiny&split=val_seen&episode=48_0"
BAD = [
    ("/api/dataset?dataset=nope", 404, "unknown dataset"),
    ("/api/dataset", 400, "missing parameter 'dataset'"),
    ("/api/episodes?dataset=tiny&split=nope", 404, "unknown split"),
    ("/api/episode?dataset=tiny&split=val_seen&episode=nope", 404, "unknown episode 'nope'"),
    ("/api/episode?dataset=tiny&split=val_seen&episode=../../etc/passwd", 404, "unknown episode"),
    ("/api/episode?dataset=tiny&split=val_seen&episode=1_0", 404, "unknown episode '1_0'"),  # a train id
    ("/api/house?dataset=tiny&house=6", 404, "house=6 is out of range"),
    ("/api/house?dataset=tiny&house=-1", 400, "not a non-negative integer"),
    ("/api/house?dataset=tiny&house=1e3", 400, "not a non-negative integer"),
    ("/api/house?dataset=tiny&house=0&house=1", 400, "given twice"),
    ("/api/house?dataset=tiny&house=0&x=1", 400, "unknown parameter 'x'"),
    ("/api/info?a=1", 400, "unknown parameter 'a'"),
    ("/api/view?dataset=tiny&house=0&node=999", 404, "node=999 is out of range"),
    ("/api/view?dataset=tiny&house=0&node=0&heading=nan", 400, "heading"),
    ("/api/view?dataset=tiny&house=0&node=0&heading=inf", 400, "heading"),
    ("/api/view?dataset=tiny&house=0&node=0&elevation=80", 400, "elevation"),
    ("/api/view?dataset=tiny&house=0&node=0&mode=x", 400, "mode"),
    ("/api/view?dataset=tiny&house=0&node=0&size=huge", 400, "size"),
    ("/api/view?dataset=tiny&house=0&x=500&y=500", 400, "outside every room"),
    ("/api/view?dataset=tiny&house=0&node=0&x=1&y=1", 400, "either node or x and y"),
    ("/api/pano?dataset=tiny&house=0", 400, "missing parameter 'x'"),
    (f"/api/walk?{EP}&path=", 400, "missing parameter 'path'"),
    (f"/api/walk?{EP}&path=0", 400, "starts at the episode's start"),
    (f"/api/walk?{EP}&path=11,2", 400, "not a neighbour"),
    (f"/api/walk?{EP}&path=11,abc", 400, "not a non-negative integer"),
    (f"/api/walk?{EP}&path=" + ",".join(["11"] * 300), 400, "at most"),
    (f"/api/replay?{EP}&source=nope", 404, "unknown replay source"),
    (f"/api/replay?{EP}&source=tier1", 404, "unknown replay source"),  # not offered by this server
    (f"/api/replay?{EP}&source=results&robot=1", 409, "does not run on the robot"),
    (f"/api/replay?{EP}&source=results&robot=yes", 400, "robot"),
    ("/api/replay?dataset=tiny&split=val_unseen&episode=64_0&source=results", 404, "no trajectory"),
    ("/api/nope", 404, "no such page"),
    ("/api/info/../../pyproject.toml", 404, "no such page"),
]


@pytest.mark.parametrize("path,status,needle", BAD)
def test_bad_requests_are_4xx_json(setup, path, status, needle):
    got, body = get_json(setup["port"], path)
    assert got == status, body
    assert needle in body["error"], body
    assert body["status"] == status
    assert "Traceback" not in body["error"]


TRAVERSAL = ["/../pyproject.toml", "/%2e%2e/%2e%2e/etc/passwd", "/static/../../README.md", "//etc/passwd",
             "/README.md", "/pyproject.toml", "/vlnjax/viewer/server.py", "/static/index.html", "/index.html",
             "/viewer.js/../viewer.css", "/viewer.js?x=1", "/.git/config", "/api/../viewer.js", "/%00",
             "/viewer.js%00.png", "/C:/Windows/win.ini", "/~/.ssh/id_rsa"]


@pytest.mark.parametrize("path", TRAVERSAL)
def test_no_request_path_reaches_the_file_system(setup, path):
    status, ctype, body = request(setup["port"], path)
    assert status in (400, 404), (path, status)
    assert ctype.startswith("application/json")
    assert b"[project]" not in body and b"root:" not in body and b"import" not in body


def test_only_the_page_and_its_files_are_served(setup):
    app = setup["app"]
    for path, (name, ctype) in server_lib.STATIC.items():
        status, got, body = request(setup["port"], path)
        assert status == 200 and got == ctype and body == app.static[name]
    status, _, _ = request(setup["port"], "/", method="POST")
    assert status == 405
    status, _, body = request(setup["port"], "/api/info", host="evil.example:80")  # DNS rebinding
    assert status == 403 and b"localhost" in body
    status, _, _ = request(setup["port"], "/api/info", host="localhost:1")
    assert status == 200


def test_walk_metrics_are_the_official_ones(setup):
    ds = setup["ds"]
    sp = ds.data.split(SPLIT)
    row = 3
    iid = sp.instr_ids[row]
    h = int(sp.episodes.house[row])
    ref = np.asarray(sp.episodes.path[row])[: int(sp.episodes.path_len[row])]
    nb = [j for _, j in scene.neighbours(ds.data.houses, h, int(ref[0])) if j != ref[1]][0]
    for walk in ([int(ref[0])], [int(v) for v in ref[:2]], [int(ref[0]), nb, int(ref[0])]):
        status, body = get_json(setup["port"], f"/api/walk?dataset=tiny&split={SPLIT}&episode={iid}&path="
                                + ",".join(map(str, walk)))
        assert status == 200, body
        pad = np.array(walk + [walk[-1]] * (8 - len(walk)))  # one shape: one compile of the reference call
        want = EPISODE_METRICS(ds.data.houses.dist[h], pad, len(walk), np.asarray(sp.episodes.path[row]), len(ref))
        for k in ("TL", "NE", "SR", "SPL", "nDTW"):
            assert body["metrics"][k] == pytest.approx(float(want[k]), abs=2e-4), (walk, k)
        assert [n["node"] for n in body["neighbours"]] == [j for _, j in scene.neighbours(ds.data.houses, h, walk[-1])]
        dist = ds.data.houses.dist[h]
        if len(walk) == 1:  # by hand: standing at the start, NE is the start-goal geodesic and nothing is walked
            assert body["metrics"]["NE"] == pytest.approx(float(dist[ref[0], ref[-1]]), abs=1e-3)
            assert body["metrics"]["TL"] == 0.0 and body["metrics"]["SR"] == 0.0
        if walk == [int(v) for v in ref[:2]]:  # one edge along the reference
            assert body["metrics"]["TL"] == pytest.approx(float(dist[ref[0], ref[1]]), abs=1e-3)
            assert body["metrics"]["NE"] == pytest.approx(float(dist[ref[1], ref[-1]]), abs=1e-3)


def test_results_replay_is_the_file(setup):
    ds, results = setup["ds"], setup["results"]
    sp = ds.data.split(SPLIT)
    for row in (0, 1):
        iid = sp.instr_ids[row]
        status, body = get_json(setup["port"], f"/api/replay?dataset=tiny&split={SPLIT}&episode={iid}&source=results")
        assert status == 200, body
        assert [s["id"] for s in body["steps"]] == [vp for vp, _, _ in results[iid]]
        assert [s["pose"][2] for s in body["steps"]] == pytest.approx([hd for _, hd, _ in results[iid]], abs=1e-4)
        last = body["steps"][-1]["metrics"]
        assert last["SR"] == 1.0 and last["NE"] == pytest.approx(0.0, abs=1e-4)  # every file path reaches the goal
    steps = get_json(setup["port"], f"/api/replay?dataset=tiny&split={SPLIT}&episode={sp.instr_ids[0]}"
                                    "&source=results")[1]["steps"]
    assert steps[0]["metrics"]["TL"] == 0.0 and steps[2]["metrics"]["TL"] > 0  # the detour is walked
    assert steps[3]["metrics"]["TL"] == steps[2]["metrics"]["TL"]  # a turn on the spot adds no length


def test_views_are_cached_pngs(setup):
    port = setup["port"]
    q = "/api/view?dataset=tiny&house=1&node=11&heading=30"
    s1, c1, b1 = request(port, q)
    s2, _, b2 = request(port, q + ".2")  # 30.2 deg quantises to 30.0: the same image
    s3, _, b3 = request(port, "/api/view?dataset=tiny&house=1&node=11&heading=120")
    assert (s1, s2, s3) == (200, 200, 200) and c1 == "image/png" and b1[:8] == b"\x89PNG\r\n\x1a\n"
    assert b1 == b2 and b1 != b3
    s, _, p = request(port, "/api/pano?dataset=tiny&house=1&node=11&mode=depth")
    assert s == 200 and p[:4] == b"\x89PNG"


def _write_r2r(tmp, ds):
    """The tiny dataset's val_seen as real R2R files (the viewer's results files name the same scans / ids)."""
    conn = tmp / "connectivity"
    r2r.export_connectivity(ds.data.houses, conn)
    tasks = tmp / "R2R_val_seen.json"
    sp = ds.data.split(SPLIT)
    r2r.write_tasks(tasks, sp.tasks.episodes, ds.data.scans, sp.tasks.instructions)
    return conn, tasks


def test_bad_results_file_same_error_as_r2r_eval(setup, capsys):
    ds, tmp, results = setup["ds"], setup["tmp"], setup["results"]
    conn, tasks = _write_r2r(tmp, ds)
    good = dict(results)
    iid = next(iter(good))
    h = int(ds.data.split(SPLIT).episodes.house[0])
    far = ds.data.scans.viewpoint_ids[h][int(ds.data.split(SPLIT).episodes.goal[0])]
    cases = {
        "not_json.json": "[{",
        "not_list.json": json.dumps({"instr_id": iid}),
        "bad_entry.json": json.dumps([{"instr_id": iid, "trajectory": [["x", 0.0]]}]),
        "unknown_vp.json": json.dumps([{"instr_id": k, "trajectory": [list(e) for e in v]} for k, v in good.items()]
                                      ).replace(good[iid][-1][0], "synth00001_vp999", 1),
        "jump.json": json.dumps([{"instr_id": k, "trajectory": [list(e) for e in (v if k != iid else [v[0], [far, 0, 0]])]}
                                 for k, v in good.items()]),
    }
    for name, text in cases.items():
        path = tmp / name
        fileio.write_text(path, text)
        assert r2r_eval.main(["--connectivity", str(conn), "--tasks", str(tasks), "--results", str(path)]) == 2
        want = capsys.readouterr().err.strip().splitlines()[-1]
        rc = viewer_cli.main(["--results", str(path), "--export", str(tmp / "never"), iid])
        got = capsys.readouterr().err.strip().splitlines()[-1]
        assert rc == 2, name
        assert got == want and got.startswith("error: ") and str(path) in got, (name, got, want)


def test_the_cli_serves_the_page_on_loopback():
    """``python -m experiments.viewer --port 0`` binds 127.0.0.1, prints the URL and serves the page."""
    import re
    import subprocess
    import sys
    import urllib.request

    proc = subprocess.Popen([sys.executable, "-m", "experiments.viewer", "--port", "0"], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)
    try:
        url = None
        for line in proc.stdout:
            m = re.match(r"vlnjax viewer: (http://127\.0\.0\.1:\d+/) ", line)
            if m:
                url = m.group(1)
                break
        assert url, "the viewer printed no URL"
        with urllib.request.urlopen(url, timeout=60) as r:
            body = r.read().decode()
            assert r.status == 200 and "<title>vlnjax viewer</title>" in body
            assert "default-src 'none'" in r.headers["Content-Security-Policy"]
    finally:
        proc.terminate()
        proc.wait(timeout=30)
