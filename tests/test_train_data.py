"""NavData from a synthetic dataset and from real R2R files (exported synthetic data), ablations, real-mode training."""

from __future__ import annotations

import json

import chex
import jax
import numpy as np
import pytest
import trainlib

from vlnjax.env import r2r
from vlnjax.env.language import tokenizer as tok_lib
from vlnjax.train import checkpoint as ckpt_lib
from vlnjax.train import configs
from vlnjax.train import data as data_lib
from vlnjax.train import train as T

trainlib.enable_compile_cache()


def test_from_synthetic_is_instruction_level():
    ds, data = trainlib.tiny_dataset(), trainlib.tiny_data()
    assert data.source == "synthetic" and data.feature_dim == trainlib.FEATURE_DIM
    for name, ep in ds.splits.items():
        s = data.split(name)
        n = ep.house.shape[0]
        k = ds.tokens[name].shape[1]
        assert s.size == n * k == s.tokens.shape[0] and s.tokens.shape[1] == 80 and s.tokens.dtype == np.int32
        assert s.instr_ids[:k] == [f"{int(ep.path_id[0])}_{j}" for j in range(k)]
        np.testing.assert_array_equal(s.episode_index, np.repeat(np.arange(n), k))
        np.testing.assert_array_equal(s.episodes.start, np.repeat(ep.start, k))
        np.testing.assert_array_equal(s.tokens, ds.tokens[name].reshape(n * k, -1))
        assert s.goal_known.all() and s.tasks.split == name and s.tasks.num_instructions == s.size
    assert data.vocab == ds.vocab
    # room label = room_type of vp_room (-1 at padding)
    h, v = 0, 5
    assert data.room_label[h, v] == ds.houses.room_type[h, ds.houses.vp_room[h, v]]
    assert (data.room_label[~np.asarray(ds.houses.vp_mask)] == -1).all()
    assert data.room_label.max() < 11


def test_blank_language_and_vision_ablations():
    data = trainlib.tiny_data()
    t = np.asarray(data.arrays("val_seen", blank_language=True).tokens)
    assert (t[:, 0] == tok_lib.UNK_ID).all() and (t[:, 1:] == 0).all()
    feats = np.asarray(data.world(blank_vision=True).features)
    assert feats.shape == data.features.shape and not feats.any()
    none = data_lib.from_synthetic(trainlib.tiny_dataset(), features="none")
    assert none.features is None and none.feature_dim == 0
    assert np.asarray(none.world().features).shape[-1] == 1  # a constant-zero channel: angle-only candidates


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """The tiny synthetic dataset written as R2R files: connectivity, task files, features TSV."""
    root = tmp_path_factory.mktemp("r2r")
    data = trainlib.tiny_data()
    r2r.export_connectivity(data.houses, root / "connectivity", data.scans)
    files = []
    for split in ("train", "val_seen", "val_unseen", "test"):
        t = data.split(split).tasks
        f = root / f"R2R_{split}.json"
        r2r.write_tasks(f, t.episodes, data.scans, t.instructions, include_goal=split != "test")
        files.append(f)
    r2r.write_features_tsv(root / "feats.tsv", data.features.astype(np.float32), data.scans)
    return root, files, data


def test_from_r2r_matches_the_synthetic_source(exported):
    root, files, syn = exported
    real = data_lib.from_r2r(root / "connectivity", files, root / "feats.tsv", report=False)
    assert real.source == "r2r" and sorted(real.splits) == sorted(syn.splits)
    assert real.vocab == tok_lib.build_vocab(syn.split("train").tasks.instructions)
    for split in ("train", "val_unseen"):
        a, b = real.split(split), syn.split(split)
        assert a.instr_ids == b.instr_ids
        np.testing.assert_array_equal(a.episodes.path, b.episodes.path[:, : a.episodes.path.shape[1]])
        assert (a.tokens > 0).sum() == (b.tokens > 0).sum()
    vm = np.asarray(syn.houses.vp_mask)
    np.testing.assert_array_equal(real.features[vm], syn.features[vm])
    assert (real.room_label == -1).all()  # real scans carry no room labels
    test = real.split("test")
    assert not test.goal_known.any()
    arr = real.arrays("test")
    np.testing.assert_array_equal(np.asarray(arr.episodes.goal), test.episodes.start)  # gathers stay in range
    no_feats = data_lib.from_r2r(root / "connectivity", files, report=False)
    assert no_feats.features is None
    with pytest.raises(ValueError, match="train split"):
        data_lib.from_r2r(root / "connectivity", files[1:], report=False)


@pytest.mark.parametrize("with_tsv", [True, False], ids=["features_tsv", "angle_only"])
def test_real_r2r_mode_trains_one_step(exported, with_tsv, tmp_path):
    root, files, _ = exported
    ov = [f"r2r_connectivity={root / 'connectivity'}", "r2r_tasks=" + ",".join(str(f) for f in files[:3])]
    if with_tsv:
        ov.append(f"r2r_features={root / 'feats.tsv'}")
    cfg = configs.get_config("smna_room_ht_tiny", ov)
    data = T.build_data(cfg)
    ckpt_lib.save_run_files(tmp_path, cfg, data.vocab)  # config.json says which data the run used
    saved = json.loads((tmp_path / "config.json").read_text())
    assert saved["dataset"] == "real_r2r" and saved["r2r_connectivity"] == str(root / "connectivity")
    assert (data.features is not None) == with_tsv
    fns, agent_cfg = T.make_agent(cfg, data)
    tables, arrays = data.world(), data.arrays("train")
    state = T.init_train_state(cfg, data, fns, tables, arrays, agent_cfg)
    chex.clear_trace_counter()
    state, m = T.make_train_step(cfg, data, fns, agent_cfg, max_traces=1)(state, tables, arrays)
    m = jax.device_get(m)
    assert int(state.bad_step[0]) == -1 and np.isfinite(m["loss"]).all()
    assert m["room"][0] == 0.0  # no room labels on real scans: the room loss has nothing to score
    # a low-level agent without visual features is refused, naming the setting
    with pytest.raises(configs.ConfigError, match="low-level"):
        configs.get_config("cma_tiny", ov[:2])
