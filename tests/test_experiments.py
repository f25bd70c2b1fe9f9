"""End-to-end entry points on the tiny benchmark: quickstart (with a few training iterations) and export."""

import json

import numpy as np

from experiments import export_r2r, quickstart
from vlnjax.env import r2r
from vlnjax.env.world import dataset
from vlnjax.report import plots


def test_quickstart_tiny(tmp_path, capsys):
    rows = quickstart.main(["--config", "tiny", "--out", str(tmp_path), "--iterations", "2",
                            "model.hidden=16", "model.word_embed=8", "model.img_proj=16", "model.room_hidden=8",
                            "batch_size=8", "eval_batch_size=16"])
    out = capsys.readouterr().out
    for split in ("val_seen", "val_unseen"):
        assert rows[f"shortest-path oracle / {split}"]["SR"] == 1.0
        assert abs(rows[f"shortest-path oracle / {split}"]["SPL"] - 1.0) < 1e-6  # float32 TL vs distance
        assert 0.0 <= rows[f"random / {split}"]["SR"] < 0.5
        assert f"SMNA + room head (ht) / {split}" in rows
    assert "| split |" in out and "mean degree" in out
    assert (tmp_path / "results.md").read_text().count("\n") >= 7
    assert (tmp_path / "training_curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the curves show the agent's logged loss terms (SMNA + room head: action, progress, room) and val SR / SPL
    runs = plots.read_runs([tmp_path / "smna_room_ht"])
    assert [p[1] for p in plots.training_panels(runs)] == ["loss", "action", "progress", "room", "SR", "SPL"]
    saved = json.loads((tmp_path / "results.json").read_text())
    assert saved["shortest-path oracle / val_unseen"]["SR"] == 1.0 and set(saved) == set(rows)


def test_export_round_trip_with_instructions_and_features(tmp_path):
    ds = dataset.build("tiny")
    res = export_r2r.export(ds, tmp_path)
    files = [res["files"][s] for s in dataset.SPLITS]
    houses, scans, tasks = r2r.load_r2r(tmp_path / "connectivity", files, max_viewpoints=ds.houses.max_viewpoints,
                                        max_neighbours=ds.houses.max_neighbours)
    order = [scans.scans.index(n) for n in res["scans"].scans]  # loaded scans come back sorted by name
    fin = np.isfinite(ds.houses.dist)
    np.testing.assert_allclose(houses.dist[order][fin], ds.houses.dist[fin], atol=1e-5)
    for t, split in zip(tasks, dataset.SPLITS):
        assert [list(x) for x in t.instructions] == ds.instructions[split]
    feats, report = r2r.read_features_tsv(res["files"]["features"], scans, max_viewpoints=ds.houses.max_viewpoints)
    np.testing.assert_array_equal(feats[order], ds.features.astype(np.float32))  # float16 -> float32 is exact
