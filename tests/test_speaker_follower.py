"""The Speaker-Follower study (experiments.speaker_follower): its configs, Welch's t rows, stopping at a deadline."""

from __future__ import annotations

import json

import pytest
import trainlib

from experiments import speaker_follower as SF
from vlnjax.train import configs


def test_study_configs():
    c = SF.study_configs("follower_tiny", "speaker_tiny", seeds=3, iterations=10, overrides=["model.hidden=48"],
                         aug_files={"aug": "a.json", "envdrop": "e.json"})
    f, a, e, s = c["follower"], c["aug"], c["envdrop"], c["speaker"]
    assert f.seeds == a.seeds == (0, 1, 2) and f.iterations == a.iterations == 10 and not f.aug_tasks
    assert a.aug_tasks == ("a.json",) and e.aug_tasks == ("e.json",) and (a.aug_ratio, a.aug_pretrain) == (0.5, 0)
    assert s.model == "speaker" and s.seeds == (0,) and s.dataset == f.dataset and dict(s.model_kwargs)["hidden"] == 48
    p = SF.study_configs("follower_tiny", "speaker_tiny", seeds=2, iterations=10, schedule="pretrain")["aug"]
    assert (p.aug_ratio, p.aug_pretrain) == (0.0, 5)  # the Speaker-Follower's: augmented first, then train only
    with pytest.raises(configs.ConfigError, match="panoramic"):
        SF.study_configs("cma_tiny", "speaker_tiny", seeds=1)
    with pytest.raises(configs.ConfigError, match="not a neural speaker"):
        SF.study_configs("follower_tiny", "follower_tiny", seeds=1)


def test_study_stops_at_the_deadline_and_says_so(tmp_path):
    out = tmp_path / "sf.md"
    doc = SF.run_study("follower_tiny", "speaker_tiny", seeds=2, iterations=4, speaker_iterations=4, aug_paths=8,
                       beam_width=2, lambdas=(0.0, 1.0), workdir=tmp_path / "runs", out=out, deadline=1e-9,
                       progress=False, data=trainlib.tiny_data())
    assert doc["meta"]["complete"] is False and "deadline" in doc["meta"]["stopped"] and not doc["rows"]
    assert "**Incomplete**" in out.read_text()
    saved = json.loads(out.with_suffix(".json").read_text())
    assert saved["meta"]["configs"]["aug"]["aug_tasks"] == [str(tmp_path / "runs" / "aug_data" / "R2R_aug.json")]


def test_welch_rows_against_the_follower():
    row = lambda sr: {"splits": {s: {"SR": {"per_seed": sr}, "SPL": {"per_seed": sr}} for s in SF.SPLITS}}  # noqa
    w = SF.welch({"follower": row([0.4, 0.5, 0.45]), "aug": row([0.5, 0.6, 0.55]), "one": row([0.3])})
    assert set(w) == {"aug", "one"} and w["one"]["val_unseen"]["SR"] is None
    assert w["aug"]["val_unseen"]["SR"]["diff"] == pytest.approx(0.1) and 0.05 < w["aug"]["val_seen"]["SPL"]["p"] < 0.1


@pytest.mark.parametrize("tool, argv, match", [
    ("augment", ["--speaker", "x", "--out", "a.json", "--paths", "0"], "argument --paths: must be an integer >= 1"),
    ("augment", ["--speaker", "x", "--out", "a.json", "--envdrop", "1"], "argument --envdrop: .*got '1'"),
    ("augment", ["--speaker", "/nonexistent/run", "--out", "/tmp/sf_a.json"], "nonexistent/run"),
    ("speaker_follower", ["--lambdas", "0,2"], "argument --lambdas: expected comma-separated numbers in \\[0, 1\\]"),
    ("speaker_follower", ["--envdrop", "0"], "argument --envdrop: .*got '0'"),
    ("speaker_follower", ["--schedule", "both"], "argument --schedule: invalid choice"),
    ("speaker_follower", ["--config", "cma_tiny"], "panoramic action space"),
])
def test_bad_options_are_one_error_line(capsys, tool, argv, match):
    import importlib
    import re

    rc = importlib.import_module(f"experiments.{tool}").main(argv)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert rc == 2 and "Traceback" not in err and len(lines) == 1, err
    assert re.search(match, lines[0]), lines[0]
