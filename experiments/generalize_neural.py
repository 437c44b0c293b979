"""``ihrl generalize point-maze`` (and every neural world): adapt a trained run to held-out goals.

The grid's protocol with environment steps as the unit: for each held-out goal, a fresh copy of
the trained run (loaded from its checkpoint) keeps learning with that goal as its only training
goal; a greedy episode every ``eval_every`` steps records whether it reaches the goal. The same
code adapts a hierarchy (master, worker and posterior all keep learning) and the flat baseline.
The master's equipartition keeps the training's recent decisions (``adapt_keep_assignment``):
it balances the training goals over the codes, and a lone new goal cannot be balanced against
itself.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from experiments.evaluate_neural import evaluation
from experiments.rundir import prepare_out_dir, write_json
from experiments.settings import AdaptConfig
from experiments.train_neural import load_run


def adapt(training, goals: list, config: AdaptConfig) -> list[tuple[int, float]]:
    """Keep learning with ``goals`` as the training goals; (steps, greedy success rate) curve."""
    for env in training.vec_env.envs:
        env.unwrapped.set_train_goals(goals)
    training.model._last_obs = None  # SB3 resets: the first episode already has a new goal
    if training.hierarchical:
        training.set_relabel_targets()
    training.hierarchy.master_eps = config.adapt_master_eps
    training.hierarchy.keep_assignment = config.adapt_keep_assignment

    def success() -> float:
        return float(np.mean([ep.success for ep in evaluation(training, goals)]))

    curve = [(0, success())]
    start = training.env_steps

    def on_eval(t: int) -> bool:
        curve.append((t - start, success()))
        return True

    callback = training.callback(config.adapt_eval_every, on_eval, decay_master=False)
    training.model.learn(config.adapt_steps, callback=callback, reset_num_timesteps=False)
    return curve


def adapt_to_goal(run_dir: Path, goal, config: AdaptConfig) -> dict:
    """Success rate of the evaluation episodes to ``goal`` before (step 0) and while
    adapting; the first success is the first evaluation with a rate >= 0.9."""
    training = load_run(run_dir)
    name = training.eval_env.unwrapped.goal_name(goal)
    curve = adapt(training, [goal], config)
    solved = [t for t, rate in curve if rate >= 0.9]
    return {
        "goal": name,
        "zero_shot_success": curve[0][1],
        "final_success": curve[-1][1],
        "steps_to_success_0_9": solved[0] if solved else None,
        "curve": curve,
    }


def transfer(run_dir: Path, config: AdaptConfig, out: Path | None = None) -> dict:
    """The trained run under changed physics: success before and while re-learning the
    training goals, and the steps until it is back at its own final success rate."""
    run_dir = Path(run_dir)
    before = load_run(run_dir)
    reference = float(np.mean([ep.success for ep in evaluation(before)]))
    physics = {
        "mass_scale": config.mass_scale,
        "damping_scale": config.damping_scale,
        "gear_scale": config.gear_scale,
    }
    changed = load_run(run_dir, overrides=physics)
    goals = list(changed.eval_env.unwrapped.train_goals)
    curve = adapt(changed, goals, config)
    recovered = [t for t, rate in curve if rate >= reference]
    result = {
        "run": str(run_dir),
        "method": changed.config.method,
        "physics": physics,
        "success_before_change": reference,
        "success_after_change": curve[0][1],
        "final_success": curve[-1][1],
        "steps_to_recover": recovered[0] if recovered else None,
        "adapt_steps": config.adapt_steps,
        "curve": curve,
    }
    out = prepare_out_dir(Path(out) if out else run_dir / "transfer")
    write_json(out / "transfer.json", result)
    return result


def format_transfer(result: dict) -> str:
    steps = result["steps_to_recover"]
    return (
        f"physics {result['physics']}: training-goal success {result['success_before_change']:.2f}"
        f" before the change, {result['success_after_change']:.2f} right after, "
        f"{result['final_success']:.2f} after {result['adapt_steps']} steps; recovered "
        + ("never" if steps is None else f"after {steps} steps")
    )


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
    lines = [f"{'goal':<16}{'zero-shot':>10}{'final':>8}{'steps to success 0.9':>24}"]
    for g in result["per_goal"]:
        steps = g["steps_to_success_0_9"]
        lines.append(
            f"{g['goal']:<16}{g['zero_shot_success']:>10.2f}{g['final_success']:>8.2f}"
            f"{'never' if steps is None else steps:>24}"
        )
    lines.append(
        f"held-out success: zero-shot {result['zero_shot_success']:.2f}, "
        f"after {result['adapt_steps']} steps {result['final_success']:.2f}"
    )
    return "\n".join(lines)
