"""Fixed input standardisation for the neural networks of a run (worker, master, posterior).

The Shadow hand's fingertips move a few centimetres around positions near 1 m, and its joint
velocities span orders of magnitude: fed raw, a network can hardly tell one pinch goal from
another (docs/results/hand_ablation.json). HER's reference implementation standardises every
input with running statistics; here they are measured once, before training, from
random-action rollouts of a fresh world with a seeded generator, so a run and its resume see
the same constants and nothing else's random stream moves. Goals live in the achieved goal's
space and share its statistics. Rewards, relabelling and success tests keep the raw values:
only the networks' first operation changes.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
from torch import nn

STATS_STEPS = 2000  # random-action steps the statistics are measured over
CLIP = 5.0  # standardised inputs are clipped to +-CLIP, as in HER's normaliser
MIN_SCALE = 1e-3  # a constant input (a fixed goal coordinate) is centred, not blown up


@dataclass
class InputStats:
    """Per-key centre and scale of a world's dict observation."""

    centre: dict[str, np.ndarray]
    scale: dict[str, np.ndarray]

    def vector(self, keys: list[tuple[str, int]]) -> tuple[np.ndarray, np.ndarray]:
        """Centre and scale of a concatenation of ``keys`` ((key, width) in order); a key
        without statistics (a one-hot, an action) passes unchanged."""
        centres, scales = [], []
        for key, width in keys:
            centres.append(self.centre.get(key, np.zeros(width)))
            scales.append(self.scale.get(key, np.ones(width)))
        return np.concatenate(centres), np.concatenate(scales)


def measure_input_stats(world: gym.Env, seed: int, steps: int = STATS_STEPS) -> InputStats:
    """Mean and standard deviation of ``observation`` and ``achieved_goal`` over ``steps``
    uniformly random actions (episodes restarted as they end), the world seeded by ``seed``."""
    rng = np.random.default_rng(seed)
    low, high = world.action_space.low, world.action_space.high
    seen: dict[str, list] = {"observation": [], "achieved_goal": []}
    obs, _ = world.reset(seed=seed)
    for _ in range(steps):
        for key, values in seen.items():
            values.append(np.ravel(obs[key]))
        obs, _, terminated, truncated, _ = world.step(rng.uniform(low, high).astype(np.float32))
        if terminated or truncated:
            obs, _ = world.reset()
    centre = {key: np.mean(v, axis=0) for key, v in seen.items()}
    scale = {key: np.maximum(np.std(v, axis=0), MIN_SCALE) for key, v in seen.items()}
    centre["desired_goal"], scale["desired_goal"] = centre["achieved_goal"], scale["achieved_goal"]
    return InputStats(centre, scale)


class Standardize(nn.Module):
    """(x - centre) / scale, clipped to +-CLIP, over the last axis; constants as buffers, so
    they travel with the network's state dict and its device."""

    def __init__(self, centre: np.ndarray, scale: np.ndarray) -> None:
        super().__init__()
        self.register_buffer("centre", torch.as_tensor(centre, dtype=torch.float32))
        self.register_buffer("scale", torch.as_tensor(scale, dtype=torch.float32))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return ((x - self.centre) / self.scale).clamp(-CLIP, CLIP)


def standardizer(stats: InputStats | None, keys: list[tuple[str, int]]) -> nn.Module:
    """A :class:`Standardize` for the concatenation of ``keys``, or the identity without
    statistics (so a run without standardisation keeps its exact numbers and state dict)."""
    return nn.Identity() if stats is None else Standardize(*stats.vector(keys))
