"""``ihrl generalize point-maze`` (and every neural world): adapt a trained run to held-out goals.

The grid's protocol with environment steps as the unit: for each held-out goal, a fresh copy of
the trained run (loaded from its checkpoint) keeps learning with that goal as its only training
goal; a greedy episode every ``eval_every`` steps records whether it reaches the goal. The same
code adapts a hierarchy (master, worker and posterior all keep learning) and the flat baseline.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from experiments.rundir import prepare_out_dir, write_json
from experiments.train_neural import HierarchyCallback, load_run
from experiments.worlds import goal_label


@dataclass
class AdaptConfig:
    adapt_steps: int = 10_000  # env steps of adaptation per held-out goal
    adapt_eval_every: int = 1000
    adapt_master_eps: float = 0.3  # the master must try its codes on a goal it never saw


def adapt_to_goal(run_dir: Path, goal, config: AdaptConfig) -> dict:
    """Success of greedy episodes to ``goal`` before (step 0) and during adaptation."""
    training = load_run(run_dir)
    for env in training.vec_env.envs:
        env.unwrapped.set_train_goals([goal])
    training.hierarchy.master_eps = config.adapt_master_eps
    curve = [(0, bool(training.greedy([goal])[0]["success"]))]

    def on_eval(t: int) -> bool:
        curve.append((t - start, bool(training.greedy([goal])[0]["success"])))
        return True

    start = training.env_steps
    callback = HierarchyCallback(training, config.adapt_eval_every, on_eval, decay_master=False)
    training.model.learn(config.adapt_steps, callback=callback, reset_num_timesteps=False)
    solved = [t for t, ok in curve if ok]
    return {
        "goal": goal_label(goal),
        "zero_shot_success": curve[0][1],
        "final_success": curve[-1][1],
        "steps_to_first_success": solved[0] if solved else None,
        "curve": curve,
    }


def run(run_dir: Path, config: AdaptConfig, out: Path | None = None) -> dict:
    """Adapt to every held-out goal of the run's world; writes ``generalization.json``."""
    run_dir = Path(run_dir)
    trained = load_run(run_dir)
    goals = trained.eval_env.unwrapped.heldout_goals
    per_goal = [adapt_to_goal(run_dir, g, config) for g in goals]
    result = {
        "run": str(run_dir),
        "method": trained.config.method,
        "adapt_steps": config.adapt_steps,
        "heldout_goals": [g["goal"] for g in per_goal],
        "zero_shot_success": float(np.mean([g["zero_shot_success"] for g in per_goal])),
        "final_success": float(np.mean([g["final_success"] for g in per_goal])),
        "per_goal": per_goal,
    }
    out = prepare_out_dir(Path(out) if out else run_dir / "generalize")
    write_json(out / "generalization.json", result)
    return result


def format_table(result: dict) -> str:
    lines = [f"{'goal':<16}{'zero-shot':>10}{'final':>8}{'steps to first success':>26}"]
    for g in result["per_goal"]:
        steps = g["steps_to_first_success"]
        lines.append(
            f"{g['goal']:<16}{g['zero_shot_success']!s:>10}{g['final_success']!s:>8}"
            f"{'never' if steps is None else steps:>26}"
        )
    lines.append(
        f"held-out success: zero-shot {result['zero_shot_success']:.2f}, "
        f"after {result['adapt_steps']} steps {result['final_success']:.2f}"
    )
    return "\n".join(lines)
