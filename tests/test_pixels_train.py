"""Pixels mode end to end: the environment serves rendered RGB-D views (a table rendered once from the floor plans,
equal to rendering on the fly), and a tiny pixel agent (CNN encoder) trains one step with finite losses."""

from __future__ import annotations

import jax
import numpy as np
import trainlib

from vlnjax.env.graph_nav import GraphNavEnv
from vlnjax.env.perception import render as render_lib
from vlnjax.train import configs
from vlnjax.train import train as T

trainlib.enable_compile_cache()
RENDER = render_lib.RenderConfig(height=8, width=8)


def test_pixel_table_equals_rendering_on_the_fly():
    data = trainlib.tiny_data()
    on_the_fly = GraphNavEnv(observe=("cand_pixels", "cand_angle", "cand_mask"), obs_mode="pixels", render=RENDER)
    world = data.world()
    table = data.world(pixels=RENDER)
    ep = jax.tree.map(lambda x: x[:3], data.arrays("val_unseen").episodes)
    a, _ = on_the_fly.reset(world, ep)
    b, _ = on_the_fly.reset(table, ep)
    assert a.cand_pixels.shape == (3, data.houses.max_neighbours, 8, 8, 4) and a.cand_feat is None
    np.testing.assert_allclose(np.asarray(a.cand_pixels), np.asarray(b.cand_pixels), atol=1e-6)
    rgb = np.asarray(a.cand_pixels)[..., :3]
    assert rgb.min() >= 0.0 and rgb.max() <= 1.0 and rgb.std() > 0.01  # real images, not blanks


def test_a_tiny_pixel_agent_trains_one_step():
    data = trainlib.subset(trainlib.tiny_data(), train=8)
    cfg = configs.get_config("follower_tiny", ["model.obs_mode=pixels", "model.cnn_channels=4,8", "model.cnn_strides=2,2",
                                               "model.cnn_out=16", "seeds=0", "batch_size=4", "max_steps=3",
                                               "image_size=8"])
    fns, agent_cfg = T.make_agent(cfg, data)
    env = T.make_env(cfg, agent_cfg)
    assert env.obs_mode == "pixels" and "cand_pixels" in env.observe and "pano_pixels" in env.observe
    assert env.render == RENDER
    world = T.make_world(cfg, data, agent_cfg)
    assert world.pixels.shape[-3:] == (8, 8, 4)
    arrays = data.arrays("train")
    state = T.init_train_state(cfg, data, fns, world, arrays, agent_cfg)
    before = [np.asarray(x) for x in jax.tree_util.tree_leaves(state.params)]  # the step donates its input
    state, m = T.make_train_step(cfg, data, fns, agent_cfg)(state, world, arrays)
    assert int(state.step[0]) == 1 and int(state.bad_step[0]) == -1
    assert np.isfinite(float(m["loss"][0])) and float(m["action"][0]) > 0
    after = jax.tree_util.tree_leaves(state.params)
    assert any(float(np.abs(x - np.asarray(y)).max()) > 0 for x, y in zip(before, after))  # it learned
