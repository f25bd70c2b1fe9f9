"""The safety monitor: budgets per sub-task, and the MJX robot's clearance watch (host side, between control ticks).

The robot is driven in short control ticks (``RobotDriver``: ``tick_substeps`` physics substeps each, 0.1 s by
default) so the monitor sees it ten times a second, like a robot's safety layer:

- **clearance**: after each tick the chassis' distance to every wall and obstacle surface (``physics.surface_distances``,
  exact for the capsule walls) and its rate of change; the robot is halted when it is closing in on a surface and
  ``clearance + rate * lookahead_s < threshold`` (the clearance it would have ``lookahead_s`` later; a robot driving
  parallel to a wall is not stopped). Halting = zero wheel speed for ``settle_ticks`` ticks, then the event
  "blocked: stopped 0.12 m from a wall" with the clearance it came to rest at.
- **collision**: a tick whose action the physics ended on contact (``RobotEnv``'s ``collided``, counted in the
  state) halts at once ("collision: ...").
- **budget**: each sub-task has ``Budget.steps`` decisions (graph actions / waypoints) and ``Budget.seconds`` of
  wall-clock (graph) or simulated time (robot); past either it is ended ("gave up: ...").

``decide(history, cfg)`` is the pure rule (tested on hand-made clearances); ``RobotDriver`` applies it.
"""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class MonitorConfig:
    threshold: float = 0.06  # metres: halt before the predicted clearance falls below this
    lookahead_s: float = 0.15  # seconds of closing speed extrapolated (0.3 s / 0.10 m halted it at door frames)
    settle_ticks: int = 3  # ticks of zero command after a halt
    enabled: bool = True  # False: drive unmonitored (the physics still ends a motion on contact)

    def __post_init__(self):
        if not self.threshold >= 0 or not self.lookahead_s >= 0 or self.settle_ticks < 0:
            raise ValueError(f"MonitorConfig: threshold / lookahead_s / settle_ticks must be >= 0, got {self}")


@dataclasses.dataclass(frozen=True)
class Budget:
    steps: int = 15  # decisions per sub-task (graph actions or waypoints)
    seconds: float = 120.0  # wall-clock (graph) / simulated seconds (robot) per sub-task

    def __post_init__(self):
        if self.steps < 1 or not self.seconds > 0:
            raise ValueError(f"Budget: steps must be >= 1 and seconds > 0, got {self}")


@dataclasses.dataclass(frozen=True)
class Halt:
    reason: str  # "clearance" | "collision"
    clearance: float  # metres at the halt decision
    surface: str  # "wall" | "obstacle"


def decide(clearance: float, previous: float | None, dt: float, collided: bool, surface: str,
           cfg: MonitorConfig) -> Halt | None:
    """Halt or carry on after one control tick: ``clearance`` now (metres to the nearest surface), ``previous`` the
    clearance a tick earlier (None on the first), ``dt`` seconds per tick."""
    if not cfg.enabled:
        return None
    if collided:
        return Halt("collision", clearance, surface)
    if previous is None:
        return Halt("clearance", clearance, surface) if clearance < cfg.threshold and cfg.lookahead_s == 0 else None
    rate = (clearance - previous) / dt
    if rate < 0 and clearance + rate * cfg.lookahead_s < cfg.threshold:
        return Halt("clearance", clearance, surface)
    return None


def blocked_message(clearance: float, surface: str) -> str:
    return f"blocked: stopped {max(clearance, 0.0):.2f} m from {'a wall' if surface == 'wall' else 'an obstacle'}"
