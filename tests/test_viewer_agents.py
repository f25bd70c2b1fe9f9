"""The viewer's per-step agent outputs come from the one rollout: ``trace.Traced`` / ``PoseRecorder`` add outputs
while the policy's own actions are executed, and what they add is what the model computes (textual attention) or what
the navigator remembers (tier 3's memory graph). Tiny dataset, an untrained Seq2Seq (its outputs are real all the same)."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from vlnjax.env import api
from vlnjax.env import rollout as rollout_lib
from vlnjax.viewer import agents as agents_lib
from vlnjax.viewer import catalog as catalog_lib
from vlnjax.viewer import scene, trace

SPLIT = "val_seen"


@pytest.fixture(scope="module")
def ds():
    return catalog_lib.Catalog(["tiny"]).get("tiny")


def test_traced_rollout_is_the_rollout():
    from tests import trainlib
    from vlnjax.train import configs
    from vlnjax.train import train as train_lib

    data = trainlib.tiny_data()  # 8-dim random features: a small program
    cfg = configs.get_config("seq2seq_tiny")
    fns, agent_cfg = train_lib.make_agent(cfg, data)
    policy, env = train_lib.policy_and_env(cfg, fns, agent_cfg)
    world = train_lib.make_world(cfg, data, agent_cfg)
    arrays = data.arrays(SPLIT)
    b = 4
    ep = jax.tree_util.tree_map(lambda x: x[:b], arrays.episodes)
    ins = api.Instruction(tokens=arrays.tokens[:b])
    shapes = jax.eval_shape(lambda: env.reset(world, ep, None)[0])  # init needs shapes only (no extra compile)
    zeros = jax.tree_util.tree_map(lambda x: np.zeros(x.shape, x.dtype), shapes)
    params = jax.jit(fns.init)(jax.random.PRNGKey(3), ins.tokens, zeros)  # untrained: real outputs, arbitrary actions
    rcfg = rollout_lib.RolloutConfig(mode="policy", labels=True)

    @jax.jit
    def traced_rollout(params, world, ep, ins, key):
        traced = rollout_lib.rollout(trace.PoseRecorder(env), world, trace.Traced(policy), params, ep, ins, key, rcfg)
        obs0, _ = env.reset(world, ep, None)
        ctx, carry = policy.init(params, key, ins, obs0)
        _, first = fns.step(params, carry[0], ctx, obs0, carry[1])  # the model's own step 0
        return traced, first.text_attn

    traced, attn0 = traced_rollout(params, world, ep, ins, jax.random.PRNGKey(0))
    # the executed actions are the policy's own (argmax of its logits: mode "policy"), and the graph followed them
    live = np.asarray(traced.live)
    act = np.asarray(traced.action)
    np.testing.assert_array_equal(act[live], np.asarray(traced.extras["logits"]).argmax(-1)[live])
    nodes = np.asarray(traced.traj["node"])
    hs, k_max = data.houses, data.houses.nbr.shape[2]
    for i in range(b):
        h = int(ep.house[i])
        for t in np.nonzero(live[:, i])[0]:
            want = nodes[i, t] if act[t, i] >= k_max else hs.nbr[h, nodes[i, t], act[t, i]]
            assert nodes[i, t + 1] == want
    attn = np.asarray(traced.extras["text_attn"])  # [T, B, L]
    assert attn.shape == (env.max_steps, b, arrays.tokens.shape[1])
    np.testing.assert_allclose(attn[0], np.asarray(attn0), rtol=1e-5, atol=1e-6)
    mask = np.asarray(arrays.tokens[:b]) > 0
    np.testing.assert_allclose(attn.sum(-1), 1.0, atol=1e-4)  # a distribution over the words
    assert np.all(attn[:, ~mask] == 0)  # ... and none on padding
    # the recorded pose is the state's: position of the recorded viewpoint, heading in [0, 2 pi)
    pose = np.asarray(traced.traj["pose"])
    nodes = np.asarray(traced.traj["node"])
    vp = data.houses.vp_pos[np.asarray(ep.house)[:, None], nodes]
    np.testing.assert_allclose(pose[..., :2], vp[..., :2], atol=1e-5)
    assert np.all((pose[..., 2] >= 0) & (pose[..., 2] < 2 * np.pi)) and not np.asarray(traced.traj["collided"]).any()


def test_tier3_replay_shows_its_plan_and_memory_graph(ds):
    agent = agents_lib.Tier3Agent()
    sp = ds.data.split(SPLIT)
    for row in (0, 7):
        text = ds.texts[SPLIT][row]
        words = len(scene.instruction_words(ds.data.vocab, text))
        r = agent.replay(ds, SPLIT, row, text, words)
        steps = r["steps"]
        assert steps[0]["node"] == int(sp.episodes.start[row])
        nodes = [s["node"] for s in steps]
        assert r["parse"] and r["parse"][-1]["action"] == "stop"
        for t, s in enumerate(steps):
            dec = s.get("decision")
            if dec is None:
                continue
            mem = dec["memory"]
            assert set(mem["visited"]) == set(nodes[: t + 1])  # it remembers exactly where it has stood
            assert not set(f["node"] for f in mem["frontier"]) & set(mem["visited"])  # frontier = seen, not visited
            assert 0 <= dec["subgoal"] < len(r["parse"])
            assert dec["kind"] == "score" and dec["candidates"][-1]["id"] == "STOP"
            if dec["action_name"] != "STOP":
                assert steps[t + 1]["node"] == dec["target"] if t + 1 < len(steps) else True
        last = steps[-1]["metrics"]
        assert set(last) >= {"NE", "SR", "SPL", "nDTW"}
