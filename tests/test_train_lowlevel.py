"""One training iteration of the low-level action-space models and of IL + A2C runs and is finite."""

from __future__ import annotations

import numpy as np
import pytest
import trainlib
from test_train_models import one_step

trainlib.enable_compile_cache()


@pytest.mark.parametrize("name", ["seq2seq_lowlevel_tiny", "cma_tiny"])
def test_lowlevel_teacher_forcing_reaches_every_goal(name):
    cfg, m = one_step(name, ["forcing=teacher"])
    assert cfg.action_space == "lowlevel"
    assert m["train_SR"][0] == 1.0  # teacher forcing with turn/tilt/forward actions reaches the goal


def test_follower_il_plus_a2c():
    cfg, m = one_step("follower_rl_tiny")
    assert cfg.rl and cfg.forcing == "teacher"
    for k in ("rl_policy", "rl_value", "rl_entropy", "rl_SR", "rl_return"):
        assert k in m
    assert m["train_SR"][0] == 1.0  # the IL rollout is teacher-forced; the A2C rollout samples
    total = cfg.weight_action * m["action"] + cfg.rl_weight * (
        m["rl_policy"] + cfg.value_coef * m["rl_value"] - cfg.entropy_coef * m["rl_entropy"])
    np.testing.assert_allclose(m["loss"], total, rtol=1e-5)
