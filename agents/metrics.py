"""Interpretability and performance measures, computed on fresh greedy rollouts."""

from __future__ import annotations

import numpy as np

from agents.episode import Episode
from agents.posterior import SnippetPosterior


def snippets_of(
    episodes: list[Episode], window: int, ahead: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every step's window of the last ``window`` (state, action) pairs, or with ``ahead`` of
    the next ``window`` from it on, and its code (-1 pads outside the episode)."""
    states, actions, codes = [], [], []
    pad = [-1] * (window - 1)
    for ep in episodes:
        s = np.array(ep.states + pad if ahead else pad + ep.states, dtype=np.int64)
        a = np.array(ep.actions + pad if ahead else pad + ep.actions, dtype=np.int64)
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
    episodes: list[Episode], posterior: SnippetPosterior, n_codes: int
) -> dict[str, float]:
    """Posterior accuracy and I(c; xi) on the snippets of ``episodes`` (tabular posterior),
    per step and per episode (:func:`per_episode_weights`), with the most any posterior could
    reach on those same snippets."""
    states, actions, codes = snippets_of(episodes, posterior.window, posterior.ahead)
    tokens = posterior.tokens(states, actions)
    log_q = posterior.log_probs(tokens) if len(codes) else np.zeros((0, n_codes))
    lengths = [len(ep.states) for ep in episodes]
    by_code = code_information(log_q, codes, n_codes, lengths)
    return {**by_code, **rollout_information(tokens, codes)}


def code_information(
    log_q: np.ndarray, codes: np.ndarray, n_codes: int, lengths: list[int]
) -> dict[str, float]:
    """:func:`information` per step, and its MI per episode (``lengths``: the steps of each
    episode the snippets come from, in order; :func:`per_episode_weights`)."""
    per_episode = information(log_q, codes, n_codes, per_episode_weights(lengths))
    return {
        **information(log_q, codes, n_codes),
        "mutual_information_per_episode_nats": per_episode["mutual_information_nats"],
    }


def per_episode_weights(lengths: list[int]) -> np.ndarray:
    """One weight per step that gives every episode the same total: snippets drawn by first
    drawing an evaluated episode (a master decision, in fixed mode), then one of its steps.
    Under it, p(c) is how often the master chose each code, not how long its episodes ran, so
    a code whose goal is reached sooner no longer weighs less and H(c) = log K for a bijection
    of goals to codes."""
    lengths = np.asarray(lengths, dtype=np.int64)
    return np.repeat(1.0 / np.maximum(lengths, 1), lengths)


def rollout_information(tokens: np.ndarray, codes: np.ndarray) -> dict[str, float]:
    """What the rollouts themselves allow: H(c) over their snippets, and the plug-in
    I(c; xi) of the empirical joint, which the best posterior of these exact snippets reaches.

    Every step is one snippet, so H(c) < log K when the codes' episodes differ in length, and
    snippets two codes share (a common first move, a forced corridor) cost the rest: MI below
    ``mutual_information_ceiling_nats`` is the posterior's error, the gap above it is the
    rollouts'.
    """
    if len(codes) == 0:
        return {"code_entropy_nats": 0.0, "mutual_information_ceiling_nats": 0.0}
    _, snippet = np.unique(tokens.reshape(len(codes), -1), axis=0, return_inverse=True)
    joint = np.zeros((snippet.max() + 1, codes.max() + 1))
    np.add.at(joint, (snippet.ravel(), codes), 1.0)
    joint /= len(codes)
    p_code, p_snippet = joint.sum(axis=0), joint.sum(axis=1, keepdims=True)
    entropy = entropy_of(p_code)
    nz = joint > 0
    conditional = float(-(joint[nz] * np.log((joint / p_snippet)[nz])).sum())
    return {"code_entropy_nats": entropy, "mutual_information_ceiling_nats": entropy - conditional}


def entropy_of(p: np.ndarray) -> float:
    """H(p) in nats of a probability vector (0 log 0 = 0)."""
    p = p[p > 0]
    return float(-(p * np.log(p)).sum())


def information(
    log_q: np.ndarray, codes: np.ndarray, n_codes: int, weights: np.ndarray | None = None
) -> dict[str, float]:
    """Posterior accuracy and I(c; xi) ~= H(c) - CE(q), in nats, against its maximum log K:
    a Barber-Agakov lower bound of the MI of the joint the snippets are drawn from, every step
    alike or by ``weights`` (one per snippet, e.g. :func:`per_episode_weights`)."""
    if len(codes) == 0:
        return {"posterior_accuracy": 0.0, "mutual_information_nats": 0.0}
    w = np.ones(len(codes)) if weights is None else np.asarray(weights, dtype=np.float64)
    accuracy = float(np.average(log_q.argmax(axis=1) == codes, weights=w))
    entropy = entropy_of(np.bincount(codes, weights=w, minlength=n_codes) / w.sum())
    cross_entropy = float(-np.average(log_q[np.arange(len(codes)), codes], weights=w))
    # signed: below 0 the posterior is worse than the code marginal (H(c) - CE < 0)
    return {"posterior_accuracy": accuracy, "mutual_information_nats": entropy - cross_entropy}


def contingency(episodes: list[Episode], rows: list[int], n_codes: int) -> np.ndarray:
    """Steps spent under each code (columns) per goal (rows): ``rows[i]`` is episode i's row."""
    table = np.zeros((max(rows, default=-1) + 1, n_codes), dtype=np.int64)
    for ep, row in zip(episodes, rows, strict=True):
        np.add.at(table[row], np.asarray(ep.codes, dtype=np.int64), 1)
    return table


def performance(episodes: list[Episode]) -> dict:
    """Win rate, median path length over the BFS optimum (where one is known), median steps
    of the successful episodes, share of single-code episodes."""
    wins = [ep for ep in episodes if ep.success]
    ratios = [ep.length / max(ep.optimal_length, 1) for ep in wins if ep.optimal_length is not None]
    return {
        "win_rate": len(wins) / max(len(episodes), 1),
        "median_path_ratio": float(np.median(ratios)) if ratios else None,
        "median_steps_to_goal": float(np.median([ep.length for ep in wins])) if wins else None,
        "single_code_share": float(np.mean([len(set(ep.codes)) == 1 for ep in episodes])),
    }


def fingertip_motion(positions: list[np.ndarray], codes: list, n_codes: int) -> np.ndarray:
    """(K, tips): metres each fingertip travels per episode under each code (which fingers a
    code moves). ``positions`` are per-episode (T + 1, 3 * tips) achieved goals (x, y, z per
    tip), ``codes`` (T,) each."""
    tips = np.asarray(positions[0]).shape[-1] // 3 if positions else 0
    total = np.zeros((n_codes, tips))
    episodes = np.zeros(n_codes)
    for pos, cs in zip(positions, codes, strict=True):
        steps = np.linalg.norm(np.diff(np.asarray(pos).reshape(-1, tips, 3), axis=0), axis=2)
        cs = np.asarray(cs, dtype=np.int64)
        np.add.at(total, cs, steps)
        episodes[np.unique(cs)] += 1
    return total / np.maximum(episodes, 1)[:, None]
