"""Trainer: loss decrease, teacher-forced rollout, seeds by vmap, resume equality, NaN stop, results files.

Tiny dataset, tiny follower (hidden 32), batch 8; each jitted program compiles once (trainlib's cache).
"""

from __future__ import annotations

import dataclasses
import os
import json

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import trainlib

from vlnjax.agents.policy import FlaxPolicy
from vlnjax.env import api, r2r
from vlnjax.env import metrics as metrics_lib
from vlnjax.env import rollout as rollout_lib
from vlnjax.train import checkpoint as ckpt_lib
from vlnjax.train import configs
from vlnjax.train import evaluate as eval_lib
from vlnjax.train import logger as logger_lib
from vlnjax.train import train as T

trainlib.enable_compile_cache()

# One training program for the whole file: follower_tiny, teacher forcing with dropout on (so the random draws
# matter), 8 training rows = one fixed batch; runs change only schedule fields, which are not in the program.
CFG = configs.get_config("follower_tiny", ["forcing=teacher", "lr=0.01", "model.dropout=0.1", "eval_every=0",
                                           "iterations=6", "checkpoint_every=2", "log_every=2"])


@pytest.fixture(scope="module")
def setup():
    data = trainlib.subset(trainlib.tiny_data(), train=8)
    fns, agent_cfg = T.make_agent(CFG, data)
    tables, arrays = data.world(), data.arrays("train")
    chex.clear_trace_counter()
    step = T.make_train_step(CFG, data, fns, agent_cfg, max_traces=1)
    return dict(data=data, fns=fns, agent_cfg=agent_cfg, tables=tables, arrays=arrays, step=step)


def _run(step, state, tables, arrays, n):
    hist = []
    for _ in range(n):
        state, m = step(state, tables, arrays)
        hist.append(m)
    return state, jax.device_get(hist)


def test_loss_decreases_on_a_fixed_batch(setup):
    s = setup
    state = T.init_train_state(CFG, s["data"], s["fns"], s["tables"], s["arrays"], s["agent_cfg"])
    state, hist = _run(s["step"], state, s["tables"], s["arrays"], 30)
    loss = np.array([h["loss"][0] for h in hist])
    assert np.isfinite(loss).all()
    assert loss[-5:].mean() < 0.6 * loss[:3].mean(), loss
    assert int(state.step[0]) == 30 and int(state.bad_step[0]) == -1


def test_teacher_forcing_rollout_follows_the_reference_path(setup):
    s = setup
    data, tables, arrays = s["data"], s["tables"], s["arrays"]
    params = trainlib.first_seed(T.init_train_state(CFG, data, s["fns"], tables, arrays, s["agent_cfg"]).params)
    env = T.make_env(CFG, s["agent_cfg"])
    ep = arrays.episodes
    ro = jax.jit(lambda p: rollout_lib.rollout(
        env, tables, FlaxPolicy(s["fns"], train=True), p, ep, api.Instruction(arrays.tokens), jax.random.PRNGKey(3),
        rollout_lib.RolloutConfig(mode="teacher")))(params)
    ro = jax.device_get(ro)
    path, plen = np.asarray(ep.path), np.asarray(ep.path_len)
    np.testing.assert_array_equal(ro.traj_len, plen)
    for b in range(len(plen)):
        np.testing.assert_array_equal(ro.traj[b, : plen[b]], path[b, : plen[b]])
        assert (ro.traj[b, plen[b]:] == path[b, plen[b] - 1]).all()
        live = ro.live[:, b]
        assert live.sum() == plen[b]  # plen - 1 moves and a STOP
        np.testing.assert_array_equal(ro.action[live, b], ro.teacher[live, b])
        # progress target: 0 at the start, 1 at the goal (where STOP is chosen)
        pt = ro.labels["progress_target"]
        assert pt[0, b] == 0.0 and pt[plen[b] - 1, b] == pytest.approx(1.0)
        rooms = np.asarray(data.room_label)[int(ep.house[b]), path[b, : plen[b]]]
        np.testing.assert_array_equal(ro.labels["room_target"][: plen[b], b], rooms)
        assert ro.reward[plen[b] - 1, b] == CFG.success_reward  # STOP at the goal
        assert ro.reward[plen[b]:, b].sum() == 0
    assert ro.final.stopped.all()
    m = metrics_lib.summarize(metrics_lib.batch_metrics(data.houses, jax.device_get(ep), ro.traj, ro.traj_len))
    assert m["SR"] == 1.0 and m["SPL"] == pytest.approx(1.0) and m["nDTW"] == pytest.approx(1.0)


def test_vmapped_seeds_equal_separate_runs(setup):
    s = setup
    data, tables, arrays = s["data"], s["tables"], s["arrays"]
    cfg2 = dataclasses.replace(CFG, seeds=(0, 5))
    both = T.init_train_state(cfg2, data, s["fns"], tables, arrays, s["agent_cfg"])
    step2 = T.make_train_step(cfg2, data, s["fns"], s["agent_cfg"])  # S=2: its own program
    both, _ = _run(step2, both, tables, arrays, 3)
    for i, seed in enumerate(cfg2.seeds):
        cfg1 = dataclasses.replace(CFG, seeds=(seed,))
        one = T.init_train_state(cfg1, data, s["fns"], tables, arrays, s["agent_cfg"])
        one, _ = _run(s["step"], one, tables, arrays, 3)  # the single-seed program (compiled once)
        chex.assert_trees_all_close(trainlib.first_seed(one.params),
                                    jax.tree_util.tree_map(lambda x: np.asarray(x)[i], both.params),
                                    rtol=1e-4, atol=1e-5)  # vmapped matmuls sum in another order
    # different seeds really are different models
    a, b = (jax.tree_util.tree_leaves(jax.tree_util.tree_map(lambda x: np.asarray(x)[i], both.params)) for i in (0, 1))
    assert any(not np.allclose(x, y) for x, y in zip(a, b))


def test_scan_unroll_changes_speed_not_results(setup):
    s = setup
    data, tables, arrays = s["data"], s["tables"], s["arrays"]
    cfg3 = dataclasses.replace(CFG, scan_unroll=4)  # 4 does not divide max_steps: the remainder path runs too
    assert CFG.max_steps % 4
    step3 = T.make_train_step(cfg3, data, s["fns"], s["agent_cfg"])
    a = T.init_train_state(CFG, data, s["fns"], tables, arrays, s["agent_cfg"])
    a, ha = _run(s["step"], a, tables, arrays, 3)
    b = T.init_train_state(cfg3, data, s["fns"], tables, arrays, s["agent_cfg"])
    b, hb = _run(step3, b, tables, arrays, 3)
    np.testing.assert_allclose([h["loss"] for h in ha], [h["loss"] for h in hb], rtol=1e-5)
    chex.assert_trees_all_close(a.params, b.params, rtol=1e-4, atol=1e-6)


def test_batch_order_is_a_function_of_seed_and_iteration():
    key = jax.random.PRNGKey(4)
    f = jax.jit(T.batch_indices, static_argnums=(2, 3))
    rows = np.concatenate([np.asarray(f(key, i, 20, 8)) for i in range(5)])  # 40 rows = two epochs
    assert sorted(rows[:20]) == list(range(20)) and sorted(rows[20:40]) == list(range(20))
    np.testing.assert_array_equal(np.asarray(f(key, 3, 20, 8)), rows[24:32])


# ----------------------------------------------------------------------------- runs


def test_resume_after_a_crash_equals_an_uninterrupted_run(tmp_path, setup):
    cfg, run_data = CFG, setup["data"]
    full = T.train_and_evaluate(cfg, tmp_path / "full", data=run_data, progress=False)
    crashed = T.train_and_evaluate(cfg, tmp_path / "crash", data=run_data, progress=False, stop_after=3)
    assert crashed["interrupted"] and crashed["iterations"] == 3
    ck = ckpt_lib.Checkpoints(tmp_path / "crash")
    assert ck.latest_step() == 2  # the crash lost only iteration 3
    ck.close()
    resumed = T.train_and_evaluate(cfg, tmp_path / "crash", data=run_data, progress=False)
    assert not resumed["interrupted"] and int(resumed["state"].step[0]) == 6
    chex.assert_trees_all_equal(jax.device_get(full["state"].params), jax.device_get(resumed["state"].params))
    chex.assert_trees_all_equal(jax.device_get(full["state"].opt_state), jax.device_get(resumed["state"].opt_state))
    # the resumed log reads as one run: the lines after the checkpoint were replaced, not duplicated
    a = [r for r in logger_lib.read_jsonl(tmp_path / "full" / "metrics.jsonl") if r["kind"] == "train"]
    b = [r for r in logger_lib.read_jsonl(tmp_path / "crash" / "metrics.jsonl") if r["kind"] == "train"]
    assert [r["iteration"] for r in b] == [2, 4, 6] == [r["iteration"] for r in a]
    assert [r["loss"] for r in a] == pytest.approx([r["loss"] for r in b], rel=1e-6)
    assert json.loads((tmp_path / "full" / "config.json").read_text())["name"] == cfg.name
    # a checkpoint from another config is refused, naming the field
    with pytest.raises(configs.ConfigError, match="batch_size"):
        T.train_and_evaluate(dataclasses.replace(cfg, batch_size=4), tmp_path / "full", data=run_data, progress=False)


def test_deadline_checkpoints_stops_and_resumes(tmp_path, setup):
    cfg, run_data = CFG, setup["data"]
    stopped = T.train_and_evaluate(cfg, tmp_path / "d", data=run_data, progress=False, deadline=0.0)
    assert stopped["interrupted"] and stopped["iterations"] == 1
    ck = ckpt_lib.Checkpoints(tmp_path / "d")
    assert ck.latest_step() == 1  # checkpointed where it stopped (checkpoint_every is 2)
    ck.close()
    resumed = T.train_and_evaluate(cfg, tmp_path / "d", data=run_data, progress=False)
    assert not resumed["interrupted"] and int(resumed["state"].step[0]) == 6


def test_nonfinite_loss_stops_with_a_clear_message_and_keeps_the_last_checkpoint(tmp_path, setup):
    # unit level: a poisoned feature table -> the update is not applied and the iteration/term are recorded
    s = setup
    bad_tables = s["tables"].replace(features=jnp.full_like(s["tables"].features, jnp.nan))
    state = T.init_train_state(CFG, s["data"], s["fns"], s["tables"], s["arrays"], s["agent_cfg"])
    before = jax.device_get(state.params)
    state, m = s["step"](state, bad_tables, s["arrays"])
    assert int(state.bad_step[0]) == 0 and T.TERMS[int(state.bad_term[0])] == "action"
    assert int(state.step[0]) == 0
    chex.assert_trees_all_equal(before, jax.device_get(state.params))

    # a run: 4 good iterations with checkpoints, then it resumes on poisoned features
    cfg, run_data = dataclasses.replace(CFG, iterations=4), s["data"]
    T.train_and_evaluate(cfg, tmp_path, data=run_data, progress=False)
    poisoned = dataclasses.replace(run_data, features=np.full_like(run_data.features, np.nan))
    with pytest.raises(T.NonFiniteError, match=r"iteration 4 \(seed 0\): loss term 'action' = nan") as e:
        T.train_and_evaluate(dataclasses.replace(cfg, iterations=8), tmp_path, data=poisoned, progress=False)
    assert "Last good checkpoint" in str(e.value) and "checkpoints/latest/4" in str(e.value)
    ck = ckpt_lib.Checkpoints(tmp_path)
    assert ck.latest_step() == 4
    template = T.init_train_state(cfg, run_data, s["fns"], run_data.world(), run_data.arrays("train"), s["agent_cfg"])
    restored, meta = ck.restore("latest", template)
    ck.close()
    assert meta["iteration"] == 4
    assert all(np.isfinite(x).all() for x in jax.tree_util.tree_leaves(jax.device_get(restored.params)))


def test_eval_results_file_scores_like_the_in_memory_metrics(tmp_path, setup):
    s = setup
    data, fns, agent_cfg = s["data"], s["fns"], s["agent_cfg"]
    state = T.init_train_state(CFG, data, fns, s["tables"], s["arrays"], agent_cfg)
    split = "val_unseen"
    policy, env = T.policy_and_env(CFG, fns, agent_cfg)
    res = eval_lib.evaluate(policy, state.params, env, data, split, batch_size=20, world=s["tables"])
    assert res.traj.shape == (1, data.split(split).size, CFG.max_steps + 1)  # 48 rows in 3 padded batches
    path = tmp_path / "results.json"
    eval_lib.write_results(path, data, split, res.traj[0], res.traj_len[0])
    entries = json.loads(path.read_text())
    assert [e["instr_id"] for e in entries] == data.split(split).instr_ids
    scored, report = eval_lib.score_results_file(path, data, split)
    assert report["scored"][split] == data.split(split).size
    assert set(res.mean) - set(scored[split]) == {"logprob"}  # the greedy decoder's extra (not in a results file)
    for k in scored[split]:
        assert scored[split][k] == pytest.approx(res.mean[k], rel=1e-5, abs=1e-6), k

    # and through the experiments.r2r_eval CLI on exported files
    from experiments import r2r_eval

    r2r.export_connectivity(data.houses, tmp_path / "conn", data.scans)
    t = data.split(split).tasks
    r2r.write_tasks(tmp_path / f"R2R_{split}.json", t.episodes, data.scans, t.instructions)
    out = tmp_path / "metrics.json"
    rc = r2r_eval.main(["--connectivity", str(tmp_path / "conn"), "--tasks", str(tmp_path / f"R2R_{split}.json"),
                        "--results", str(path), "--out", str(out)])
    assert rc == 0
    cli = json.loads(out.read_text())[split]
    for k in scored[split]:
        assert cli[k] == pytest.approx(res.mean[k], rel=1e-5, abs=1e-6), k


def test_best_checkpoint_is_selected_on_val_seen_and_a_fresh_rerun_clears_old_events(tmp_path, setup, capsys):
    """The best checkpoint is the one with the highest val_seen SPL (mean over seeds) unless select_split says
    otherwise; the choice is in best.json and the checkpoint's meta. A fresh run in the same workdir leaves no
    TensorBoard events of the earlier one; a resumed run keeps them (TensorBoard purges the redone steps)."""
    cfg, data = dataclasses.replace(CFG, eval_every=2), setup["data"]

    def evals(wd, split):
        return {r["iteration"]: r["SPL"] for r in logger_lib.read_jsonl(wd / "metrics.jsonl")
                if r["kind"] == f"eval/{split}"}

    for select in ("val_seen", "val_unseen"):
        wd = tmp_path / select
        run_cfg = dataclasses.replace(cfg, select_split=select)
        T.train_and_evaluate(run_cfg, wd, data=data, progress=False)
        spl = evals(wd, select)
        assert sorted(spl) == [2, 4, 6]
        want = min((it for it in spl if spl[it] == max(spl.values())))  # the first of the best (strictly better)
        best = json.loads((wd / "best.json").read_text())
        assert (best["select_split"], best["metric"], best["iteration"]) == (select, "SPL", want)
        assert best["best_spl"] == pytest.approx(spl[want]) and set(best["metrics"]) == {"val_seen", "val_unseen"}
        ck = ckpt_lib.Checkpoints(wd)
        assert ck.steps("best") == [want]
        ck.close()
        assert json.loads((wd / "config.json").read_text())["select_split"] == select
    # fresh rerun into the same workdir (no checkpoints: resume=False removes them)
    wd = tmp_path / "val_seen"
    assert len(list((wd / "tb").iterdir())) == 1
    (wd / "tb" / "events.out.tfevents.0.old").write_bytes(b"")  # stands for an older run's event file
    capsys.readouterr()
    T.train_and_evaluate(dataclasses.replace(cfg, iterations=2), wd, data=data, progress=True, resume=False)
    out, err = capsys.readouterr()
    assert "train_SR=" in err and " SR=" not in err  # the bar's SR is the training rollouts', and says so
    assert f"a fresh run in {wd}: removed the earlier run's tb, results, final_metrics.json, best.json" in out
    events = sorted(p.name for p in (wd / "tb").iterdir())
    assert len(events) == 1 and not events[0].endswith(".old")
    assert sorted(evals(wd, "val_seen")) == [2]
    # a resumed run keeps the events (and the log) of the iterations before its checkpoint
    T.train_and_evaluate(dataclasses.replace(cfg, iterations=4), wd, data=data, progress=False)
    assert len(list((wd / "tb").iterdir())) == 2 and sorted(evals(wd, "val_seen")) == [2, 4]


def test_the_progress_bar_rate_leaves_out_the_first_step(monkeypatch):
    """A first step of 100 s (the compile) then steps of 1 s: the bar's rate is 1 it/s, its ETA 95 s; counted in,
    the compile would make the rate a fraction of that."""
    import tqdm.std as tqdm_std

    now = [0.0]
    monkeypatch.setattr(tqdm_std, "time", lambda: now[0])

    def bar_after(restart: bool):
        now[0] = 0.0
        bar = tqdm_std.tqdm(total=100, initial=0, mininterval=0, file=open(os.devnull, "w"))
        now[0] = 100.0  # the first iteration, compile included
        T._restart_clock(bar, 1) if restart else bar.update(1)
        for _ in range(4):
            now[0] += 1.0
            bar.update(1)
        d = bar.format_dict
        bar.close()
        return d

    d = bar_after(restart=True)
    assert d["n"] == 5 and d["elapsed"] == pytest.approx(4.0) and d["rate"] == pytest.approx(1.0)
    assert bar_after(restart=False)["rate"] < 0.5  # what the bar showed before
