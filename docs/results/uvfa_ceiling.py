"""What UVFA zero-shot could reach with perfect training data, written to
docs/results/uvfa_ceiling.json. Run from the repository root with the venv active:

    python docs/results/uvfa_ceiling.py

For each grid study config the steps-to-go table of its training goals is the exact BFS
table (no learning error, every entry observed), the moves are the maze's true ones, and
each predictor of ``uvfa.factorization`` is asked what the protocol's zero-shot asks: does a
greedy walk on the values seeded from its prediction reach the unseen goal from the start.
The model ``fit_uvfa`` selects on these perfect columns is reported too.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from envs.maze import load_maze
from experiments.config import build_config, config_path
from experiments.rundir import write_json
from experiments.settings import GridConfig
from uvfa.factorization import fit_uvfa, greedy_reach, landmark_bound, successor_steps

CONFIGS = ("open_4goals", "four_rooms_4goals", "open_8goals", "four_rooms_8goals")


def ceiling(name: str) -> dict:
    config = build_config(GridConfig, config_path(name), None)
    spec = load_maze(config.maze)
    goals = np.array([spec.index(tuple(g)) for g in config.train_goals])
    start = spec.index(spec.starts[0])
    distances = spec.distances.astype(float)
    unseen = np.array(
        [
            i
            for i in range(spec.n_states)
            if i not in set(goals.tolist()) | {start} and distances[start, i] >= 0
        ]
    )
    columns, cells = distances[:, goals], np.array(spec.free_cells, dtype=float)
    through = (columns[:, None, :] + columns[unseen][None, :, :]).min(axis=-1)
    predictors = {
        "exact_bfs": distances[:, unseen],
        "landmark_bound": landmark_bound(columns, unseen, cells),
        "through_a_landmark": through,
        "grid_distance": np.abs(cells[:, None, :] - cells[unseen][None, :, :]).sum(axis=-1),
        "successor_walk": successor_steps(spec.transitions, unseen),
    }
    model = fit_uvfa(columns, np.ones_like(columns, dtype=bool), goals, cells, 0, spec.transitions)
    predictors[f"fit_uvfa ({model.feature_set})"] = model.predict(unseen)

    def zero_shot(predicted: np.ndarray) -> float:
        reached = [
            greedy_reach(predicted[:, j], g, spec.transitions)[start] for j, g in enumerate(unseen)
        ]
        return float(np.mean(reached))

    return {"n_unseen_goals": len(unseen), **{k: zero_shot(v) for k, v in predictors.items()}}


if __name__ == "__main__":
    write_json(Path("docs/results/uvfa_ceiling.json"), {name: ceiling(name) for name in CONFIGS})
