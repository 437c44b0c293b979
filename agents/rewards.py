"""Reward composition: env + beta * posterior (MI) + lambda * planner, every term kept apart."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class RewardTerms:
    """Per-transition reward terms; ``total`` is exactly what the learners are trained on."""

    env: np.ndarray
    posterior: np.ndarray
    planner: np.ndarray
    beta: float
    lam: float

    @property
    def total(self) -> np.ndarray:
        """The worker's reward."""
        return self.env + self.beta * self.posterior + self.lam * self.planner

    @property
    def master(self) -> np.ndarray:
        """The master's reward: no posterior term, or the most-used (most recognisable) code
        would look best for every goal and the codes would collapse onto one."""
        return self.env + self.lam * self.planner


def posterior_reward(log_q_code: np.ndarray, n_codes: int) -> np.ndarray:
    """InfoRL / DIAYN form log q(c|xi) - log p(c) with the uniform prior p(c) = 1/K.

    Clipped to [-log K, log K]: an over-confident posterior otherwise charges tens of nats
    for crossing another code's states (the shared start, say) and drowns the env reward.
    """
    bound = np.log(n_codes)
    return np.clip(log_q_code + bound, -bound, bound)


def planner_reward(previous_codes: np.ndarray, codes: np.ndarray, first_step: np.ndarray):
    """-1 on a step whose code differs from the previous step's in the same episode, else 0."""
    return -((previous_codes != codes) & ~first_step).astype(np.float64)


def smdp_target(ret, steps, boot, terminal, gamma: float):
    """The master's SMDP target: the segment's discounted return plus gamma^k times the value
    where it ended, unless the episode terminated there."""
    return ret + gamma**steps * boot * (1.0 - terminal)
