"""Decoders (vlnjax.train.decode): beam search and progress inference against greedy decoding.

Tiny SMNA (hidden 32) at its random initialisation on the tiny dataset, and a hand-built scripted "model" on a
5-node graph whose progress estimate drops on a dead end. Each jitted decoder compiles once (trainlib's cache);
the room-head accuracy extras are checked by test_room_aux.py.
"""

from __future__ import annotations

import dataclasses
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import trainlib
from conftest import make_graph_houses

from vlnjax.env import api
from vlnjax.env import metrics as metrics_lib
from vlnjax.env.graph_nav import GraphNavEnv
from vlnjax.env.world.types import Episodes, to_device
from vlnjax.train import configs
from vlnjax.train import decode as decode_lib
from vlnjax.train import evaluate as eval_lib
from vlnjax.train import train as T

trainlib.enable_compile_cache()

# features=none: the data experiments.eval rebuilds from this config, so the CLI test reuses the same programs
CFG = configs.get_config("smna_tiny", ["features=none"])
KEY = jax.random.PRNGKey(0)


@pytest.fixture(scope="module")
def smna():
    data = T.build_data(CFG)
    fns, agent_cfg = T.make_agent(CFG, data)
    world = data.world()
    state = T.init_train_state(CFG, data, fns, world, data.arrays("train"), agent_cfg)
    arrays = data.arrays("val_unseen")
    policy, env = T.policy_and_env(CFG, fns, agent_cfg)

    def run(name, **options):  # the evaluator's program (vmapped over the one seed), as experiments.eval runs it
        fn = eval_lib.make_eval_fn(policy, env, name, **options)
        out = fn(state.params, world, arrays.episodes, api.Instruction(arrays.tokens), eval_lib.seed_keys((0,)))
        return trainlib.first_seed(jax.device_get(out))

    greedy = run("greedy")
    return dict(data=data, world=world, arrays=arrays, run=run, greedy=greedy, fns=fns, agent_cfg=agent_cfg,
                state=state, policy=policy, env=env)


def _tl(data, arrays, traj, traj_len):
    return np.asarray(metrics_lib.batch_metrics(data.houses, jax.device_get(arrays.episodes), traj, traj_len)["TL"])


def _assert_graph_path(houses, episodes, traj, traj_len):
    nbr, mask = np.asarray(houses.nbr), np.asarray(houses.nbr_mask)
    for i in range(traj.shape[0]):
        h, n = int(episodes.house[i]), int(traj_len[i])
        assert 1 <= n <= traj.shape[1]
        assert traj[i, 0] == int(episodes.start[i])
        for a, b in zip(traj[i, : n - 1], traj[i, 1:n]):
            assert a == b or b in nbr[h, a][mask[h, a]], (i, a, b)  # every move is an edge
        assert (traj[i, n:] == traj[i, n - 1]).all()


def test_beam_width_1_is_greedy(smna):
    g_traj, g_len, g_ex = smna["greedy"]
    traj, traj_len, ex = smna["run"]("beam", beam_width=1)
    np.testing.assert_array_equal(traj, g_traj)
    np.testing.assert_array_equal(traj_len, g_len)
    np.testing.assert_allclose(ex["logprob"], g_ex["logprob"], rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ex["score"], g_ex["logprob"], rtol=1e-5, atol=1e-5)
    # one beam: the agent walks exactly the chosen path
    np.testing.assert_allclose(ex["TL_explored"], _tl(smna["data"], smna["arrays"], traj, traj_len), rtol=1e-5,
                               atol=1e-4)


def test_beam_search_scores_at_least_greedy_and_walks_graph_edges(smna):
    data, arrays = smna["data"], smna["arrays"]
    _, _, g_ex = smna["greedy"]
    traj, traj_len, ex = smna["run"]("beam", beam_width=4)
    assert (ex["score"] >= g_ex["logprob"] - 1e-4).all()
    assert (ex["score"] > g_ex["logprob"] + 1e-4).any()  # the search finds better paths than greedy somewhere
    np.testing.assert_allclose(ex["score"], ex["logprob"], rtol=1e-6)  # progress_weight = 0
    episodes = jax.device_get(arrays.episodes)
    _assert_graph_path(data.houses, episodes, traj, traj_len)
    tl = _tl(data, arrays, traj, traj_len)
    assert (ex["TL_explored"] >= tl - 1e-3).all() and (ex["TL_explored"] > tl + 1e-3).any()


def test_beam_length_penalty_scores_normalised_paths(smna):
    _, g_len, g_ex = smna["greedy"]
    traj, traj_len, ex = smna["run"]("beam", beam_width=4, length_penalty=1.0)
    n = traj_len.astype(np.float64)
    # the search score of the result is its log-probability per action (progress_weight 0) ...
    np.testing.assert_allclose(ex["score"], ex["logprob"] / n, rtol=1e-5, atol=1e-6)
    # ... and, the greedy path being kept, at least the greedy path's per-action log-probability
    assert (ex["score"] >= g_ex["logprob"] / g_len - 1e-4).all()
    _assert_graph_path(smna["data"].houses, jax.device_get(smna["arrays"].episodes), traj, traj_len)
    _, plain_len, _ = smna["run"]("beam", beam_width=4)
    assert traj_len.mean() >= plain_len.mean()  # the penalty undoes the bias towards early STOPs
    with pytest.raises(ValueError, match="length_penalty"):
        decode_lib.make_decoder("beam", smna["policy"], smna["env"], length_penalty=-1.0)


def test_progress_inference_with_infinite_threshold_is_greedy(smna):
    g_traj, g_len, _ = smna["greedy"]
    traj, traj_len, ex = smna["run"]("progress", threshold=math.inf)
    np.testing.assert_array_equal(traj, g_traj)
    np.testing.assert_array_equal(traj_len, g_len)
    assert (ex["backtracks"] == 0).all()


# ----------------------------------------------------------------------------- a hand-built case

# 0 - 1 - 2 - 3 (goal), with a dead end 1 - 4. The scripted policy prefers the dead end at 1 and stops there;
# its progress estimate drops from 0.3 (at 1) to -0.2 (at 4).
POS = [(0, 0, 0), (2, 0, 0), (4, 0, 0), (6, 0, 0), (2, 2, 0)]
EDGES = [(0, 1), (1, 2), (2, 3), (1, 4)]
PREFER = {0: {1: 2.0}, 1: {4: 3.0, 2: 2.0}, 2: {3: 2.0}, 3: {}, 4: {}}  # logits of moves (others 0)
STOP_LOGIT = {0: -1.0, 1: -1.0, 2: -1.0, 3: 5.0, 4: 4.0}
PROGRESS = [0.0, 0.3, 0.6, 1.0, -0.2]


@dataclasses.dataclass(frozen=True)
class _ScriptPolicy:
    """A policy whose logits and progress estimate are tables of the current node (``params`` = (logits [V, K + 1],
    progress [V])); its carry counts the steps it took (restored by progress inference's undo)."""

    privileged = False

    def init(self, params, key, instruction, obs):
        return None, jnp.zeros(obs.node.shape)

    def act(self, params, ctx, carry, obs, key):
        logits, progress = params
        lg = logits[obs.node]
        return jnp.argmax(lg, -1).astype(jnp.int32), carry + 1.0, {"logits": lg, "progress": progress[obs.node]}

    def commit(self, params, ctx, carry, obs, action):
        return carry


@pytest.fixture(scope="module")
def script():
    houses = make_graph_houses([(POS, EDGES)])
    v, k = houses.nbr.shape[1:]
    logits = np.full((v, k + 1), -1e9, np.float32)
    for i in range(v):
        for s in range(k):
            if houses.nbr_mask[0, i, s]:
                logits[i, s] = PREFER[i].get(int(houses.nbr[0, i, s]), 0.0)
        logits[i, k] = STOP_LOGIT[i]
    feats = np.broadcast_to(np.arange(v, dtype=np.float32)[None, :, None, None], (1, v, 36, 1)).copy()
    world = api.World(houses=to_device(houses), features=jnp.asarray(feats), room_label=jnp.full((1, v), -1, jnp.int32))
    ep = Episodes(house=np.zeros(1, np.int32), start=np.zeros(1, np.int32), goal=np.full(1, 3, np.int32),
                  path=np.array([[0, 1, 2, 3]], np.int32), path_len=np.array([4], np.int32),
                  heading=np.zeros(1, np.float32), distance=np.array([6.0], np.float32), path_id=np.zeros(1, np.int32))
    params = (jnp.asarray(logits), jnp.asarray(PROGRESS, jnp.float32))
    env = GraphNavEnv(max_steps=8)

    def run(name, **options):
        dec = decode_lib.make_decoder(name, _ScriptPolicy(), env, **options)
        out = jax.jit(dec)(params, world, to_device(ep), api.Instruction(jnp.ones((1, 3), jnp.int32)), KEY)
        traj, n, ex = jax.device_get(out)
        return traj[0, : n[0]].tolist(), ex

    return dict(run=run, houses=houses, ep=ep)


def test_progress_drop_steps_back_and_takes_the_next_best_move(script):
    greedy, _ = script["run"]("greedy")
    assert greedy == [0, 1, 4]  # the dead end, where it stops
    inf, ex = script["run"]("progress", threshold=math.inf)
    assert inf == greedy and ex["backtracks"][0] == 0
    path, ex = script["run"]("progress", threshold=0.1)
    # 0.3 -> -0.2 at node 4: back to 1 (a real move), the dead end is banned there, then 2 and the goal
    assert path == [0, 1, 4, 1, 2, 3] and ex["backtracks"][0] == 1
    m = metrics_lib.episode_metrics(script["houses"].dist[0], np.array(path), len(path), script["ep"].path[0], 4)
    assert float(m["TL"]) == pytest.approx(2 + 2 + 2 + 2 + 2) and float(m["SR"]) == 1.0  # the back-track counts
    small, _ = script["run"]("progress", threshold=0.6)  # a drop of 0.5 is below this threshold
    assert small == greedy


def test_beam_search_on_the_scripted_graph(script):
    greedy, g = script["run"]("greedy")
    one, ex1 = script["run"]("beam", beam_width=1)
    assert one == greedy and ex1["TL_explored"][0] == pytest.approx(4.0)
    path, ex = script["run"]("beam", beam_width=3)
    assert ex["score"][0] >= g["logprob"][0] - 1e-6
    # the progress monitor's 1.0 at the goal vs -0.2 at the dead end decides with a large weight
    path_pm, ex_pm = script["run"]("beam", beam_width=3, progress_weight=10.0)
    assert path_pm == [0, 1, 2, 3]
    assert ex_pm["score"][0] == pytest.approx(ex_pm["logprob"][0] + 10.0 * PROGRESS[3], rel=1e-5)
    assert ex_pm["TL_explored"][0] >= 6.0 - 1e-4
    plain, _ = script["run"]("beam", beam_width=3, progress_weight=10.0, keep_greedy=False)  # textbook beam search
    assert plain == [0, 1, 2, 3]


def test_decoder_options_and_errors(smna):
    assert decode_lib.parse_options("beam", ["beam_width=3", "progress_weight=0.5", "keep_greedy=false"]) == {
        "beam_width": 3, "progress_weight": 0.5, "keep_greedy": False}
    assert decode_lib.parse_options("progress", ["threshold=inf"]) == {"threshold": math.inf}
    with pytest.raises(ValueError, match="beam_width"):
        decode_lib.parse_options("beam", ["beam_widht=3"])
    with pytest.raises(ValueError, match="no option"):
        decode_lib.make_decoder("greedy", smna["policy"], smna["env"], beam_width=2)
    with pytest.raises(ValueError, match="positive int"):
        decode_lib.make_decoder("beam", smna["policy"], smna["env"], beam_width=0)
    with pytest.raises(ValueError, match="panoramic"):
        decode_lib.make_decoder("beam", None, GraphNavEnv(action_space="lowlevel", max_steps=40))
    # progress inference needs a progress monitor
    follower = configs.get_config("follower_tiny")
    fns, agent_cfg = T.make_agent(follower, smna["data"])
    policy, env = T.policy_and_env(follower, fns, agent_cfg)
    dec = decode_lib.make_decoder("progress", policy, env)
    data, world, a = smna["data"], smna["world"], smna["arrays"]
    template = jax.eval_shape(lambda: T.init_train_state(follower, data, fns, world, data.arrays("train"), agent_cfg))
    params = jax.tree_util.tree_map(lambda x: jax.ShapeDtypeStruct(x.shape[1:], x.dtype), template.params)
    with pytest.raises(ValueError, match="progress monitor"):
        jax.eval_shape(dec, params, world, a.episodes, api.Instruction(a.tokens), KEY)


def test_eval_cli_decodes_with_every_decoder(tmp_path, smna):
    from experiments import eval as eval_cli
    from vlnjax.train import checkpoint as ckpt_lib

    ckpt_lib.save_run_files(tmp_path, CFG, smna["data"].vocab)
    ck = ckpt_lib.Checkpoints(tmp_path)
    ck.save("latest", smna["state"], {"iteration": 0})
    ck.close()
    out = {}
    for dec, opts in (("greedy", []), ("beam", ["-o", "beam_width=4"]), ("progress", ["-o", "threshold=inf"])):
        rc = eval_cli.main(["--checkpoint", str(tmp_path), "--split", "val_unseen", "--decode", dec, *opts,
                            "--metrics-out", str(tmp_path / f"{dec}.json")])
        assert rc == 0
        out[dec] = json.loads((tmp_path / f"{dec}.json").read_text())["val_unseen"]
        assert (tmp_path / "results" / f"val_unseen_{dec}.json").exists()
    assert out["beam"]["TL_explored"] >= out["beam"]["TL"] - 1e-4
    assert out["beam"]["score"] >= out["greedy"]["logprob"] - 1e-4
    assert out["progress"]["backtracks"] == 0 and out["progress"]["SPL"] == pytest.approx(out["greedy"]["SPL"])
    assert eval_cli.main(["--checkpoint", str(tmp_path), "--decode", "beam", "-o", "width=2"]) == 2
