"""Greedy episodes as pictures: positions in the world's plot coordinates, codes, beliefs.

What training keeps of each evaluation (``record_training``) and what recordings draw; plain
arrays, so a checkpoint stores them as data. No rerun, no matplotlib here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agents.episode import TERMS, Episode


@dataclass
class RecordedEpisode:
    """One greedy episode in the world's picture coordinates."""

    points: np.ndarray  # (T + 1, 2)
    codes: np.ndarray  # (T,)
    log_q: np.ndarray | None  # (T, K) posterior log-beliefs, None for a flat run
    rewards: np.ndarray  # (T, 3): env, beta * posterior, lambda * planner, as learned
    goal: np.ndarray  # (2,)
    goal_label: str
    success: bool
    fingertips: np.ndarray | None = None  # (T + 1, 5, 3) on the hand


def tabular_recorded(training, records: list[Episode]) -> list[RecordedEpisode]:
    """Tabular greedy episodes (state ids) as recorded episodes in (col, row) coordinates."""
    from agents.metrics import snippets_of
    from agents.tabular import visited_states

    spec, posterior = training.spec, training.posterior
    cells = np.array(spec.free_cells, dtype=float)[:, ::-1]
    episodes = []
    for ep in records:
        states, actions, codes = snippets_of([ep], posterior.window, posterior.ahead)
        log_q = posterior.log_probs(posterior.tokens(states, actions))
        episodes.append(
            RecordedEpisode(
                points=cells[visited_states(spec, ep)],
                codes=codes,
                log_q=log_q,
                rewards=np.asarray(ep.rewards, dtype=np.float64).reshape(-1, len(TERMS)),
                goal=cells[ep.goal],
                goal_label=str(spec.free_cells[ep.goal]),
                success=ep.success,
            )
        )
    return episodes


def neural_recorded(training, greedy: list[Episode]) -> list[RecordedEpisode]:
    """Neural-run greedy episodes as recorded episodes in the world's picture coordinates."""
    world = training.eval_env.unwrapped
    episodes = []
    for ep in greedy:
        codes = np.asarray(ep.codes, dtype=np.int64)
        log_q = None
        rewards = np.asarray(ep.rewards, dtype=np.float64).reshape(-1, len(TERMS))
        if training.hierarchical and ep.snippets is not None:
            h = training.hierarchy
            log_q = h.posterior.log_probs(ep.snippets)
            rewards[:, 1] = h.params.beta * h.intrinsic_reward(ep.snippets, codes)
        hand = training.config.world == "hand"
        episodes.append(
            RecordedEpisode(
                points=world.plot_xy(np.asarray(ep.positions)),
                codes=codes,
                log_q=log_q,
                rewards=rewards,
                goal=world.goal_point(ep.goal),
                goal_label=world.goal_name(ep.goal),
                success=ep.success,
                fingertips=np.asarray(ep.positions).reshape(-1, 5, 3) if hand else None,
            )
        )
    return episodes
