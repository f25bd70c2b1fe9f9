"""``GraphNavEnv``: the viewpoint-graph environment behind the ``vlnjax.env.api`` interface.

    env = GraphNavEnv(action_space="panoramic", max_steps=15, observe=("cand_feat", "cand_angle", "cand_mask"))
    obs, state = env.reset(world, episodes, key)
    obs, state, reward, done, info = env.step(world, state, action, key)

The dynamics are in ``dynamics`` (state, transition, teacher), the observation function in ``observations``, the
reward terms in ``rewards``. Everything is jittable and batched over episodes; the key is unused (the graph is
deterministic) but part of the interface.
"""

from __future__ import annotations

import dataclasses
from typing import Optional

import jax.numpy as jnp

from vlnjax.env.api import Observation, World
from vlnjax.env.graph_nav import dynamics, observations, rewards
from vlnjax.env.perception import render as render_lib
from vlnjax.env.world.types import Episodes

OBS_MODES = ("features", "pixels")


@dataclasses.dataclass(frozen=True)
class GraphNavEnv:
    action_space: str = "panoramic"  # "panoramic" | "lowlevel"
    max_steps: int = 15  # R2R agents: ~15 panoramic steps; low-level needs more (e.g. 40)
    hfov_deg: float = 75.0  # R2R simulator: 640x480 at 60 deg vertical FOV -> ~75 deg horizontal
    observe: tuple = observations.CANDIDATE_FIELDS  # Observation fields to build (a model's required_obs())
    obs_mode: str = "features"  # "pixels": the *_pixels fields are rendered by the raycaster
    render: Optional[render_lib.RenderConfig] = None  # pixels mode (default RenderConfig(16 x 16))
    reward_cfg: rewards.RewardConfig = rewards.RewardConfig()

    def __post_init__(self):
        if self.action_space not in dynamics.ACTION_SPACES:
            raise ValueError(f"GraphNavEnv.action_space must be one of {dynamics.ACTION_SPACES}, got "
                             f"{self.action_space!r}")
        if not isinstance(self.max_steps, int) or self.max_steps < 1:
            raise ValueError(f"GraphNavEnv.max_steps must be a positive int, got {self.max_steps!r}")
        if self.obs_mode not in OBS_MODES:
            raise ValueError(f"GraphNavEnv.obs_mode must be one of {OBS_MODES}, got {self.obs_mode!r}")
        if self.obs_mode == "pixels" and self.render is None:
            object.__setattr__(self, "render", render_lib.RenderConfig(height=16, width=16))
        object.__setattr__(self, "observe", tuple(self.observe))

    # -- the interface ---------------------------------------------------------------------------

    def num_actions(self, world: World) -> int:
        return dynamics.num_actions(self.action_space, world.houses)

    def reset(self, world: World, episodes: Episodes, key=None) -> tuple[Observation, dynamics.GraphState]:
        state = dynamics.initial_state(world.houses, episodes)
        return self.observation(world, state), state

    def step(self, world: World, state: dynamics.GraphState, action, key=None):
        new = dynamics.transition(world.houses, state, action, self)
        reward = rewards.reward(world, state, new, self.reward_cfg)
        return self.observation(world, new), new, reward, new.done, {"stopped": new.stopped}

    def observation(self, world: World, state) -> Observation:
        return observations.observe(world, state, self)

    def teacher_action(self, world: World, state) -> jnp.ndarray:
        return dynamics.teacher_action(world.houses, state, self)

    def labels(self, world: World, state) -> dict:
        """Per-step supervision at the current viewpoint x_t (privileged):
        ``progress_target`` = clip(1 - d(x_t, goal) / d(x_0, goal), -1, 1) (the SMNA progress monitor's target: 0 at
        the start, 1 at the goal, negative when farther than the start; 1 when start == goal) and ``room_target``
        = the room category of x_t (-1 unknown)."""
        dist = world.houses.dist
        d0 = dist[state.house, state.start, state.goal]
        d_t = dist[state.house, state.node, state.goal]
        progress = jnp.where(d0 > 0, jnp.clip(1.0 - d_t / jnp.where(d0 > 0, d0, 1.0), -1.0, 1.0), 1.0)
        return {"progress_target": progress, "room_target": world.room_label[state.house, state.node]}

    def record(self, state):
        return state.node
