"""experiments.sweep: grid parsing, and a 2-point x 2-seed sweep on the tiny config through the CLI."""

from __future__ import annotations

import json

import pytest
import trainlib

from experiments import sweep


def test_grid_parsing_and_points():
    grid = sweep.parse_grid(["lr=0.001,0.01", "model.hidden=16,32", "eval_splits=val_seen;val_unseen"])
    assert grid == [("lr", ["0.001", "0.01"]), ("model.hidden", ["16", "32"]),
                    ("eval_splits", ["val_seen,val_unseen"])]
    points = sweep.grid_points(grid)
    assert len(points) == 4 and points[1] == ["lr=0.001", "model.hidden=32", "eval_splits=val_seen,val_unseen"]
    assert sweep.point_name(["lr=0.001", "model.room_head=img+ht"]) == "lr-0.001_model.room_head-img+ht"
    for bad, msg in ((["seeds=0,1"], "--seeds"), (["lr"], "key=v1"), (["lr=1", "lr=2"], "twice"), ([], "at least")):
        with pytest.raises(ValueError, match=msg):
            sweep.parse_grid(bad)
    # every point's config is validated before anything trains
    cfgs = sweep.build_point_configs("smna_tiny", [("lr", ["0.001", "0.01"])], 3, ["iterations=2", "eval_every=0"])
    assert [c.lr for _, c in cfgs] == [0.001, 0.01] and all(c.seeds == (0, 1, 2) for _, c in cfgs)
    assert all(c.eval_every == 2 for _, c in cfgs)  # the final evaluation ranks the points
    assert sweep.main(["--config", "smna_tiny", "--grid", "model.hiden=8,16"]) == 2


def test_sweep_cli_trains_and_ranks_the_grid(tmp_path):
    args = ["--config", "smna_tiny", "--grid", "lr=0.001,0.01", "--seeds", "2", "--set", "iterations=3",
            "features=none", "--workdir", str(tmp_path), "--no-progress"]
    r = trainlib.run_cli("experiments.sweep", *args)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-4000:]
    res = json.loads((tmp_path / "sweep.json").read_text())
    rows = res["rows"]
    # ranked on val_seen (select_split's default), not on the split the agents are scored on
    assert sorted(r["name"] for r in rows) == ["lr-0.001", "lr-0.01"] and res["rank_split"] == "val_seen"
    spl = [r["splits"]["val_seen"]["mean"]["SPL"] for r in rows]
    assert spl == sorted(spl, reverse=True)
    for row in rows:
        assert row["seeds"] == [0, 1] and row["iterations"] == 3
        per = row["splits"]["val_unseen"]["per_seed"]["SPL"]
        assert len(per) == 2 and row["splits"]["val_unseen"]["mean"]["SPL"] == pytest.approx(sum(per) / 2)
        assert (tmp_path / row["name"] / "metrics.jsonl").exists()
        assert (tmp_path / row["name"] / "checkpoints" / "latest").is_dir()
    md = (tmp_path / "sweep.md").read_text()
    table = [line for line in md.splitlines() if line.startswith("| ") and "`lr=" in line]
    assert [line.split("|")[1].strip() for line in table] == ["1", "2"] and "±" in table[0]
    assert f"`{rows[0]['point'][0]}`" in table[0]
    # rerunning reuses the finished runs (evaluated again, not retrained): the same table
    r = trainlib.run_cli("experiments.sweep", *args)
    assert r.returncode == 0, r.stderr[-4000:]
    again = json.loads((tmp_path / "sweep.json").read_text())["rows"]
    assert [a["splits"]["val_unseen"]["per_seed"] for a in again] == [b["splits"]["val_unseen"]["per_seed"]
                                                                      for b in rows]
