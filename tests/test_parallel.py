"""Data parallelism (vlnjax.train.parallel): a 4-device run equals the 1-device run; the batch is sharded.

The multi-device part runs in a subprocess with ``XLA_FLAGS=--xla_force_host_platform_device_count=4`` (the flag
must be set before jax is imported) and XLA's backend optimisation off (compilation dominates); tiny follower
(hidden 16), batch 8 of 16 training rows (so the iterations draw different batches), student forcing with dropout
(so the random draws matter), 2 seeds, 3 iterations.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import numpy as np
import pytest
import trainlib

from vlnjax.train import configs, parallel
from vlnjax.train import train as T

ROOT = Path(__file__).resolve().parents[1]

SCRIPT = textwrap.dedent("""
    import json, sys
    import jax, numpy as np
    sys.path.insert(0, {tests!r})
    import trainlib
    from vlnjax.train import configs, parallel, train as T

    trainlib.enable_compile_cache()
    assert jax.device_count() == 4, jax.devices()
    seen = []
    make_constraint = parallel.batch_constraint

    def spy(mesh, num_seeds):  # record the sharding of the drawn tokens [B, L] inside the jitted step
        shard = make_constraint(mesh, num_seeds)
        def f(tree):
            tree = shard(tree)
            jax.debug.inspect_array_sharding(tree[1], callback=lambda s: seen.append(list(s.spec)))
            return tree
        return f

    parallel.batch_constraint = spy
    data = trainlib.subset(trainlib.tiny_data(), train=16)
    cfg = configs.get_config("follower_tiny", ["model.hidden=16", "model.img_proj=16", "model.dropout=0.1",
                                               "eval_every=0", "iterations=3", "seeds=0,1"])
    fns, agent_cfg = T.make_agent(cfg, data)
    out = {{}}
    for n in (4, 1):
        mesh = parallel.make_mesh(devices=jax.devices()[:n])
        step = T.make_train_step(cfg, data, fns, agent_cfg, mesh=mesh)
        tables = parallel.put_replicated(data.world(), mesh)
        arrays = parallel.put_replicated(data.arrays("train"), mesh)
        state = T.init_train_state(cfg, data, fns, tables, arrays, agent_cfg, mesh=mesh)
        losses = []
        for _ in range(3):
            state, m = step(state, tables, arrays)
            losses.append(np.asarray(m["loss"]).tolist())
        leaf = jax.tree_util.tree_leaves(state.params)[0]
        out[n] = dict(params=[np.asarray(x).tolist() for x in jax.tree_util.tree_leaves(state.params)],
                      losses=losses, devices=len(leaf.sharding.device_set), step=np.asarray(state.step).tolist(),
                      metric_devices=len(m["loss"].sharding.device_set))
    print("RESULT " + json.dumps(dict(out=out, seen=seen)))
""")


def test_four_devices_equal_one_device_and_shard_the_batch():
    env = dict(os.environ)
    env["XLA_FLAGS"] = " ".join([env.get("XLA_FLAGS", ""), "--xla_force_host_platform_device_count=4",
                                 "--xla_backend_optimization_level=0"]).strip()
    env["JAX_PLATFORMS"] = "cpu"
    p = subprocess.run([sys.executable, "-c", SCRIPT.format(tests=str(ROOT / "tests"))], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-4000:]
    line = [ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")][-1]
    res = json.loads(line[len("RESULT "):])
    four, one = res["out"]["4"], res["out"]["1"]
    assert four["devices"] == four["metric_devices"] == 4 and one["devices"] == 1
    assert four["step"] == one["step"] == [3, 3]
    # the drawn batch is sharded along "data" on 4 devices (vmapped seed axis unsharded), unsharded on 1
    assert res["seen"] == [[None, "data"], []], res["seen"]
    np.testing.assert_allclose(four["losses"], one["losses"], rtol=1e-5, atol=1e-6)
    assert len(four["params"]) == len(one["params"])
    for a, b in zip(four["params"], one["params"]):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)
    assert not np.allclose(np.asarray(four["params"][0])[0], np.asarray(four["params"][0])[1])  # seeds differ


# ----------------------------------------------------------------------------- in-process (1 device)


def test_mesh_construction_and_errors():
    n = jax.device_count()
    m = parallel.make_mesh()
    assert m.axis_names == ("seed", "data") and dict(m.shape) == {"seed": 1, "data": n}
    assert dict(parallel.make_mesh(1).shape) == {"seed": 1, "data": 1}
    with pytest.raises(parallel.MeshError, match=rf"num_devices={n + 1} but only {n} devices"):
        parallel.make_mesh(n + 1)
    with pytest.raises(parallel.MeshError, match=r"mesh_seed_axis=3 must be a positive divisor of the 1 devices"):
        parallel.make_mesh(1, seed_axis=3)
    # a 2x2 mesh described on fake devices: seeds shard over "seed" when they divide it, else the batch uses both
    devs = [jax.devices()[0]] * 4
    m22 = parallel.make_mesh(devices=devs, seed_axis=2)
    assert parallel.seed_spec(m22, 2) == "seed" and parallel.batch_axes(m22, 2) == "data"
    assert parallel.seed_spec(m22, 3) is None and parallel.batch_axes(m22, 3) == ("seed", "data")
    assert parallel.batch_shards(m22, 2) == 2 and parallel.batch_shards(m22, 3) == 4
    m4 = parallel.make_mesh(devices=devs)
    with pytest.raises(configs.ConfigError, match=r"batch_size=6 does not divide by the 4 devices"):
        parallel.check_batch(m4, 1, 6)
    parallel.check_batch(m4, 1, 8)


def test_config_fields_validate_and_may_change_on_resume():
    c = configs.get_config("follower_tiny", ["num_devices=1", "mesh_seed_axis=1"])
    assert (c.num_devices, c.mesh_seed_axis) == (1, 1)
    with pytest.raises(configs.ConfigError, match=r"mesh_seed_axis must be a positive int"):
        configs.get_config("follower_tiny", ["mesh_seed_axis=0"])
    configs.check_resume(c, configs.get_config("follower_tiny", ["num_devices=4", "mesh_seed_axis=2"]))
    with pytest.raises(configs.ConfigError, match=rf"num_devices={jax.device_count() + 1} but only"):
        T.make_train_step(configs.get_config("follower_tiny", [f"num_devices={jax.device_count() + 1}"]),
                          trainlib.tiny_data(), *T.make_agent(configs.get_config("follower_tiny"),
                                                              trainlib.tiny_data()))
