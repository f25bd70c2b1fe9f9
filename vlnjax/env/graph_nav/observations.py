"""The graph environment's observation function: what a policy sees at a viewpoint (``api.Observation``).

Features mode gathers from the per-viewpoint table ``world.features [H, V, 36, F]``; pixels mode renders RGB-D
images with the raycaster (``vlnjax.env.perception``) at the same views. Which fields are built is the
environment's ``observe`` tuple (a model's ``required_obs()``); ``node``, ``pose``, ``t``, ``action_mask`` and
``cand_node`` are always there (they cost nothing).
"""

from __future__ import annotations

import jax.numpy as jnp

from vlnjax.env import constants as C
from vlnjax.env.api import CANDIDATE_FIELDS, Observation, World  # noqa: F401  (CANDIDATE_FIELDS: the default)
from vlnjax.env.graph_nav import dynamics
from vlnjax.env.graph_nav.geometry import (
    angle_feature,
    neighbour_geometry,
    rel_angle,
    view_angles,
    view_index,
)
from vlnjax.env.perception import features as feat_lib
from vlnjax.env.world.types import Houses

OBS_FIELDS = ("cand_feat", "cand_angle", "cand_mask", "pano_feat", "pano_angle", "pano_depth", "view_feat",
              "cand_pixels", "pano_pixels", "view_pixels")


def candidate_views(houses: Houses, state):
    """Per neighbour slot: the panorama view containing it [B, K], its relative angle feature [B, K, 128], mask."""
    hh, node = state.house, state.node
    heading, elev = neighbour_geometry(houses, hh, node)
    ang = angle_feature(rel_angle(heading - state.heading[..., None]), elev - state.elevation[..., None])
    return view_index(heading, elev), ang, houses.nbr_mask[hh, node]


def candidates(houses: Houses, features, state):
    """Candidate observations (panoramic action space): cand_feat [B, K, F] (feature of the view containing each
    neighbour), cand_angle [B, K, 128], mask [B, K] bool. ``features``: [H, V, 36, F] (any float dtype)."""
    view, ang, mask = candidate_views(houses, state)
    feat = features[state.house[..., None], state.node[..., None], view]
    return feat, ang, mask


def panorama(houses: Houses, features, state):
    """All 36 views at the current viewpoint: feat [B, 36, F] and their relative angle features [B, 36, 128]."""
    feat = features[state.house, state.node]
    return feat, panorama_angles(state)


def panorama_angles(state):
    vh, ve = view_angles()
    return angle_feature(rel_angle(vh - state.heading[..., None]), ve - state.elevation[..., None])


def candidate_table(houses: Houses, features):
    """[H, V, K, F]: for every viewpoint and neighbour slot, the feature of the panorama view containing that
    neighbour (what ``candidates`` gathers per step; the view depends only on the graph). Jittable."""
    h, v = houses.vp_mask.shape
    hh = jnp.broadcast_to(jnp.arange(h)[:, None], (h, v))
    nn = jnp.broadcast_to(jnp.arange(v)[None, :], (h, v))
    heading, elev = neighbour_geometry(houses, hh, nn)
    return features[hh[..., None], nn[..., None], view_index(heading, elev)]


def pixel_table(houses: Houses, render_cfg, batch: int = 4096):
    """[H, V, 36, h, w, 4] rendered RGB-D views of every viewpoint (padded viewpoints render their slot's
    position, unused). The graph environment only ever looks from viewpoints at the 36 view directions, so
    pixels mode can gather from this table instead of rendering inside every step."""
    h, v = houses.vp_mask.shape
    idx = jnp.stack(jnp.meshgrid(jnp.arange(h), jnp.arange(v), jnp.arange(C.NUM_VIEWS), indexing="ij"), -1)
    idx = idx.reshape(-1, 3)
    chunks = [feat_lib.pixels(houses, c[:, 0], c[:, 1], c[:, 2], render_cfg) for c in
              (idx[i: i + batch] for i in range(0, idx.shape[0], batch))]
    img = jnp.concatenate(chunks, 0)
    return img.reshape((h, v, C.NUM_VIEWS) + img.shape[1:])


def _pixels(world: World, cfg, house, node, view):
    """Rendered views [..., h, w, 4] of (house, node, view) index arrays: from ``world.pixels`` when present."""
    if world.pixels is not None:
        return world.pixels[house, node, view]
    flat = [x.reshape(-1) for x in jnp.broadcast_arrays(house, node, view)]
    img = feat_lib.pixels(world.houses, *flat, cfg.render)
    return img.reshape(jnp.broadcast_shapes(house.shape, node.shape, view.shape) + img.shape[1:])


def observe(world: World, state, cfg) -> Observation:
    """The Observation of ``state`` for an environment config ``cfg`` (fields ``observe``, ``obs_mode``,
    ``render``, ``action_space``, ``hfov_deg``). Jittable."""
    houses = world.houses
    need = set(cfg.observe)
    unknown = need - set(OBS_FIELDS)
    if unknown:
        raise ValueError(f"GraphNavEnv.observe: unknown Observation field(s) {sorted(unknown)}; known: {OBS_FIELDS}")
    hh, node = state.house, state.node
    out = dict(
        node=node, t=state.t, action_mask=dynamics.action_mask(houses, state, cfg), cand_node=houses.nbr[hh, node],
        pose=jnp.stack([state.x, state.y, state.heading, state.elevation], -1),
    )
    pixels = cfg.obs_mode == "pixels"
    if need & {"cand_feat", "cand_angle", "cand_mask", "cand_pixels"}:
        view, out["cand_angle"], out["cand_mask"] = candidate_views(houses, state)
        if pixels:
            out["cand_pixels"] = _pixels(world, cfg, hh[..., None], node[..., None], view)
        elif world.cand_features is not None:
            out["cand_feat"] = world.cand_features[hh, node]
        else:
            out["cand_feat"] = world.features[hh[..., None], node[..., None], view]
    if need & {"pano_feat", "pano_angle", "pano_depth", "pano_pixels"}:
        out["pano_angle"] = panorama_angles(state)
        if pixels:
            out["pano_pixels"] = _pixels(world, cfg, hh[..., None], node[..., None], jnp.arange(C.NUM_VIEWS))
        else:
            out["pano_feat"] = world.features[hh, node]
        if "pano_depth" in need and world.pano_depth is not None:
            out["pano_depth"] = world.pano_depth[hh, node]
    if need & {"view_feat", "view_pixels"}:
        view = view_index(state.heading, state.elevation)
        if pixels:
            out["view_pixels"] = _pixels(world, cfg, hh, node, view)
        else:
            out["view_feat"] = world.features[hh, node, view]
    return Observation(**out)
