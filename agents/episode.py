"""The types both hierarchies share: a finished episode and an open master decision."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

TERMS = ("env", "posterior", "planner")  # the reward terms every run reports apart


@dataclass
class Episode:
    """One finished episode, tabular or neural.

    The grid fills ``states``/``actions`` (cell ids); continuous worlds fill ``positions``
    (achieved goals, the start included) and ``snippets`` (the posterior's window per step).
    """

    goal: Any  # a cell id on the tabular grid, the goal vector elsewhere
    success: bool
    length: int
    codes: list[int] = field(default_factory=list)
    returns: dict[str, float] = field(default_factory=dict)  # per term of TERMS
    rewards: list[list[float]] = field(default_factory=list)  # per step, TERMS, as learned
    states: list[int] = field(default_factory=list)
    actions: list[int] = field(default_factory=list)
    positions: list[np.ndarray] = field(default_factory=list)
    snippets: np.ndarray | None = None  # (steps, L, D), set when the episode ends
    env: int = 0  # which of the batched envs ran it
    optimal_length: int | None = None  # BFS steps from the start, where known


@dataclass
class Segment:
    """A master decision still running: where it was taken, its code, the discounted return
    and the steps so far. Fields are scalars (one env) or arrays (batched envs). ``held`` is
    the code that was being followed when the decision was taken (K: none, at an episode's
    start), for a master whose state has no room for it (the neural master's input has)."""

    start: Any
    code: Any
    ret: Any = 0.0
    steps: Any = 0
    held: Any = None

    def add(self, reward: Any, gamma: float) -> None:
        self.ret = self.ret + gamma**self.steps * reward
        self.steps = self.steps + 1
