"""The graph environment behind the API: pure reset/step, observations, rewards, the one rollout, one compile."""

import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tests.reference.numpy_env import NumpyNavEnv
from vlnjax.agents.baselines import ShortestPathOracle
from vlnjax.env import api
from vlnjax.env import rollout as rollout_lib
from vlnjax.env.graph_nav import (
    DOWN,
    FORWARD,
    LEFT,
    RIGHT,
    STOP,
    UP,
    GraphNavEnv,
    RewardConfig,
    geometry,
)
from vlnjax.env.world import dataset

NO_TOKENS = api.Instruction(tokens=jnp.zeros((1, 1), jnp.int32))


@pytest.fixture(scope="module")
def data():
    ds = dataset.build("tiny", cache=False)
    houses = jax.tree.map(jnp.asarray, ds.houses)
    h, v = houses.vp_mask.shape
    feats = jax.random.normal(jax.random.PRNGKey(3), (h, v, 36, 8))
    room = jnp.asarray(np.where(np.asarray(ds.houses.vp_mask), np.asarray(ds.houses.vp_room) % 11, -1), jnp.int32)
    world = api.World(houses=houses, features=feats, room_label=room)
    return world, jax.tree.map(jnp.asarray, ds.split("train")), ds


class UniformPolicy:
    """A uniform random valid action (STOP included) from the observation only."""

    privileged = False

    def init(self, params, key, instruction, obs):
        return None, ()

    def act(self, params, ctx, carry, obs, key):
        a = jax.random.categorical(key, jnp.where(obs.action_mask, 0.0, -jnp.inf)).astype(jnp.int32)
        return a, carry, {}

    def commit(self, params, ctx, carry, obs, action):
        return carry


@pytest.mark.parametrize("space,steps", [("panoramic", 10), ("lowlevel", 60)])
def test_oracle_follows_the_reference_path(data, space, steps):
    world, ep, _ = data
    env = GraphNavEnv(action_space=space, max_steps=steps, observe=())
    ro = jax.jit(lambda e, k: rollout_lib.rollout(env, world, ShortestPathOracle(), None, e, NO_TOKENS, k))(
        ep, jax.random.PRNGKey(0))
    assert bool(ro.final.stopped.all()) and bool((ro.final.node == ep.goal).all())
    traj, tlen = np.asarray(ro.traj), np.asarray(ro.traj_len)
    for i in range(ep.size):
        nodes = traj[i, : tlen[i]]
        dedup = [nodes[0]] + [b for a, b in zip(nodes[:-1], nodes[1:]) if b != a]
        np.testing.assert_array_equal(dedup, np.asarray(ep.path[i, : ep.path_len[i]]))
    if space == "panoramic":
        np.testing.assert_array_equal(tlen, np.asarray(ep.path_len))  # no heading-only entries
        # the teacher is the imitation label: it equals the executed (oracle) action on every live step
        live = np.asarray(ro.live)
        np.testing.assert_array_equal(np.asarray(ro.teacher)[live], np.asarray(ro.action)[live])


def test_only_a_privileged_policy_sees_the_teacher(data):
    world, ep, _ = data
    env = GraphNavEnv(max_steps=4, observe=())
    seen = {}

    class Spy(UniformPolicy):
        def act(self, params, ctx, carry, obs, key):
            seen[type(self).privileged] = obs.teacher is not None
            return super().act(params, ctx, carry, obs, key)

    class PrivilegedSpy(Spy):
        privileged = True

    for pol in (Spy(), PrivilegedSpy()):
        rollout_lib.rollout(env, world, pol, None, jax.tree.map(lambda x: x[:4], ep), NO_TOKENS, jax.random.PRNGKey(0))
    assert seen == {False: False, True: True}


def test_rollout_compiles_once_is_vmappable_and_deterministic(data):
    world, ep, _ = data
    env = GraphNavEnv(max_steps=6, observe=api.CANDIDATE_FIELDS)

    def roll(ep_batch, key):
        return rollout_lib.rollout(env, world, UniformPolicy(), None, ep_batch, NO_TOKENS, key).traj

    run = jax.jit(chex.assert_max_traces(roll, n=1))
    sub = lambda i: jax.tree.map(lambda x: x[i * 8:(i + 1) * 8], ep)
    for i in range(3):  # new data, same shapes: no retrace
        traj = run(sub(i), jax.random.PRNGKey(i))
    chex.assert_shape(traj, (8, env.max_steps + 1))
    chex.assert_type(traj, jnp.int32)
    keys = jax.random.split(jax.random.PRNGKey(5), 3)
    many = jax.jit(jax.vmap(roll, in_axes=(None, 0)))(sub(0), keys)
    for j in range(3):
        np.testing.assert_array_equal(np.asarray(many[j]), np.asarray(run(sub(0), keys[j])))
    np.testing.assert_array_equal(np.asarray(run(sub(0), keys[0])), np.asarray(run(sub(0), keys[0])))


def test_steps_move_along_edges_reward_and_freeze(data):
    world, ep, ds = data
    env = GraphNavEnv(max_steps=12, observe=())
    obs, st = env.reset(world, ep)
    key = jax.random.PRNGKey(1)
    step = jax.jit(env.step)
    nbr, nmask = np.asarray(world.houses.nbr), np.asarray(world.houses.nbr_mask)
    dist = np.asarray(world.houses.dist)
    k_max = world.houses.max_neighbours
    for t in range(14):
        key, k = jax.random.split(key)
        a = jax.random.categorical(k, jnp.where(obs.action_mask, 0.0, -jnp.inf)).astype(jnp.int32)
        obs, new, reward, done, _ = step(world, st, a)
        for i in range(ep.size):
            h, n = int(st.house[i]), int(st.node[i])
            g = int(st.goal[i])
            if bool(st.done[i]):  # frozen, no reward
                assert int(new.node[i]) == n and int(new.t[i]) == int(st.t[i]) and float(reward[i]) == 0.0
            elif int(a[i]) < k_max:
                m = int(new.node[i])
                assert m == nbr[h, n, int(a[i])] and nmask[h, n, int(a[i])]
                p0, p1 = ds.houses.vp_pos[h, n], ds.houses.vp_pos[h, m]
                hd = math.atan2(p1[0] - p0[0], p1[1] - p0[1]) % (2 * math.pi)
                assert abs(math.remainder(float(new.heading[i]) - hd, 2 * math.pi)) < 1e-4
                np.testing.assert_allclose([float(new.x[i]), float(new.y[i])], p1[:2], atol=1e-5)
                # reward: metres of geodesic distance to the goal gained
                np.testing.assert_allclose(float(reward[i]), dist[h, n, g] - dist[h, m, g], atol=1e-5)
            else:
                assert bool(new.stopped[i]) and int(new.node[i]) == n
                assert float(reward[i]) == (3.0 if dist[h, n, g] < 3.0 else -3.0)
            assert int(obs.node[i]) == int(new.node[i])
        np.testing.assert_array_equal(np.asarray(done), np.asarray(new.done))
        st = new
    assert bool(st.done.all()) and int(st.t.max()) <= env.max_steps


def test_reward_terms_compose(data):
    world, ep, _ = data
    e = jax.tree.map(lambda x: x[:6], ep)
    full = GraphNavEnv(max_steps=5, observe=())
    sign = GraphNavEnv(max_steps=5, observe=(), reward_cfg=RewardConfig(shaping="sign", terms=("progress",)))
    _, st = full.reset(world, e)
    a = jnp.zeros(6, jnp.int32)  # slot 0 is always a real neighbour
    _, _, r_full, _, _ = full.step(world, st, a)
    _, _, r_sign, _, _ = sign.step(world, st, a)
    np.testing.assert_array_equal(np.asarray(r_sign), np.sign(np.asarray(r_full)))
    with pytest.raises(ValueError, match="terms"):
        RewardConfig(terms=("progress", "curiosity"))


def _forward_slot_numpy(ds, h, n, heading, hfov_deg=75.0):
    """The R2R low-level FORWARD target written out: the neighbour nearest the view centre within hfov / 2."""
    best, best_d = -1, math.inf
    for k in range(ds.houses.nbr.shape[2]):
        if not ds.houses.nbr_mask[h, n, k]:
            continue
        d = ds.houses.vp_pos[h, ds.houses.nbr[h, n, k]] - ds.houses.vp_pos[h, n]
        delta = abs(math.remainder(math.atan2(d[0], d[1]) - heading, 2 * math.pi))
        if delta <= math.radians(hfov_deg) / 2 + 1e-9 and delta < best_d:
            best, best_d = k, delta
    return best


def test_lowlevel_turns_tilts_and_forward(data):
    world, ep, ds = data
    env = GraphNavEnv(action_space="lowlevel", max_steps=20, observe=())
    e = jax.tree.map(lambda x: x[:8], ep)
    obs, st = env.reset(world, e)
    h0 = np.asarray(st.heading)
    _, st, *_ = env.step(world, st, jnp.full(8, RIGHT))
    np.testing.assert_allclose(np.asarray(st.heading), (h0 + math.pi / 6) % (2 * math.pi), atol=1e-5)
    _, st, *_ = env.step(world, st, jnp.full(8, LEFT))
    _, st, *_ = env.step(world, st, jnp.full(8, LEFT))
    np.testing.assert_allclose(np.asarray(st.heading), (h0 - math.pi / 6) % (2 * math.pi), atol=1e-5)
    _, st, *_ = env.step(world, st, jnp.full(8, UP))
    obs, st, *_ = env.step(world, st, jnp.full(8, UP))  # clipped at +30 deg
    np.testing.assert_allclose(np.asarray(st.elevation), math.pi / 6, atol=1e-6)
    before, heading = np.asarray(st.node), np.asarray(st.heading)
    _, st2, *_ = env.step(world, st, jnp.full(8, FORWARD))
    for i in range(8):
        h = int(st.house[i])
        k = _forward_slot_numpy(ds, h, int(before[i]), float(heading[i]))
        assert bool(obs.action_mask[i, FORWARD]) == (k >= 0)  # FORWARD is valid exactly when it moves
        expect = int(ds.houses.nbr[h, before[i], k]) if k >= 0 else int(before[i])
        assert int(st2.node[i]) == expect
    _, st3, *_ = env.step(world, st2, jnp.full(8, DOWN))
    np.testing.assert_allclose(np.asarray(st3.elevation), 0.0, atol=1e-6)
    _, st4, *_ = env.step(world, st3, jnp.full(8, STOP))
    assert bool(st4.stopped.all()) and bool(st4.done.all())


def test_observation_fields_shapes_and_view_index(data):
    world, ep, _ = data
    houses = world.houses
    env = GraphNavEnv(observe=api.CANDIDATE_FIELDS + api.PANORAMA_FIELDS + ("view_feat",))
    obs, st = env.reset(world, ep)
    b, k = ep.size, houses.max_neighbours
    chex.assert_shape([obs.cand_feat, obs.cand_angle, obs.pano_feat, obs.view_feat],
                      [(b, k, 8), (b, k, 128), (b, 36, 8), (b, 8)])
    chex.assert_shape([obs.node, obs.pose, obs.action_mask, obs.cand_node], [(b,), (b, 4), (b, k + 1), (b, k)])
    chex.assert_tree_all_finite((obs.cand_feat, obs.cand_angle, obs.pano_angle))
    assert obs.teacher is None and obs.cand_pixels is None
    np.testing.assert_array_equal(np.asarray(obs.cand_node), np.asarray(houses.nbr[st.house, st.node]))
    # view index: heading 0 level -> 12, heading 90 deg up -> 24 + 3, 330 deg down -> 11
    vi = geometry.view_index(jnp.array([0.0, math.pi / 2, math.radians(330)]), jnp.array([0.0, 0.6, -0.5]))
    np.testing.assert_array_equal(np.asarray(vi), [12, 27, 11])
    # the candidate feature is the panorama view containing the neighbour
    hd, el = geometry.neighbour_geometry(houses, st.house, st.node)
    vidx = geometry.view_index(hd, el)
    np.testing.assert_allclose(np.asarray(obs.cand_feat[0, 0]), np.asarray(obs.pano_feat[0, vidx[0, 0]]))
    af = geometry.angle_feature(jnp.array(0.0), jnp.array(0.0))
    np.testing.assert_allclose(np.asarray(af[:4]), [0, 1, 0, 1], atol=1e-6)
    with pytest.raises(ValueError, match="unknown Observation field"):
        GraphNavEnv(observe=("cand_smell",)).reset(world, ep)


def test_labels_are_progress_and_room(data):
    world, ep, _ = data
    env = GraphNavEnv(observe=())
    _, st = env.reset(world, ep)
    lab = env.labels(world, st)
    at_goal = np.asarray(ep.start == ep.goal)
    np.testing.assert_allclose(np.asarray(lab["progress_target"]), np.where(at_goal, 1.0, 0.0), atol=1e-6)
    np.testing.assert_array_equal(np.asarray(lab["room_target"]), np.asarray(world.room_label[st.house, st.node]))


def test_bad_config():
    with pytest.raises(ValueError, match="action_space"):
        GraphNavEnv(action_space="continuous_jump")
    with pytest.raises(ValueError, match="max_steps"):
        GraphNavEnv(max_steps=0)
    with pytest.raises(ValueError, match="obs_mode"):
        GraphNavEnv(obs_mode="smell")


def test_matches_the_numpy_reference_environment(data):
    world, ep, ds = data
    env = GraphNavEnv(max_steps=8, observe=api.CANDIDATE_FIELDS)
    ref = NumpyNavEnv(ds.houses, np.asarray(world.features), max_steps=env.max_steps)
    e = jax.tree.map(lambda x: x[:12], ep)
    obs, st = env.reset(world, e)
    rs = [ref.reset(int(e.house[i]), int(e.start[i]), int(e.goal[i]), float(e.heading[i])) for i in range(12)]
    rng = np.random.default_rng(0)
    step = jax.jit(env.step)
    k_max = world.houses.max_neighbours
    for t in range(10):
        acts = [int(rng.integers(k_max + 1)) for _ in range(12)]  # invalid slots included
        for i in range(12):
            rf, ra = ref.candidates(rs[i])
            np.testing.assert_allclose(np.asarray(obs.cand_feat[i]), rf, rtol=1e-6)
            np.testing.assert_allclose(np.asarray(obs.cand_angle[i]), ra, atol=1e-5)
        obs, st, *_ = step(world, st, jnp.array(acts, jnp.int32))
        rs = [ref.step(r, ac) for r, ac in zip(rs, acts)]
        np.testing.assert_array_equal(np.asarray(st.node), [r["node"] for r in rs])
        np.testing.assert_array_equal(np.asarray(st.done), [r["done"] for r in rs])
        np.testing.assert_allclose(np.asarray(st.heading), [r["heading"] for r in rs], atol=1e-5)
