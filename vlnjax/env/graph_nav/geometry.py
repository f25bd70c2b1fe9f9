"""Angles on the viewpoint graph (R2R conventions): headings are radians clockwise from +y (heading 0 looks along
+y, pi/2 along +x; the heading from a to b is ``atan2(dx, dy)``), elevation is radians above the horizon."""

from __future__ import annotations

import math

import jax.numpy as jnp

from vlnjax.env import constants as C
from vlnjax.env.world.types import Houses

TURN = math.radians(C.HEADING_STEP)  # 30 deg: one low-level turn, one panorama column / row
TWO_PI = 2.0 * math.pi


def wrap(a):
    """Wrap to [0, 2 pi)."""
    return jnp.mod(a, TWO_PI)


def rel_angle(a):
    """Wrap to (-pi, pi]."""
    return a - TWO_PI * jnp.round(a / TWO_PI)


def neighbour_geometry(houses: Houses, house, node):
    """Absolute heading and elevation from ``node`` to each neighbour slot: [..., K] each."""
    nb = houses.nbr[house, node]
    p0 = houses.vp_pos[house, node]
    p1 = houses.vp_pos[house[..., None], nb]
    d = p1 - p0[..., None, :]
    heading = wrap(jnp.arctan2(d[..., 0], d[..., 1]))
    horiz = jnp.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2)
    elev = jnp.arctan2(d[..., 2], jnp.maximum(horiz, 1e-6))
    return heading, elev


def view_index(heading, elevation):
    """Panorama view (0..35) whose centre is nearest an absolute direction (DESIGN 3.3 order)."""
    hbin = jnp.mod(jnp.round(heading / TURN).astype(jnp.int32), C.NUM_HEADINGS)
    ebin = jnp.clip(jnp.round(elevation / TURN).astype(jnp.int32) + 1, 0, C.NUM_ELEVATIONS - 1)
    return ebin * C.NUM_HEADINGS + hbin


def view_angles():
    """Absolute heading and elevation of the 36 panorama view centres: [36] each."""
    vh = jnp.arange(C.NUM_VIEWS) % C.NUM_HEADINGS * TURN
    ve = (jnp.arange(C.NUM_VIEWS) // C.NUM_HEADINGS - 1) * TURN
    return vh, ve


def angle_feature(rel_heading, elevation):
    """EnvDrop angle feature [sin h, cos h, sin e, cos e] tiled to 128: [..., 128]."""
    f = jnp.stack([jnp.sin(rel_heading), jnp.cos(rel_heading), jnp.sin(elevation), jnp.cos(elevation)], -1)
    return jnp.tile(f, (1,) * (f.ndim - 1) + (C.ANGLE_FEATURE_SIZE // 4,))
