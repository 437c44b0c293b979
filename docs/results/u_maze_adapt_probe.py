"""Why a U-maze hierarchy loses a held-out goal it reached zero-shot while adapting: per greedy
evaluation of ``ihrl generalize``'s protocol, the success rate, the codes the master picks and
each code's success when forced, with the configured posterior weight beta and with beta = 0;
and, as a control, the same budget spent training on the run's own training goals only (the
held-out goal never drawn, only evaluated), with the adaptation's master exploration and with
none. Run from the repository root with the venv active, on the machine that holds the run:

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


def probe(
    run_dir: Path,
    goal_name: str,
    beta: float | None = None,
    draw_heldout: bool = True,
    master_eps: float = AdaptConfig.adapt_master_eps,
) -> tuple[float, list[dict]]:
    """The posterior weight the run learnt with, and one row per evaluation of the held-out
    goal; ``draw_heldout`` False keeps training on the run's training goals instead."""
    training = load_run(run_dir)
    if beta is not None:
        h = training.hierarchy
        h.params = dataclasses.replace(h.params, beta=beta)
    world = training.eval_env.unwrapped
    goal = next(g for g in world.heldout_goals if world.goal_name(g) == goal_name)
    config, rows = AdaptConfig(adapt_master_eps=master_eps), []
    train_goals = list(world.train_goals)

    def spy(run, _adapted_goals=None):  # each of adapt's evaluations: the held-out goal's
        eps = evaluation(run, [goal])
        forced = [
            float(np.mean([e.success for e in greedy(run, [goal], code=c, seeds=eval_seeds(run))]))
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
    generalize_neural.adapt(training, [goal] if draw_heldout else train_goals, config)
    return training.hierarchy.params.beta, rows


def main(run_dir: str, goal: str) -> None:
    out = read_json(OUT) if OUT.exists() else {}
    run_dir_path = Path(run_dir)
    entry = {
        f"beta {beta:g}": rows for beta, rows in (probe(run_dir_path, goal, b) for b in (None, 0.0))
    }
    for eps in (AdaptConfig.adapt_master_eps, 0.0):
        _, rows = probe(run_dir_path, goal, draw_heldout=False, master_eps=eps)
        entry[f"training goals only, master eps {eps:g}"] = rows
    out[f"{run_dir} {goal}"] = entry
    write_json(OUT, out)


if __name__ == "__main__":
    main(*sys.argv[1:])
