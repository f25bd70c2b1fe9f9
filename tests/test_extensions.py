"""experiments.extensions without training: the rows' configs (the pretraining builds the model the
pretrained row fine-tunes, DAgger keeps every trajectory over ten rounds), the page from a results document, and
resuming keeps finished rows."""

from __future__ import annotations

import numpy as np
import pytest

from experiments import extensions as X
from vlnjax.train import configs


def test_rows_configs(tmp_path):
    jobs = {j: (g, c) for j, g, c, _ in X.job_configs("cpu", 5, 1000, workdir=tmp_path)}
    assert set(jobs) == {j[0] for j in X.JOBS}
    for j, (g, c) in jobs.items():
        assert c.dataset == "small" and c.seeds == (0, 1, 2, 3, 4) and c.iterations == 1000 and c.batch_size == 64
        assert c.agent_config().hidden == (64 if g == "transformer" else 128)
        assert c.eval_every == (200 if g == "transformer" else 1000)
    assert jobs["vlnbert_pretrained"][1].init_from == str(tmp_path / X.PRETRAIN_JOB)
    assert jobs["vlnbert"][1].init_from == ""
    s, d = jobs["seq2seq_student"][1], jobs["seq2seq_dagger"][1]
    assert s.forcing == "student" and d.forcing == "dagger"
    assert d.dagger_round == 100 and d.dagger_capacity == 1000 * 64
    aux = jobs["smna_auxrn"][1]
    assert (aux.weight_retell, aux.weight_aux_progress, aux.weight_angle, aux.weight_match) == (0.2,) * 4
    assert jobs["smna_angle"][1].weight_retell == 0 and jobs["smna_angle"][1].weight_angle == 0.2
    # the pretraining run builds exactly the fine-tuned transformer (up to dropout), on the same benchmark
    pre = X.pretrain_config("cpu", 5).train_config()
    ft = jobs["vlnbert_pretrained"][1]
    assert pre.dataset == ft.dataset and pre.model == ft.model
    assert pre.agent_config(100, 80) == ft.agent_config(100, 80)
    ref = {j: c for j, _, c, _ in X.job_configs("reference", 5, 3000)}
    assert ref["vlnbert"].agent_config().hidden == 768 and ref["smna"].agent_config().hidden == 512
    assert ref["smna"].dataset == "r2r"
    with pytest.raises(configs.ConfigError, match="unknown job"):
        X.job_configs("cpu", 5, only=["nope"])
    # --pretrain-set: the pretraining run's own fields after the scale's; a bad key is an error naming it
    small = X.pretrain_config("cpu", 3, steps=60, pretrain_set=["train_houses=4", "heldout_houses=2"])
    assert (small.steps, small.train_houses, small.heldout_houses, small.seeds) == (60, 4, 2, 3)
    assert small.paths_per_house == X.SCALES["cpu"]["pretrain"]["paths_per_house"]
    with pytest.raises(configs.ConfigError, match="bogus"):
        X.pretrain_config("cpu", 3, pretrain_set=["bogus=1"])


def _row(job, sr):
    per = {m: {"per_seed": list(v), "mean": float(np.mean(v)), "std": float(np.std(v, ddof=1))}
           for m, v in (("SR", sr), ("SPL", sr), ("nDTW", sr))}
    g = next(g for j, g, *_ in X.JOBS if j == job)
    lab = next(lab for j, *_, lab in X.JOBS if j == job)
    return {"job": job, "group": g, "label": lab, "config": {"name": job}, "iterations": 10, "wall_s": 1.0,
            "seeds": [0, 1, 2], "splits": {"val_seen": per, "val_unseen": per}}


def test_page_from_a_document():
    rows = {"smna": _row("smna", [0.3, 0.32, 0.31]), "smna_angle": _row("smna_angle", [0.4, 0.41, 0.39])}
    doc = {"meta": {"command": "python -m experiments.extensions", "device": "cpu", "date": "today", "commit": "abc",
                    "dataset": "small", "seeds": 3, "scale": "cpu", "scale_text": "CPU.", "jobs": ["smna", "smna_angle",
                                                                                                  "smna_match"]},
           "rows": rows}
    doc["welch"] = X.welch_rows(rows)
    assert [r["job"] for r in doc["welch"]] == ["smna_angle"] and doc["welch"][0]["SR"]["diff"] == pytest.approx(0.09)
    page = X.markdown(doc)
    assert "## SMNA with AuxRN's auxiliary reasoning tasks" in page and "| SMNA + angle prediction | 3 | 10 |" in page
    assert "+9.0" in page and "not yet trained: smna_match" in page
    assert "Seq2Seq" not in page.split("## What the rows are")[0]  # no empty groups


def test_resume_keeps_finished_rows(tmp_path):
    out = tmp_path / "page.md"
    (job, _, cfg, _), = X.job_configs("quick", 2, only=["smna"], workdir=tmp_path)
    done = dict(_row("smna", [0.3, 0.32]), config=cfg.to_dict(), iterations=cfg.iterations)
    meta = {"scale": "quick", "seeds": 2, "iterations": cfg.iterations, "shared": []}
    from vlnjax import fileio
    fileio.write_json(out.with_suffix(".json"), {"meta": meta, "rows": {"smna": done, "random": done}})
    doc = X.run("quick", 2, only=["smna"], workdir=tmp_path, out=out, progress=False)
    assert doc["rows"]["smna"] == done  # kept, not retrained
    assert not (tmp_path / "smna").exists()
    assert "SMNA" in out.read_text()
