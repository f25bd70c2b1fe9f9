"""experiments.results (docs/results.md): seed statistics, job configs, the grounding verdict, a tiny end-to-end run."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from experiments import report, results


def test_seed_statistics_by_hand():
    assert report.stats([1.0, 2.0, 3.0]) == (2.0, 1.0)
    assert report.stats([4.0]) == (4.0, 0.0)
    m, s = report.stats([float("nan"), None, 2.0, 4.0])
    assert m == 3.0 and s == pytest.approx(math.sqrt(2.0))
    assert all(math.isnan(x) for x in report.stats([]))
    assert report.cell(0.5, 0.125, True) == "50.0 ± 12.5" and report.cell(3.14159, 0.5, False) == "3.14 ± 0.50"
    assert report.cell(float("nan"), 0.0, True) == "-"
    num = report.seed_numbers([{"SR": 0.2, "NE": 5.0, "episodes": 10}, {"SR": 0.4, "NE": 7.0, "episodes": 10}])
    assert set(num) == {"SR", "NE"} and num["SR"]["per_seed"] == [0.2, 0.4]
    assert num["NE"]["mean"] == 6.0 and num["NE"]["std"] == pytest.approx(math.sqrt(2.0))


def test_job_configs_share_overrides_and_validate():
    from vlnjax.train import configs

    jobs = results.job_configs("tiny", 3, iterations=7, shared=("forcing=mixed", "lr=0.001"))
    assert [j for j, _, _ in jobs] == [j[0] for j in results.JOBS]
    for job, cfg, _ in jobs:
        assert cfg.dataset == "tiny" and cfg.seeds == (0, 1, 2) and cfg.iterations == 7 and cfg.eval_every == 7
        assert cfg.forcing == "mixed" and cfg.lr == 0.001
    by = {j: c for j, c, _ in jobs}
    assert by["no_language"].blank_language and not by["no_language"].blank_vision
    assert by["no_vision"].blank_vision and not by["smna_room_ht"].blank_vision
    assert by["no_language"].model_kwargs == by["smna_room_ht"].model_kwargs  # the same agent, ablated
    with pytest.raises(configs.ConfigError, match="unknown job 'smnaa'"):
        results.job_configs("tiny", 2, only=["smnaa"])
    with pytest.raises(configs.ConfigError, match="--seeds"):
        results.job_configs("tiny", 0)


def _row(job, sr_unseen, label=None):
    return {"job": job, "label": label or job, "config": None, "iterations": 10, "wall_s": 1.0,
            "splits": {"val_unseen": {"SR": {"per_seed": [sr_unseen], "mean": sr_unseen, "std": 0.0}}}}


@pytest.mark.parametrize("full,nolang,best,verdict", [
    (0.55, 0.20, 0.55, "needs the instruction"),
    (0.55, 0.52, 0.55, "too easy"),  # the no-language agent is within 5 points
    (0.95, 0.20, 0.95, "too easy"),  # above the SR 0.9 ceiling
    (0.12, 0.05, 0.12, "inconclusive"),  # the full agent has not learned (random is 0.10)
])
def test_grounding_verdict(full, nolang, best, verdict):
    rows = {"random": _row("random", 0.10), "smna_room_ht": _row("smna_room_ht", full),
            "no_language": _row("no_language", nolang), "no_vision": _row("no_vision", 0.3),
            "seq2seq": _row("seq2seq", best - 0.01)}
    text = "\n".join(results.grounding(rows))
    assert verdict in text
    assert f"{100 * (full - nolang):.1f} SR points" in text


def test_room_aux_rows_and_markdown(tmp_path):
    per = {"SR": {"per_seed": [0.5, 0.7], "mean": 0.6, "std": 0.14}, "SPL": {"per_seed": [0.4, 0.6], "mean": 0.5,
                                                                            "std": 0.14}}
    doc = {"meta": {"config": "smna", "iterations": 99, "seeds": [0, 1]},
           "numbers": {"metrics": {"baseline": {"greedy": {"val_unseen": per}}, "ht": {"greedy": {"val_unseen": per}},
                                   "img": {"greedy": {"val_unseen": per}}}}}
    path = tmp_path / "room_aux.json"
    path.write_text(json.dumps(doc))
    rows = results.from_room_aux(path)
    assert set(rows) == {"smna", "smna_room_ht"} and rows["smna"]["iterations"] == 99
    assert "workdir" not in rows["smna"]  # none recorded: no curves to look for
    doc["meta"]["workdir"] = "runs/ra"
    path.write_text(json.dumps(doc))
    assert results.from_room_aux(path)["smna_room_ht"]["workdir"] == str(Path("runs/ra/ht"))
    assert rows["smna"]["dataset_record"] is None  # an older room_aux JSON records no dataset
    doc["meta"]["dataset_record"] = {"name": "small", "key": "abc"}
    path.write_text(json.dumps(doc))
    assert results.from_room_aux(path)["smna"]["dataset_record"] == {"name": "small", "key": "abc"}
    md = results.markdown({"meta": {"dataset": "tiny", "seeds": 2, "shared": ["lr=0.001"], "device": "cpu",
                                    "date": "today"}, "rows": rows})
    line = next(x for x in md.splitlines() if x.startswith("| SMNA + room head (ht) | 2 | 99"))
    assert "60.0 ± 14.0" in line and "50.0 ± 14.0" in line
    assert "2 seed(s) per learned agent" in md
    # rows over another number of seeds than this run's (merged from elsewhere): the header says so
    md5 = results.markdown({"meta": {"dataset": "tiny", "seeds": 5, "shared": [], "device": "cpu", "date": "today"},
                            "rows": rows})
    assert "as in the `seeds` column" in md5 and "5 seed(s)" not in md5


def test_results_end_to_end_tiny(tmp_path):
    out = tmp_path / "results.md"
    rc = results.main(["--dataset", "tiny", "--seeds", "2", "--iterations", "2", "--only", "no_language",
                       "--set", "forcing=mixed", "model.hidden=16", "model.word_embed=8", "model.img_proj=16",
                       "batch_size=4", "eval_batch_size=64", "features=none", "--workdir", str(tmp_path / "runs"),
                       "--out", str(out), "--no-progress"])
    assert rc == 0
    doc = json.loads(out.with_suffix(".json").read_text())
    assert set(doc["rows"]) == {"random", "shortest-path oracle", "no_language"}
    from vlnjax.train import data as data_lib  # what the rows were measured on: the dataset the run built

    assert doc["meta"]["dataset_record"]["key"] == data_lib.dataset_config("tiny", "none").key()
    oracle = doc["rows"]["shortest-path oracle"]["splits"]["val_unseen"]
    assert oracle["SR"]["mean"] == 1.0 and oracle["SPL"]["mean"] == pytest.approx(1.0)
    nl = doc["rows"]["no_language"]
    assert nl["iterations"] == 2 and nl["config"]["blank_language"] and len(nl["splits"]["val_seen"]["SR"]["per_seed"]) == 2
    assert len(doc["rows"]["random"]["splits"]["val_unseen"]["SR"]["per_seed"]) == 2
    md = out.read_text()
    assert "instruction blanked" in md and "Random baseline" in md and "Not all of the full" in md
    assert (tmp_path / "results_curves.png").stat().st_size > 1000 and "results_curves.png" in md
    # --merge keeps earlier rows; --only none trains nothing, and its baselines use the shared overrides' data
    rc = results.main(["--dataset", "tiny", "--seeds", "2", "--only", "none", "--merge", str(out.with_suffix(".json")),
                       "--out", str(tmp_path / "merged.md"), "--no-progress", "features=none"])
    merged = json.loads((tmp_path / "merged.json").read_text())
    assert rc == 0 and "no_language" in merged["rows"]
    assert data_lib.dataset_config("tiny", "none").key() != data_lib.dataset_config("tiny", "auto").key()
    assert merged["meta"]["dataset_record"]["key"] == data_lib.dataset_config("tiny", "none").key()


def _seeds_row(job, srs):
    return {"job": job, "label": job, "config": None, "iterations": 10, "wall_s": 1.0,
            "splits": {"val_unseen": {"SR": {"per_seed": list(srs), "mean": sum(srs) / len(srs), "std": 0.0}}}}


def test_findings_hold_tie_and_reverse():
    rows = {"random": _seeds_row("random", [0.06, 0.07, 0.05]),
            "seq2seq": _seeds_row("seq2seq", [0.50, 0.51, 0.49]),
            "smna": _seeds_row("smna", [0.43, 0.44, 0.42]),  # significantly below Seq2Seq: does not hold
            "smna_room_ht": _seeds_row("smna_room_ht", [0.44, 0.42, 0.43]),  # a tie with SMNA
            "no_language": _seeds_row("no_language", [0.09, 0.10, 0.08]),
            "no_vision": _seeds_row("no_vision", [0.40, 0.39, 0.41])}  # 3 points below the full agent: not far
    text = "\n".join(results.findings(rows, {"learned": [0.5, 0.52], "zero-shot": [0.3, 0.29], "modular": [0.2, 0.22]}))
    lines = {ln.split(":")[0]: ln for ln in text.splitlines() if ln.startswith("- ")}
    assert "not significant" in lines["- The room head improves SMNA (the thesis; SMNA + room head (ht) vs SMNA)"]
    assert "does not hold" in lines["- SMNA >= Seq2Seq (Ma et al. 2019)"] and "-7.0 points" in text
    assert "**holds**" in lines["- The instruction-blanked agent far below the full agent (>= 10 points)"]
    assert "**does not hold**" in lines["- The vision-blanked agent far below the full agent (>= 10 points)"]
    assert "**holds**" in lines["- The vision-blanked agent above random"]
    assert "**holds**" in lines["- learned > zero-shot > modular (the seed tutorial)"]
    one_seed = dict(rows, smna=_row("smna", 0.5))
    assert "not tested" in "\n".join(results.findings(one_seed))
