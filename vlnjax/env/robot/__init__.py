"""The MJX robot (continuous VLN-CE-style mode): physics, controllers and RobotEnv (model / physics / control / env)
and its geometry (grid: occupancy and geodesic fields; teacher: the low-level geodesic follower; metrics: R2R
metrics on driven trajectories)."""
