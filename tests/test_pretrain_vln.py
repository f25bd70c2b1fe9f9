"""Vision-language pretraining (vlnjax.train.pretrain_vln) at the tiny scale: the pairs and their hard negatives are
walks of the pretraining houses with the benchmark's vocabulary, masking follows BERT's recipe, a run trains,
evaluates and resumes to the same weights as an uninterrupted one, and fine-tuning starts from its weights."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import trainlib

from vlnjax.env.world import pretraining as pre_lib
from vlnjax.train import configs
from vlnjax.train import pretrain_vln as PV
from vlnjax.train import train as T

trainlib.enable_compile_cache()


@pytest.fixture(scope="module")
def data():
    run = PV.apply_overrides(PV.VLNPretrainConfig(), ["tiny=1"])
    return run, PV.build_data(run)


def test_pairs_are_walks_with_hard_negatives(data):
    run, d = data
    nav, p = d.nav, d.train
    assert set(nav.splits) == {"train", "heldout"} and nav.vocab == d.vln.vocab  # the benchmark's word ids
    houses = nav.houses
    k = houses.max_neighbours
    n = p.tokens.shape[0]
    assert p.neg_actions.shape[0] == 3 * n and p.actions.shape == (n, run.train_config().max_steps)
    for i in range(0, n, 5):
        for ep, act in ((jax.tree_util.tree_map(lambda x: x[i], p.episodes), p.actions[i]),
                        *[(jax.tree_util.tree_map(lambda x: x[3 * i + j], p.neg_episodes), p.neg_actions[3 * i + j])
                          for j in range(3)]):
            node = int(ep.start)
            for a in act:  # every action is a real neighbour slot until STOP
                if a == k:
                    break
                assert houses.nbr_mask[ep.house, node, a]
                node = int(houses.nbr[ep.house, node, a])
            assert node == int(ep.goal)
    # the positive is the episode's reference path; "shortened" ends before its goal
    i = 0
    assert int(p.episodes.goal[i]) == int(p.episodes.path[i, p.episodes.path_len[i] - 1])
    assert (p.neg_episodes.goal[1::3] != p.episodes.goal).all()
    # the houses are the pretraining houses, none of the benchmark's
    assert nav.houses.vp_pos.shape[0] == run.train_houses + run.heldout_houses
    assert not set(pre_lib.house_fingerprints(nav.houses)) & set(pre_lib.house_fingerprints(d.vln.houses))


def test_masking_follows_bert():
    tok = jnp.asarray(np.tile(np.r_[np.arange(4, 40), 3, 0, 0], (200, 1)).astype(np.int32))
    inp, sel = jax.device_get(PV.mask_tokens(jax.random.PRNGKey(0), tok, 0.15, 50))
    tok = np.asarray(tok)
    assert not sel[tok < PV.FIRST_WORD].any()  # never <pad> / <eos>
    assert abs(sel.sum() / (tok >= PV.FIRST_WORD).sum() - 0.15) < 0.02
    assert (inp[~sel] == tok[~sel]).all()
    masked = (inp[sel] == PV.MASK_ID).mean()
    kept = (inp[sel] == tok[sel]).mean()
    assert abs(masked - 0.8) < 0.05 and 0.05 < kept < 0.16


def _params(res):
    return jax.device_get(res["state"].params)


def test_runs_evaluates_and_resumes_exactly(data, tmp_path):
    run, d = data
    full = PV.train(run, tmp_path / "full", data=d, progress=False)
    assert full["steps"] == run.steps and len(full["history"]) == run.steps // run.log_every
    for h in full["history"]:
        assert all(np.isfinite(v) for v in h.values())
    r = full["after"][0]
    for v in (r["itm"]["all"], r["mlm"], r["sap"], r["sap_chance"], r["mlm_chance"]):
        assert 0.0 <= v <= 1.0
    cut = PV.train(run, tmp_path / "cut", data=d, progress=False, stop_after=run.log_every)
    assert cut["steps"] == run.log_every
    resumed = PV.train(run, tmp_path / "cut", data=d, progress=False)
    assert resumed["resumed_from"] == run.log_every and resumed["steps"] == run.steps
    jax.tree_util.tree_map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6), _params(resumed),
                           _params(full))
    # fine-tuning: every seed starts from a pretrained seed's agent weights
    tcfg = configs.get_config("vlnbert_tiny", ["seeds=0,1,2", f"init_from={tmp_path / 'full'}"])
    fns, acfg = T.make_agent(tcfg, d.vln)
    template = T.init_train_state(tcfg, d.vln, fns, d.vln.world(), d.vln.arrays("train"), acfg).params
    got = jax.device_get(PV.initial_params(tcfg, d.vln, acfg, template))
    pre = _params(full)["agent"]
    for i in range(3):
        jax.tree_util.tree_map(lambda a, b: np.testing.assert_array_equal(a[i], b[i % run.seeds]), got, pre)
    bad = configs.get_config("vlnbert_tiny", ["model.hidden=16", f"init_from={tmp_path / 'full'}"])
    with pytest.raises(configs.ConfigError, match="hidden"):
        PV.initial_params(bad, d.vln, T.make_agent(bad, d.vln)[1], template)
    with pytest.raises(configs.ConfigError, match="not a pretraining workdir"):
        PV.initial_params(configs.get_config("vlnbert_tiny", [f"init_from={tmp_path}"]), d.vln, acfg, template)
