"""The neural speaker (vlnjax.models.neural_speaker, vlnjax.train.neural_speaker) and corpus BLEU.

Tiny speaker (hidden 32) on the tiny dataset with a random 8-channel feature table (trainlib): walking routes gives
the follower's observations; the training loop (``--config speaker``) makes the loss fall on a fixed batch, evaluates
BLEU and writes its files; jitted greedy / sampled decoding returns valid word ids ending in <eos>.
"""

from __future__ import annotations

import json
import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import trainlib

from vlnjax.env.language import bleu
from vlnjax.env.language import tokenizer as tok_lib
from vlnjax.env.world.types import take
from vlnjax.train import configs
from vlnjax.train import neural_speaker as NS
from vlnjax.train import train as T

trainlib.enable_compile_cache()

CFG = configs.get_config("speaker_tiny", ["lr=1e-2", "iterations=40", "log_every=10", "eval_every=40",
                                          "checkpoint_every=40", "eval_batch_size=16", "model.decode_len=24"])


@pytest.fixture(scope="module")
def setup():
    # 8 train rows = one batch: every iteration trains on the same instructions (a fixed batch)
    data = trainlib.subset(trainlib.tiny_data(), train=8, val_seen=12, val_unseen=12)
    fns, agent_cfg = T.make_agent(CFG, data)
    env, world = T.make_env(CFG, agent_cfg), T.make_world(CFG, data, agent_cfg)
    return dict(data=data, fns=fns, cfg=agent_cfg, env=env, world=world)


@pytest.fixture(scope="module")
def trained(setup, tmp_path_factory):
    workdir = tmp_path_factory.mktemp("speaker")
    out = T.train_and_evaluate(CFG, workdir, data=setup["data"], progress=False)
    return dict(out, workdir=workdir)


def test_walk_gives_the_follower_observations_along_the_route(setup):
    data, env, world = setup["data"], setup["env"], setup["world"]
    ep = jax.tree_util.tree_map(jnp.asarray, take(data.split("val_seen").episodes, np.arange(6)))
    walk = jax.jit(lambda e, nodes: NS.walk(env, world, e, nodes, e.path_len))
    route, valid = walk(ep, ep.path)
    assert bool(valid.all())
    np.testing.assert_array_equal(np.asarray(route.mask.sum(0)), np.asarray(ep.path_len))  # n - 1 moves + STOP
    feats = np.asarray(world.features, np.float32)
    for b in range(6):
        n, h = int(ep.path_len[b]), int(ep.house[b])
        for t in range(n):
            node = int(ep.path[b, t])
            np.testing.assert_array_equal(np.asarray(route.pano_feat[t, b], np.float32), feats[h, node])
            act = np.asarray(route.act_feat[t, b], np.float32)
            if t == n - 1:  # STOP: no action feature
                assert not act.any() and not np.asarray(route.act_angle[t, b]).any()
            else:  # the feature of one of the panorama's views (the one toward the next viewpoint)
                assert np.isclose(feats[h, node], act).all(-1).any()
    # a route that jumps to a non-neighbour is flagged and stops there
    bad = np.asarray(ep.path).copy()
    nbrs = set(np.asarray(data.houses.nbr[int(ep.house[0]), int(bad[0, 0])])[
        np.asarray(data.houses.nbr_mask[int(ep.house[0]), int(bad[0, 0])])].tolist())
    far = next(v for v in range(int(np.asarray(data.houses.vp_mask[int(ep.house[0])]).sum()))
               if v not in nbrs and v != int(bad[0, 0]))
    bad[0, 1] = far
    _, valid = walk(ep, jnp.asarray(bad))
    assert not bool(valid[0]) and bool(valid[1:].all())


def test_training_loop_loss_falls_on_a_fixed_batch_and_evaluates_bleu(setup, trained):
    hist = trained["history"]
    assert [h["iteration"] for h in hist] == [10, 20, 30, 40]
    assert hist[-1]["speaker"] < 0.6 * hist[0]["speaker"], [h["speaker"] for h in hist]
    ev = trained["final_eval"]
    for split in ("val_seen", "val_unseen"):
        m = ev[split].mean
        assert 0.0 <= m["BLEU4"] <= m["BLEU1"] <= 1.0 and m["episodes"] == len(ev[split].texts[0]) > 0
        assert all(isinstance(t, str) and t.strip() for t in ev[split].texts[0])
        # the results file: an R2R task file of the generated instructions, one per path
        got = json.loads((trained["workdir"] / "results" / f"{split}_speaker.json").read_text())
        assert [e["instructions"] for e in got] == [[t] for t in ev[split].texts[0]]
    cfg, _, fns, _, state, meta = T.load_run(trained["workdir"], data=setup["data"])
    assert cfg.model == "speaker" and meta["metric"] == "BLEU4"
    chex.assert_trees_all_close(state.params, trained["state"].params)


def test_jitted_decoding_returns_word_ids_ending_in_eos(setup, trained):
    data, env, world, model = setup["data"], setup["env"], setup["world"], setup["fns"].model
    params = trainlib.first_seed(trained["state"].params)
    v, length = model.cfg.vocab_size, model.cfg.decode_len

    @jax.jit
    @chex.assert_max_traces(n=1)
    def both(e, key):
        route, _ = NS.walk(env, world, e, e.path, e.path_len)
        return (NS.generate(model, params, route, key, sample=False),
                NS.generate(model, params, route, key, sample=True),
                NS.generate(model, params, route, key, sample=True, temperature=1e-4))

    for split in ("val_seen", "val_unseen"):  # two batches, one compile
        ep = jax.tree_util.tree_map(jnp.asarray, take(data.split(split).episodes, np.arange(10)))
        (g, g_lp), (s, s_lp), (c, _) = jax.device_get(both(ep, jax.random.PRNGKey(3)))
        np.testing.assert_array_equal(c, g)  # sampling at temperature -> 0 is the argmax
        for toks, lp in ((g, g_lp), (s, s_lp)):
            assert toks.shape == (10, length) and toks.dtype == np.int32
            assert ((toks >= 0) & (toks < v)).all() and np.isfinite(lp).all() and (lp <= 0).all()
            for row in toks:
                end = int(np.argmax(row == tok_lib.EOS_ID))
                assert row[end] == tok_lib.EOS_ID and end >= 1  # an <eos>, after at least one word
                assert not np.isin(row[:end], NS.NEVER + (tok_lib.EOS_ID,)).any()
                assert (row[end + 1:] == tok_lib.PAD_ID).all()
    # the trained speaker has learned its fixed batch: an instruction is likelier given its own route than given
    # another path's route (what pragmatic inference uses)
    tr = data.split("train")
    rows = np.unique(tr.episode_index[:8], return_index=True)[1]  # one instruction of each path of the batch
    ep = jax.tree_util.tree_map(jnp.asarray, take(tr.episodes, rows))
    toks = jnp.asarray(tr.tokens[rows])
    score = jax.jit(lambda e: NS.token_logprobs(model, params, NS.walk(env, world, e, e.path, e.path_len)[0],
                                                toks).sum(-1))
    own, other = score(ep), score(jax.tree_util.tree_map(lambda x: jnp.roll(x, 1, 0), ep))
    assert len(rows) >= 2 and bool((own > other).all()), (own, other)


def test_corpus_bleu_hand_computed():
    hyp = ["the cat sat on the mat", "walk to the door"]
    refs = [["the cat is on the mat", "there is a cat on the mat"], ["walk to the door", "go to the red door"]]
    b = bleu.text_bleu(hyp, refs)
    # clipped / total n-grams over both segments: 1-grams (5 + 4) / (6 + 4), 2-grams (3 + 3) / (5 + 3),
    # 3-grams (1 + 2) / (4 + 2), 4-grams (0 + 1) / (3 + 1); c = 10 = r (closest reference lengths 6 and 4): BP = 1
    assert b["precisions"] == pytest.approx([9 / 10, 3 / 4, 1 / 2, 1 / 4])
    assert (b["hyp_len"], b["ref_len"], b["brevity_penalty"]) == (10, 10, 1.0)
    assert b["bleu"] == pytest.approx((9 / 10 * 3 / 4 * 1 / 2 * 1 / 4) ** 0.25)
    # the first segment alone has no matching 4-gram: BLEU-4 0 (no smoothing), BLEU-1 = 5/6
    assert bleu.text_bleu(hyp[:1], refs[:1])["bleu"] == 0.0
    assert bleu.text_bleu(hyp[:1], refs[:1], max_n=1)["bleu"] == pytest.approx(5 / 6)
    # brevity: one word against a 4-word reference, BP = exp(1 - 4 / 1); ties go to the shorter reference
    assert bleu.text_bleu(["walk"], [["walk to the door"]], max_n=1)["brevity_penalty"] == pytest.approx(math.exp(-3))
    assert bleu.closest_ref_length(5, [6, 4]) == 4
    scores = NS.text_scores(hyp, refs)
    assert scores["BLEU4"] == pytest.approx(b["bleu"]) and scores["BLEU1"] == pytest.approx(0.9)
    assert scores["words_mean"] == 5.0 and scores["vocabulary"] == 8.0
    with pytest.raises(ValueError, match="2 hypotheses for 1"):
        bleu.corpus_bleu([["a"], ["b"]], [[["a"]]])
