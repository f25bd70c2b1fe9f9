"""experiments.room_aux: the variant configs, and the whole study end to end (``--quick``: tiny config, 2 seeds,
4 iterations) through the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trainlib

from experiments import room_aux
from vlnjax.train import configs


def test_variant_configs():
    cfgs = room_aux.variant_configs("smna_room_ht_tiny", 3, iterations=7, overrides=["lr=0.001"])
    assert list(cfgs) == ["baseline", "ht", "img", "img+ht"]
    heads = [dict(c.model_kwargs)["room_head"] for c in cfgs.values()]
    assert heads == [None, "ht", "img", "img+ht"]
    assert all(c.seeds == (0, 1, 2) and c.iterations == 7 and c.lr == 0.001 for c in cfgs.values())
    assert cfgs["baseline"].name == "smna_tiny" and cfgs["img+ht"].name == "smna_tiny+room_img_ht"
    # from a base without a room head, the baseline keeps the named config's model kwargs exactly, so a run of
    # that config (e.g. experiments.results' smna job) resumes in its workdir without a config mismatch
    plain = room_aux.variant_configs("smna_tiny", 2, iterations=7)
    same = configs.get_config("smna_tiny", ["seeds=0,1", "iterations=7"])
    assert plain["baseline"].model_kwargs == same.model_kwargs
    configs.check_resume(same, plain["baseline"])
    with pytest.raises(configs.ConfigError, match="Self-Monitoring"):
        room_aux.variant_configs("follower_tiny", 2)


def test_room_aux_quick_end_to_end(tmp_path):
    out = tmp_path / "docs" / "results.md"
    r = trainlib.run_cli("experiments.room_aux", "--quick", "--set", "features=none", "--workdir",
                         str(tmp_path / "runs"), "--out", str(out), "--maps", "2", "--no-progress")
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-4000:]
    md = out.read_text()
    for section in ("## Greedy decoding", "## Beam search", "## Progress inference", "## Room-classification accuracy",
                    "mention a room vs not", "## Training curves", "## Example trajectories",
                    "Wall-clock of the whole study"):
        assert section in md, section
    assert md.count("*gain vs baseline*") == 9  # 3 variants x 3 decoders
    for png in ("results_curves.png", "results_map1.png", "results_map2.png"):
        assert (out.parent / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"]({png})" in md
    res = json.loads((out.parent / "results.json").read_text())
    num = res["numbers"]
    assert res["meta"]["seeds"] == [0, 1] and res["meta"]["timing"]["total_s"] > 0
    assert res["meta"]["dataset_record"]["name"] == "tiny" and len(res["meta"]["dataset_record"]["key"]) == 16
    assert list(num["metrics"]) == ["baseline", "ht", "img", "img+ht"]
    for tag, per_dec in num["metrics"].items():
        assert list(per_dec) == ["greedy", "beam", "progress"]
        for dec, per_split in per_dec.items():
            for split in ("val_seen", "val_unseen"):
                m = per_split[split]
                assert len(m["SPL"]["per_seed"]) == 2
                assert m["NE"]["mean"] == pytest.approx(np.mean(m["NE"]["per_seed"]))
        beam = per_dec["beam"]["val_unseen"]
        assert all(e >= t - 1e-3 for e, t in zip(beam["TL_explored"]["per_seed"], beam["TL"]["per_seed"]))
        assert "backtracks" in per_dec["progress"]["val_unseen"]
        # room accuracy: only the room-head variants have it
        assert ("room_acc" in per_dec["greedy"]["val_unseen"]) == (tag != "baseline")
    assert num["room"]["baseline"] == {}
    for tag in ("ht", "img", "img+ht"):
        for split in ("val_seen", "val_unseen"):
            acc = num["room"][tag][split]
            assert len(acc["per_seed"]) == 2 and all(0.0 <= a <= 1.0 for a in acc["per_seed"])
            assert 0.0 < acc["majority"] <= 1.0
    counts = num["mention_counts"]["val_unseen"]["names_room"]
    assert counts["yes"] + counts["no"] == 48
    # the four runs: seeds vmapped in one program each, with the loss terms logged per seed
    for tag in ("baseline", "ht", "img", "img_ht"):
        cfg = json.loads((tmp_path / "runs" / tag / "config.json").read_text())
        assert cfg["seeds"] == [0, 1]
        lines = [json.loads(x) for x in (tmp_path / "runs" / tag / "metrics.jsonl").read_text().splitlines()]
        train = [x for x in lines if x["kind"] == "train"]
        assert len(train) == 4 and len(train[-1]["per_seed"]["loss"]) == 2
        assert ("room" in train[-1]) == (tag != "baseline")
