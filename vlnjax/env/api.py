"""The environment API: what every environment implements and every policy sees (gymnax-style).

An environment is a frozen dataclass that holds only its static configuration; everything that changes lives in
explicit pytrees. The houses and their per-viewpoint tables are the ``World`` (like gymnax env params), passed to
every call, so one compiled program serves any stack of houses of the same padded shape::

    obs, state = env.reset(world, episodes, key)
    obs, state, reward, done, info = env.step(world, state, action, key)

Both are pure, jittable and batched over a leading axis B (B episodes at once); finished episodes are frozen (a
step changes nothing in them and returns reward 0). ``vlnjax.env.graph_nav.GraphNavEnv`` (the viewpoint graph,
panoramic or low-level actions) and ``vlnjax.env.robot`` (the MJX robot) implement it; ``vlnjax.env.rollout.rollout``
drives any of them with any ``vlnjax.agents.policy.Policy``.

Besides ``reset`` / ``step`` an environment gives the privileged signals a trainer or an oracle may use, never a
policy: ``teacher_action(world, state)`` (the shortest-path action, the imitation label) and
``labels(world, state)`` (per-step supervision: progress toward the goal, room category). ``record(state)`` is what
the rollout stores per step for the metrics (the viewpoint for the graph; the pose too for the robot), and
``trajectory_length`` is the one rule for how long a trajectory is.
"""

from __future__ import annotations

from typing import Any, Optional, Protocol

import flax.struct as struct
import jax
import jax.numpy as jnp

from vlnjax.env.world.types import Episodes, Houses

Array = Any
CANDIDATE_FIELDS = ("cand_feat", "cand_angle", "cand_mask")
PANORAMA_FIELDS = ("pano_feat", "pano_angle")
PIXEL_FIELDS = {"cand_feat": "cand_pixels", "pano_feat": "pano_pixels", "view_feat": "view_pixels"}


@struct.dataclass
class Observation:
    """What a policy sees at one step (B episodes). Fields an environment does not fill are None.

    node         [B] int32          current viewpoint index (R2R agents know their viewpoint id)
    pose         [B, 4] float32     x, y (metres), heading (R2R: radians clockwise from +y), elevation
    t            [B] int32          actions taken so far
    action_mask  [B, A] bool        valid actions (panoramic: neighbour slots, STOP at index K; low-level:
                                    FORWARD only when a neighbour is inside the field of view)
    cand_feat    [B, K, F]          feature of the view containing each neighbour (panoramic)
    cand_angle   [B, K, 128]        EnvDrop angle feature of each neighbour, relative to the agent
    cand_mask    [B, K] bool        real neighbour slots
    cand_node    [B, K] int32       viewpoint index of each neighbour slot
    pano_feat    [B, 36, F]         the 36 panorama views (12 headings x 3 elevations, DESIGN 3.3 order)
    pano_angle   [B, 36, 128]       their relative angle features
    pano_depth   [B, 36, Fd]        optional per-view depth descriptor (CMA's D in features mode)
    view_feat    [B, F]             the current view only (low-level agents)
    cand_pixels  [B, K, h, w, 4]    RGB in [0, 1] + depth in metres, one rendered image per neighbour (pixels mode)
    pano_pixels  [B, 36, h, w, 4]   the 36 panorama images
    view_pixels  [B, h, w, 4]       the current view image
    teacher      [B] int32          PRIVILEGED: the teacher's action; filled by the rollout only for a policy that
                                    declares ``privileged = True`` (the shortest-path oracle)
    """

    node: Optional[Array] = None
    pose: Optional[Array] = None
    t: Optional[Array] = None
    action_mask: Optional[Array] = None
    cand_feat: Optional[Array] = None
    cand_angle: Optional[Array] = None
    cand_mask: Optional[Array] = None
    cand_node: Optional[Array] = None
    pano_feat: Optional[Array] = None
    pano_angle: Optional[Array] = None
    pano_depth: Optional[Array] = None
    view_feat: Optional[Array] = None
    cand_pixels: Optional[Array] = None
    pano_pixels: Optional[Array] = None
    view_pixels: Optional[Array] = None
    teacher: Optional[Array] = None


@struct.dataclass
class World:
    """Per-house tables on the device, shared by every split (the environment's "params").

    houses      Houses [H, ...]    floor plans, viewpoint graphs, geodesics
    features    [H, V, 36, F]      per-viewpoint panorama features (a constant-zero [H, V, 36, 1] without visual
                                   features)
    room_label  [H, V] int32       room category of each viewpoint, -1 where unknown
    pano_depth  [H, V, 36, Fd]     optional depth descriptors (None when absent)
    cand_features [H, V, K, F]     optional candidate-major copy of ``features``: the view containing neighbour
                                   slot k of viewpoint v (one contiguous [K, F] block per step instead of K rows)
    pixels      [H, V, 36, h, w, 4] optional rendered RGB-D views (pixels mode; rendered on the fly when absent)
    robot       optional tables of the MJX robot (``vlnjax.env.robot.env.RobotTables``: occupancy grids, goal fields)
    """

    houses: Houses
    features: Array
    room_label: Array
    pano_depth: Optional[Array] = None
    cand_features: Optional[Array] = None
    pixels: Optional[Array] = None
    robot: Optional[Any] = None


@struct.dataclass
class Instruction:
    """The instruction a policy is given at ``init`` (B episodes).

    tokens        [B, L] int32   word ids of ``vlnjax.env.language.tokenizer`` (0 = padding)
    slots         optional       a parsed instruction (fixed-size slot arrays) for parse-based navigators
    feature_mask  optional [B, F] a per-episode mask over the visual feature channels (environmental dropout of
                                 augmented instructions: ``vlnjax.train.augment.FeatureDropPolicy`` applies it)
    """

    tokens: Array
    slots: Optional[Any] = None
    feature_mask: Optional[Array] = None


class Environment(Protocol):
    """The interface (structural: any frozen dataclass with these members implements it)."""

    max_steps: int

    def num_actions(self, world: World) -> int: ...

    def reset(self, world: World, episodes: Episodes, key) -> tuple[Observation, Any]: ...

    def step(self, world: World, state, action, key) -> tuple[Observation, Any, Array, Array, dict]: ...

    def teacher_action(self, world: World, state) -> Array: ...

    def labels(self, world: World, state) -> dict: ...

    def record(self, state) -> Any: ...


def trajectory_length(final_state) -> jax.Array:
    """[B] entries of a trajectory: the start plus one per action other than STOP (an R2R results file lists the
    start and the viewpoint after every action; a STOP adds none). Every rollout and decoder uses this rule."""
    return final_state.t - final_state.stopped.astype(jnp.int32) + 1


def freeze(live, new, old):
    """``tree_map(where(live, new, old))`` with ``live`` [B] broadcast over each leaf's trailing dims: finished
    episodes keep their old values (env states, policy carries)."""

    def sel(n, o):
        return jnp.where(live.reshape(live.shape + (1,) * (n.ndim - live.ndim)), n, o)

    return jax.tree_util.tree_map(sel, new, old)
