"""Graph environment: pure reset/step, teachers reach the goal, finished agents freeze, one compile."""

import functools
import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vlnjax.env.graph_nav import nav
from vlnjax.env.world import dataset


@pytest.fixture(scope="module")
def data():
    ds = dataset.build("tiny", cache=False)
    return jax.tree.map(jnp.asarray, ds.houses), jax.tree.map(jnp.asarray, ds.split("train")), ds


def teacher_policy(houses, cfg):
    def policy(ps, st, key):
        return nav.teacher_action(houses, st, cfg), ps
    return policy


@pytest.mark.parametrize("space,steps", [("panoramic", 10), ("lowlevel", 60)])
def test_teacher_follows_the_reference_path(data, space, steps):
    houses, ep, _ = data
    cfg = nav.EnvConfig(action_space=space, max_steps=steps)
    run = jax.jit(lambda s, k: nav.rollout(houses, s, teacher_policy(houses, cfg), (), k, cfg))
    final, traj, tlen = run(nav.reset(houses, ep), jax.random.PRNGKey(0))
    assert bool(final.stopped.all()) and bool((final.node == ep.goal).all())
    traj, tlen = np.asarray(traj), np.asarray(tlen)
    for i in range(ep.size):
        nodes = traj[i, : tlen[i]]
        dedup = [nodes[0]] + [b for a, b in zip(nodes[:-1], nodes[1:]) if b != a]
        np.testing.assert_array_equal(dedup, np.asarray(ep.path[i, : ep.path_len[i]]))
    if space == "panoramic":
        np.testing.assert_array_equal(tlen, np.asarray(ep.path_len))  # no heading-only entries


def test_rollout_compiles_once_and_is_vmappable(data):
    houses, ep, _ = data
    cfg = nav.EnvConfig(max_steps=6)

    def policy(ps, st, k):
        mask = nav.action_mask(houses, st, cfg)
        return jax.random.categorical(k, jnp.where(mask, 0.0, -jnp.inf)).astype(jnp.int32), ps

    def roll(ep_batch, key):
        return nav.rollout(houses, nav.reset(houses, ep_batch), policy, (), key, cfg)

    run = jax.jit(chex.assert_max_traces(roll, n=1))
    sub = lambda i: jax.tree.map(lambda x: x[i * 8:(i + 1) * 8], ep)
    for i in range(3):  # new data, same shapes: no retrace
        final, traj, tlen = run(sub(i), jax.random.PRNGKey(i))
    chex.assert_shape(traj, (8, cfg.max_steps + 1))
    chex.assert_type(traj, jnp.int32)
    # vmap over seeds equals separate calls; same key gives the same rollout (deterministic)
    keys = jax.random.split(jax.random.PRNGKey(5), 3)
    many = jax.jit(jax.vmap(roll, in_axes=(None, 0)))(sub(0), keys)[1]
    for j in range(3):
        np.testing.assert_array_equal(np.asarray(many[j]), np.asarray(jax.jit(roll)(sub(0), keys[j])[1]))


def test_random_walk_moves_only_along_edges_and_freezes_when_done(data):
    houses, ep, ds = data
    cfg = nav.EnvConfig(max_steps=12)
    st = nav.reset(houses, ep)
    key = jax.random.PRNGKey(1)
    step = jax.jit(functools.partial(nav.step, houses, cfg=cfg))
    nbr, nmask = np.asarray(houses.nbr), np.asarray(houses.nbr_mask)
    for t in range(14):
        key, k = jax.random.split(key)
        mask = nav.action_mask(houses, st, cfg)
        a = jax.random.categorical(k, jnp.where(mask, 0.0, -jnp.inf)).astype(jnp.int32)
        new = step(st, a)
        for i in range(ep.size):
            if bool(st.done[i]):  # frozen
                assert int(new.node[i]) == int(st.node[i]) and int(new.t[i]) == int(st.t[i])
            elif int(a[i]) < houses.max_neighbours:
                h, n = int(st.house[i]), int(st.node[i])
                assert int(new.node[i]) == nbr[h, n, int(a[i])] and nmask[h, n, int(a[i])]
                # heading is the direction of travel, pose follows the node
                p0, p1 = ds.houses.vp_pos[h, n], ds.houses.vp_pos[h, int(new.node[i])]
                hd = math.atan2(p1[0] - p0[0], p1[1] - p0[1]) % (2 * math.pi)
                assert abs(math.remainder(float(new.heading[i]) - hd, 2 * math.pi)) < 1e-4
                np.testing.assert_allclose([float(new.x[i]), float(new.y[i])], p1[:2], atol=1e-5)
            else:
                assert bool(new.stopped[i]) and int(new.node[i]) == int(st.node[i])
        st = new
    assert bool(st.done.all()) and int(st.t.max()) <= cfg.max_steps


def test_lowlevel_turns_and_forward(data):
    houses, ep, ds = data
    cfg = nav.EnvConfig(action_space="lowlevel", max_steps=20)
    st = nav.reset(houses, jax.tree.map(lambda x: x[:4], ep))
    h0 = np.asarray(st.heading)
    st = nav.step(houses, st, jnp.full(4, nav.RIGHT), cfg)
    np.testing.assert_allclose(np.asarray(st.heading), (h0 + math.pi / 6) % (2 * math.pi), atol=1e-5)
    st = nav.step(houses, st, jnp.full(4, nav.UP), cfg)
    st = nav.step(houses, st, jnp.full(4, nav.UP), cfg)  # clipped at +30 deg
    np.testing.assert_allclose(np.asarray(st.elevation), math.pi / 6, atol=1e-6)
    before = np.asarray(st.node)
    fwd = nav._forward_target(houses, st, cfg)
    st2 = nav.step(houses, st, jnp.full(4, nav.FORWARD), cfg)
    for i in range(4):
        if int(fwd[i]) >= 0:
            assert int(st2.node[i]) == int(houses.nbr[st.house[i], before[i], fwd[i]])
        else:
            assert int(st2.node[i]) == before[i]


def test_observations_shapes_and_view_index(data):
    houses, ep, _ = data
    feats = nav.random_feature_table(jax.random.PRNGKey(0), houses, dim=16)
    st = nav.reset(houses, ep)
    f, a, m = nav.candidates(houses, feats, st)
    chex.assert_shape(f, (ep.size, houses.max_neighbours, 16))
    chex.assert_shape(a, (ep.size, houses.max_neighbours, 128))
    chex.assert_tree_all_finite((f, a))
    pf, pa = nav.panorama(houses, feats, st)
    chex.assert_shape(pf, (ep.size, 36, 16))
    # view index: heading 0 level -> 12, heading 90 deg up -> 24 + 3, 330 deg down -> 11
    vi = nav.view_index(jnp.array([0.0, math.pi / 2, math.radians(330)]), jnp.array([0.0, 0.6, -0.5]))
    np.testing.assert_array_equal(np.asarray(vi), [12, 27, 11])
    # the candidate feature is the panorama view containing the neighbour
    hd, el = nav.neighbour_geometry(houses, st.house, st.node)
    vidx = nav.view_index(hd, el)
    np.testing.assert_allclose(np.asarray(f[0, 0]), np.asarray(pf[0, vidx[0, 0]]))
    # angle feature of a neighbour straight ahead is [0, 1, 0, 1]
    af = nav.angle_feature(jnp.array(0.0), jnp.array(0.0))
    np.testing.assert_allclose(np.asarray(af[:4]), [0, 1, 0, 1], atol=1e-6)


def test_bad_config():
    with pytest.raises(ValueError, match="action_space"):
        nav.EnvConfig(action_space="continuous_jump")
    with pytest.raises(ValueError, match="max_steps"):
        nav.EnvConfig(max_steps=0)


def test_matches_the_numpy_reference_environment(data):
    from tests.reference.numpy_env import NumpyNavEnv

    houses, ep, ds = data
    cfg = nav.EnvConfig(max_steps=8)
    feats = nav.random_feature_table(jax.random.PRNGKey(3), houses, dim=8)
    ref = NumpyNavEnv(ds.houses, np.asarray(feats), max_steps=cfg.max_steps)
    e = jax.tree.map(lambda x: x[:12], ep)
    st = nav.reset(houses, e)
    rs = [ref.reset(int(e.house[i]), int(e.start[i]), int(e.goal[i]), float(e.heading[i])) for i in range(12)]
    rng = np.random.default_rng(0)
    step = jax.jit(functools.partial(nav.step, houses, cfg=cfg))
    for t in range(10):
        acts = [int(rng.integers(houses.max_neighbours + 1)) for _ in range(12)]  # invalid slots included
        f, a, _ = nav.candidates(houses, feats, st)
        for i in range(12):
            rf, ra = ref.candidates(rs[i])
            np.testing.assert_allclose(np.asarray(f[i]), rf, rtol=1e-6)
            np.testing.assert_allclose(np.asarray(a[i]), ra, atol=1e-5)
        st = step(st, jnp.array(acts, jnp.int32))
        rs = [ref.step(r, ac) for r, ac in zip(rs, acts)]
        np.testing.assert_array_equal(np.asarray(st.node), [r["node"] for r in rs])
        np.testing.assert_array_equal(np.asarray(st.done), [r["done"] for r in rs])
        np.testing.assert_allclose(np.asarray(st.heading), [r["heading"] for r in rs], atol=1e-5)
