"""Pytrees of the environment: a stacked batch of houses and a batch of episodes.

Every array is padded to a fixed size with a mask so that batches of houses stack and
functions jit once. Leading dimension H (houses) or N (episodes). Padded neighbour slots
point at the node itself (so gathers are always in range) and carry ``nbr_mask=False``.

Headings follow R2R: radians clockwise from +y (heading 0 looks along +y, pi/2 along +x);
the heading from a to b is ``atan2(dx, dy)``. Elevation is radians above the horizon.
"""

from __future__ import annotations

import flax.struct as struct
import jax
import jax.numpy as jnp
import numpy as np


@struct.dataclass
class Houses:
    """A stack of H houses. Sizes: R rooms, W wall segments, D doors, O objects, V viewpoints, K neighbours."""

    # Rooms (axis-aligned rectangles of the floor plan).
    room_box: jax.Array  # [H, R, 4] float32 (x0, y0, x1, y1) metres
    room_type: jax.Array  # [H, R] int32 index into ROOM_TYPES
    room_mask: jax.Array  # [H, R] bool
    # Room appearance (world.appearance; v1: the category's colour, plain, names -1; v2: drawn per room instance).
    room_wall_rgb: jax.Array  # [H, R, 3] float32 in [0, 1]
    room_floor_rgb: jax.Array  # [H, R, 3] float32
    room_ceiling_rgb: jax.Array  # [H, R, 3] float32
    room_wall_pattern: jax.Array  # [H, R] int32 index into WALL_PATTERNS
    room_floor_pattern: jax.Array  # [H, R] int32 index into FLOOR_PATTERNS
    room_wall_colour: jax.Array  # [H, R] int32 index into WALL_COLOURS (-1: v1)
    room_floor_material: jax.Array  # [H, R] int32 index into FLOOR_MATERIALS (-1: v1)
    room_ceiling_colour: jax.Array  # [H, R] int32 index into CEILING_COLOURS (-1: v1)
    # Walls: 2-D segments, each the face of one room (walls have thickness, faces are distinct).
    wall_seg: jax.Array  # [H, W, 4] float32 (x0, y0, x1, y1)
    wall_room: jax.Array  # [H, W] int32 room index whose face this is
    wall_mask: jax.Array  # [H, W] bool
    # Doors: openings between two rooms (or a room and outdoors).
    door_pos: jax.Array  # [H, D, 2] float32 centre of the opening
    door_rooms: jax.Array  # [H, D, 2] int32 the two room indices
    door_mask: jax.Array  # [H, D] bool
    # Objects: vertical cylinders (x, y, radius) spanning heights z0..z1.
    obj_pos: jax.Array  # [H, O, 2] float32
    obj_radius: jax.Array  # [H, O] float32
    obj_z: jax.Array  # [H, O, 2] float32 (z0, z1)
    obj_class: jax.Array  # [H, O] int32 index into OBJECT_CLASSES
    obj_colour: jax.Array  # [H, O] int32 index into COLOURS
    obj_room: jax.Array  # [H, O] int32 room index
    obj_mask: jax.Array  # [H, O] bool
    # Viewpoints and the navigation graph.
    vp_pos: jax.Array  # [H, V, 3] float32 camera position (x, y, z)
    vp_room: jax.Array  # [H, V] int32 room index (-1 where unknown, e.g. real scans)
    vp_mask: jax.Array  # [H, V] bool
    nbr: jax.Array  # [H, V, K] int32 neighbour viewpoint index (self where padded)
    nbr_mask: jax.Array  # [H, V, K] bool
    edge_len: jax.Array  # [H, V, K] float32 metres (0 where padded)
    dist: jax.Array  # [H, V, V] float32 geodesic metres (inf where unreachable or padded)
    next_hop: jax.Array  # [H, V, V] int32 first node after i on a shortest i->j path (j if i == j; -1 unreachable)

    @property
    def num_houses(self) -> int:
        return self.vp_pos.shape[0]

    @property
    def max_viewpoints(self) -> int:
        return self.vp_pos.shape[1]

    @property
    def max_neighbours(self) -> int:
        return self.nbr.shape[2]

    def num_viewpoints(self) -> jax.Array:
        return self.vp_mask.sum(-1)

    def index(self, h) -> "Houses":
        """One house (h an int) or a gathered batch (h an int array)."""
        return jax.tree_util.tree_map(lambda x: x[h], self)


@struct.dataclass
class Episodes:
    """N navigation episodes. Reference path padded to L nodes with its last node."""

    house: jax.Array  # [N] int32 index into the Houses stack
    start: jax.Array  # [N] int32 viewpoint
    goal: jax.Array  # [N] int32 viewpoint
    path: jax.Array  # [N, L] int32 reference path (start .. goal), padded with goal
    path_len: jax.Array  # [N] int32 number of nodes on the reference path
    heading: jax.Array  # [N] float32 start heading (radians, R2R convention)
    distance: jax.Array  # [N] float32 geodesic start-goal metres
    path_id: jax.Array  # [N] int32

    @property
    def size(self) -> int:
        return self.house.shape[0]

    def index(self, i) -> "Episodes":
        return jax.tree_util.tree_map(lambda x: x[i], self)


def to_numpy(tree):
    return jax.tree_util.tree_map(np.asarray, tree)


def to_device(tree):
    return jax.tree_util.tree_map(jnp.asarray, tree)


def stack(trees):
    """Stack a list of same-shape pytrees along a new leading axis (numpy, host side)."""
    return jax.tree_util.tree_map(lambda *xs: np.stack(xs), *trees)


def take(tree, rows):
    """Rows ``rows`` of every leaf (NumPy or device arrays alike): ``tree_map(lambda x: x[rows], tree)``."""
    return jax.tree_util.tree_map(lambda x: x[rows], tree)
