"""UVFA (Schaul et al. 2015) on the value table of the training goals, to seed unseen goals.

1. Collect V_g(s) from the trained hierarchy for the training goals and turn it into
   steps-to-go d = 1 + log V / log gamma (the sparse reward makes V = gamma^(d-1)).
2. Complete the (states x training goals) table over its observed entries only (masked ALS),
   rank chosen by the reconstruction error on held-out observed entries: state embeddings phi.
3. Fit a two-stream bilinear map d(s, g) ~ [phi(s), x(s)]^T W [phi(g), x(g)] where x are cell
   coordinates and the goal side uses the goal cell's *own* state embedding, so it carries
   structure for goals never trained on (one-hot goals could not). The feature set and ridge
   strength are chosen by leave-one-training-goal-out error.
   A second candidate needs no map at all: a goal is a state, so the completed table holds
   the steps from the goal cell to every training goal, and the triangle inequality bounds
   d(s, g) >= max_k |d(s, g_k) - d(g, g_k)| (the ALT heuristic of A* search, the training
   goals as landmarks), and by the grid distance |dr| + |dc| (zero only at the goal, so
   cells the landmarks cannot tell from the goal are no resting place). It follows the walls
   wherever the landmarks do; the leave-one-goal-out error decides between it and the
   bilinear map.
   A third needs the observed moves (which the seeding in 4 uses anyway): the successor
   representation M(s, g) of a uniformly random walk over them (Dayan 1993), the value table
   of *every* goal under the exploration policy, so every goal cell has a column that knows
   the walls. A greedy walk on M reaches its goal from every connected state (see
   :func:`successor_values`), which no bound from a few landmarks can promise; its length is
   the predicted steps-to-go.
4. Predict d(s, g') for an unseen goal; seed Q(s, a) through the observed transitions (for a
   goal no observed move enters, optimistically: an untried move may begin a straight path).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def steps_to_go(values: np.ndarray, gamma: float) -> np.ndarray:
    return 1.0 + np.log(np.clip(values, 1e-12, 1.0)) / np.log(gamma)


def masked_als(
    table: np.ndarray, mask: np.ndarray, rank: int, reg: float = 1e-2, iters: int = 30
) -> tuple[np.ndarray, np.ndarray]:
    """Low-rank ``table ~ U @ V.T`` fitted on ``mask`` entries only (alternating ridge).

    Spectral start (SVD of the rescaled zero-filled table): a small random start was seen to
    stall far from the optimum.
    """
    density = mask.mean() if mask.size else 1.0  # a fold may keep no column
    filled = np.where(mask, table, 0.0) / max(density, 1e-12)
    left, sing, right = np.linalg.svd(filled, full_matrices=False)
    u = left[:, :rank] * np.sqrt(sing[:rank])
    v = right[:rank].T * np.sqrt(sing[:rank])
    eye = reg * np.eye(rank)
    n, m = table.shape
    for _ in range(iters):
        for i in range(n):
            a = v[mask[i]]
            u[i] = np.linalg.solve(a.T @ a + eye, a.T @ table[i, mask[i]])
        for j in range(m):
            a = u[mask[:, j]]
            v[j] = np.linalg.solve(a.T @ a + eye, a.T @ table[mask[:, j], j])
    return u, v


def choose_rank(table: np.ndarray, mask: np.ndarray, max_rank: int, seed: int = 0):
    """Rank with the lowest error on 15% of the observed entries held out of the fit."""
    rng = np.random.default_rng(seed)
    held = mask & (rng.random(mask.shape) < 0.15)
    held &= (mask & ~held).sum(axis=1, keepdims=True) >= 1  # every row keeps a fitted entry
    fit = mask & ~held
    errors = {}
    for rank in range(1, max_rank + 1):
        u, v = masked_als(table, fit, rank)
        errors[rank] = float(np.abs((u @ v.T - table)[held]).mean()) if held.any() else 0.0
    best = min(errors, key=errors.get)
    return best, errors


@dataclass
class UVFAModel:
    """Fitted two-stream model; ``predict(goal_ids)`` gives steps-to-go for every state."""

    state_features: np.ndarray | None  # (S, p): [phi(s), coordinates]; bilinear map only
    weights: np.ndarray | None  # (p, p); bilinear map only
    completed: np.ndarray  # (S, G_train): the completed steps-to-go table
    cells: np.ndarray  # (S, 2): each state's (row, col)
    rank: int
    feature_set: str
    ridge: float
    rank_errors: dict
    reconstruction_mae: float  # completed table vs observed entries, training goals
    loo_goal_mae: float  # leave-one-training-goal-out prediction error
    transitions: np.ndarray | None = None  # (S, A) observed moves, -1 unseen

    def predict(self, goal_ids: np.ndarray) -> np.ndarray:
        if self.feature_set == "landmarks":
            return landmark_bound(self.completed, goal_ids, self.cells)
        if self.feature_set == "successor":
            return successor_steps(self.transitions, goal_ids)
        return self.state_features @ self.weights @ self.state_features[goal_ids].T


def observed_moves(transitions: np.ndarray) -> np.ndarray:
    """(S, A) the state each move leads to, an unseen move (-1) staying where it is."""
    return np.where(transitions >= 0, transitions, np.arange(len(transitions))[:, None])


def successor_values(transitions: np.ndarray, goal_ids: np.ndarray) -> np.ndarray:
    """(S, len(goal_ids)) M(s, g) = sum_t gamma^t P(s_t = g | s_0 = s) for a uniformly random
    walk over the observed moves (an unseen move stays), gamma = 1 - 1/S so it decays over
    the maze's size rather than a few cells. Away from g, M(s, g) is gamma times an average
    of M over s's moves, so less than its best move's: a greedy walk on M strictly climbs and
    reaches g from every state the observed moves connect to it."""
    n, n_actions = transitions.shape
    nxt = observed_moves(transitions)
    walk = np.zeros((n, n))
    np.add.at(walk, (np.repeat(np.arange(n), n_actions), nxt.ravel()), 1.0 / n_actions)
    gamma = 1.0 - 1.0 / n
    return np.linalg.solve(np.eye(n) - gamma * walk, np.eye(n)[:, goal_ids])


def successor_steps(transitions: np.ndarray, goal_ids: np.ndarray) -> np.ndarray:
    """(S, len(goal_ids)) the length of the greedy walk on the successor values from each
    state to the goal (twice the state count where the observed moves do not connect them).
    Seeded as values, these lengths are the walk's own (V(s) = gamma V(next)), so the
    adaptation's first updates have nothing to correct along it; a greedy walk on them moves
    to a neighbour with a shorter walk, so it reaches the goal too."""
    m = successor_values(transitions, goal_ids)  # (S, U)
    n = len(transitions)
    nxt = observed_moves(transitions)
    cols = np.arange(len(goal_ids))
    step = nxt[np.arange(n)[:, None], m[nxt].argmax(axis=1)]  # (S, U) the greedy move's state
    steps = np.full(m.shape, 2.0 * n)
    for s in np.argsort(-m, axis=0, kind="stable"):  # every column from its goal outwards
        at_goal = s == goal_ids
        after = step[s, cols]
        climbs = m[after, cols] > m[s, cols]
        steps[s, cols] = np.where(at_goal, 0.0, np.where(climbs, 1.0 + steps[after, cols], 2.0 * n))
    return np.minimum(steps, 2.0 * n)


def landmark_bound(completed: np.ndarray, goal_ids: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """(S, len(goal_ids)): the larger of two lower bounds on d(s, g): max over landmarks k of
    |d(s, g_k) - d(g, g_k)|, and the grid distance between the cells."""
    alt = np.abs(completed[:, None, :] - completed[goal_ids][None, :, :]).max(axis=-1)
    grid = np.abs(cells[:, None, :] - cells[goal_ids][None, :, :]).sum(axis=-1)
    return np.maximum(alt, grid)


def _features(phi: np.ndarray, coords: np.ndarray, feature_set: str) -> np.ndarray:
    quad = (coords**2).sum(axis=1, keepdims=True)
    ones = np.ones((len(coords), 1))
    parts = {
        "embedding": [ones, phi],
        "coordinates": [ones, coords, quad],
        "embedding+coordinates": [ones, phi, coords, quad],
    }[feature_set]
    return np.concatenate(parts, axis=1)


def _fit_bilinear(h, goal_ids, table, mask, ridge):
    """Ridge fit of table[s, j] ~ h[s] @ W @ h[goal_ids[j]] on the observed entries."""
    rows, cols = np.nonzero(mask)
    x = np.einsum("np,nq->npq", h[rows], h[goal_ids[cols]]).reshape(len(rows), -1)
    p = h.shape[1]
    w = np.linalg.solve(x.T @ x + ridge * np.eye(p * p), x.T @ table[rows, cols])
    return w.reshape(p, p)


FEATURE_SETS = ("embedding", "coordinates", "embedding+coordinates")
RIDGES = (1e-3, 1e-1, 1e1)


def leave_one_goal_out(
    distances: np.ndarray, mask: np.ndarray, rank: int, j: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Features and completed table refitted without training goal j's column, so nothing of
    j's values reaches what it is predicted with; returns (features, completed, kept)."""
    keep = np.arange(distances.shape[1]) != j
    u, v = masked_als(distances[:, keep], mask[:, keep], min(rank, int(keep.sum())))
    return u * np.linalg.norm(v, axis=0), completed(distances[:, keep], mask[:, keep], u, v), keep


def completed(distances: np.ndarray, mask: np.ndarray, u: np.ndarray, v: np.ndarray):
    """The table as observed, its unobserved entries from the factorisation."""
    return np.where(mask, distances, u @ v.T)


def fit_uvfa(
    distances: np.ndarray,
    mask: np.ndarray,
    goal_ids: np.ndarray,
    cells: np.ndarray,
    seed: int = 0,
    transitions: np.ndarray | None = None,
) -> UVFAModel:
    """``distances``: (S, G_train) steps-to-go, observed where ``mask``; ``cells`` each
    state's (row, col). The prediction is chosen by leave-one-training-goal-out, each fold with
    its own factorisation: with ``transitions`` (S, A) first by how often a greedy walk on the
    seeded values reaches the left-out goal from the states that reached it (what zero-shot
    success needs), then preferring the successor walk (its reach is proven for every goal),
    then by the error in steps."""
    cells = np.asarray(cells, dtype=float)
    coords = cells / max(cells.max(), 1.0)
    max_rank = min(len(goal_ids), 8)
    rank, rank_errors = choose_rank(distances, mask, max_rank, seed)
    u, v = masked_als(distances, mask, rank)
    reconstruction = float(np.abs((u @ v.T - distances)[mask]).mean())
    folds = [leave_one_goal_out(distances, mask, rank, j) for j in range(len(goal_ids))]

    def loo_error(predict) -> tuple[float, float]:
        errs, reached = [], []
        for j, fold in enumerate(folds):
            pred = predict(j, *fold)
            errs.append(np.abs(pred - distances[:, j])[mask[:, j]].mean())
            if transitions is not None:
                reached.append(greedy_reach(pred, goal_ids[j], transitions)[mask[:, j]].mean())
        return -float(np.mean(reached)) if reached else 0.0, float(np.mean(errs))

    def bilinear(feature_set, ridge):
        def predict(j, phi, _completed, keep):
            h = _features(phi, coords, feature_set)
            w = _fit_bilinear(h, goal_ids[keep], distances[:, keep], mask[:, keep], ridge)
            return h @ w @ h[goal_ids[j]]

        return predict

    def landmarks(j, _phi, completed, _keep):
        return landmark_bound(completed, goal_ids[j : j + 1], cells)[:, 0]

    def successor(j, _phi, _completed, _keep):  # no training column used: nothing to leak
        return successor_steps(transitions, goal_ids[j : j + 1])[:, 0]

    candidates = {}
    if len(goal_ids) > 1:  # the map and the landmarks predict a goal from the others' columns
        candidates = {(f, r): bilinear(f, r) for f in FEATURE_SETS for r in RIDGES}
        candidates["landmarks", 0.0] = landmarks
    if transitions is not None:
        candidates["successor", 0.0] = successor
    if not candidates:
        raise ValueError("UVFA needs two training goals, or the observed moves, to predict from")
    scores = {key: loo_error(predict) for key, predict in candidates.items()}

    def preference(item):  # most left-out goals reached; then the successor walk, whose reach is
        (kind, _), (minus_reach, error) = item  # proven for every goal, not only those left out
        return minus_reach, kind != "successor", error

    (feature_set, ridge), (_, score) = min(scores.items(), key=preference)
    h = weights = None  # the landmark bound and the successor walk need no map
    if feature_set in FEATURE_SETS:
        h = _features(u * np.linalg.norm(v, axis=0), coords, feature_set)
        weights = _fit_bilinear(h, goal_ids, distances, mask, ridge)
    return UVFAModel(
        h,
        weights,
        completed(distances, mask, u, v),
        cells,
        rank,
        feature_set,
        ridge,
        rank_errors,
        reconstruction,
        score,
        transitions,
    )


def greedy_reach(predicted_steps: np.ndarray, goal_id: int, transitions: np.ndarray) -> np.ndarray:
    """(S,) whether a greedy walk on the values ``predicted_steps`` give (:func:`predicted_q`)
    reaches the goal from each state within twice the number of states' steps (every walk at
    once). Only observed moves can reach it, so the seed's optimism for a goal no observed move
    enters (:func:`seeded_q`) would change nothing here."""
    q = predicted_q(predicted_steps, goal_id, transitions, 0.95)  # any gamma: same argmax
    moves, states = observed_moves(transitions), np.arange(len(transitions))
    for _ in range(2 * len(transitions)):
        nxt = moves[states, q[states].argmax(axis=1)]
        states = np.where(states == goal_id, states, nxt)
    return states == goal_id


def moves_to(transitions: np.ndarray, cost: np.ndarray) -> np.ndarray:
    """(S,) the least over states t of ``cost[t]`` plus the observed moves from each state to
    t (infinite where no observed path leads to a state of finite cost)."""
    nxt = observed_moves(transitions)
    steps = np.asarray(cost, dtype=float)
    while True:
        closer = np.minimum(steps, 1.0 + steps[nxt].min(axis=1))
        if np.array_equal(closer, steps):
            return steps
        steps = closer


def predicted_q(
    predicted_steps: np.ndarray, goal_id: int, transitions: np.ndarray, gamma: float
) -> np.ndarray:
    """Q(s, a) = 1 if the observed move reaches the goal, else gamma * V_hat(next state)."""
    v_hat = gamma ** (np.maximum(predicted_steps, 1.0) - 1.0)
    nxt = observed_moves(transitions)
    return np.where(nxt == goal_id, 1.0, gamma * v_hat[nxt])


def seeded_q(
    predicted_steps: np.ndarray,
    goal_id: int,
    transitions: np.ndarray,
    gamma: float,
    cells: np.ndarray,
) -> np.ndarray:
    """The worker's values for an unseen goal: :func:`predicted_q` where an observed move
    enters the goal.

    A goal no observed move enters (past the farthest cell training went to, ``cells`` each
    state's (row, col)) has no prediction to follow: there an untried move from s is worth
    what it would be if it began a straight path to the goal, gamma^(|dr| + |dc| - 1), never
    less than its true value (optimism in the face of the unknown, as the worker's optimistic
    start, but no more than the grid allows), and an observed move gamma times the best value
    past it, so the worker walks to the untried move that may lie nearest the goal and tries
    it rather than wandering."""
    if (transitions == goal_id).any():
        return predicted_q(predicted_steps, goal_id, transitions, gamma)
    nxt = observed_moves(transitions)
    untried = transitions < 0
    bound = np.maximum(np.abs(cells - cells[goal_id]).sum(axis=1), 1.0)  # moves, at least
    steps = moves_to(transitions, np.where(untried.any(axis=1), bound, np.inf))
    return np.where(untried, gamma ** (bound - 1.0)[:, None], gamma ** steps[nxt])
