"""The recurrent cross-modal transformer (``vlnbert``) through the one rollout, the train step and the one evaluator:
one training step of its tiny config compiles once, every forcing mode rolls out and gives a finite loss and
gradient, greedy / beam / progress decoding score a split. (Shapes, masks, padding invariance and gradients of the
module itself: tests/test_models.py's ``vlnbert`` case; bfloat16: tests/test_perf.py.)"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import trainlib

from vlnjax.agents.policy import FlaxPolicy
from vlnjax.env import api
from vlnjax.env import rollout as rollout_lib
from vlnjax.env.world.types import take
from vlnjax.train import configs, losses
from vlnjax.train import train as T

trainlib.enable_compile_cache()


@pytest.fixture(scope="module")
def run():
    data = trainlib.subset(trainlib.tiny_data(), val_seen=8)
    cfg = configs.get_config("vlnbert_tiny", ["model.progress_monitor=true", "seeds=0,1", "batch_size=4"])
    fns, acfg = T.make_agent(cfg, data)
    world, arrays = data.world(), data.arrays("train")
    state = T.init_train_state(cfg, data, fns, world, arrays, acfg)
    chex.clear_trace_counter()
    step = T.make_train_step(cfg, data, fns, acfg, max_traces=1)
    state, m = step(state, world, arrays)
    state, m = step(state, world, arrays)  # a second call: no retrace
    return dict(data=data, cfg=cfg, fns=fns, acfg=acfg, world=world, arrays=arrays, state=state,
                metrics=jax.device_get(m))


def test_train_step_runs_compiles_once_and_is_finite(run):
    m, state = run["metrics"], run["state"]
    assert np.asarray(state.step).tolist() == [2, 2] and np.asarray(state.bad_step).tolist() == [-1, -1]
    for k, v in m.items():
        assert np.isfinite(v).all(), (k, v)
    assert "progress" in m and m["action"].shape == (2,)
    chex.assert_tree_all_finite(jax.device_get(state.params))


def test_every_forcing_mode_rolls_out_with_finite_loss_and_gradient(run):
    fns, cfg, world, arrays = run["fns"], run["cfg"], run["world"], run["arrays"]
    env = T.make_env(cfg, run["acfg"])
    policy = FlaxPolicy(fns, train=True, expose=True)
    params = jax.tree_util.tree_map(lambda x: x[0], run["state"].params)
    ep, tok = take(arrays.episodes, jnp.arange(4)), arrays.tokens[:4]
    k = cfg.agent_config(len(run["data"].vocab), run["data"].max_len)

    @jax.jit
    def all_modes(params, key):
        out = {}
        for mode in rollout_lib.MODES:
            def loss(p):
                ro = rollout_lib.rollout(env, world, policy, p, ep, api.Instruction(tok), key,
                                         rollout_lib.RolloutConfig(mode=mode))
                return losses.action_loss(ro.extras["logits"], ro.teacher, ro.live), ro
            (l, ro), g = jax.value_and_grad(loss, has_aux=True)(params)
            out[mode] = (l, optax_norm(g), ro.extras, ro.action, ro.teacher, ro.live)
        return out

    res = jax.device_get(all_modes(params, jax.random.PRNGKey(3)))
    t, a = env.max_steps, world.houses.max_neighbours + 1
    for mode, (l, gn, ex, action, teacher, live) in res.items():
        assert np.isfinite(l) and np.isfinite(gn) and gn > 0, mode
        chex.assert_shape(ex["logits"], (t, 4, a))
        chex.assert_shape(ex["state"], (t, 4, k.hidden))
        chex.assert_shape(ex["progress"], (t, 4))
        chex.assert_shape(ex["cand_angle"], (t, 4, a - 1, 4))
        assert live[0].all()
    _, _, _, action, teacher, live = res["teacher"]
    np.testing.assert_array_equal(action[live], teacher[live])  # teacher forcing follows the teacher


def optax_norm(tree):
    return jnp.sqrt(sum(jnp.sum(jnp.square(x)) for x in jax.tree_util.tree_leaves(tree)))


@pytest.mark.parametrize("decode,options", [("greedy", {}), ("beam", {"beam_width": 2}), ("progress", {})])
def test_decoding_through_the_one_evaluator(run, decode, options):
    res = T.evaluate_run(run["cfg"], run["data"], run["state"].params, ["val_seen"], decode=decode, fns=run["fns"],
                         agent_cfg=run["acfg"], batch_size=8, **options)["val_seen"]
    assert len(res.per_seed) == 2 and res.traj.shape[:2] == (2, 8)
    for key in ("SR", "SPL", "nDTW", "TL"):
        assert np.isfinite(res.mean[key]), (decode, key)
    if decode == "beam":
        assert (res.extras["TL_explored"] >= res.per_episode["TL"] - 1e-4).all()
