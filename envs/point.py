"""MuJoCo point-mass worlds behind the multi-goal interface.

* :class:`PointMaze`: gymnasium-robotics' PointMaze built from a :class:`~envs.maze.MazeSpec`, so
  one maze file drives the grid and the continuous world; goals are free cells (placed at the cell
  centre), the episode ends on success (``continuing_task=False``).
* :class:`PointArena`: dm_control's ``point_mass`` physics, an open square arena with goals
  anywhere on the plane; by default a ring around the centre ("move away from the centre in
  different directions").

Both can scale the point's mass, joint damping and actuator gear (physics transfer).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces

from envs.goal_env import MultiGoalEnv
from envs.headless import choose_headless_gl
from envs.maze import Cell, MazeError, MazeSpec, load_maze

choose_headless_gl()

SUCCESS_RADIUS_MAZE = 0.45  # gymnasium-robotics' own threshold
SUCCESS_RADIUS_ARENA = 0.03
ARENA_HALF_WIDTH = 0.29  # the joint range of dm_control's point_mass


def scale_physics(model, data, mass: float = 1.0, damping: float = 1.0, gear: float = 1.0) -> None:
    """Multiply the moving bodies' mass, every joint's damping and every actuator's gear.

    ``mj_setConst`` refreshes what the compiler derived from the masses: without it (measured,
    mujoco 3.11) a changed ``body_mass`` leaves the mass matrix, and so the motion, unchanged.
    """
    import mujoco

    for name, value in (("mass", mass), ("damping", damping), ("gear", gear)):
        if not (np.isfinite(value) and value > 0):
            raise MazeError(f"physics {name} scale must be a positive number, got {value}")
    model.body_mass[1:] *= mass
    model.dof_damping[:] *= damping
    model.actuator_gear[:, 0] *= gear
    mujoco.mj_setConst(model, data)


class PointMaze(MultiGoalEnv[Cell]):
    """A point mass in the maze of ``maze``; goals are its free cells other than the start."""

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(
        self,
        maze: str | MazeSpec | list = "u_maze",
        train_goals: list[Cell] | None = None,
        max_episode_steps: int | None = None,
        position_noise: float = 0.0,
        physics: dict[str, float] | None = None,
        render_mode: str | None = None,
    ) -> None:
        from gymnasium_robotics.envs.maze.point_maze import PointMazeEnv

        self.spec_maze = spec = load_maze(maze)
        if spec.scale != 1.0:
            raise MazeError("PointMaze needs a maze with cell size 1 (gymnasium-robotics' scale)")
        maze_map, self._map_offset = spec.to_maze_map(), 0
        if not (spec.walls[[0, -1]].all() and spec.walls[:, [0, -1]].all()):
            # the grid's border is a wall; without one the mass would roll off the maze. A
            # ring of walls moves no cell's position (the map stays centred), only its index
            width = spec.shape[1] + 2
            maze_map = [[1] * width, *([1, *row, 1] for row in maze_map), [1] * width]
            self._map_offset = 1
        self._env = PointMazeEnv(
            maze_map=maze_map,
            continuing_task=False,
            reset_target=False,
            render_mode=render_mode,
        )
        self._env.position_noise_range = position_noise
        scale_physics(self._env.model, self._env.data, **(physics or {}))
        self.observation_space = self._env.observation_space
        self.action_space = self._env.action_space
        self.render_mode = render_mode
        self.max_episode_steps = max_episode_steps or max(100, 50 * int(spec.distances.max()))
        starts = set(spec.starts)
        self.goals = [c for c in spec.free_cells if c not in starts]
        self.set_train_goals(train_goals or list(spec.goals) or [self.goals[-1]])
        self.goal = self.train_goals[0]
        self._t = 0

    def check_goal(self, goal: Any) -> Cell:
        cell = self.spec_maze.check_cell(goal, "goal")
        self.spec_maze.check_reachable(cell)
        if cell in self.spec_maze.starts:
            raise MazeError(f"goal {cell} is the start cell; choose another free cell")
        return cell

    @property
    def start_noise(self) -> float:
        return float(self._env.position_noise_range)

    def goal_vector(self, goal: Any) -> np.ndarray:
        return np.asarray(self.spec_maze.cell_to_xy(self.check_goal(goal)), dtype=np.float64)

    def _on_goal_changed(self) -> None:
        self._env.goal = self.spec_maze.cell_to_xy(self.goal)
        self._env.update_target_site_pos()

    def is_success(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        return np.linalg.norm(achieved_goal - desired_goal, axis=-1) <= SUCCESS_RADIUS_MAZE

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._choose_goal(options)
        spec = self.spec_maze
        if options and options.get("start") is not None:
            start = spec.check_cell(options["start"], "start")
        else:
            start = spec.starts[int(self.np_random.integers(len(spec.starts)))]
        offset = self._map_offset
        cells = {"goal_cell": np.array(self.goal) + offset, "reset_cell": np.array(start) + offset}
        obs, info = self._env.reset(seed=seed, options=cells)
        self._t = 0
        info["is_success"] = info["success"]
        return obs, info

    def step(self, action):
        obs, reward, terminated, _, info = self._env.step(action)
        self._t += 1
        info["is_success"] = info["success"]
        return obs, reward, terminated, self._t >= self.max_episode_steps and not terminated, info

    def plot_xy(self, achieved_goal) -> np.ndarray:
        """Maze-picture (col, row) coordinates of physical (x, y) positions."""
        xy = np.asarray(achieved_goal, dtype=np.float64)
        h, w = self.spec_maze.shape
        col = xy[..., 0] + w / 2 - 0.5
        row = h / 2 - xy[..., 1] - 0.5
        return np.stack([col, row], axis=-1)

    def goal_point(self, goal: Any) -> np.ndarray:
        return np.asarray(goal, dtype=np.float64)[::-1]

    def render(self):
        return self._env.render()

    def close(self) -> None:
        self._env.close()

    @property
    def model(self):
        return self._env.model


def ring_goals(n: int, radius: float) -> list[np.ndarray]:
    """``n`` goals evenly spaced on a circle around the arena's centre, the first on +x."""
    angles = 2 * np.pi * np.arange(n) / n
    return [np.round([radius * np.cos(a), radius * np.sin(a)], 12) for a in angles]


class PointArena(MultiGoalEnv[np.ndarray]):
    """dm_control's point mass in its walled square arena; goals are points on the plane.

    Starts at rest in the centre. The default goal set is a ring of ``n_goals`` points at
    ``radius``; the even-numbered ones train, the odd-numbered ones are held out.
    """

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 50}
    arena_half_width = ARENA_HALF_WIDTH

    def __init__(
        self,
        goals: list | None = None,
        train_goals: list | None = None,
        n_goals: int = 8,
        radius: float = 0.2,
        max_episode_steps: int = 200,
        physics: dict[str, float] | None = None,
        render_mode: str | None = None,
    ) -> None:
        from dm_control.suite import point_mass

        self.physics = point_mass.Physics.from_xml_string(*point_mass.get_model_and_assets())
        p = self.physics
        scale_physics(p.model.ptr, p.data.ptr, **(physics or {}))
        box = spaces.Box(-np.inf, np.inf, (2,), np.float64)
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(-np.inf, np.inf, (4,), np.float64),
                "achieved_goal": box,
                "desired_goal": box,
            }
        )
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.render_mode = render_mode
        self.max_episode_steps = max_episode_steps
        self.goals = [self.check_goal(g) for g in (goals or ring_goals(n_goals, radius))]
        self.set_train_goals(train_goals or self.goals[::2])
        self.set_goal(self.train_goals[0])
        self._t = 0

    def check_goal(self, goal: Any) -> np.ndarray:
        g = np.asarray(goal, dtype=np.float64)
        if g.shape != (2,) or not np.all(np.isfinite(g)):
            raise MazeError(f"an arena goal is a finite (x, y) pair, got {goal!r}")
        if np.any(np.abs(g) > ARENA_HALF_WIDTH):
            raise MazeError(
                f"goal {g.tolist()} is outside the arena; keep |x|, |y| <= {ARENA_HALF_WIDTH}"
            )
        return g

    def _on_goal_changed(self) -> None:
        self.physics.named.model.geom_pos["target", :2] = self.goal

    def is_success(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        return np.linalg.norm(achieved_goal - desired_goal, axis=-1) <= SUCCESS_RADIUS_ARENA

    def _obs(self) -> dict:
        data = self.physics.data
        pos = data.qpos[:2].copy()
        return {
            "observation": np.concatenate([pos, data.qvel[:2]]),
            "achieved_goal": pos,
            "desired_goal": self.goal.copy(),
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._choose_goal(options)
        self.physics.reset()
        self._t = 0
        obs = self._obs()
        return obs, {"is_success": bool(self.is_success(obs["achieved_goal"], self.goal))}

    def step(self, action):
        self.physics.set_control(np.clip(action, -1.0, 1.0))
        self.physics.step()
        self._t += 1
        obs = self._obs()
        success = bool(self.is_success(obs["achieved_goal"], self.goal))
        truncated = self._t >= self.max_episode_steps and not success
        return obs, float(success), success, truncated, {"is_success": success}

    def render(self):
        return self.physics.render(height=240, width=240, camera_id=0)

    @property
    def model(self):
        return self.physics.model
