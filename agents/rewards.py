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

    def weighted(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The terms as the worker adds them: env, beta * posterior, lambda * planner."""
        return self.env, self.beta * self.posterior, self.lam * self.planner

    @property
    def master(self) -> np.ndarray:
        """The master's reward: no posterior term, or the most-used (most recognisable) code
        would look best for every goal and the codes would collapse onto one."""
        return self.env + self.lam * self.planner


def posterior_reward(log_q_code: np.ndarray, log_p_code: np.ndarray, n_codes: int) -> np.ndarray:
    """log q(c|xi) - log p(c), p(c) the running marginal of the codes in use, in [-log K, 0].

    Capped at 0: the uncapped form is positive whenever q > p, so in an episodic task every
    step the worker stays pays, and reaching the goal forfeits the rest (the old uniform-prior
    form lowered the win rate at beta = 0.05). Capped, it only charges the steps whose code the
    posterior cannot tell apart, never pays for staying. Floored at -log K: an over-confident
    posterior otherwise charges tens of nats for crossing another code's states (the shared
    start, say) and drowns the env reward.
    """
    return np.clip(log_q_code - log_p_code, -np.log(n_codes), 0.0)


def updated_marginal(marginal: np.ndarray, codes: np.ndarray, rate: float = 0.05) -> np.ndarray:
    """The running code marginal p(c): an exponential average of each batch's code shares."""
    share = np.bincount(codes, minlength=len(marginal)) / max(len(codes), 1)
    return (1.0 - rate) * marginal + rate * share


def planner_reward(previous_codes: np.ndarray, codes: np.ndarray, first_step: np.ndarray):
    """-1 on a step whose code differs from the previous step's in the same episode, else 0."""
    return -((previous_codes != codes) & ~first_step).astype(np.float64)


def smdp_target(ret, steps, boot, terminal, gamma: float):
    """The master's SMDP target: the segment's discounted return plus gamma^k times the value
    where it ended, unless the episode terminated there."""
    return ret + gamma**steps * boot * (1.0 - terminal)
