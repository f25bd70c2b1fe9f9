"""TrainConfig: named configs, key=value overrides, clear errors, (de)serialisation, resume checks, CLI errors."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

from vlnjax.train import configs
from vlnjax.train import train as T
from vlnjax.train.configs import ConfigError


def test_every_named_config_is_valid_and_has_a_tiny_variant():
    names = set(configs.CONFIG_NAMES)
    for base in ("seq2seq", "seq2seq_lowlevel", "follower", "follower_rl", "smna", "smna_room_ht", "smna_room_img",
                 "smna_room_img_ht", "cma", "cma_panoramic"):
        assert base in names and base + "_tiny" in names
        c, t = configs.get_config(base), configs.get_config(base + "_tiny")
        assert c.action_space == t.action_space
        assert t.dataset == "tiny" and t.batch_size == 8 and dict(t.model_kwargs)["hidden"] == 32
    assert configs.get_config("smna_room_ht").agent_config().room_head == "ht"
    assert configs.get_config("cma").action_space == "lowlevel" and configs.get_config("cma").max_steps == 40
    d = configs.get_config("smna")
    assert (d.lr, d.batch_size, d.weight_action, d.weight_progress, d.weight_room) == (1e-3, 64, 0.5, 0.5, 0.2)
    assert d.forcing == "mixed" and configs.TrainConfig().lr == 1e-4  # the recipe that learns; the paper's default
    # the benchmarks' reference configs: SMNA, hidden 512, batch 64; r2r for 20,000 iterations
    r, s = configs.get_config("r2r"), configs.get_config("small")
    assert (r.model, r.dataset, r.iterations, r.batch_size, r.agent_config().hidden) == ("smna", "r2r", 20000, 64, 512)
    assert (s.model, s.dataset, s.agent_config().room_head) == ("smna", "small", None)


def test_overrides_top_level_and_nested_model_fields():
    c = configs.get_config("smna", ["model.hidden=128", "batch_size=32", "forcing=mixed", "mixed_ratio=0.25",
                                    "seeds=0,1,2", "rl=true", "lr=3e-4", "model.room_head=img+ht",
                                    "blank_language=yes", "eval_splits=val_unseen", "select_split=val_unseen"])
    assert c.batch_size == 32 and c.forcing == "mixed" and c.mixed_ratio == 0.25 and c.seeds == (0, 1, 2)
    assert c.rl is True and c.lr == 3e-4 and c.blank_language and c.eval_splits == ("val_unseen",)
    a = c.agent_config(vocab_size=50)
    assert a.hidden == 128 and a.room_head == "img+ht" and a.vocab_size == 50
    assert configs.apply_overrides(c, ["model.room_head=none"]).agent_config().room_head is None
    assert math.isinf(configs.get_config("follower", ["lr=inf"]).lr)
    # switching the model keeps compatible model fields
    f = configs.get_config("smna_room_ht", ["model=follower"])
    assert f.model == "follower" and f.agent_config().room_head == "ht"
    c2 = configs.get_config("cma", ["model.cnn_channels=8,16", "model.cnn_strides=2,2"]).agent_config()
    assert c2.cnn_channels == (8, 16) and c2.cnn_strides == (2, 2)


@pytest.mark.parametrize("overrides, match", [
    (["batchsize=3"], r"no field 'batchsize'.*did you mean 'batch_size'"),
    (["model.hiden=3"], r"SMNAConfig \(model 'smna'\) has no field 'hiden'.*did you mean 'hidden'"),
    (["batch_size=big"], r"batch_size=big: expected an integer, got 'big'"),
    (["forcing=teachr"], r"forcing='teachr' is not one of .*did you mean 'teacher'"),
    (["rl=maybe"], r"rl=maybe: expected true/false"),
    (["model=smnaa"], r"not a registered model.*did you mean 'smna'"),
    (["mixed_ratio=1.5"], r"mixed_ratio must be in \[0, 1\]"),
    (["batch_size"], r"expected key=value"),
    (["seeds=1,1"], r"duplicates"),
    (["model.action_space=lowlevel"], r"smna.*action_space"),
    (["model.vocab_size=10"], r"set from the data"),
    (["dataset=huge"], r"dataset='huge' is not a synthetic dataset config"),
    (["r2r_tasks=a.json"], r"need r2r_connectivity"),
    (["decode=beems"], r"decode=.beems. is not one of.*did you mean .beam."),
])
def test_override_errors_name_the_field_and_value(overrides, match):
    with pytest.raises(ConfigError, match=match):  # configs checks its fields; train the dataset / decoder names
        T.check_config(configs.get_config("smna", overrides))


def test_best_checkpoint_split_and_real_r2r_dataset_label(tmp_path):
    c = configs.get_config("smna")
    assert c.select_split == "val_seen" and c.to_dict()["select_split"] == "val_seen"  # model selection off val_unseen
    assert configs.get_config("smna", ["select_split=val_unseen"]).select_split == "val_unseen"  # only when asked
    with pytest.raises(ConfigError, match=r"select_split='val_seen' .* is not one of eval_splits=\['val_unseen'\]"):
        configs.get_config("smna", ["eval_splits=val_unseen"])
    # a real-R2R run is labelled as one, whatever synthetic dataset the named config had
    ov = ["r2r_connectivity=conn", "r2r_tasks=R2R_train.json,R2R_val_seen.json,R2R_val_unseen.json"]
    for name in ("smna", "r2r"):
        r = configs.get_config(name, ov)
        assert r.dataset == configs.REAL_R2R == "real_r2r" and r.to_dict()["dataset"] == "real_r2r"
    p = tmp_path / "config.json"  # a config.json written before the label existed reads the same
    p.write_text(json.dumps(dict(configs.get_config("smna", ov).to_dict(), dataset="small")))
    assert configs.load_config_json(p).dataset == "real_r2r"
    assert configs.get_config("smna").dataset == "small"


def test_incompatible_combinations():
    with pytest.raises(ConfigError, match=r"low-level action space.*features=none"):
        configs.get_config("cma", ["features=none"])
    with pytest.raises(ConfigError, match=r"low-level action space.*real R2R mode without r2r_features"):
        configs.get_config("seq2seq_lowlevel", ["r2r_connectivity=conn", "r2r_tasks=R2R_train.json"])
    with pytest.raises(ConfigError, match="max_steps=5 is too short"):
        configs.get_config("cma", ["max_steps=5"])
    with pytest.raises(ConfigError, match=r"model\.depth_proj.*FollowerConfig|FollowerConfig.*depth_proj"):
        configs.get_config("cma_tiny", ["model=follower"])  # cma_tiny sets depth_proj
    configs.get_config("follower", ["features=none"])  # panoramic without vision: fine (angle-only candidates)
    with pytest.raises(ConfigError, match="unknown config 'smma'.*did you mean 'smna'"):
        configs.get_config("smma")


def test_json_round_trip_and_resume_check(tmp_path):
    c = configs.get_config("smna_room_ht", ["seeds=0,3", "model.hidden=64", "lr=inf"])
    p = tmp_path / "config.json"
    p.write_text(c.to_json())
    back = configs.load_config_json(p)
    assert back == c
    configs.check_resume(back, dataclasses.replace(c, iterations=5, eval_every=7))  # schedule may change
    with pytest.raises(ConfigError, match=r"another config.*model_kwargs.*lr: checkpoint inf vs now 0.001"):
        configs.check_resume(back, configs.apply_overrides(c, ["model.hidden=32", "lr=0.001"]))
    p.write_text('{"batch_size": 8, "bogus": 1}')
    with pytest.raises(ConfigError, match=r"unknown TrainConfig field\(s\) \['bogus'\]"):
        configs.load_config_json(p)


def test_train_cli_reports_config_errors(capsys):
    from experiments import train as train_cli

    assert train_cli.main(["--config", "follower_tiny", "model.hiddden=4"]) == 2
    assert "has no field 'hiddden'" in capsys.readouterr().err
    assert train_cli.main(["--list"]) == 0
    assert "smna_room_ht_tiny" in capsys.readouterr().out


def test_learning_rate_warmup_and_cosine_by_hand():
    assert T.learning_rate(configs.get_config("smna_tiny", ["lr=0.002"])) == 0.002  # constant: a plain float
    s = T.learning_rate(configs.get_config("smna_tiny", ["lr=0.002", "warmup=4", "iterations=14"]))
    assert [float(s(i)) for i in (0, 2, 4, 13)] == pytest.approx([0.0, 0.001, 0.002, 0.002])
    s = T.learning_rate(configs.get_config("smna_tiny", ["lr=0.002", "warmup=4", "iterations=14", "lr_schedule=cosine"]))
    # after the warm-up: lr * (0.1 + 0.9 * (1 + cos(pi * k / 10)) / 2), k = iteration - 4
    assert float(s(9)) == pytest.approx(0.002 * (0.1 + 0.9 * 0.5))
    assert float(s(14)) == pytest.approx(0.0002)
    with pytest.raises(configs.ConfigError, match="lr_schedule"):
        configs.get_config("smna_tiny", ["lr_schedule=linear"])
