"""Interpretability and performance measures, computed on fresh greedy rollouts."""

from __future__ import annotations

import numpy as np

from agents.posterior import SnippetPosterior
from agents.tabular import EpisodeRecord


def snippets_of(episodes: list[EpisodeRecord], window: int) -> tuple[np.ndarray, np.ndarray]:
    """Every step's window of the last ``window`` (state, action) pairs, and its code."""
    states, actions, codes = [], [], []
    for ep in episodes:
        s = np.array([-1] * (window - 1) + ep.states, dtype=np.int64)
        a = np.array([-1] * (window - 1) + ep.actions, dtype=np.int64)
        for t in range(len(ep.states)):
            states.append(s[t : t + window])
            actions.append(a[t : t + window])
        codes.extend(ep.codes)
    return (
        np.array(states).reshape(-1, window),
        np.array(actions).reshape(-1, window),
        np.array(codes, dtype=np.int64),
    )


def interpretability(
    episodes: list[EpisodeRecord], posterior: SnippetPosterior, n_codes: int
) -> dict[str, float]:
    """Posterior accuracy and I(c; xi) on the snippets of ``episodes`` (tabular posterior)."""
    states, actions, codes = snippets_of(episodes, posterior.window)
    if len(codes) == 0:
        return information(np.zeros((0, n_codes)), codes, n_codes)
    return information(posterior.log_probs(posterior.tokens(states, actions)), codes, n_codes)


def information(log_q: np.ndarray, codes: np.ndarray, n_codes: int) -> dict[str, float]:
    """Posterior accuracy and I(c; xi) ~= H(c) - CE(q), in nats, against its maximum log K."""
    if len(codes) == 0:
        return {"posterior_accuracy": 0.0, "mutual_information_nats": 0.0}
    accuracy = float((log_q.argmax(axis=1) == codes).mean())
    freq = np.bincount(codes, minlength=n_codes) / len(codes)
    entropy = float(-(freq[freq > 0] * np.log(freq[freq > 0])).sum())
    cross_entropy = float(-log_q[np.arange(len(codes)), codes].mean())
    return {
        "posterior_accuracy": accuracy,
        "mutual_information_nats": max(0.0, entropy - cross_entropy),
    }


def contingency(episodes: list[EpisodeRecord], goals: list[int], n_codes: int) -> np.ndarray:
    """Steps spent under each code (columns) in the episodes of each goal (rows)."""
    table = np.zeros((len(goals), n_codes), dtype=np.int64)
    row = {g: i for i, g in enumerate(goals)}
    for ep in episodes:
        np.add.at(table[row[ep.goal]], np.asarray(ep.codes, dtype=np.int64), 1)
    return table


def performance(episodes: list[EpisodeRecord], distances: np.ndarray, start: int) -> dict:
    """Win rate, median path length over the BFS optimum, share of single-code episodes."""
    wins = [ep for ep in episodes if ep.success]
    ratios = [ep.length / max(int(distances[start, ep.goal]), 1) for ep in wins]
    return {
        "win_rate": len(wins) / max(len(episodes), 1),
        "median_path_ratio": float(np.median(ratios)) if ratios else None,
        "single_code_share": float(np.mean([len(set(ep.codes)) == 1 for ep in episodes])),
    }
