"""The Speaker-Follower study (experiments.speaker_follower): Welch's t, its configs, and stopping at a deadline."""

from __future__ import annotations

import json
import math

import pytest
import trainlib

from experiments import speaker_follower as SF
from experiments.report import t_two_sided_p, welch_t
from vlnjax.train import configs


def test_welch_t_hand_computed():
    # means 2.5 and 5, variances 5/3 and 20/3 over 4 values each: se^2 = 5/12 + 20/12 = 25/12, t = -2.5 / sqrt(25/12)
    # = -sqrt(3); df = (25/12)^2 / ((5/12)^2 / 3 + (20/12)^2 / 3) = 75/17
    w = welch_t([1, 2, 3, 4], [2, 4, 6, 8])
    assert w["t"] == pytest.approx(-math.sqrt(3)) and w["df"] == pytest.approx(75 / 17) and w["diff"] == -2.5
    assert w["p"] == pytest.approx(0.15158050484530375, rel=1e-9)  # Student's t, two-sided (scipy's value)
    # closed forms: df = 1 is Cauchy, p = 1 - 2 atan(|t|) / pi; df = 2: p = 1 - |t| / sqrt(2 + t^2)
    assert t_two_sided_p(1.0, 1) == pytest.approx(0.5, abs=1e-12)
    assert t_two_sided_p(-1.0, 2) == pytest.approx(1 - 1 / math.sqrt(3), abs=1e-12)
    assert t_two_sided_p(0.0, 7.5) == pytest.approx(1.0)
    assert math.isnan(welch_t([1.0], [2.0, 3.0])["t"]) and math.isnan(welch_t([1, 1], [1, 1])["p"])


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
