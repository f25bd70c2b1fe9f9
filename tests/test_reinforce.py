"""REINFORCE with a moving-average baseline, and the imitation-warm-up-then-RL schedule (issue 12)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import trainlib

from vlnjax.train import configs, losses
from vlnjax.train import train as T

trainlib.enable_compile_cache()


def test_reinforce_loss_by_hand():
    logits = jnp.array([[[0.0, 1.0]], [[2.0, 0.0]]])  # [T=2, B=1, A=2]
    actions = jnp.array([[1], [0]])
    rewards = jnp.array([[1.0], [2.0]])
    mask = jnp.ones((2, 1), bool)
    baseline = jnp.array([1.0, 0.5])
    terms, mean = losses.reinforce_loss(logits, actions, rewards, mask, 0.5, baseline)
    g = np.array([1.0 + 0.5 * 2.0, 2.0])  # discounted returns
    logp = np.array([1.0 - np.log(1 + np.e), 2.0 - np.log(np.e ** 2 + 1)])
    np.testing.assert_allclose(float(terms["rl_policy"]), np.mean(-logp * (g - np.asarray(baseline))), rtol=1e-5)
    np.testing.assert_allclose(np.asarray(mean), g, rtol=1e-6)
    # a step with no live episode keeps the old baseline
    _, mean2 = losses.reinforce_loss(logits, actions, rewards, jnp.array([[True], [False]]), 0.5, baseline)
    np.testing.assert_allclose(np.asarray(mean2), [1.0, 0.5])


def test_warm_up_then_reinforce_moves_the_baseline():
    data = trainlib.subset(trainlib.tiny_data(), train=16)
    cfg = configs.get_config("follower_reinforce_tiny", ["rl_start=2", "seeds=0", "baseline_decay=0.5"])
    assert cfg.rl and cfg.rl_algo == "reinforce" and cfg.forcing == "teacher"
    fns, agent_cfg = T.make_agent(cfg, data)
    world, arrays = T.make_world(cfg, data, agent_cfg), data.arrays("train")
    state = T.init_train_state(cfg, data, fns, world, arrays, agent_cfg)
    step = T.make_train_step(cfg, data, fns, agent_cfg)
    on, base = [], []
    for _ in range(4):
        state, m = step(state, world, arrays)
        on.append(float(m["rl_on"][0]))
        base.append(np.asarray(state.rl_baseline[0]))
        assert np.isfinite(float(m["loss"][0]))
    assert on == [0.0, 0.0, 1.0, 1.0]
    assert np.abs(base[1]).max() == 0.0 and np.abs(base[2]).max() > 0  # moves only once RL is on
    # with decay 1/2 the baseline is halfway between the old one and the batch mean of the returns
    assert not np.allclose(base[2], base[3])
