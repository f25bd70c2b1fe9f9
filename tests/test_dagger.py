"""DAgger (forcing="dagger", vlnjax.train.dagger): after k rounds the on-device buffer holds the states the policy
visited in every round, each with the teacher's action there; the aggregate trains through the one rollout."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import trainlib

from vlnjax.agents.policy import FlaxPolicy, ReplayPolicy
from vlnjax.env import api
from vlnjax.env import rollout as rollout_lib
from vlnjax.env.world.types import take
from vlnjax.train import configs
from vlnjax.train import dagger as dagger_lib
from vlnjax.train import train as T

trainlib.enable_compile_cache()
K_ROUNDS, B, CAP = 3, 4, 16


def test_buffer_ring_and_sampling():
    buf = dagger_lib.empty(5, 2)
    a = jnp.arange(6).reshape(2, 3)  # [T=2, B=3]
    buf = dagger_lib.add(buf, jnp.array([7, 8, 9]), a, a + 10, a > 0, 0)
    assert int(buf.fill) == 3 and buf.row.tolist() == [7, 8, 9, 0, 0]
    np.testing.assert_array_equal(buf.actions[:3], a.T)
    buf = dagger_lib.add(buf, jnp.array([1, 2, 3]), a, a, a > 0, 1)  # wraps: overwrites the oldest
    assert int(buf.count) == 6 and int(buf.fill) == 5 and buf.row.tolist() == [3, 8, 9, 1, 2]
    assert buf.round.tolist() == [1, 0, 0, 1, 1]
    idx = dagger_lib.sample(dagger_lib.empty(8, 2).replace(count=jnp.int32(3)), jax.random.PRNGKey(0), 64)
    assert 0 <= int(idx.min()) and int(idx.max()) < 3


@pytest.fixture(scope="module")
def run():
    data = trainlib.tiny_data()
    cfg = configs.get_config("seq2seq_tiny", ["forcing=dagger", f"dagger_capacity={CAP}", "dagger_round=1",
                                              f"batch_size={B}", "dagger_decay=0.5"])
    fns, acfg = T.make_agent(cfg, data)
    world, arrays = data.world(), data.arrays("train")
    state = T.init_train_state(cfg, data, fns, world, arrays, acfg)
    p0 = jax.device_get(state.params)
    step = T.make_train_step(cfg, data, fns, acfg)
    ms = []
    for _ in range(K_ROUNDS):
        state, m = step(state, world, arrays)
        ms.append(jax.device_get(m))
    return dict(data=data, cfg=cfg, fns=fns, acfg=acfg, world=world, arrays=arrays, state=state, p0=p0, ms=ms)


def test_buffer_holds_every_rounds_visited_states_with_teacher_labels(run):
    cfg, state, arrays = run["cfg"], run["state"], run["arrays"]
    buf = jax.tree_util.tree_map(lambda x: np.asarray(x)[0], jax.device_get(state.dagger))
    n = K_ROUNDS * B
    assert int(buf.count) == n and buf.round.tolist() == sum([[r] * B for r in range(K_ROUNDS)], []) + [-1] * (CAP - n)
    # the rows are each iteration's training batch
    key = jax.random.PRNGKey(cfg.seeds[0])
    rows = np.concatenate([np.asarray(T.batch_indices(jax.random.fold_in(key, 1), i, arrays.size, B))
                           for i in range(K_ROUNDS)])
    np.testing.assert_array_equal(buf.row[:n], rows)
    # replaying each stored trajectory visits states whose teacher action is the stored label, and ends as stored
    env = T.make_env(cfg, run["acfg"])
    params = jax.tree_util.tree_map(lambda x: x[0], state.params)
    ep, tok = take(arrays.episodes, jnp.asarray(buf.row[:n])), arrays.tokens[jnp.asarray(buf.row[:n])]
    ro = jax.jit(lambda p, acts: rollout_lib.rollout(env, run["world"], ReplayPolicy(FlaxPolicy(run["fns"])),
                                                     (p, acts), ep, api.Instruction(tok), jax.random.PRNGKey(0)))(
        params, jnp.asarray(buf.actions[:n], jnp.int32))
    live = np.asarray(ro.live).T
    np.testing.assert_array_equal(live, buf.live[:n])
    np.testing.assert_array_equal(np.asarray(ro.action).T[live], buf.actions[:n][live])
    np.testing.assert_array_equal(np.asarray(ro.teacher).T[live], buf.teacher[:n][live])
    # round 0 has beta = 1: those trajectories follow the teacher
    r0 = buf.round[:n] == 0
    np.testing.assert_array_equal(buf.actions[:n][r0][live[r0]], buf.teacher[:n][r0][live[r0]])
    assert [float(m["dagger_beta"][0]) for m in run["ms"]] == [1.0, 0.5, 0.25]
    assert [float(m["dagger_fill"][0]) for m in run["ms"]] == [B, 2 * B, 3 * B]


def test_dagger_trains_on_the_aggregate(run):
    for m in run["ms"]:
        assert all(np.isfinite(v).all() for v in m.values())
        assert m["action"][0] > 0
    changed = jax.tree_util.tree_map(lambda a, b: bool(np.any(np.asarray(a) != b)), run["state"].params, run["p0"])
    assert any(jax.tree_util.tree_leaves(changed))
    assert int(run["state"].step[0]) == K_ROUNDS
