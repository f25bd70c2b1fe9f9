"""Training-curve data and figures: the curves show the keys the logger writes (and nothing else)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vlnjax.report import plots


def _run(tmp_path, name, seeds=(0.2, 0.4)):
    rows = []
    for it in (10, 20, 30):
        rows.append({"kind": "train", "iteration": it, "loss": 3.0 / it, "action": 2.0 / it, "progress": 0.5 / it,
                     "room": 0.1 * it, "train_SR": 0.1})
        for split in ("val_seen", "val_unseen"):
            per = [s + it / 100 for s in seeds]
            rows.append({"kind": f"eval/{split}", "iteration": it, "SR": float(np.mean(per)),
                         "SPL": float(np.mean(per)) / 2, "per_seed": {"SR": per, "SPL": [p / 2 for p in per]}})
    d = tmp_path / name
    d.mkdir()
    (d / "metrics.jsonl").write_text("\n".join(json.dumps(r) for r in rows) + "\n")
    return d


def test_series_is_the_seed_mean_and_band(tmp_path):
    recs = plots.read_runs([_run(tmp_path, "a")])["a"]
    its, m, lo, hi = plots.series(recs, "eval/val_unseen", "SR")
    np.testing.assert_array_equal(its, [10, 20, 30])
    np.testing.assert_allclose(m, [0.4, 0.5, 0.6])
    np.testing.assert_allclose(lo, [0.3, 0.4, 0.5])
    np.testing.assert_allclose(hi, [0.5, 0.6, 0.7])
    its, m, lo, hi = plots.series(recs, "train", "action")  # one value per row: no band
    np.testing.assert_allclose(m, [0.2, 0.1, 2 / 30])
    np.testing.assert_array_equal(lo, m)
    assert len(plots.series(recs, "train", "loss_action")[0]) == 0  # the old, never-logged name


def test_training_curves_plot_every_logged_loss_term(tmp_path):
    runs = plots.read_runs([_run(tmp_path, "a"), _run(tmp_path, "b")], ["A", "B"])
    panels = plots.training_panels(runs)
    assert [p[1] for p in panels] == ["loss", "action", "progress", "room", "SR", "SPL"]
    assert panels[-1][0] == ("eval/val_seen", "eval/val_unseen")
    # the two splits are told apart by line style and marker
    assert plots.SPLIT_STYLE["val_seen"] != plots.SPLIT_STYLE["val_unseen"]
    png = plots.training_curves([tmp_path / "a", tmp_path / "b"], tmp_path / "c.png", ["A", "B"])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("kind", ["eval/val_unseen", ("eval/val_seen", "eval/val_unseen")])
def test_curve_panels_draw_one_line_per_run_and_split(tmp_path, kind):
    runs = plots.read_runs([_run(tmp_path, "a")], ["A"])
    plots.curve_panels(runs, [(kind, "SR", "SR")], tmp_path / "p.png")
    assert (tmp_path / "p.png").stat().st_size > 3000


def test_a_torn_line_or_a_missing_log_is_left_out_with_a_warning(tmp_path, capsys):
    d = _run(tmp_path, "a")
    with open(d / "metrics.jsonl", "a") as f:
        f.write('{"kind": "train", "iter')  # torn by a crash mid-write
    (tmp_path / "empty").mkdir()
    runs = plots.read_runs([d, tmp_path / "empty"], ["A", "E"])
    assert list(runs) == ["A"] and len(runs["A"]) == 9
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2
    assert err[0] == f"warning: {tmp_path / 'empty'} has no metrics.jsonl: left out of the plot"
    assert err[1].startswith(f"warning: {d / 'metrics.jsonl'}: line 10 is not JSON (torn by an interrupted run?)")
