"""Why a U-maze hierarchy loses a held-out goal it reached zero-shot while adapting: per greedy
evaluation of ``ihrl generalize``'s protocol, the success rate, the codes the master picks and
each code's success when forced, with the configured posterior weight beta and with beta = 0.
Run from the repository root with the venv active, on the machine that holds the run:

    python docs/results/u_maze_adapt_probe.py RUN_DIR "(3, 2)"

writes docs/results/u_maze_adapt_probe.json (one entry per run and goal).
"""

from __future__ import annotations

import dataclasses
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from experiments import generalize_neural
from experiments.evaluate_neural import eval_seeds, evaluation, greedy
from experiments.rundir import read_json, write_json
from experiments.settings import AdaptConfig
from experiments.train_neural import load_run

OUT = Path("docs/results/u_maze_adapt_probe.json")


def probe(run_dir: Path, goal_name: str, beta: float | None) -> tuple[float, list[dict]]:
    """The posterior weight the adaptation ran with, and one row per evaluation."""
    training = load_run(run_dir)
    if beta is not None:
        h = training.hierarchy
        h.params = dataclasses.replace(h.params, beta=beta)
    world = training.eval_env.unwrapped
    goal = next(g for g in world.heldout_goals if world.goal_name(g) == goal_name)
    config, rows = AdaptConfig(), []

    def spy(run, goals=None):  # each of adapt's evaluations, every eval_every steps
        eps = evaluation(run, goals)
        forced = [
            float(np.mean([e.success for e in greedy(run, goals, code=c, seeds=eval_seeds(run))]))
            for c in range(run.config.codes)
        ]
        picked = Counter(int(c) for e in eps for c in set(e.codes))
        rows.append(
            {
                "adapt_steps": len(rows) * config.adapt_eval_every,
                "success": float(np.mean([e.success for e in eps])),
                "episodes_per_code": dict(sorted(picked.items())),
                "forced_code_success": forced,
            }
        )
        return eps

    generalize_neural.evaluation = spy
    generalize_neural.adapt(training, [goal], config)
    return training.hierarchy.params.beta, rows


def main(run_dir: str, goal: str) -> None:
    out = read_json(OUT) if OUT.exists() else {}
    runs = [probe(Path(run_dir), goal, beta) for beta in (None, 0.0)]
    out[f"{run_dir} {goal}"] = {f"beta {beta:g}": rows for beta, rows in runs}
    write_json(OUT, out)


if __name__ == "__main__":
    main(*sys.argv[1:])
