"""The multi-goal interface every world here honours (grid, point-mass, hand).

It is gymnasium-robotics' GoalEnv convention, so HER and other goal-RL tools work unchanged:
a Dict observation ``observation / achieved_goal / desired_goal``, a batched
``compute_reward(achieved_goal, desired_goal, info)`` and ``info["is_success"]``. On top of it:
a finite, named goal list, a train / held-out split of it, and the goal chosen at reset with
``options={"goal": g}`` or changed at any time with :meth:`MultiGoalEnv.set_goal`.
"""

from __future__ import annotations

from abc import abstractmethod
from typing import Any, Generic, TypeVar

import gymnasium as gym
import numpy as np

GoalT = TypeVar("GoalT")


class MultiGoalEnv(gym.Env, Generic[GoalT]):
    """Base class: subclasses provide the goal list, goal checks and the success test.

    The sparse reward is 1 on the step that reaches the goal and 0 otherwise; reaching the goal
    terminates the episode (soft termination, gamma_g(s_g) = 0).
    """

    goals: list[GoalT]
    train_goals: list[GoalT]
    goal: GoalT
    # the chance of each training goal at a reset that names none (None: uniform); set by
    # :class:`GoalCurriculum`
    train_goal_weights: np.ndarray | None = None

    @abstractmethod
    def check_goal(self, goal: Any) -> GoalT:
        """Canonical form of ``goal``, or a one-line ``ValueError`` naming the problem."""

    @abstractmethod
    def is_success(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        """Batched success test over the leading axes of the goal arrays."""

    @abstractmethod
    def _on_goal_changed(self) -> None:
        """Refresh whatever the observation caches about the goal."""

    def generators(self) -> list[np.random.Generator]:
        """Every RNG a reset or step draws from: the world's own and, for a world built on an
        upstream env (``_env``), that env's, so a run can save and restore them."""
        inner = getattr(self, "_env", None)
        return [self.np_random] + ([inner.np_random] if inner is not None else [])

    def goal_vector(self, goal: Any) -> np.ndarray:
        """The ``desired_goal`` array of a goal from the goal list."""
        return np.asarray(self.check_goal(goal), dtype=np.float64).reshape(-1)

    def train_goal_vectors(self) -> np.ndarray:
        """(G, goal dim): the ``desired_goal`` arrays of the training goals, in order."""
        return np.stack([self.goal_vector(g) for g in self.train_goals])

    @property
    def start_noise(self) -> float:
        """How far a reset may move the start from its nominal place (0: resets repeat)."""
        return 0.0

    @property
    def heldout_goals(self) -> list[GoalT]:
        """Every goal of the world that is not a training goal."""
        train = {self._key(g) for g in self.train_goals}
        return [g for g in self.goals if self._key(g) not in train]

    def set_train_goals(self, goals: list[Any]) -> None:
        """Each goal checked by the world, and listed once (a repeat would draw it more often
        and give it a second code, unasked)."""
        from envs.maze import MazeError

        checked = [self.check_goal(g) for g in goals]
        if not checked:
            raise MazeError("the training goal list is empty; give at least one goal")
        seen = set()
        for goal in checked:
            key = self._key(goal)  # the interface's goal identity, as the held-out list's
            if key in seen:
                shown = goal if isinstance(goal, tuple) else np.asarray(goal).tolist()
                raise MazeError(f"training goal {shown} is listed twice; give each goal once")
            seen.add(key)
        self.train_goals = checked

    def set_goal(self, goal: Any) -> None:
        """Change the goal now (also mid-episode); the next observation carries it."""
        self.goal = self.check_goal(goal)
        self._on_goal_changed()

    def _choose_goal(self, options: dict | None) -> None:
        """Goal from ``options["goal"]``, else one training goal drawn by the seeded RNG."""
        if options and options.get("goal") is not None:
            self.set_goal(options["goal"])
        elif self.train_goal_weights is None:
            i = int(self.np_random.integers(len(self.train_goals)))
            self.set_goal(self.train_goals[i])
        else:
            i = int(self.np_random.choice(len(self.train_goals), p=self.train_goal_weights))
            self.set_goal(self.train_goals[i])

    def compute_reward(self, achieved_goal, desired_goal, info) -> np.ndarray | float:
        success = self.is_success(np.asarray(achieved_goal), np.asarray(desired_goal))
        reward = success.astype(np.float64)
        return float(reward) if reward.ndim == 0 else reward

    def compute_terminated(self, achieved_goal, desired_goal, info) -> np.ndarray | bool:
        success = self.is_success(np.asarray(achieved_goal), np.asarray(desired_goal))
        return bool(success) if success.ndim == 0 else success

    def goal_name(self, goal: Any) -> str:
        """A short label for figures and tables: ``(r, c)`` for cells, rounded numbers else."""
        arr = np.asarray(goal, dtype=float).reshape(-1)
        if np.all(arr == np.round(arr)):
            return str(tuple(int(v) for v in arr))
        return "(" + ", ".join(f"{v:.2f}" for v in arr) + ")"

    def plot_xy(self, achieved_goal) -> np.ndarray:
        """Picture coordinates (x, y) of achieved goals, for figures and recordings."""
        return np.asarray(achieved_goal, dtype=np.float64)[..., :2]

    def goal_point(self, goal: Any) -> np.ndarray:
        """Picture coordinates of a goal from the goal list."""
        return self.plot_xy(goal)

    @staticmethod
    def _key(goal: Any) -> Any:
        arr = np.asarray(goal)
        return tuple(np.round(arr.reshape(-1), 9).tolist())


def action_charge(scaled_actions: np.ndarray, penalty: float) -> np.ndarray:
    """The action penalty: ``penalty`` times the mean squared action, scaled to [-1, 1] (as
    SB3 stores it), per transition along the last axis."""
    return penalty * np.mean(np.square(scaled_actions, dtype=np.float64), axis=-1)


class TrainingReward(gym.Wrapper):
    """The reward a learner trains on, in ``step`` and in ``compute_reward`` alike (so HER's
    relabelled rewards are the same function): the sparse success reward, or with ``dense``
    minus the distance to the goal (gymnasium-robotics' ``HandReachDense``) over ``scale``,
    minus ``cost`` per step. Success, and so termination and every reported number, stays the
    world's test. With ``scale`` the success distance (the hand's 1 cm), a step costs the
    success radii still to go: in metres the term was too small against the step cost and
    SAC's entropy bonus to steer anything.

    A step cost of 1 turns success rewards 1 / 0 into HER's 0 / -1: with termination on
    success, ending the episode is then worth something; SAC's entropy bonus otherwise pays a
    worker for staying alive, and it learns to avoid the goal.

    ``action_penalty`` subtracts :func:`action_charge` of the step's action (HER's hand used
    1.0, on the actor's loss; here on the reward, so SB3 stays unmodified). It does not depend
    on the goal: ``step`` puts it in ``info["action_charge"]``, and ``compute_reward``
    subtracts it again from the infos HER relabels with (``info`` None: not included, the
    caller subtracts it from the stored actions).
    """

    def __init__(
        self,
        env: gym.Env,
        cost: float = 0.0,
        dense: bool = False,
        scale: float = 1.0,
        action_penalty: float = 0.0,
    ) -> None:
        super().__init__(env)
        self.cost, self.dense, self.scale = cost, dense, scale
        self.action_penalty = action_penalty

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self.dense:
            reward = -float(self._distance(obs["achieved_goal"], obs["desired_goal"]))
        reward = reward - self.cost
        if self.action_penalty:
            low, high = self.action_space.low, self.action_space.high
            scaled = 2.0 * (np.asarray(action) - low) / (high - low) - 1.0
            info = {**info, "action_charge": float(action_charge(scaled, self.action_penalty))}
            reward = reward - info["action_charge"]
        return obs, reward, terminated, truncated, info

    def compute_reward(self, achieved_goal, desired_goal, info):
        if self.dense:
            reward = -self._distance(achieved_goal, desired_goal) - self.cost
        else:
            reward = self.env.unwrapped.compute_reward(achieved_goal, desired_goal, info)
            reward = reward - self.cost
        if self.action_penalty and info is not None:
            if isinstance(info, dict):
                return reward - info["action_charge"]
            return reward - np.array([i["action_charge"] for i in info], dtype=np.float64)
        return reward

    def _distance(self, achieved_goal, desired_goal) -> np.ndarray:
        diff = np.asarray(achieved_goal, dtype=np.float64) - np.asarray(desired_goal)
        return np.linalg.norm(diff, axis=-1) / self.scale


class GoalCurriculum(gym.Wrapper):
    """Draws the training goals by their recent failures: goal g weighs 2 - s_g, s_g the
    success share of its last ``window`` episodes here (0 before its first), so a goal that
    keeps failing is drawn up to twice as often as one that always succeeds, and every goal
    stays in the draw. The world still draws (with its seeded RNG, after any reseeding);
    this wrapper only sets the weights, before each reset."""

    def __init__(self, env: gym.Env, window: int = 20) -> None:
        super().__init__(env)
        self.window = window
        self.outcomes: dict[tuple, list[bool]] = {}  # per goal key, its latest successes

    def weights(self) -> np.ndarray:
        world = self.env.unwrapped
        keys = [MultiGoalEnv._key(g) for g in world.train_goals]
        success = np.array([np.mean(self.outcomes.get(k, [])[-self.window :] or 0.0) for k in keys])
        return (2.0 - success) / (2.0 - success).sum()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self.env.unwrapped.train_goal_weights = self.weights()
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if terminated or truncated:
            key = MultiGoalEnv._key(self.env.unwrapped.goal)
            recent = self.outcomes.setdefault(key, [])
            recent.append(bool(info.get("is_success", False)))
            del recent[: -self.window]
        return obs, reward, terminated, truncated, info

    def state(self) -> dict:
        return {"outcomes": [[list(k), v] for k, v in self.outcomes.items()]}

    def load_state(self, state: dict) -> None:
        self.outcomes = {tuple(k): list(v) for k, v in state["outcomes"]}
        self.env.unwrapped.train_goal_weights = self.weights()
