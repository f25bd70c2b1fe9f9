"""Which objects a viewpoint's panorama shows: ``visible_objects(houses, house_idx, node) -> [N, O] bool``.

An object is visible from a viewpoint when at least one pixel of one of the 36 panorama views (rendered by
``render.render_panorama_batch`` at ``resolution`` x ``resolution``, 60 deg vertical FOV, as the view features'
renders) shows it. Used to check that the landmarks an instruction names are visible along the route it describes.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from vlnjax.env.perception import render as R
from vlnjax.env.world.types import Houses


@functools.partial(jax.jit, static_argnames=("cfg", "num_objects"))
def _visible(scene, vp_pos, house_idx, node, cfg: R.RenderConfig, num_objects: int):
    view = R.render_panorama_batch(scene, house_idx, vp_pos[house_idx, node], cfg)  # leaves [N, 36, h, w]
    ids = view.obj.reshape(view.obj.shape[0], -1)  # [N, 36 h w], -1 = no object
    hit = jnp.zeros((ids.shape[0], num_objects + 1), bool).at[jnp.arange(ids.shape[0])[:, None],
                                                              jnp.where(ids >= 0, ids, num_objects)].set(True)
    return hit[:, :num_objects]


def visible_objects(houses: Houses, house_idx, node, resolution: int = 32, chunk: int = 64) -> np.ndarray:
    """[N, O] bool: object o of house ``house_idx[i]`` is seen by the panorama at viewpoint ``node[i]``."""
    house_idx = np.asarray(house_idx, np.int32).reshape(-1)
    node = np.asarray(node, np.int32).reshape(-1)
    num_objects = int(np.asarray(houses.obj_mask).shape[1])
    cfg = R.RenderConfig(height=resolution, width=resolution, vfov_deg=60.0)
    scene = jax.tree_util.tree_map(jnp.asarray, R.scene_of(houses))
    vp_pos = jnp.asarray(houses.vp_pos)
    out = np.zeros((len(node), num_objects), bool)
    for s in range(0, len(node), chunk):
        part = slice(s, min(s + chunk, len(node)))
        n = part.stop - part.start
        hi = np.resize(house_idx[part], chunk)  # pad to one shape: one compile
        ni = np.resize(node[part], chunk)
        out[part] = np.asarray(_visible(scene, vp_pos, jnp.asarray(hi), jnp.asarray(ni), cfg, num_objects))[:n]
    return out & np.asarray(houses.obj_mask)[house_idx]
