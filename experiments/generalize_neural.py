"""``ihrl generalize point-maze`` (and every neural world): adapt a trained run to held-out goals.

The grid's protocol with environment steps as the unit: for each held-out goal, a fresh copy of
the trained run (loaded from its checkpoint) keeps learning with that goal as its only training
goal; a greedy episode every ``eval_every`` steps records whether it reaches the goal. The same
code adapts a hierarchy (master, worker and posterior all keep learning) and the flat baseline.
The master's equipartition keeps the training's recent decisions (``adapt_keep_assignment``):
it balances the training goals over the codes, and a lone new goal cannot be balanced against
itself.

Every held-out goal starts from the checkpoint (its RNGs included), so the goals do not depend
on one another: each finished goal is written to ``generalization.partial.json`` as it ends, and
an interrupted adaptation resumes with the goals left, giving the numbers of an uninterrupted
one. A finished result is never replaced without ``overwrite``.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np
from tqdm import tqdm

from experiments.config import ConfigError
from experiments.evaluate_neural import evaluation
from experiments.rundir import (
    prepare_out_dir,
    read_config,
    read_json,
    refuse_replacing,
    write_json,
)
from experiments.settings import AdaptConfig
from experiments.train_neural import KIND, load_run

RESULT, PARTIAL, TRANSFER = "generalization.json", "generalization.partial.json", "transfer.json"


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


def identity(run_dir: Path, config: AdaptConfig) -> dict:
    """What a stored adaptation must share with this one to be resumed: the trained run's
    configuration and the adaptation's options."""
    return {"trained_config": read_config(run_dir, KIND), "adapt": asdict(config)}


def claimed(out: Path, name: str, same: dict, resume: bool, overwrite: bool):
    """What ``out/name`` already holds for this adaptation: None where it is to be written
    afresh, else the stored result (or partial result) to go on from. A stored one is refused
    unless ``resume`` (of the same run with the same options, ``same``: :func:`identity`) or
    ``overwrite`` says what to do with it."""
    path = out / name
    if overwrite or not path.is_file():
        return None
    if not resume:
        partial = name == PARTIAL
        refuse_replacing(
            path, "an interrupted adaptation; continue it with --resume" if partial else "a result"
        )
    stored = read_json(path)
    if stored.get("trained_config") != same["trained_config"]:
        raise ConfigError(
            f"{str(path)!r} adapted another trained run; resume it with its own --run, or start "
            "again with --overwrite"
        )
    options = same["adapt"]
    if stored.get("adapt") != options:
        changed = sorted(k for k in options if (stored.get("adapt") or {}).get(k) != options[k])
        raise ConfigError(
            f"{str(path)!r} was adapted with other options ({', '.join(changed)}); resume with "
            "the same ones, or start again with --overwrite"
        )
    return stored


def transfer(
    run_dir: Path,
    config: AdaptConfig,
    out: Path | None = None,
    resume: bool = False,
    overwrite: bool = False,
) -> dict:
    """The trained run under changed physics: success before and while re-learning the
    training goals, and the steps until it is back at its own final success rate. One
    adaptation: ``resume`` returns a finished one, an interrupted one starts again."""
    run_dir = Path(run_dir)
    out = Path(out) if out else run_dir / "transfer"
    same = identity(run_dir, config)
    if (stored := claimed(out, TRANSFER, same, resume, overwrite)) is not None:
        return stored
    before = load_run(run_dir)
    prepare_out_dir(out)
    if overwrite:
        (out / TRANSFER).unlink(missing_ok=True)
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
        **same,
        "curve": curve,
    }
    write_json(out / TRANSFER, result)
    return result


def format_transfer(result: dict) -> str:
    steps = result["steps_to_recover"]
    return (
        f"physics {result['physics']}: training-goal success {result['success_before_change']:.2f}"
        f" before the change, {result['success_after_change']:.2f} right after, "
        f"{result['final_success']:.2f} after {result['adapt_steps']} steps; recovered "
        + ("never" if steps is None else f"after {steps} steps")
    )


def run(
    run_dir: Path,
    config: AdaptConfig,
    out: Path | None = None,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = False,
) -> dict:
    """Adapt to every held-out goal of the run's world; writes ``generalization.json``.
    ``resume``: a finished result is returned as it is, an interrupted one goes on with the
    goals it has not finished (see the module's docstring)."""
    run_dir = Path(run_dir)
    out = Path(out) if out else run_dir / "generalize"
    same = identity(run_dir, config)
    if (finished := claimed(out, RESULT, same, resume, overwrite)) is not None:
        return finished
    partial = claimed(out, PARTIAL, same, resume, overwrite)
    trained = load_run(run_dir)
    goals = trained.eval_env.unwrapped.heldout_goals
    result = {
        "run": str(run_dir),
        "method": trained.config.method,
        "adapt_steps": config.adapt_steps,
        **same,
        "heldout_goals": [trained.eval_env.unwrapped.goal_name(g) for g in goals],
    }
    per_goal = [] if partial is None else partial["per_goal"]
    if [g["goal"] for g in per_goal] != result["heldout_goals"][: len(per_goal)]:
        raise ConfigError(
            f"{str(out / PARTIAL)!r} holds other goals than the run's held-out ones; start "
            "again with --overwrite"
        )
    prepare_out_dir(out)
    if overwrite:  # the old result goes only once the new adaptation can start
        for name in (RESULT, PARTIAL):
            (out / name).unlink(missing_ok=True)
    bar = tqdm(total=len(goals), initial=len(per_goal), desc="held-out goals", disable=not progress)
    with bar:
        for goal in goals[len(per_goal) :]:
            per_goal.append(adapt_to_goal(run_dir, goal, config))
            write_json(out / PARTIAL, {**result, "per_goal": per_goal})
            bar.set_postfix(final=f"{per_goal[-1]['final_success']:.2f}")
            bar.update()
    result.update(
        zero_shot_success=float(np.mean([g["zero_shot_success"] for g in per_goal])),
        final_success=float(np.mean([g["final_success"] for g in per_goal])),
        per_goal=per_goal,
    )
    write_json(out / RESULT, result)
    (out / PARTIAL).unlink()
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
