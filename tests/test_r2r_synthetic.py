"""Generated houses exported in the real R2R formats and read back: same graphs, same geodesics."""

import json

import numpy as np
import pytest

from experiments import r2r_check, r2r_eval
from vlnjax.agents import baselines
from vlnjax.env import r2r
from vlnjax.env.world import dataset
from vlnjax.train import data as data_lib
from vlnjax.train import evaluate as eval_lib


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    ds = dataset.build("tiny", cache=False)
    out = tmp_path_factory.mktemp("r2r")
    scans = r2r.export_connectivity(ds.houses, out / "connectivity")
    files = []
    for split in ("train", "val_unseen"):
        ep = ds.split(split)
        instr = [[f"walk to viewpoint {int(g)} number {k}" for k in range(3)] for g in ep.goal]
        f = out / f"R2R_{split}.json"
        r2r.write_tasks(f, ep, scans, instr)
        files.append(f)
    return ds, out, scans, files


def test_generated_houses_round_trip_with_identical_geodesics(exported):
    ds, out, scans, files = exported
    houses, scans2, tasks = r2r.load_r2r(out / "connectivity", files, max_viewpoints=ds.houses.max_viewpoints,
                                         max_neighbours=ds.houses.max_neighbours)
    assert scans2.scans == scans.scans
    np.testing.assert_array_equal(houses.nbr_mask, ds.houses.nbr_mask)
    np.testing.assert_array_equal(houses.nbr, ds.houses.nbr)
    np.testing.assert_array_equal(houses.next_hop, ds.houses.next_hop)
    fin = np.isfinite(ds.houses.dist)
    np.testing.assert_array_equal(np.isfinite(houses.dist), fin)
    np.testing.assert_allclose(houses.dist[fin], ds.houses.dist[fin], atol=1e-5)  # lengths recomputed from poses
    for t, split in zip(tasks, ("train", "val_unseen")):
        ep = ds.split(split)
        np.testing.assert_array_equal(t.episodes.path[:, : ep.path.shape[1]], ep.path)
        np.testing.assert_allclose(t.episodes.distance, ep.distance, atol=1e-4)
        assert t.num_instructions == 3 * ep.size


def test_check_and_eval_tools_on_exported_synthetic_data(exported, tmp_path, capsys):
    ds, out, scans, files = exported
    assert r2r_check.main(["--connectivity", str(out / "connectivity"), "--tasks", *map(str, files)]) == 0
    text = capsys.readouterr().out
    n = ds.split("val_unseen").size
    assert f"{n}/{n}" in text or str(n) in text
    # a random-agent results file, written through the same writer training code uses
    data = data_lib.from_synthetic(ds, features="none")
    _, policy, env = baselines.BASELINES["random"]
    direct = eval_lib.evaluate(policy, None, env, data, "val_unseen")  # per instruction, the one evaluator
    tasks = r2r.load_r2r(out / "connectivity", files[1:])[2][0]
    eps, ids, _, _ = tasks.per_instruction()
    assert ids == data.split("val_unseen").instr_ids
    res = r2r.trajectories_to_results(ds.houses, scans, eps, ids, direct.traj[0], direct.traj_len[0])
    rfile = tmp_path / "results.json"
    r2r.write_results(rfile, res)
    mfile = tmp_path / "metrics.json"
    assert r2r_eval.main(["--connectivity", str(out / "connectivity"), "--tasks", str(files[1]),
                          "--results", str(rfile), "--out", str(mfile)]) == 0
    m = json.loads(mfile.read_text())["val_unseen"]
    for k in ("SR", "SPL", "nDTW", "CLS", "TL", "NE"):  # the file path and the in-memory path agree
        assert m[k] == pytest.approx(direct.mean[k], abs=1e-4), k
    assert m["episodes"] == 3 * ds.split("val_unseen").size
