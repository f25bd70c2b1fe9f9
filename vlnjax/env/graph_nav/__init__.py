"""The viewpoint-graph environment (R2R's discrete navigation graph).

    env.py           GraphNavEnv: reset / step / teacher_action / labels / record (the vlnjax.env.api interface)
    dynamics.py      GraphState, action spaces (panoramic, low-level), the transition, the shortest-path teacher
    observations.py  the observation function: candidates, panorama, current view, rendered pixels
    rewards.py       composable reward terms (distance gained, success bonus)
    geometry.py      headings, elevations, panorama view indices, EnvDrop angle features
"""

from vlnjax.env.graph_nav.dynamics import (  # noqa: F401
    DOWN,
    FORWARD,
    LEFT,
    NUM_LOWLEVEL_ACTIONS,
    RIGHT,
    STOP,
    UP,
    GraphState,
)
from vlnjax.env.graph_nav.env import GraphNavEnv  # noqa: F401
from vlnjax.env.graph_nav.rewards import RewardConfig  # noqa: F401
