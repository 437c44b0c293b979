"""The Shadow hand world: gymnasium-robotics ``HandReach-v3`` behind the multi-goal interface.

A goal is 15 numbers, the five fingertips' xyz. The goal list is finite and seeded: pinch
targets where the thumb meets one of the four fingers, drawn with HandReach's own goal sampler
(``goals_per_finger`` per finger). The first of each finger trains, the rest are held out, so a
code can come to mean "pinch with this finger". Upstream ``reset`` ignores options: the goal is
set after the reset and the observation rebuilt.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from envs.goal_env import MultiGoalEnv
from envs.headless import choose_headless_gl
from envs.maze import MazeError

choose_headless_gl()

FINGERS = ("first", "middle", "ring", "little", "thumb")  # HandReach's fingertip order
SUCCESS_DISTANCE = 0.01  # upstream's distance_threshold (metres, over all 15 numbers)


class HandReach(MultiGoalEnv[np.ndarray]):
    """HandReach-v3 with a finite goal list; success (distance < 1 cm) ends the episode."""

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(
        self,
        goals_per_finger: int = 2,
        goal_seed: int = 0,
        train_goals: list | None = None,
        max_episode_steps: int = 50,
        render_mode: str | None = None,
    ) -> None:
        from gymnasium_robotics.envs.shadow_dexterous_hand.reach import MujocoHandReachEnv

        if goals_per_finger < 1:
            raise MazeError(f"goals_per_finger must be >= 1, got {goals_per_finger}")
        self._env = MujocoHandReachEnv(render_mode=render_mode, reward_type="sparse")
        self.observation_space = self._env.observation_space
        self.action_space = self._env.action_space
        self.render_mode = render_mode
        self.max_episode_steps = max_episode_steps
        self.goal_fingers: list[str] = []
        self.goals = self._pinch_goals(goals_per_finger, goal_seed)
        first_of_each = [self.goals[i] for i in range(0, len(self.goals), goals_per_finger)]
        self.set_train_goals(train_goals if train_goals is not None else first_of_each)
        self.set_goal(self.train_goals[0])
        self._t = 0

    def _pinch_goals(self, per_finger: int, seed: int) -> list[np.ndarray]:
        """Draw upstream goals with a private RNG until every finger has ``per_finger``."""
        env, rest = self._env, self._env.initial_goal.reshape(5, 3)
        saved = env._np_random
        env._np_random = np.random.default_rng(seed)
        by_finger: dict[int, list[np.ndarray]] = {f: [] for f in range(4)}
        try:
            while min(len(v) for v in by_finger.values()) < per_finger:
                goal = env._sample_goal()
                moved = np.flatnonzero(np.abs(goal.reshape(5, 3) - rest).max(axis=1) > 1e-9)
                finger = [f for f in moved if f != 4]
                if len(finger) == 1 and len(by_finger[finger[0]]) < per_finger:
                    by_finger[finger[0]].append(goal.copy())
        finally:
            env._np_random = saved
        goals = []
        for f in range(4):
            goals.extend(by_finger[f])
            self.goal_fingers.extend([FINGERS[f]] * per_finger)
        return goals

    def check_goal(self, goal: Any) -> np.ndarray:
        g = np.asarray(goal, dtype=np.float64)
        if g.shape != (15,):
            raise MazeError(
                f"a hand goal is 15 numbers (five fingertips x xyz), got shape {g.shape}"
            )
        if not np.all(np.isfinite(g)):
            raise MazeError("a hand goal must be finite; it holds NaN or infinity")
        return g

    def _on_goal_changed(self) -> None:
        self._env.goal = self.goal.copy()

    def is_success(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        return np.linalg.norm(achieved_goal - desired_goal, axis=-1) < SUCCESS_DISTANCE

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._choose_goal(options)
        self._env.reset(seed=seed)
        self._env.goal = self.goal.copy()
        obs = self._env._get_obs()
        self._t = 0
        return obs, {"is_success": bool(self.is_success(obs["achieved_goal"], self.goal))}

    def step(self, action):
        obs, _, _, _, _ = self._env.step(action)
        self._t += 1
        success = bool(self.is_success(obs["achieved_goal"], self.goal))
        truncated = self._t >= self.max_episode_steps and not success
        return obs, float(success), success, truncated, {"is_success": success}

    def goal_name(self, goal: Any) -> str:
        """``pinch <finger> #k``: which finger meets the thumb, and which of its targets."""
        key = self._key(goal)
        for i, g in enumerate(self.goals):
            if self._key(g) == key:
                finger = self.goal_fingers[i]
                return f"pinch {finger} #{self.goal_fingers[:i].count(finger)}"
        return super().goal_name(goal)

    def plot_xy(self, achieved_goal) -> np.ndarray:
        """The thumb tip's (x, y): the thumb travels to a different finger for each pinch."""
        return np.asarray(achieved_goal, dtype=np.float64)[..., 12:14]

    def render(self):
        return self._env.render()

    def close(self) -> None:
        self._env.close()
