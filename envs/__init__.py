"""Worlds behind one multi-goal interface. Importing this package registers the ``ihrl/*`` ids.

>>> import gymnasium, envs
>>> env = gymnasium.make("ihrl/GridMaze-v0", maze="four_rooms")
"""

from gymnasium.envs.registration import register, registry

try:  # gymnasium-robotics prints a notice on stderr about its Adroit envs (unused here)
    from farama_notifications import notifications

    notifications.pop("gymnasium_robotics", None)
except ImportError:
    pass

from envs.goal_env import MultiGoalEnv
from envs.grid import BatchedGridMaze, GridMaze
from envs.maze import DEFAULT_MAZE, MazeError, MazeSpec, builtin_names, load_maze

__all__ = [
    "DEFAULT_MAZE",
    "BatchedGridMaze",
    "GridMaze",
    "MazeError",
    "MazeSpec",
    "MultiGoalEnv",
    "builtin_names",
    "load_maze",
]

# Every id works with no argument: each entry point defaults to a built-in world.
ENV_IDS = {
    "ihrl/GridMaze-v0": "envs.grid:GridMaze",
    "ihrl/PointMaze-v0": "envs.point:PointMaze",
    "ihrl/PointArena-v0": "envs.point:PointArena",
    "ihrl/HandReach-v0": "envs.hand:HandReach",
}

for env_id, entry_point in ENV_IDS.items():
    if env_id not in registry:
        register(id=env_id, entry_point=entry_point, disable_env_checker=False)
