"""One training iteration of each model family runs and is finite (panoramic models); see also
test_train_lowlevel.py. Losses a model does not produce (progress, room) are skipped."""

from __future__ import annotations

import chex
import jax
import numpy as np
import pytest
import trainlib

from vlnjax.train import configs
from vlnjax.train import train as T

trainlib.enable_compile_cache()


def one_step(name, overrides=()):
    data = trainlib.tiny_data()
    cfg = configs.get_config(name, list(overrides))
    fns, agent_cfg = T.make_agent(cfg, data)
    tables, arrays = data.world(), data.arrays("train")
    state = T.init_train_state(cfg, data, fns, tables, arrays, agent_cfg)
    chex.clear_trace_counter()
    step = T.make_train_step(cfg, data, fns, agent_cfg, max_traces=1)
    state, m = step(state, tables, arrays)
    state, m = step(state, tables, arrays)  # no retrace
    m = jax.device_get(m)
    assert int(state.step[0]) == 2 and int(state.bad_step[0]) == -1
    for k, v in m.items():
        assert np.isfinite(v).all(), (name, k, v)
    leaves = jax.tree_util.tree_leaves(jax.device_get(state.params))
    assert all(np.isfinite(x).all() for x in leaves)
    return cfg, m


def test_seq2seq_panoramic():
    cfg, m = one_step("seq2seq_tiny")
    assert "progress" not in m and "room" not in m and "rl_policy" not in m  # the model has neither head
    assert m["loss"][0] == pytest.approx(cfg.weight_action * m["action"][0], rel=1e-6)


def test_smna_with_progress_monitor_and_room_head():
    cfg, m = one_step("smna_room_img_ht_tiny")
    total = cfg.weight_action * m["action"] + cfg.weight_progress * m["progress"] + cfg.weight_room * m["room"]
    np.testing.assert_allclose(m["loss"], total, rtol=1e-5)
    assert 0 < m["room"][0] < 10 and 0 <= m["progress"][0] <= 4


def test_cma_panoramic():
    one_step("cma_panoramic_tiny", ["forcing=mixed", "mixed_ratio=0.5"])
