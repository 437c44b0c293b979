"""The worlds the neural hierarchy trains on, by name, and what each knows about itself.

A world is a :class:`~envs.goal_env.MultiGoalEnv` plus what the scripts need around it: the start
options of an evaluation episode, the shortest path where one is known, and how to draw it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from envs.goal_env import MultiGoalEnv
from envs.maze import MazeError

WORLDS = ("grid", "point-maze", "point-arena", "hand")
DEFAULT_MAZES = {"grid": "open", "point-maze": "u_maze"}


@dataclass
class WorldSettings:
    """The slice of a config that builds a world."""

    world: str
    maze: str
    train_goals: list
    max_episode_steps: int
    physics: dict[str, float]
    render_mode: str | None = None
    start_noise: float = 0.0


def goal_cells(goals: list) -> list[tuple[int, int]]:
    """Maze worlds' goals are (row, col) cells; a non-integer entry is a one-line error."""
    cells = []
    for g in goals:
        if len(g) != 2 or any(not float(v).is_integer() for v in g):
            raise MazeError(f"goal {list(g)} is not a cell; write it as ROW,COL integers")
        cells.append((int(g[0]), int(g[1])))
    return cells


def check_maze_goals(s: WorldSettings) -> None:
    """The maze and goal checks that need no physics (a goal in a wall, a malformed maze
    file), so they answer before the world's heavy imports; the world repeats them."""
    if s.world not in DEFAULT_MAZES:
        return
    from envs.maze import load_maze

    spec = load_maze(s.maze or DEFAULT_MAZES[s.world])
    if s.train_goals:
        spec.with_goals(goal_cells(s.train_goals))


def make_world(s: WorldSettings) -> MultiGoalEnv:
    """The world named ``s.world``; a bad name, maze or goal raises a one-line error."""
    steps = s.max_episode_steps or None
    if s.world == "grid":
        from envs.grid import GridMaze

        return GridMaze(
            s.maze or DEFAULT_MAZES["grid"],
            obs_mode="onehot",
            max_episode_steps=steps,
            train_goals=goal_cells(s.train_goals),
        )
    if s.world == "point-maze":
        from envs.point import PointMaze

        return PointMaze(
            s.maze or DEFAULT_MAZES["point-maze"],
            train_goals=goal_cells(s.train_goals),
            max_episode_steps=steps,
            position_noise=s.start_noise,
            physics=s.physics,
        )
    if s.world == "point-arena":
        from envs.point import PointArena

        return PointArena(
            train_goals=[list(g) for g in s.train_goals] or None,
            max_episode_steps=steps or 200,
            physics=s.physics,
        )
    if s.world == "hand":
        from envs.hand import HandReach

        return HandReach(
            train_goals=[list(g) for g in s.train_goals] or None,
            max_episode_steps=steps or 50,
            render_mode=s.render_mode,
        )
    raise MazeError(f"unknown world {s.world!r}; choose one of {', '.join(WORLDS)}")


def reset_options(env: MultiGoalEnv, goal: Any) -> dict:
    """Evaluation episodes start where training episodes do: the world's (first) start."""
    options: dict = {"goal": goal}
    spec = getattr(env, "spec_maze", None)
    if spec is not None:
        options["start"] = spec.starts[0]
    return options


def optimal_length(env: MultiGoalEnv, goal: Any) -> int | None:
    """BFS steps from the start to ``goal`` on the grid; None where no shortest path is known."""
    from envs.grid import GridMaze

    if not isinstance(env, GridMaze):
        return None
    spec = env.spec_maze
    return int(spec.distances[spec.index(spec.starts[0]), spec.index(goal)])
