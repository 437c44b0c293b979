"""Where `ihrl`'s adaptation episodes go for one unseen goal, written to
docs/results/adapt_trace.json. Run from the repository root with the venv active:

    python docs/results/adapt_trace.py RUN_DIR R,C [EPISODES]

(a finished `ihrl train grid` run, the unseen goal's cell, 40 episodes by default). The goal
alone gets the protocol's copy and defaults (budget, ε, count bonus, sweep) at the
training's worker step size and a goal reward of 1 (the protocol's defaults before they became
1 and 1000), once as the default
and once with ``--adapt-explore-beyond-experience``; per episode the code the master
chose, whether it reached the goal, how close it came (BFS moves from the cells it acted in:
1 where it arrived) and how many of its steps were within 2 moves of the training goal
nearest the unseen one (the region its code should carry it to). The 36 rooms' trace in the
README: the seed-0 run of ``ihrl generalize grid --maze docs/results/mazes/rooms36.txt
--codes 8 --budget 300 --seed 0``, goal 1,23.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from experiments import generalize_grid, train_grid
from experiments.rundir import write_json
from experiments.settings import GeneralizeConfig

OUT = Path("docs/results/adapt_trace.json")


def trace(training, goal: int, near: int, episodes: int, beyond: bool) -> list[dict]:
    spec = training.spec
    # the goal reward and the master of the time (1000 and the least-tried master the defaults
    # since): the traced episodes as committed
    gen = GeneralizeConfig(
        adapt_explore_beyond_experience=beyond,
        adapt_goal_reward=1.0,
        adapt_master_least_tried=False,
    )
    unseen = np.array([goal])
    agent, params = generalize_grid.method_agent("ihrl", training, unseen, None)
    runner = generalize_grid.adaptation_runner(training, agent, params, unseen, gen, record=True)
    rows = []
    for _ in range(episodes):
        generalize_grid.adaptation_episode(runner, gen)
        (ep,) = runner.take_episodes()
        rows.append(
            {
                "code": ep.codes[0],
                "success": ep.success,
                "length": ep.length,
                "closest_moves_to_goal": int(min(spec.distances[s, goal] for s in ep.states)),
                "steps_near_the_nearest_training_goal": int(
                    sum(spec.distances[s, near] <= 2 for s in ep.states)
                ),
            }
        )
    return rows


def main(run_dir: str, cell: str, episodes: int = 40) -> None:
    training = train_grid.resume_finished(Path(run_dir))
    spec = training.spec
    goal = spec.index(tuple(int(v) for v in cell.split(",")))
    trained = [spec.index(g) for g in spec.goals]
    near = min(trained, key=lambda g: spec.distances[g, goal])
    start = spec.index(spec.starts[0])
    none = training.config.codes
    codes = training.agent.master_values(
        np.zeros(len(trained), dtype=np.int64), np.full(len(trained), start), trained, none
    ).argmax(axis=1)
    result = {
        "run": run_dir,
        "goal": list(spec.free_cells[goal]),
        "nearest_training_goal": list(spec.free_cells[near]),
        "moves_from_it": int(spec.distances[near, goal]),
        "its_code": int(codes[trained.index(near)]),
        "default": trace(training, goal, near, episodes, beyond=False),
        "explore_beyond_experience": trace(training, goal, near, episodes, beyond=True),
    }
    write_json(OUT, result)
    print(json.dumps({k: v for k, v in result.items() if not isinstance(v, list)}))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], *(int(a) for a in sys.argv[3:]))
