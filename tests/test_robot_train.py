"""One training iteration of a low-level agent on the MJX robot (imitation of the continuous teacher) runs, is
finite and follows the teacher; the robot configs exist.

The training step compiles the whole robot rollout (MJX physics, the renderer, the model and its gradient): 50 s
on the idle 2-core development machine (the slowest single test after the end-to-end studies)."""

from __future__ import annotations

import chex
import jax
import numpy as np
import trainlib

from vlnjax.env.robot import env as robot_env
from vlnjax.train import configs
from vlnjax.train import train as T

trainlib.enable_compile_cache()


def test_robot_configs():
    for name in ("seq2seq_robot", "cma_robot"):
        cfg = configs.get_config(name)
        assert cfg.env == "robot" and cfg.action_space == "lowlevel" and cfg.forcing == "mixed"
        assert configs.get_config(name + "_tiny").max_steps == 12


def test_one_teacher_forced_step_on_the_robot():
    data = trainlib.tiny_data()
    cfg = configs.get_config("seq2seq_robot_tiny", ["forcing=teacher", "batch_size=4", "max_steps=10"])
    fns, agent_cfg = T.make_agent(cfg, data)
    env = T.make_env(cfg, agent_cfg)
    assert isinstance(env, robot_env.RobotEnv) and env.observe == ("view_feat",)
    world, arrays = T.make_world(cfg, data, agent_cfg), data.arrays("train")
    assert world.robot is not None
    state = T.init_train_state(cfg, data, fns, world, arrays, agent_cfg)
    chex.clear_trace_counter()
    step = T.make_train_step(cfg, data, fns, agent_cfg, max_traces=1)
    state, m = step(state, world, arrays)
    m = jax.device_get(m)
    assert int(state.step[0]) == 1 and int(state.bad_step[0]) == -1
    for k, v in m.items():
        assert np.isfinite(v).all(), (k, v)
    assert m["action"][0] > 0 and m["train_steps"][0] > 0
    assert all(np.isfinite(x).all() for x in jax.tree_util.tree_leaves(jax.device_get(state.params)))
