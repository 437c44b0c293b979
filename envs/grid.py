"""The discrete grid maze: one gymnasium env, and a numpy-batched twin for fast tabular work."""

from __future__ import annotations

from typing import Any, ClassVar, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from envs.goal_env import MultiGoalEnv
from envs.maze import DEFAULT_MAZE, MOVES, Cell, MazeError, MazeSpec, load_maze

ObsMode = Literal["index", "coords", "onehot"]
OBS_MODES: tuple[str, ...] = ("index", "coords", "onehot")


def encode_states(spec: MazeSpec, obs_mode: str) -> tuple[gym.Space, list]:
    """Observation space and the per-state encodings (state index, (row, col) in [0,1], one-hot)."""
    n = spec.n_states
    if obs_mode == "index":
        return spaces.Discrete(n), [np.int64(i) for i in range(n)]
    if obs_mode == "coords":
        h, w = spec.shape
        scale = np.array([max(h - 1, 1), max(w - 1, 1)], dtype=np.float32)
        codes = [np.asarray(cell, dtype=np.float32) / scale for cell in spec.free_cells]
        return spaces.Box(0.0, 1.0, (2,), np.float32), codes
    if obs_mode == "onehot":
        return spaces.Box(0.0, 1.0, (n,), np.float32), list(np.eye(n, dtype=np.float32))
    raise MazeError(f"unknown obs_mode {obs_mode!r}; choose one of {', '.join(OBS_MODES)}")


class GridMaze(MultiGoalEnv[Cell]):
    """Four moves (up, down, left, right); a wall or the border leaves the agent in place.

    Goals are cells ``(row, col)``; every free cell is a goal, the maze's ``G`` cells (or
    ``train_goals``) are the training goals. The time limit is internal (``truncated``) so
    ``gymnasium.make`` adds no extra wrapper to the hot path.
    """

    metadata: ClassVar[dict] = {"render_modes": ["ansi", "rgb_array"], "render_fps": 10}

    def __init__(
        self,
        maze: str | MazeSpec | list = DEFAULT_MAZE,
        obs_mode: ObsMode = "index",
        max_episode_steps: int | None = None,
        train_goals: list[Cell] | None = None,
        render_mode: str | None = None,
    ) -> None:
        self.spec_maze = load_maze(maze)
        spec = self.spec_maze
        self.obs_mode = obs_mode
        self._mutable = obs_mode != "index"
        space, self._codes = encode_states(spec, obs_mode)
        self.observation_space = spaces.Dict(
            {"observation": space, "achieved_goal": space, "desired_goal": space}
        )
        self.action_space = spaces.Discrete(len(MOVES))
        self.max_episode_steps = max_episode_steps or spec.default_time_limit()
        self.render_mode = render_mode
        self.goals = list(spec.free_cells)
        self.set_train_goals(train_goals or list(spec.goals) or [spec.free_cells[-1]])
        self._next = spec.transitions.tolist()  # python lists: the fastest per-step lookup
        self._start_ids = [spec.index(c) for c in spec.starts]
        self.state = self._start_ids[0]
        self.set_goal(self.train_goals[0])
        self._t = 0

    # ----------------------------------------------------------------- goals
    def check_goal(self, goal: Any) -> Cell:
        cell = self.spec_maze.check_cell(goal, "goal")
        self.spec_maze.check_reachable(cell)
        return cell

    def _on_goal_changed(self) -> None:
        self.goal_id = self.spec_maze.index(self.goal)
        self._goal_code = self._codes[self.goal_id]

    def goal_vector(self, goal: Any) -> np.ndarray:
        return np.asarray(self._codes[self.spec_maze.index(self.check_goal(goal))], np.float64)

    def is_success(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        if self.obs_mode == "index":  # SB3 / HER hand Discrete goals over as (batch, 1)
            same = np.asarray(achieved_goal == desired_goal)
            return same[..., 0] if same.ndim and same.shape[-1] == 1 else same
        return np.all(achieved_goal == desired_goal, axis=-1)

    # ----------------------------------------------------------------- dynamics
    def _obs(self) -> dict:
        code, goal = self._codes[self.state], self._goal_code
        if self._mutable:  # arrays go out as fresh copies; np.int64 scalars are immutable
            return {
                "observation": code.copy(),
                "achieved_goal": code.copy(),
                "desired_goal": goal.copy(),
            }
        return {"observation": code, "achieved_goal": code, "desired_goal": goal}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._choose_goal(options)
        if options and options.get("start") is not None:
            start = self.spec_maze.check_cell(options["start"], "start")
            self.state = self.spec_maze.index(start)
        elif len(self._start_ids) == 1:
            self.state = self._start_ids[0]
        else:
            self.state = self._start_ids[int(self.np_random.integers(len(self._start_ids)))]
        self._t = 0
        return self._obs(), {"is_success": self.state == self.goal_id}

    def step(self, action):
        self.state = state = self._next[self.state][action]
        self._t += 1
        success = state == self.goal_id
        obs = self._obs()
        truncated = self._t >= self.max_episode_steps and not success
        return obs, float(success), success, truncated, {"is_success": success}

    def plot_xy(self, achieved_goal) -> np.ndarray:
        """(col, row) of encoded cells: the maze picture's x, y."""
        spec, ag = self.spec_maze, np.asarray(achieved_goal)
        if self.obs_mode == "coords":
            h, w = spec.shape
            rows_cols = ag.reshape(-1, 2) * np.array([max(h - 1, 1), max(w - 1, 1)])
        else:
            idx = ag.reshape(-1, spec.n_states).argmax(1) if self.obs_mode == "onehot" else ag
            rows_cols = np.array(spec.free_cells)[np.asarray(idx).reshape(-1)]
        return np.asarray(rows_cols, dtype=np.float64)[:, ::-1]

    def goal_point(self, goal: Any) -> np.ndarray:
        return np.asarray(goal, dtype=np.float64)[::-1]

    @property
    def cell(self) -> Cell:
        return self.spec_maze.free_cells[self.state]

    def render(self):
        spec = self.spec_maze
        if self.render_mode == "ansi":
            chars = np.where(spec.walls, "#", ".").astype("<U1")
            chars[self.goal] = "G"
            chars[self.cell] = "A"
            return "\n".join("".join(row) for row in chars)
        if self.render_mode == "rgb_array":
            img = np.where(spec.walls[..., None], 40, 230).astype(np.uint8).repeat(3, axis=2)
            img[self.goal] = (40, 180, 40)
            img[self.cell] = (200, 40, 40)
            return img.repeat(16, axis=0).repeat(16, axis=1)
        return None


class BatchedGridMaze:
    """``n`` grid mazes stepped at once on numpy arrays of state indices.

    Same dynamics, reward (1 on reaching the goal), termination and time limit as
    :class:`GridMaze`. Finished envs are reset in the same call (their start state is what
    ``step`` returns the true next states; envs that finished are then reset, so
    :attr:`states` holds the start state of their next episode).
    """

    def __init__(
        self, maze: str | MazeSpec | list, n: int, max_episode_steps: int | None = None, seed=0
    ) -> None:
        self.spec = load_maze(maze)
        self.n = n
        self.max_episode_steps = max_episode_steps or self.spec.default_time_limit()
        self.rng = np.random.default_rng(seed)
        self._next_flat = np.ascontiguousarray(self.spec.transitions.reshape(-1))
        self._starts = np.array([self.spec.index(c) for c in self.spec.starts], dtype=np.int64)
        self.states = np.empty(n, dtype=np.int64)
        self.goals = np.zeros(n, dtype=np.int64)
        self.t = np.zeros(n, dtype=np.int64)
        self._flat = np.empty(n, dtype=np.int64)

    def reset(self, goals: np.ndarray | list[Cell], starts: np.ndarray | None = None) -> np.ndarray:
        """Set every env's goal (state indices or cells) and put each at a start state."""
        self.goals[:] = self._as_indices(goals)
        if starts is None:
            starts = self._starts[self.rng.integers(len(self._starts), size=self.n)]
        self.states[:] = self._as_indices(starts)
        self.t[:] = 0
        return self.states.copy()

    def state(self) -> dict:
        """Everything that changes while stepping (for exact resume)."""
        return {
            "states": self.states,
            "goals": self.goals,
            "t": self.t,
            "rng": self.rng.bit_generator.state,
        }

    def load_state(self, state: dict) -> None:
        self.states[:], self.goals[:], self.t[:] = state["states"], state["goals"], state["t"]
        self.rng.bit_generator.state = state["rng"]

    def _as_indices(self, cells_or_ids) -> np.ndarray:
        arr = np.asarray(cells_or_ids, dtype=np.int64)
        if arr.ndim == 2:
            for cell in arr:
                self.spec.check_cell(cell, "goal")
            arr = self.spec.index_grid[arr[:, 0], arr[:, 1]]
        return np.broadcast_to(arr, (self.n,))

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Advance every env; returns (states, rewards, terminated, truncated)."""
        flat = self._flat
        np.multiply(self.states, len(MOVES), out=flat)
        flat += actions
        np.take(self._next_flat, flat, out=self.states)
        self.t += 1
        next_states = self.states.copy()
        terminated = next_states == self.goals
        truncated = (self.t >= self.max_episode_steps) & ~terminated
        done = terminated | truncated
        if done.any():
            self.states[done] = (
                self._starts[0]
                if len(self._starts) == 1
                else self._starts[self.rng.integers(len(self._starts), size=int(done.sum()))]
            )
            self.t[done] = 0
        return next_states, terminated.astype(np.float64), terminated, truncated
