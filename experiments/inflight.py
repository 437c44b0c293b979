"""What a neural run holds between two env steps, as data, so a resume is bit-exact.

A checkpoint taken mid-episode must bring back the physics of the running episodes, every RNG
(numpy's and torch's global ones and the action space's, which SB3 samples from, and each
world's), SB3's last observation and episode buffers, the hierarchy wrapper's open segment and
snippet window, the Monitor's running return and the goal curriculum's recent outcomes.
Physics is not stored: :class:`EpisodeLog` keeps the reset that began the running episode (the
RNG states before it, its seed and options) and the actions since, and replays them on the
restored world, which MuJoCo reproduces exactly.
"""

from __future__ import annotations

import copy
import random
from collections import deque
from dataclasses import asdict
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from agents.episode import Episode, Segment
from agents.sb3 import CodeConditionedEnv, find_wrapper
from envs.goal_env import GoalCurriculum


def generator_states(world) -> list[dict]:
    return [copy.deepcopy(g.bit_generator.state) for g in world.unwrapped.generators()]


def set_generator_states(world, states: list[dict]) -> None:
    for g, state in zip(world.unwrapped.generators(), states, strict=True):
        g.bit_generator.state = state


class EpisodeLog(gym.Wrapper):
    """Remembers how the running episode began and what was done since, to replay it."""

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._begin = {"rng": generator_states(self.env), "seed": seed, "options": options}
        self._actions: list[np.ndarray] = []
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        self._actions.append(np.array(action, copy=True))
        return self.env.step(action)

    def state(self) -> dict:
        return {**self._begin, "actions": list(self._actions), "now": generator_states(self.env)}

    def restore(self, state: dict) -> None:
        """Replay the saved episode on this world; it ends in the saved physics and RNGs."""
        set_generator_states(self.env, state["rng"])
        self.reset(seed=state["seed"], options=state["options"])
        for action in state["actions"]:
            self.step(action)
        set_generator_states(self.env, state["now"])


WRAPPER_FIELDS = ("_tokens", "_obs", "_t", "_code", "_prev_code", "_goal_seen")
MONITOR_FIELDS = ("rewards", "needs_reset", "total_steps")
MODEL_FIELDS = ("_last_obs", "_last_original_obs", "_last_episode_starts")


def capture(training) -> dict:
    """The in-flight state of ``training`` (a :class:`~experiments.train_neural.NeuralTraining`)."""
    envs = []
    for env in training.vec_env.envs:
        entry: dict[str, Any] = {
            "episode": find_wrapper(env, EpisodeLog).state(),
            "monitor": {k: copy.copy(getattr(env, k)) for k in MONITOR_FIELDS},
        }
        curriculum = find_wrapper(env, GoalCurriculum)
        if curriculum is not None:
            entry["curriculum"] = curriculum.state()
        if training.hierarchical:
            w = find_wrapper(env, CodeConditionedEnv)
            entry["wrapper"] = {k: copy.deepcopy(getattr(w, k)) for k in WRAPPER_FIELDS}
            entry["segment"] = asdict(w._seg)
            entry["open_episode"] = asdict(w._episode)
            entry["finished"] = [asdict(ep) for ep in w.finished]
        envs.append(entry)
    model = training.model
    return {
        "envs": envs,
        "model": {k: copy.deepcopy(getattr(model, k)) for k in MODEL_FIELDS},
        "ep_info_buffer": list(model.ep_info_buffer or []),
        "ep_success_buffer": list(model.ep_success_buffer or []),
        # SB3 draws its random actions (the warm-up's, DQN's epsilon) from the action space
        "action_space": copy.deepcopy(model.action_space.np_random.bit_generator.state),
        "numpy": np.random.get_state(),
        "torch": torch.get_rng_state(),
        "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
        "python": random.getstate(),
    }


def restore(training, state: dict) -> None:
    """Put ``state`` (from :func:`capture`) back; SB3's ``learn`` then goes on without a reset."""
    for env, entry in zip(training.vec_env.envs, state["envs"], strict=True):
        if "curriculum" in entry:  # first: the running episode's goal was drawn with it
            find_wrapper(env, GoalCurriculum).load_state(entry["curriculum"])
        find_wrapper(env, EpisodeLog).restore(entry["episode"])
        for k, v in entry["monitor"].items():
            setattr(env, k, v)
        if training.hierarchical:
            w = find_wrapper(env, CodeConditionedEnv)
            for k, v in entry["wrapper"].items():
                setattr(w, k, v)
            w._seg = Segment(**entry["segment"])
            w._episode = Episode(**entry["open_episode"])
            w.finished = [Episode(**ep) for ep in entry["finished"]]
    model = training.model
    for k, v in state["model"].items():
        setattr(model, k, v)
    window = model._stats_window_size
    model.ep_info_buffer = deque(state["ep_info_buffer"], maxlen=window)
    model.ep_success_buffer = deque(state["ep_success_buffer"], maxlen=window)
    training.vec_env._seeds = [None] * training.vec_env.num_envs  # the first reset's seed was used
    if "action_space" in state:  # (a checkpoint from before it was kept resumes as then)
        model.action_space.np_random.bit_generator.state = state["action_space"]
    np.random.set_state(state["numpy"])
    torch.set_rng_state(state["torch"])
    if state["cuda"]:
        torch.cuda.set_rng_state_all(state["cuda"])
    random.setstate(state["python"])
