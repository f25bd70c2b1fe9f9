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
            k = view.shape[-1]
            img = feat_lib.pixels(houses, jnp.repeat(hh, k), jnp.repeat(node, k), view.reshape(-1), cfg.render)
            out["cand_pixels"] = img.reshape(view.shape + img.shape[1:])
        else:
            out["cand_feat"] = world.features[hh[..., None], node[..., None], view]
    if need & {"pano_feat", "pano_angle", "pano_depth", "pano_pixels"}:
        out["pano_angle"] = panorama_angles(state)
        if pixels:
            n = C.NUM_VIEWS
            img = feat_lib.pixels(houses, jnp.repeat(hh, n), jnp.repeat(node, n), jnp.tile(jnp.arange(n), hh.shape[0]),
                                  cfg.render)
            out["pano_pixels"] = img.reshape(hh.shape + (n,) + img.shape[1:])
        else:
            out["pano_feat"] = world.features[hh, node]
        if "pano_depth" in need and world.pano_depth is not None:
            out["pano_depth"] = world.pano_depth[hh, node]
    if need & {"view_feat", "view_pixels"}:
        view = view_index(state.heading, state.elevation)
        if pixels:
            out["view_pixels"] = feat_lib.pixels(houses, hh, node, view, cfg.render)
        else:
            out["view_feat"] = world.features[hh, node, view]
    return Observation(**out)
