"""Augmented paths (vlnjax.train.augment): sampling, the R2R task file and r2r_check, environmental dropout, the
train + augmented schedule and a follower training step on it.

Tiny dataset with a random 8-channel feature table (trainlib); the neural speaker that describes the paths is the
tiny one at its random initialisation (what it says does not matter here, only that it is written and read back).
"""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import trainlib

from experiments import r2r_check
from vlnjax.env import api, r2r
from vlnjax.env.world.types import to_numpy
from vlnjax.train import augment as A
from vlnjax.train import configs
from vlnjax.train import train as T

trainlib.enable_compile_cache()

N_PATHS = 30


@pytest.fixture(scope="module")
def data():
    return trainlib.tiny_data()


@pytest.fixture(scope="module")
def aug(data, tmp_path_factory):
    """Sampled paths described by the tiny speaker with environmental dropout, written with connectivity."""
    d = tmp_path_factory.mktemp("aug")
    eps = A.sample_paths(data, N_PATHS, np.random.default_rng(0))
    cfg = configs.get_config("speaker_tiny", ["model.decode_len=16"])
    fns, acfg = T.make_agent(cfg, data)
    env, world = T.make_env(cfg, acfg), T.make_world(cfg, data, acfg)
    state = T.init_train_state(cfg, data, fns, world, data.arrays("train"), acfg)
    texts, drop = A.label(fns.model, state.params, env, world, data, eps, envdrop=0.4, batch_size=16)
    A.write_aug(d / "R2R_aug.json", data, eps, texts, drop)
    r2r.export_connectivity(data.houses, d / "connectivity", data.scans)
    return dict(dir=d, file=d / "R2R_aug.json", episodes=eps, texts=texts, drop=drop)


def test_sampled_paths_are_new_shortest_paths_distributed_as_train(data):
    eps = to_numpy(A.sample_paths(data, 200, np.random.default_rng(1)))
    tr = to_numpy(data.split("train").tasks.episodes)
    hs = data.houses
    assert set(np.unique(eps.house)) <= set(np.unique(tr.house))  # train houses only
    used = {(int(h), int(a), int(b)) for s in ("train", "val_seen") for h, a, b in
            zip(*(np.asarray(getattr(data.split(s).tasks.episodes, f)) for f in ("house", "start", "goal")))}
    new = {(int(h), int(a), int(b)) for h, a, b in zip(eps.house, eps.start, eps.goal)}
    assert len(new) == 200 and not new & used
    for i in range(200):
        h, n = int(eps.house[i]), int(eps.path_len[i])
        nodes = eps.path[i, :n]
        assert nodes[0] == eps.start[i] and nodes[-1] == eps.goal[i] and (eps.path[i, n:] == eps.goal[i]).all()
        length = sum(float(hs.edge_len[h, a][list(hs.nbr[h, a]).index(b)]) for a, b in zip(nodes[:-1], nodes[1:]))
        assert length == pytest.approx(float(hs.dist[h, nodes[0], nodes[-1]]), abs=1e-3) == eps.distance[i]
    hops, hops_tr = eps.path_len - 1, tr.path_len - 1
    assert set(hops) <= set(hops_tr) and abs(hops.mean() - hops_tr.mean()) < 0.4
    assert abs(eps.distance.mean() - tr.distance.mean()) < 1.5
    share = np.bincount(eps.house) / 200  # each house's share follows the train split's
    share_tr = np.bincount(tr.house) / len(tr.house)
    np.testing.assert_allclose(share[share_tr > 0], share_tr[share_tr > 0], atol=0.01)
    assert len(set(eps.path_id) & set(int(p) for s in data.splits.values() for p in s.tasks.episodes.path_id)) == 0
    with pytest.raises(ValueError, match="unused start-goal pairs"):
        A.sample_paths(data, 10**6, np.random.default_rng(0))


def test_augmented_file_round_trips_through_r2r_check(data, aug, capsys):
    rc = r2r_check.main(["--connectivity", str(aug["dir"] / "connectivity"), "--tasks", str(aug["file"]), "--strict"])
    printed = capsys.readouterr().out
    assert rc == 0 and f"{N_PATHS} / {N_PATHS}" in printed  # every path valid, every distance = its geodesic
    entries = json.loads(aug["file"].read_text())
    assert [e["instructions"] for e in entries] == [[t] for t in aug["texts"]] and all(t for t in aug["texts"])
    assert [e["feature_dropout"] for e in entries] == aug["drop"]
    rows = A.load_rows(aug["file"], data)
    ep = to_numpy(aug["episodes"])
    for f in ("house", "start", "goal", "path_len", "path_id"):
        np.testing.assert_array_equal(np.asarray(getattr(rows.episodes, f)), np.asarray(getattr(ep, f)))
    np.testing.assert_allclose(np.asarray(rows.episodes.distance), ep.distance, atol=1e-5)
    assert [data.vocab.decode(t) for t in rows.tokens] == aug["texts"]
    np.testing.assert_array_equal(rows.feature_seed, [d["seed"] for d in aug["drop"]])
    np.testing.assert_allclose(rows.feature_rate, 0.4)
    entries[3]["feature_dropout"] = {"rate": 1.5, "seed": 3}
    bad = aug["dir"] / "R2R_bad.json"
    bad.write_text(json.dumps(entries))
    with pytest.raises(r2r.R2RFormatError, match=r"entry 3 .*feature_dropout"):
        A.load_rows(bad, data)


def test_environmental_dropout_masks_every_view_alike(data):
    m = np.asarray(A.envdrop_mask(np.array([5, 5, 6, -1]), np.array([0.4, 0.4, 0.4, 0.4], np.float32), 4096))
    np.testing.assert_array_equal(m[0], m[1])  # a seed is one mask
    assert not np.array_equal(m[0], m[2]) and (m[3] == 1).all()
    assert set(np.unique(m[:3])) == {0.0, np.float32(1 / 0.6)} and abs((m[0] > 0).mean() - 0.6) < 0.03
    env = T.make_env(configs.get_config("follower_tiny"), configs.get_config("follower_tiny").agent_config())
    world = data.world()
    obs, _ = env.reset(world, jax.tree_util.tree_map(lambda x: x[:3], data.arrays("train").episodes))
    mask = jnp.asarray(np.random.default_rng(0).integers(0, 2, (3, data.feature_dim)), jnp.float32)
    masked = A.mask_observation(obs, mask)
    np.testing.assert_allclose(masked.cand_feat, obs.cand_feat * mask[:, None], rtol=1e-3)
    np.testing.assert_allclose(masked.pano_feat, obs.pano_feat * mask[:, None], rtol=1e-3)
    np.testing.assert_array_equal(masked.cand_angle, obs.cand_angle)  # angles are not features

    class Probe:  # a policy that reports what it sees
        privileged = False

        def init(self, params, key, instruction, obs):
            return None, obs.pano_feat.sum((1, 2))

        def act(self, params, context, carry, obs, key):
            return jnp.zeros(obs.node.shape, jnp.int32), carry, {"seen": obs.cand_feat.sum((1, 2))}

        def commit(self, params, context, carry, obs, action):
            return obs.cand_feat.sum((1, 2))

    p = A.FeatureDropPolicy(Probe())
    ins = api.Instruction(tokens=jnp.zeros((3, 4), jnp.int32), feature_mask=mask)
    ctx, carry = p.init(None, None, ins, obs)
    np.testing.assert_allclose(carry, masked.pano_feat.sum((1, 2)), rtol=1e-3)
    _, _, ex = p.act(None, ctx, carry, obs, None)
    np.testing.assert_allclose(ex["seen"], masked.cand_feat.sum((1, 2)), rtol=1e-3)
    np.testing.assert_allclose(p.commit(None, ctx, carry, obs, 0), masked.cand_feat.sum((1, 2)), rtol=1e-3)


def test_schedule_and_a_follower_step_on_train_plus_augmented(data, aug):
    cfg = configs.get_config("follower_tiny", [f"aug_tasks={aug['file']}", "aug_pretrain=2", "aug_ratio=0.25"])
    rows = A.train_arrays(cfg, data)
    n0 = data.split("train").size
    assert isinstance(rows, A.AugArrays) and rows.num_base == n0 and rows.size == n0 + N_PATHS and rows.has_dropout
    aug_ids = set(int(p) for p in aug["episodes"].path_id)
    key = jax.random.PRNGKey(4)
    draw = jax.jit(lambda c, it: A.draw_batch(c, key, it, rows, data.feature_dim), static_argnums=0)
    for it in range(6):
        ep, ins = draw(cfg, it)
        from_aug = np.isin(np.asarray(ep.path_id), list(aug_ids))
        assert from_aug.sum() == (8 if it < 2 else 2)  # pretraining: augmented only; then 2 of 8
        fm = np.asarray(ins.feature_mask)
        assert (fm[~from_aug] == 1).all() and (fm[from_aug] != 1).any(-1).all()
    plain = configs.apply_overrides(cfg, ["aug_pretrain=0", "aug_ratio=0"])  # no augmented rows: the plain stream
    for it in (0, 5, 13):
        ep, _ = draw(plain, it)
        idx = T.batch_indices(jax.random.fold_in(key, 1), it, n0, 8)
        np.testing.assert_array_equal(np.asarray(ep.path_id), np.asarray(data.arrays("train").episodes.path_id)[idx])
    # one jitted training step of the follower on train + augmented rows, feature masks included
    fns, acfg = T.make_agent(cfg, data)
    world = T.make_world(cfg, data, acfg)
    state = T.init_train_state(cfg, data, fns, world, rows, acfg)
    step = T.make_train_step(cfg, data, fns, acfg)
    for _ in range(3):
        state, m = step(state, world, rows)
    assert int(np.asarray(state.step)[0]) == 3 and np.isfinite(np.asarray(m["loss"])).all()


def test_real_r2r_mode_reads_augmented_files_too(tmp_path):
    """R2R-format files (the tiny benchmark exported): augmented paths sampled on the loaded graphs, written with the
    real scan / viewpoint names, train next to R2R_train.json (aug_tasks in real R2R mode)."""
    from experiments import export_r2r
    from vlnjax.env.world import dataset

    export_r2r.export(dataset.build("tiny"), tmp_path, with_features=False)
    tasks = [str(tmp_path / f"R2R_{s}.json") for s in ("train", "val_seen", "val_unseen")]
    real = T.build_data(configs.get_config("follower_tiny", [f"r2r_connectivity={tmp_path / 'connectivity'}",
                                                              "r2r_tasks=" + ",".join(tasks)]))
    eps = A.sample_paths(real, 12, np.random.default_rng(2))
    A.write_aug(tmp_path / "R2R_aug.json", real, eps, [f"walk to viewpoint {i}." for i in range(12)])
    assert json.loads((tmp_path / "R2R_aug.json").read_text())[0]["scan"].startswith("tiny_train_")
    cfg = configs.get_config("follower_tiny", [f"r2r_connectivity={tmp_path / 'connectivity'}",
                                               "r2r_tasks=" + ",".join(tasks), f"aug_tasks={tmp_path / 'R2R_aug.json'}"])
    rows = A.train_arrays(cfg, real)
    assert rows.num_base == real.split("train").size and rows.size == rows.num_base + 12 and not rows.has_dropout
    np.testing.assert_array_equal(np.asarray(rows.episodes.path_id)[rows.num_base:], eps.path_id)
