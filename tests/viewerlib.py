"""Shared helpers of the viewer tests: a results file with a detour and a turn, a server in a thread."""

from __future__ import annotations

import threading

from vlnjax.env import r2r
from vlnjax.viewer import scene
from vlnjax.viewer import server as server_lib


def wandering_results(ds, split: str, row: int, path) -> tuple[dict, str]:
    """The shortest-path results of every instruction of ``split``, except row ``row``'s, which first walks to a
    neighbour of the start and back, turns on the spot (a repeated viewpoint, new heading), then takes the shortest
    path; written to ``path``. Returns (results, that row's instr_id)."""
    sp = ds.data.split(split)
    results = r2r.shortest_path_results(ds.data.houses, ds.data.scans, sp.tasks)
    iid = sp.instr_ids[row]
    h, start = int(sp.episodes.house[row]), int(sp.episodes.start[row])
    ids = ds.data.scans.viewpoint_ids[h]
    nb = scene.neighbours(ds.data.houses, h, start)[-1][1]
    best = results[iid]
    results[iid] = [best[0], (ids[nb], 1.0, 0.0), (ids[start], 2.0, 0.0), (ids[start], 2.5, 0.1)] + best[1:]
    r2r.write_results(path, results)
    return results, iid


def serve(app) -> server_lib.Server:
    """``app`` on a free loopback port, served by a daemon thread (the caller shuts it down)."""
    srv = server_lib.make_server(app, "127.0.0.1", 0)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    return srv


def results_app(tmp, split: str, row: int):
    """An App on the tiny dataset offering ``wandering_results`` (row ``row``) as its results file, checked as the
    CLI checks it. Returns (app, dataset, results, instr_id of the wandering row, results path)."""
    from experiments import viewer as viewer_cli
    from vlnjax.viewer import catalog as catalog_lib

    cat = catalog_lib.Catalog(["tiny"])
    ds = cat.get("tiny")
    path = tmp / "results.json"
    results, iid = wandering_results(ds, split, row, path)
    app = server_lib.App(cat, {}, viewer_cli.load_results(str(path), ds), {"dataset": "tiny", "split": split})
    return app, ds, results, iid, path
