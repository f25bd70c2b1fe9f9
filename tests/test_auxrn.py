"""AuxRN's auxiliary terms (losses.auxrn_losses on the heads of models.auxrn): hand-computed values on tiny cases,
weight 0 = no head and no term, each term's gradient reaches its own head and the agent's state-producing
parameters and nothing else, and a training step with all four composes the loss from them."""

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
from vlnjax.models import auxrn
from vlnjax.train import configs, losses
from vlnjax.train import train as T

trainlib.enable_compile_cache()
ALL = ["weight_retell=0.3", "weight_aux_progress=0.4", "weight_angle=0.5", "weight_match=0.6"]


# ----------------------------------------------------------------------------- hand-computed values


def test_retell_loss_by_hand():
    logits = np.zeros((1, 3, 4), np.float32)
    logits[0, 0] = [0.0, 0.0, np.log(2.0), 0.0]  # p(token 2) = 2 / 5
    tokens = np.array([[2, 3, 0]])  # the third position is padding
    want = (-np.log(2 / 5) - np.log(1 / 4)) / 2
    np.testing.assert_allclose(losses.retell_loss(logits, tokens), want, rtol=1e-6)


def test_progress_target_and_loss_by_hand():
    np.testing.assert_allclose(losses.step_progress_target(3, jnp.array([4, 2])),
                               [[0.25, 0.5], [0.5, 1.0], [0.75, 1.0]])
    logits = jnp.array([[0.0], [np.log(3.0)]])  # sigmoid = 1/2, 3/4
    target = losses.step_progress_target(2, jnp.array([4]))  # 1/4, 1/2
    # BCE = softplus(x) - y x: ln 2 - 0;  ln 4 - ln 3 / 2
    want = (np.log(2.0) + np.log(4.0) - 0.5 * np.log(3.0)) / 2
    np.testing.assert_allclose(losses.aux_progress_loss(logits, target, jnp.ones((2, 1), bool)), want, rtol=1e-6)
    np.testing.assert_allclose(losses.aux_progress_loss(logits, target, jnp.array([[True], [False]])), np.log(2.0),
                               rtol=1e-6)


def test_angle_target_and_loss_by_hand():
    cand = np.zeros((2, 1, 3, 4), np.float32)  # T=2, B=1, K=3
    cand[0, 0, 1] = [0.0, 1.0, 0.0, 1.0]
    cand[1, 0, 2] = [1.0, 0.0, 0.5, 0.5]
    teacher = np.array([[1], [3]])  # a move to slot 1, then STOP (= K)
    target, move = losses.teacher_angle(jnp.asarray(cand), jnp.asarray(teacher))
    np.testing.assert_allclose(target[0, 0], [0.0, 1.0, 0.0, 1.0])
    assert move.tolist() == [[True], [False]]
    pred = np.zeros((2, 1, 4), np.float32)
    # only the move step counts: mean((0 - [0, 1, 0, 1])^2) = 0.5
    np.testing.assert_allclose(losses.angle_loss(pred, target, move), 0.5, rtol=1e-6)


def test_matching_loss_by_hand():
    np.testing.assert_allclose(losses.matching_loss(jnp.zeros(3), jnp.zeros(3)), np.log(2.0), rtol=1e-6)
    want = 0.5 * (np.log1p(np.exp(-2.0)) + np.log1p(np.exp(-1.0)))
    np.testing.assert_allclose(losses.matching_loss(jnp.array([2.0]), jnp.array([-1.0])), want, rtol=1e-6)


# ----------------------------------------------------------------------------- weight 0 = off


def test_weight_zero_means_no_head_no_parameters():
    data = trainlib.tiny_data()
    off = configs.get_config("smna_tiny")
    _, acfg = T.make_agent(off, data)
    assert losses.aux_terms(off) == () and losses.aux_heads(off, acfg) is None
    fns, acfg = T.make_agent(off, data)
    shape = jax.eval_shape(lambda: T.init_train_state(off, data, fns, data.world(), data.arrays("train"), acfg))
    assert shape.aux is None and shape.dagger is None
    for i, term in enumerate(auxrn.TERMS):
        cfg = configs.get_config("smna_tiny", [ALL[i]])
        assert losses.aux_terms(cfg) == (term,)
        assert losses.aux_heads(cfg, acfg).cfg.terms == (term,)


# ----------------------------------------------------------------------------- gradients


@pytest.fixture(scope="module")
def setup():
    data = trainlib.tiny_data()
    cfg = configs.get_config("smna_tiny", ALL + ["forcing=student"])
    fns, acfg = T.make_agent(cfg, data)
    world, arrays = data.world(), data.arrays("train")
    state = T.init_train_state(cfg, data, fns, world, arrays, acfg)
    first = lambda t: jax.tree_util.tree_map(lambda x: x[0], t)  # noqa: E731
    return dict(data=data, cfg=cfg, fns=fns, acfg=acfg, world=world, arrays=arrays, state=state,
                params=first(state.params), aux=first(state.aux))


def _nonzero(tree):
    return {jax.tree_util.keystr(p): bool(np.abs(np.asarray(g)).max() > 0)
            for p, g in jax.tree_util.tree_flatten_with_path(tree)[0]}


def test_each_term_reaches_its_head_and_the_state_only(setup):
    s = setup
    heads = losses.aux_heads(s["cfg"], s["acfg"])
    env = T.make_env(s["cfg"], s["acfg"])
    policy = FlaxPolicy(s["fns"], expose=True)
    ep, tok = take(s["arrays"].episodes, jnp.arange(6)), s["arrays"].tokens[:6]
    rcfg = rollout_lib.RolloutConfig(mode="student")

    def term_loss(name, params, aux):
        ro = rollout_lib.rollout(env, s["world"], policy, params, ep, api.Instruction(tok), jax.random.PRNGKey(1), rcfg)
        text = losses.pooled_words(s["fns"], params, tok)
        return losses.auxrn_losses(heads, aux, ro, tok, ep.path_len, text)[name]

    names = [losses.AUX_TERMS[t][0] for t in auxrn.TERMS]
    grads = jax.device_get(jax.jit(lambda p, a: {n: jax.grad(lambda p, a: term_loss(n, p, a), (0, 1))(p, a)
                                                 for n in names})(s["params"], s["aux"]))
    prefix = {"retell": "r_", "aux_progress": "p_", "angle": "a_", "match": "m_"}
    for name, (g_agent, g_aux) in grads.items():
        chex.assert_tree_all_finite((g_agent, g_aux))
        nz = _nonzero(g_aux)
        mine = {k: v for k, v in nz.items() if k.startswith(f"['{prefix[name]}")}
        others = {k: v for k, v in nz.items() if k not in mine}
        assert mine and all(mine.values()), (name, mine)  # every parameter of its own head learns
        assert not any(others.values()), (name, [k for k, v in others.items() if v])  # no other head's
        agent = _nonzero(g_agent)
        assert agent["['lstm']['hi']['kernel']"] and agent["['encoder']['embed']['embedding']"], name
        # the action query, the progress monitor and the critic do not produce the state: no gradient
        top = lambda k: k.split("']")[0][2:]  # noqa: E731
        assert {"w_a", "w_h", "w_pm", "value_head"} <= {top(k) for k in agent}
        dead = [k for k, v in agent.items() if v and top(k) in ("w_a", "w_h", "w_pm", "value_head")]
        assert not dead, (name, dead)


def test_train_step_composes_the_weighted_terms(setup):
    s = setup
    step = T.make_train_step(s["cfg"], s["data"], s["fns"], s["acfg"])
    state, m = step(s["state"], s["world"], s["arrays"])
    m = jax.device_get(m)
    c = s["cfg"]
    want = (c.weight_action * m["action"] + c.weight_progress * m["progress"] + 0.3 * m["retell"]
            + 0.4 * m["aux_progress"] + 0.5 * m["angle"] + 0.6 * m["match"])
    np.testing.assert_allclose(m["loss"], want, rtol=1e-5)
    assert 0 < m["match"][0] < 3 and 0 < m["retell"][0] < 10
    changed = jax.tree_util.tree_map(lambda a, b: bool(np.any(np.asarray(a) != np.asarray(b))), state.aux, s["aux"])
    assert all(jax.tree_util.tree_leaves(changed))  # the heads are trained with the agent
