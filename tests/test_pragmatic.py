"""Pragmatic inference (vlnjax.train.pragmatic): reranking beam-search routes with the neural speaker.

A hand-built pool on a 4-node graph, where the speaker's score changes the chosen route at a hand-computed lambda;
then the tiny follower and the tiny speaker (random initialisation) on the tiny dataset: the candidates' speaker
scores are the speaker's log-probabilities of the instruction on each route, lambda = 0 keeps the beam's choice,
lambda = 1 picks other routes, and the registered ``pragmatic`` decoder agrees with the host-side reranking.
"""

from __future__ import annotations

import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import trainlib
from conftest import make_graph_houses

from vlnjax.env import api
from vlnjax.env.world.types import to_device
from vlnjax.train import checkpoint as ckpt_lib
from vlnjax.train import configs
from vlnjax.train import decode as decode_lib
from vlnjax.train import neural_speaker as NS
from vlnjax.train import pragmatic as P
from vlnjax.train import train as T

trainlib.enable_compile_cache()

W = 3
B = 8


def test_rerank_hand_computed():
    # 0 -(2 m)- 1 -(2 m)- 2, and 0 -(3 m)- 3
    houses = make_graph_houses([([[0, 0, 0], [2, 0, 0], [4, 0, 0], [0, 3, 0]], [[0, 1], [1, 2], [0, 3]])])
    world = api.World(houses=to_device(houses), features=jnp.zeros((1, 4, 36, 1)), room_label=jnp.zeros((1, 4), int))
    episodes = types.SimpleNamespace(house=np.zeros(1, np.int32))  # rerank reads only the house
    cands = dict(traj=np.array([[[[0, 1, 2, 2], [0, 3, 3, 3], [0, 0, 0, 0]]]]), traj_len=np.array([[[3, 2, 1]]]),
                 follower=np.array([[[-1.0, -2.0, 0.0]]]), speaker=np.array([[[-5.0, -1.0, 10.0]]]),
                 valid=np.array([[[True, True, False]]]), explored=np.array([[10.0]]), pos=np.array([[2]]))
    # route A = 0-1-2 scores -1 - 4 lam, route B = 0-3 scores -2 + lam: A up to lam = 0.2, then B; the invalid third
    # slot is never chosen. TL_explored: the search's 10 m + the walk from where it ended (node 2) to the route's end
    for lam, route, explored in ((0.0, [0, 1, 2, 2], 10.0), (0.1, [0, 1, 2, 2], 10.0), (0.3, [0, 3, 3, 3], 17.0),
                                 (1.0, [0, 3, 3, 3], 17.0)):
        traj, traj_len, expl = P.rerank(cands, lam, world, episodes)
        assert traj[0, 0].tolist() == route and traj_len[0, 0] == (3 if route[1] == 1 else 2)
        assert expl[0, 0] == pytest.approx(explored)
    idx = P.rerank_index(jnp.asarray(cands["speaker"][0]), jnp.asarray(cands["follower"][0]),
                         jnp.asarray(cands["valid"][0]), 0.3)
    assert idx.tolist() == [1]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    # features=none (angle features only): the speaker run reloaded by the decoder rebuilds the same data
    fcfg = configs.get_config("follower_tiny", ["features=none"])
    data = T.build_data(fcfg)
    fns, facfg = T.make_agent(fcfg, data)
    world = T.make_world(fcfg, data, facfg)
    fstate = T.init_train_state(fcfg, data, fns, world, data.arrays("train"), facfg)
    policy, env = T.policy_and_env(fcfg, fns, facfg)
    # a neural speaker "run" on disk (its initial state checkpointed), for the registered decoder to load
    scfg = configs.get_config("speaker_tiny", ["features=none"])
    sfns, sacfg = T.make_agent(scfg, data)
    sstate = T.init_train_state(scfg, data, sfns, T.make_world(scfg, data, sacfg), data.arrays("train"), sacfg)
    run = tmp_path_factory.mktemp("speaker_run")
    ckpt_lib.save_run_files(run, scfg, data.vocab)
    ck = ckpt_lib.Checkpoints(run)
    ck.save("latest", sstate, {"iteration": 0})
    ck.close()
    arrays = data.arrays("val_unseen")
    ep = jax.tree_util.tree_map(lambda x: x[:B], arrays.episodes)
    ins = api.Instruction(tokens=arrays.tokens[:B, :48])
    return dict(data=data, world=world, policy=policy, env=env, fparams=fstate.params, smodel=sfns.model,
                sparams=jax.tree_util.tree_map(lambda x: x[0], sstate.params), run=run, ep=ep, ins=ins)


def test_the_speaker_changes_the_chosen_route(tiny):
    t = tiny
    fn = P.make_candidates_fn(t["policy"], t["env"], t["smodel"], beam_width=W)
    pool, sp = fn(t["fparams"], t["sparams"], t["world"], t["ep"], t["ins"], jax.random.PRNGKey(0)[None])
    pool0 = jax.tree_util.tree_map(lambda x: x[0], pool)
    valid = np.asarray(pool0.valid)
    assert valid[:, 0].all()
    # the speaker scores: log P_S(instruction | route) of each route, walked on its own
    senv = P.speaker_env(t["env"], t["smodel"])
    routes, lens = pool0.traj.reshape(B * W, -1), pool0.traj_len.reshape(B * W)
    rep = lambda x: jnp.repeat(x, W, axis=0)  # noqa: E731
    own = jax.jit(lambda: NS.token_logprobs(t["smodel"], t["sparams"], NS.walk(
        senv, t["world"], jax.tree_util.tree_map(rep, t["ep"]), routes, lens)[0], rep(t["ins"].tokens)).sum(-1))()
    np.testing.assert_allclose(np.asarray(sp[0])[valid], np.asarray(own).reshape(B, W)[valid], rtol=1e-4, atol=1e-3)
    cands = jax.device_get(dict(traj=pool.traj, traj_len=pool.traj_len, follower=pool.rank, speaker=sp,
                                valid=pool.valid, explored=pool.explored, pos=pool.pos))
    t0, _, e0 = P.rerank(cands, 0.0, t["world"], t["ep"])
    t1, l1, e1 = P.rerank(cands, 1.0, t["world"], t["ep"])
    best = np.argmax(np.asarray(pool0.rank), 1)  # lambda = 0: the beam's own choice (rank = log-probability)
    np.testing.assert_array_equal(t0[0], np.asarray(pool0.traj)[np.arange(B), best])
    changed = (t0[0] != t1[0]).any(-1)
    assert changed.any(), "the speaker's scores never changed the chosen route"
    assert (e1[0] >= 0).all() and np.isfinite(e0).all()
    # the registered decoder (loads the speaker run) agrees with the host-side reranking
    dec = decode_lib.make_decoder("pragmatic", t["policy"], t["env"], speaker=str(t["run"]), speaker_weight=1.0,
                                  beam_width=W)
    params = jax.tree_util.tree_map(lambda x: x[0], t["fparams"])
    traj, traj_len, extras = jax.jit(dec)(params, t["world"], t["ep"], t["ins"], jax.random.PRNGKey(0))
    np.testing.assert_array_equal(np.asarray(traj), t1[0])
    np.testing.assert_array_equal(np.asarray(traj_len), l1[0])
    np.testing.assert_allclose(np.asarray(extras["TL_explored"]), e1[0], rtol=1e-5)
    with pytest.raises(ValueError, match="not a neural speaker run|speaker="):
        decode_lib.make_decoder("pragmatic", t["policy"], t["env"])
