"""Tests of vlnjax.env.metrics: hand-computed cases, a plain-Python reference, properties, shapes."""

from __future__ import annotations

import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import make_graph_houses
from hypothesis import given, settings
from hypothesis import strategies as st

from vlnjax.env import metrics
from vlnjax.env.constants import SUCCESS_RADIUS
from vlnjax.env.world import graph, types

NAMES = metrics.METRIC_NAMES

# ---------------------------------------------------------------------------------------------
# Plain-Python reference (loops, math.exp; no jax). Unpadded lists; dist is any [V][V] table.
# ---------------------------------------------------------------------------------------------


def py_path_length(dist, nodes):
    return sum(float(dist[a][b]) for a, b in zip(nodes[:-1], nodes[1:]))


def py_collapse(nodes):
    out = [nodes[0]]
    for x in nodes[1:]:
        if x != out[-1]:
            out.append(x)
    return out


def py_dtw(dist, pred, ref):
    big = math.inf
    dp = [[big] * (len(ref) + 1) for _ in range(len(pred) + 1)]
    dp[0][0] = 0.0
    for i in range(1, len(pred) + 1):
        for j in range(1, len(ref) + 1):
            best = min(dp[i - 1][j], dp[i][j - 1], dp[i - 1][j - 1])
            dp[i][j] = float(dist[pred[i - 1]][ref[j - 1]]) + best
    return dp[len(pred)][len(ref)]


def py_metrics(dist, traj, ref, radius=SUCCESS_RADIUS):
    d = lambda a, b: float(dist[a][b])  # noqa: E731
    start, goal = ref[0], ref[-1]
    tl = py_path_length(dist, traj)
    ne = d(traj[-1], goal)
    oracle = min(d(p, goal) for p in traj)
    sr = 1.0 if ne < radius else 0.0
    osr = 1.0 if oracle < radius else 0.0
    shortest = d(start, goal)
    spl = sr * shortest / max(tl, shortest, 0.01)
    pred = py_collapse(traj)
    ndtw = math.exp(-py_dtw(dist, pred, ref) / (len(ref) * radius))
    pc = sum(math.exp(-min(d(r, p) for p in pred) / radius) for r in ref) / len(ref)
    epl = pc * py_path_length(dist, ref)
    pl_p = py_path_length(dist, pred)
    denom = epl + abs(epl - pl_p)
    ls = 1.0 if denom == 0 else epl / denom
    return dict(TL=tl, NE=ne, SR=sr, OSR=osr, SPL=spl, oracle_error=oracle, steps=float(len(traj) - 1),
                nDTW=ndtw, SDTW=sr * ndtw, CLS=pc * ls)


def pad(seq, size, fill):
    seq = list(seq)
    assert len(seq) <= size
    return np.array(seq + [fill] * (size - len(seq)), np.int32)


def assert_close(got, want, rtol=1e-4, atol=2e-5, msg=""):
    for k in NAMES:
        np.testing.assert_allclose(np.asarray(got[k], np.float64), want[k], rtol=rtol, atol=atol, err_msg=f"{k} {msg}")


# ---------------------------------------------------------------------------------------------
# 1. Hand-computed cases on a tiny explicit graph.
#
#   5 (4,2)                 6 (8,3)
#   |                       |
#   0 ---- 1 ---- 2 ---- 3 ---- 4      nodes 0..4 at x = 0,2,4,6,8 (y = 0), z = 1.5 everywhere
#   (edge lengths: 2 m along the line, 2 m for 2-5, exactly 3 m for 4-6)
#   geodesics: d(i, j) = 2|i-j| on the line, d(5, k) = 2 + 2|k-2|, d(6, k) = 3 + 2|4-k|.
# ---------------------------------------------------------------------------------------------

LINE_POS = np.array([[0, 0, 1.5], [2, 0, 1.5], [4, 0, 1.5], [6, 0, 1.5], [8, 0, 1.5], [4, 2, 1.5], [8, 3, 1.5]],
                    np.float32)
LINE_EDGES = np.array([[0, 1], [1, 2], [2, 3], [3, 4], [2, 5], [4, 6]])
T_HAND, L_HAND = 12, 6

# Each case: (ref, traj, radius, expected).
HAND_CASES = {
    # Detour into the branch, stop one node short. TL = 5 edges * 2 = 10; NE = d(3,4) = 2 < 3 -> SR = 1;
    # oracle = min(8,6,4,6,4,2) = 2; SPL = 8 / max(10, 8) = 0.8.
    # DTW(P=[0,1,2,5,2,3], R=[0..4]) by the table: rows D[1]=[0,2,6,12,20], D[2]=[2,0,2,6,12],
    # D[3]=[6,2,0,2,6], D[4]=[12,6,2,4,8], D[5]=[16,8,2,4,8], D[6]=[22,12,4,2,4] -> DTW = 4,
    # nDTW = exp(-4 / (5 * 3)) = 0.765928.
    # CLS: ref nodes 0..3 are on the path (0 m), node 4 is 2 m from node 3: PC = (4 + e^(-2/3)) / 5 = 0.902683;
    # EPL = 8 PC = 7.221467; LS = 7.221467 / (7.221467 + |7.221467 - 10|) = 0.722147; CLS = 0.651870.
    "detour_success": ([0, 1, 2, 3, 4], [0, 1, 2, 5, 2, 3], 3.0,
                       dict(TL=10, NE=2, SR=1, OSR=1, SPL=0.8, oracle_error=2, steps=5,
                            nDTW=0.7659283, SDTW=0.7659283, CLS=0.6518699)),
    # Same path with heading-only moves (repeats): steps counts them (8); nDTW/CLS use the collapsed path,
    # so they equal the case above (uncollapsed DTW would be 6 -> nDTW 0.670).
    "detour_with_repeats": ([0, 1, 2, 3, 4], [0, 0, 1, 2, 5, 5, 2, 3, 3], 3.0,
                            dict(TL=10, NE=2, SR=1, OSR=1, SPL=0.8, oracle_error=2, steps=8,
                                 nDTW=0.7659283, SDTW=0.7659283, CLS=0.6518699)),
    # Detour case with success_radius = 2.5 (radius enters SR, nDTW and PC): NE = 2 < 2.5 -> SR = 1, SPL = 0.8;
    # nDTW = exp(-4 / (5 * 2.5)) = 0.726149; PC = (4 + e^(-2/2.5)) / 5 = 0.889866, EPL = 7.118926,
    # LS = 7.118926 / 10 = 0.711893, CLS = 0.633489.
    "detour_radius_2.5": ([0, 1, 2, 3, 4], [0, 1, 2, 5, 2, 3], 2.5,
                          dict(TL=10, NE=2, SR=1, OSR=1, SPL=0.8, oracle_error=2, steps=5,
                               nDTW=0.7261490, SDTW=0.7261490, CLS=0.6334889)),
    # Stop in the branch. TL = 6; NE = d(5,4) = 6 -> SR = 0; oracle = min(8,6,4,6) = 4 -> OSR = 0.
    # DTW: rows 1-4 as above -> D[4][5] = 8, nDTW = exp(-8/15) = 0.586646.
    # PC = (3 + e^(-2/3) + e^(-4/3)) / 5 = 0.755403 (node 3 is 2 m from 2, node 4 is 4 m from 2);
    # EPL = 6.043223; LS = 6.043223 / (6.043223 + 0.043223) = 0.992899; CLS = 0.750038.
    "stop_in_branch": ([0, 1, 2, 3, 4], [0, 1, 2, 5], 3.0,
                       dict(TL=6, NE=6, SR=0, OSR=0, SPL=0, oracle_error=4, steps=3,
                            nDTW=0.5866462, SDTW=0, CLS=0.7500384)),
    # Goal in the branch, agent goes straight on: NE = d(3,5) = 4 (fail) but passes node 2 at 2 m (OSR = 1).
    # DTW(P=[0,1,2,3], R=[0,1,2,5]) = 4 (D[4] = [12,6,2,4]); nDTW = exp(-4/12) = 0.716531.
    # PC = (3 + e^(-2/3)) / 4 = 0.878355; PL(P) = PL(R) = 6 so LS = PC; CLS = PC^2 = 0.771506.
    "wrong_turn_oracle": ([0, 1, 2, 5], [0, 1, 2, 3], 3.0,
                          dict(TL=6, NE=4, SR=0, OSR=1, SPL=0, oracle_error=2, steps=3,
                               nDTW=0.7165313, SDTW=0, CLS=0.7715062)),
    # Overshoot onto node 6, exactly 3.0 m from the goal: strict threshold -> SR = 0 (OSR = 1, passed the goal).
    # TL = 8 + 3 = 11. DTW = 3 (only the last point costs, d(6,4) = 3); nDTW = exp(-3/15) = 0.818731.
    # PC = 1; EPL = 8; LS = 8 / (8 + 3) = 0.727273 = CLS.
    "overshoot_exactly_3m": ([0, 1, 2, 3, 4], [0, 1, 2, 3, 4, 6], 3.0,
                             dict(TL=11, NE=3, SR=0, OSR=1, SPL=0, oracle_error=0, steps=5,
                                  nDTW=0.8187308, SDTW=0, CLS=0.7272727)),
    # Same with success_radius = 3.5: SR = 1, SPL = 8/11 = 0.727273, nDTW = exp(-3/17.5) = 0.842460.
    "overshoot_radius_3.5": ([0, 1, 2, 3, 4], [0, 1, 2, 3, 4, 6], 3.5,
                             dict(TL=11, NE=3, SR=1, OSR=1, SPL=0.7272727, oracle_error=0, steps=5,
                                  nDTW=0.8424604, SDTW=0.8424604, CLS=0.7272727)),
    # Start == goal, never moves: l = 0 so SPL = 1 * 0 / max(0, 0, 0.01) = 0 (official formula);
    # DTW = 0 -> nDTW = 1; PC = 1, EPL = 0 = PL(P): 0/0 guard -> LS = 1, CLS = 1.
    "start_is_goal_stay": ([2], [2], 3.0,
                           dict(TL=0, NE=0, SR=1, OSR=1, SPL=0, oracle_error=0, steps=0,
                                nDTW=1, SDTW=1, CLS=1)),
    # Start == goal, wanders 2 -> 5 -> 2: TL = 4; DTW = 0 + 2 + 0 -> nDTW = exp(-2/3) = 0.513417;
    # PC = 1, EPL = 0, PL(P) = 4 -> LS = 0 -> CLS = 0.
    "start_is_goal_wander": ([2], [2, 5, 2], 3.0,
                             dict(TL=4, NE=0, SR=1, OSR=1, SPL=0, oracle_error=0, steps=2,
                                  nDTW=0.5134171, SDTW=0.5134171, CLS=0)),
}


@pytest.fixture(scope="module")
def line_dist():
    houses = make_graph_houses([(LINE_POS, LINE_EDGES)])
    return houses.dist[0]


def test_line_graph_distances(line_dist):
    # The hand numbers rely on these geodesics.
    assert line_dist[0, 4] == 8 and line_dist[5, 4] == 6 and line_dist[6, 4] == 3 and line_dist[5, 6] == 9


_hand_jit = jax.jit(metrics.episode_metrics)


@pytest.mark.parametrize("name", list(HAND_CASES))
def test_hand_cases(line_dist, name):
    ref, traj, radius, want = HAND_CASES[name]
    got = _hand_jit(line_dist, pad(traj, T_HAND, -7), len(traj), pad(ref, L_HAND, 99), len(ref), radius)
    assert set(got) == set(NAMES)
    assert_close(got, {k: float(v) for k, v in want.items()}, rtol=1e-5, atol=1e-6, msg=name)
    # The Python reference agrees with the hand numbers too (so it can be trusted on random cases).
    assert_close(py_metrics(line_dist, traj, ref, radius), {k: float(v) for k, v in want.items()},
                 rtol=1e-5, atol=1e-6, msg=f"python reference {name}")


def test_padding_is_ignored(line_dist):
    ref, traj, radius, want = HAND_CASES["detour_success"]
    base = _hand_jit(line_dist, pad(traj, 8, 0), len(traj), pad(ref, 5, 0), len(ref))
    for t_fill, r_fill, t_size, l_size in [(-1, -1, 8, 5), (1000, 4, 20, 9), (5, 6, 30, 12)]:
        got = _hand_jit(line_dist, pad(traj, t_size, t_fill), len(traj), pad(ref, l_size, r_fill), len(ref), radius)
        for k in NAMES:
            np.testing.assert_allclose(got[k], base[k], rtol=1e-6, err_msg=k)


def test_collapse_repeats_hand():
    traj = jnp.array([3, 3, 1, 1, 1, 4, 3, 3, 9, 9, 2], jnp.int32)
    out, n = metrics.collapse_repeats(traj, 8)  # entries 8.. are padding
    assert int(n) == 4
    np.testing.assert_array_equal(out, [3, 1, 4, 3, 3, 3, 3, 3, 3, 3, 3])  # padded with the last kept node
    out, n = metrics.collapse_repeats(traj, 1)
    assert int(n) == 1 and np.all(np.asarray(out) == 3)
    out, n = metrics.collapse_repeats(traj, 11)
    np.testing.assert_array_equal(out[:6], [3, 1, 4, 3, 9, 2])
    assert int(n) == 6


# ---------------------------------------------------------------------------------------------
# 2. Random graphs and padded trajectories against the Python reference.
# ---------------------------------------------------------------------------------------------

VMAX, T, L = 10, 16, 10


def random_graph(rng, vmax=VMAX):
    """Connected graph: random spanning tree plus extra edges, positions in a 10 m box."""
    n = int(rng.integers(3, vmax + 1))
    pos = np.c_[rng.uniform(0, 10, (n, 2)), 1.5 + rng.uniform(-0.3, 0.3, n)].astype(np.float32)
    edges = [(i, int(rng.integers(0, i))) for i in range(1, n)]
    for _ in range(int(rng.integers(0, n))):
        a, b = rng.choice(n, 2, replace=False)
        edges.append((int(a), int(b)))
    return pos, np.array(edges)


def random_houses(rng, h):
    return make_graph_houses([random_graph(rng) for _ in range(h)], max_nodes=VMAX, max_nbrs=VMAX)


def _neighbours(houses, hi, v):
    return [int(x) for x, m in zip(houses.nbr[hi, v], houses.nbr_mask[hi, v]) if m]


def random_walk(rng, houses, hi, start, length, p_stay):
    nodes = [start]
    while len(nodes) < length:
        if rng.random() < p_stay:
            nodes.append(nodes[-1])
        else:
            nodes.append(int(rng.choice(_neighbours(houses, hi, nodes[-1]))))
    return nodes


def random_reference(rng, houses, hi):
    """Shortest path between two distinct nodes (like R2R) or a repeat-free random walk; 2..L nodes."""
    n = int(houses.vp_mask[hi].sum())
    while True:
        start, goal = (int(x) for x in rng.choice(n, 2, replace=False))
        if rng.random() < 0.6:
            ref = graph.shortest_path(houses.next_hop[hi], start, goal)
        else:
            ref = random_walk(rng, houses, hi, start, int(rng.integers(2, L + 1)), p_stay=0.0)
        if len(ref) <= L:
            return ref


def insert_repeats(rng, nodes, max_len, p=0.3):
    """nodes with random consecutive duplicates (heading-only moves), at most max_len long."""
    out, budget = [], max_len - len(nodes)
    for x in nodes:
        out.append(x)
        while budget > 0 and rng.random() < p:
            out.append(x)
            budget -= 1
    return out


def random_trajectory(rng, houses, hi, ref):
    """Random walk from the start (sometimes elsewhere), or the reference with repeats, cut or extended."""
    u = rng.random()
    start = ref[0] if rng.random() < 0.9 else int(rng.integers(0, houses.vp_mask[hi].sum()))
    if u < 0.3:
        traj = insert_repeats(rng, ref, T)
        cut = int(rng.integers(1, len(traj) + 1))
        traj = traj[:cut] if rng.random() < 0.5 else traj
        if len(traj) < T and rng.random() < 0.5:
            traj = traj + random_walk(rng, houses, hi, traj[-1], int(rng.integers(1, T - len(traj) + 1)), 0.2)[1:]
        return traj
    return random_walk(rng, houses, hi, start, int(rng.integers(1, T + 1)), p_stay=0.25)


def random_batch(seed, h=4, n=64):
    """houses, episodes, traj [n, T], traj_len [n] and the unpadded lists (house, ref, traj)."""
    rng = np.random.default_rng(seed)
    houses = random_houses(rng, h)
    rows = []
    for _ in range(n):
        hi = int(rng.integers(0, h))
        ref = random_reference(rng, houses, hi)
        rows.append((hi, ref, random_trajectory(rng, houses, hi, ref)))
    episodes = make_episodes(houses, rows)
    traj = np.stack([pad(t, T, int(rng.integers(-3, 2 * VMAX))) for _, _, t in rows])
    traj_len = np.array([len(t) for _, _, t in rows], np.int32)
    return houses, episodes, traj, traj_len, rows


def make_episodes(houses, rows):
    n = len(rows)
    path = np.stack([pad(r, L, r[-1]) for _, r, _ in rows])
    house = np.array([h for h, _, _ in rows], np.int32)
    return types.Episodes(
        house=house,
        start=path[:, 0],
        goal=np.array([r[-1] for _, r, _ in rows], np.int32),
        path=path,
        path_len=np.array([len(r) for _, r, _ in rows], np.int32),
        heading=np.zeros(n, np.float32),
        distance=np.array([houses.dist[h, r[0], r[-1]] for h, r, _ in rows], np.float32),
        path_id=np.arange(n, dtype=np.int32),
    )


# Fixed padded shapes (V = VMAX, T, L) so this jit traces exactly once across all examples.
_traced_episode = jax.jit(chex.assert_max_traces(metrics.episode_metrics, n=1))


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_episode_matches_python_reference(seed):
    rng = np.random.default_rng(seed)
    houses = random_houses(rng, 1)
    dist = houses.dist[0]
    for _ in range(4):
        ref = random_reference(rng, houses, 0)
        traj = random_trajectory(rng, houses, 0, ref)
        radius = SUCCESS_RADIUS if rng.random() < 0.5 else float(rng.uniform(1.0, 5.0))
        got = _traced_episode(dist, pad(traj, T, int(rng.integers(-3, 30))), np.int32(len(traj)),
                              pad(ref, L, int(rng.integers(-3, 30))), np.int32(len(ref)), radius)
        want = py_metrics(dist, traj, ref, radius)
        assert_close(got, want, msg=f"traj={traj} ref={ref}")
        # Single look-ups: exact, so the strict threshold is compared on identical numbers.
        assert float(got["SR"]) == want["SR"] and float(got["OSR"]) == want["OSR"]


@settings(max_examples=15, deadline=None)
@given(st.lists(st.integers(0, 4), min_size=1, max_size=T), st.integers(-5, 20))
def test_collapse_matches_python(seq, fill):
    out, n = jax.jit(metrics.collapse_repeats)(pad(seq, T, fill), np.int32(len(seq)))
    want = py_collapse(seq)
    assert int(n) == len(want)
    np.testing.assert_array_equal(out, pad(want, T, want[-1]))


@pytest.fixture(scope="module")
def batch():
    houses, episodes, traj, traj_len, rows = random_batch(seed=1234, h=6, n=300)
    out = metrics.batch_metrics(houses, episodes, traj, traj_len)
    return houses, episodes, traj, traj_len, rows, {k: np.asarray(v) for k, v in out.items()}


def test_batch_matches_python_reference(batch):
    houses, _, _, _, rows, out = batch
    for i, (hi, ref, traj) in enumerate(rows):
        assert_close({k: out[k][i] for k in NAMES}, py_metrics(houses.dist[hi], traj, ref), msg=f"episode {i}")


def test_batch_equals_vmapped_episode_metrics(batch):
    houses, episodes, traj, traj_len, _, out = batch
    d = houses.dist[episodes.house]  # [N, V, V] is fine in a test
    ep = jax.jit(jax.vmap(metrics.episode_metrics))(d, traj, traj_len, episodes.path, episodes.path_len)
    for k in NAMES:
        np.testing.assert_allclose(ep[k], out[k], rtol=1e-6, atol=1e-6, err_msg=k)


# ---------------------------------------------------------------------------------------------
# 3. Properties.
# ---------------------------------------------------------------------------------------------


def test_metric_bounds(batch):
    houses, episodes, _, traj_len, rows, m = batch
    eps = 1e-6
    assert np.all(np.isin(m["SR"], [0.0, 1.0])) and np.all(np.isin(m["OSR"], [0.0, 1.0]))
    assert np.all(m["OSR"] >= m["SR"])
    assert np.all(m["SPL"] >= 0) and np.all(m["SPL"] <= m["SR"] + eps)
    assert np.all(m["nDTW"] > 0) and np.all(m["nDTW"] <= 1)
    assert np.all(m["SDTW"] <= m["nDTW"] + eps)
    np.testing.assert_array_equal(m["SDTW"], m["SR"] * m["nDTW"])
    # Every reference here has >= 2 distinct consecutive nodes, so PL(R) > 0 and CLS > 0.
    assert np.all(m["CLS"] > 0) and np.all(m["CLS"] <= 1 + eps)
    assert np.all(m["NE"] >= m["oracle_error"])
    assert np.all(m["TL"] >= 0)
    np.testing.assert_array_equal(m["steps"], traj_len - 1)
    # Both outcomes occur, so the bounds above are not vacuous.
    assert 0 < m["SR"].mean() < 1 and 0 < m["OSR"].mean() < 1 and m["nDTW"].min() < 0.9


def test_shortest_path_trajectory_is_perfect():
    rng = np.random.default_rng(7)
    houses = random_houses(rng, 4)
    rows = []
    for _ in range(100):
        hi = int(rng.integers(0, 4))
        n = int(houses.vp_mask[hi].sum())
        s, g = (int(x) for x in rng.choice(n, 2, replace=False))
        ref = graph.shortest_path(houses.next_hop[hi], s, g)
        rows.append((hi, ref, insert_repeats(rng, ref, T)))  # heading-only moves along the way
    episodes = make_episodes(houses, rows)
    traj = np.stack([pad(t, T, -1) for _, _, t in rows])
    traj_len = np.array([len(t) for _, _, t in rows], np.int32)
    m = {k: np.asarray(v) for k, v in metrics.batch_metrics(houses, episodes, traj, traj_len).items()}
    np.testing.assert_array_equal(m["SR"], 1.0)
    np.testing.assert_array_equal(m["nDTW"], 1.0)  # DTW is exactly 0 on the diagonal
    np.testing.assert_array_equal(m["CLS"], 1.0)  # PC = 1 and EPL == PL(P) exactly
    np.testing.assert_allclose(m["SPL"], 1.0, rtol=1e-5)
    np.testing.assert_allclose(m["TL"], episodes.distance, rtol=1e-5)
    np.testing.assert_allclose(m["TL"], [py_path_length(houses.dist[h], r) for h, r, _ in rows], rtol=1e-5)
    np.testing.assert_array_equal(m["NE"], 0.0)


def test_repeats_do_not_change_path_metrics():
    houses, episodes, traj, traj_len, rows = random_batch(seed=99, h=4, n=128)
    rng = np.random.default_rng(5)
    rep = [insert_repeats(rng, t, T, p=0.4) if len(t) <= T // 2 else t for _, _, t in rows]
    traj2 = np.stack([pad(t, T, 0) for t in rep])
    len2 = np.array([len(t) for t in rep], np.int32)
    assert np.sum(len2 > traj_len) > 20  # enough episodes actually got repeats
    a = metrics.batch_metrics(houses, episodes, traj, traj_len)
    b = metrics.batch_metrics(houses, episodes, traj2, len2)
    for k in ("nDTW", "CLS", "SDTW", "TL", "NE", "SR", "OSR", "oracle_error", "SPL"):
        np.testing.assert_allclose(b[k], a[k], rtol=1e-6, err_msg=k)
    np.testing.assert_array_equal(b["steps"], len2 - 1)


# ---------------------------------------------------------------------------------------------
# 4. Shapes, dtypes, finiteness, no [N, V, V] intermediate, summarize.
# ---------------------------------------------------------------------------------------------


def test_batch_shapes_dtypes_finite(batch):
    houses, episodes, traj, traj_len, _, _ = batch
    out = metrics.batch_metrics(houses, episodes, traj, traj_len)
    n = episodes.size
    assert tuple(out) == NAMES
    chex.assert_tree_shape_prefix(out, (n,))
    chex.assert_shape(list(out.values()), (n,))
    chex.assert_type(list(out.values()), jnp.float32)
    chex.assert_tree_all_finite(out)
    # Works under an outer jit too (e.g. inside an evaluation step).
    out2 = jax.jit(metrics.batch_metrics)(houses, episodes, traj, traj_len)
    chex.assert_trees_all_close(out, out2)


def test_batch_does_not_materialise_per_episode_dist():
    houses, episodes, traj, traj_len, _ = random_batch(seed=3, h=3, n=7)
    hlo = metrics._batch_metrics.lower(houses.dist, episodes.house, episodes.path, episodes.path_len, traj,
                                       traj_len, jnp.float32(3.0)).as_text()
    assert f"{7}x{VMAX}x{VMAX}x" not in hlo
    # The check is meaningful: gathering dist per episode first does show that shape.
    naive = jax.jit(lambda d, h: jax.vmap(metrics.episode_metrics)(d[h], traj, traj_len, episodes.path,
                                                                    episodes.path_len))
    assert f"{7}x{VMAX}x{VMAX}x" in naive.lower(houses.dist, episodes.house).as_text()


def test_summarize():
    m = {"SR": np.array([1.0, 0.0, 1.0, 1.0]), "TL": np.array([2.0, 4.0, 6.0, 100.0]),
         "SPL": jnp.array([0.5, 0.0, 1.0, 0.0])}
    s = metrics.summarize(m)
    assert s == {"TL": 28.0, "SR": 0.75, "SPL": 0.375, "episodes": 4}
    s = metrics.summarize(m, mask=np.array([True, True, True, False]))
    assert s["episodes"] == 3 and s["SR"] == pytest.approx(2 / 3) and s["TL"] == 4.0 and s["SPL"] == 0.5
    s = metrics.summarize(m, mask=np.zeros(4, bool))
    assert s["episodes"] == 0 and math.isnan(s["SR"])
    assert all(isinstance(v, float) for k, v in s.items() if k != "episodes")
