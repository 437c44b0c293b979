"""``ihrl generalize grid``: how fast does a trained hierarchy solve goals it never trained on?

One protocol for every method: for each free cell that is neither a training goal nor the
start, start from the trained state (an independent copy per goal, all goals in one batch),
evaluate greedily before any update (zero-shot), then adapt one episode per round up to the
budget, evaluating greedily after each. Same budget, time limit, exploration and seed for all.
During adaptation every method learns from the env reward (+ planner term for the hierarchy);
the posterior is not retrained on the new goal, so its term is off.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from agents.params import TabularParams
from agents.tabular import HierarchyRunner, TabularHierarchy, greedy_episodes
from envs.grid import BatchedGridMaze
from experiments.config import ConfigError
from experiments.rundir import prepare_out_dir, write_json
from experiments.settings import GeneralizeConfig
from experiments.train_grid import GridTraining
from uvfa.factorization import fit_uvfa, seeded_q, steps_to_go


def unseen_goal_ids(training: GridTraining) -> np.ndarray:
    spec = training.spec
    excluded = set(training.train_goal_ids.tolist()) | {spec.index(c) for c in spec.starts}
    start = spec.index(spec.starts[0])
    return np.array(
        [i for i in range(spec.n_states) if i not in excluded and spec.distances[start, i] >= 0],
        dtype=np.int64,
    )


# --------------------------------------------------------------------- UVFA
def training_value_table(training: GridTraining) -> tuple[np.ndarray, np.ndarray]:
    """V_g(s) of the trained hierarchy for the training goals, and where it was observed.

    Measured, not read off the worker's Q table (which also holds the intrinsic terms and
    optimistic untried entries): one greedy rollout from every state to every training goal,
    V = gamma^(steps - 1) where the goal is reached, unobserved where it is not. Each goal keeps
    the code the master gives it at the start cell, wherever the rollout begins.
    """
    spec, config = training.spec, training.config
    goals = training.train_goal_ids
    n_states = spec.n_states
    agent = training.agent.replicate(1)
    codes = agent.master_q[0, spec.index(spec.starts[0]), goals].argmax(axis=1)
    agent.master_q[0, :, goals] = 0.0
    agent.master_q[0, :, goals, codes] = 1.0
    starts = np.repeat(np.arange(n_states), len(goals))
    episodes = greedy_episodes(
        agent,
        spec,
        np.tile(goals, n_states),
        config,
        None,
        config.time_limit(spec),
        starts=starts,
    )
    steps = np.array([ep.length if ep.success else -1 for ep in episodes]).reshape(n_states, -1)
    observed = steps > 0
    values = np.where(observed, config.gamma ** (np.maximum(steps, 1) - 1.0), 0.0)
    return values, observed


def fit_training_uvfa(training: GridTraining, unseen: np.ndarray):
    spec, gamma = training.spec, training.config.gamma
    values, observed = training_value_table(training)
    coords = np.array(spec.free_cells, dtype=float) / max(spec.shape)
    model = fit_uvfa(
        steps_to_go(values, gamma), observed, training.train_goal_ids, coords, training.config.seed
    )
    predicted = model.predict(unseen)  # (S, U) steps to go
    true = spec.distances[:, unseen].astype(float)
    valid = (true > 0) & (spec.distances[:, [spec.index(spec.starts[0])]] >= 0)
    report = {
        "rank": model.rank,
        "rank_heldout_mae": model.rank_errors,
        "feature_set": model.feature_set,
        "ridge": model.ridge,
        "reconstruction_mae_steps": model.reconstruction_mae,
        "leave_one_goal_out_mae_steps": model.loo_goal_mae,
        "heldout_goal_mae_steps": float(np.abs(predicted - true)[valid].mean()),
    }
    return predicted, report


# --------------------------------------------------------------------- methods
def method_agent(method, training, unseen, predicted) -> tuple[TabularHierarchy, TabularParams]:
    """The starting point of ``method``: one independent learner copy per unseen goal."""
    n_copies, spec, config = len(unseen), training.spec, training.config
    params = TabularParams(
        **{f.name: getattr(config, f.name) for f in dataclasses.fields(TabularParams)}
    )
    params.beta = 0.0
    if method == "scratch":
        params.codes, params.code_mode, params.lam = 1, "fixed", 0.0
        return TabularHierarchy(spec.n_states, spec.n_states, 4, 1, copies=n_copies), params
    agent = training.agent.replicate(n_copies)
    if method == "ihrl_uvfa":
        # One new code per unseen goal whose worker values are the UVFA prediction, and a
        # master row that prefers it; then the hierarchy adapts as usual.
        seeds = np.stack(
            [
                seeded_q(predicted[:, j], g, agent.seen_next, config.gamma)
                for j, g in enumerate(unseen)
            ]
        )
        agent.worker_q = np.concatenate([agent.worker_q, seeds[:, :, None, :]], axis=2)
        agent.worker_visits = np.pad(agent.worker_visits, ((0, 0), (0, 0), (0, 1), (0, 0)))
        v_hat = config.gamma ** (np.maximum(predicted.T, 1.0) - 1.0)  # (U, S)
        agent.master_q = np.pad(agent.master_q, ((0, 0), (0, 0), (0, 0), (0, 1)))
        rows = np.arange(n_copies)
        agent.master_q[rows, :, unseen, : params.codes] = 0.0
        agent.master_q[rows, :, unseen, params.codes] = v_hat
        params.codes += 1
    return agent, params


def adapt(
    method: str, training: GridTraining, unseen: np.ndarray, gen: GeneralizeConfig, predicted
):
    spec, config = training.spec, training.config
    limit = config.time_limit(spec)
    agent, params = method_agent(method, training, unseen, predicted)
    copies = np.arange(len(unseen))
    env = BatchedGridMaze(spec, len(unseen), limit, seed=config.seed)
    rng = np.random.default_rng(config.seed)
    runner = HierarchyRunner(agent, env, params, None, rng, goal_pool=unseen, copy_of_env=copies)
    start = spec.index(spec.starts[0])
    optimal = spec.distances[start, unseen]
    solved_at = np.full(len(unseen), -1)
    win_curve, path_curve = [], []
    for episode in range(gen.budget + 1):
        if episode > 0:  # one adaptation episode for every goal
            runner.reset_all()
            active = np.ones(len(unseen), dtype=bool)
            while active.any():
                done = runner.step(
                    0.0, gen.adapt_eps, learn_worker=method != "mlsh_warmup", active=active
                )
                active &= ~done
            runner.update_master()
        evals = greedy_episodes(agent, spec, unseen, params, None, limit, copy_of_env=copies)
        success = np.array([ep.success for ep in evals])
        lengths = np.array([ep.length for ep in evals])
        solved_at[(solved_at < 0) & success] = episode
        win_curve.append(float(success.mean()))
        path_curve.append(
            float(np.median(lengths[success] / optimal[success])) if success.any() else None
        )
    per_goal = [
        {
            "goal": list(spec.free_cells[g]),
            "method": method,
            "zero_shot_success": bool(solved_at[j] == 0),
            "episodes_to_solve": int(solved_at[j]) if solved_at[j] >= 0 else None,
            "final_win_rate": float(success[j]),
            "path_length": int(lengths[j]) if success[j] else None,
            "optimal_length": int(optimal[j]),
        }
        for j, g in enumerate(unseen)
    ]
    return per_goal, {"win_rate": win_curve, "median_path_ratio": path_curve}


def summarise(per_goal: list[dict], budget: int) -> dict:
    """Medians over unseen goals; a goal not solved in the budget counts as 'more than budget'."""
    solve = np.array(
        [g["episodes_to_solve"] if g["episodes_to_solve"] is not None else np.inf for g in per_goal]
    )
    median = float(np.median(solve))
    ratios = [g["path_length"] / max(g["optimal_length"], 1) for g in per_goal if g["path_length"]]
    return {
        "zero_shot_win_rate": float(np.mean([g["zero_shot_success"] for g in per_goal])),
        "median_episodes_to_solve": median if np.isfinite(median) else None,
        "solved_within_budget": float(np.isfinite(solve).mean()),
        "final_win_rate": float(np.mean([g["final_win_rate"] for g in per_goal])),
        "median_path_ratio": float(np.median(ratios)) if ratios else None,
        "budget": budget,
    }


def run_protocol(training: GridTraining, gen: GeneralizeConfig, out: Path, figures=True) -> dict:
    unseen = unseen_goal_ids(training)
    if len(unseen) == 0:
        raise ConfigError("no unseen goal left: every reachable free cell is a training goal")
    predicted, uvfa_report = fit_training_uvfa(training, unseen)
    result = {
        "maze": training.spec.name,
        "train_goals": [list(g) for g in training.spec.goals],
        "n_unseen_goals": len(unseen),
        "uvfa": uvfa_report,
        "methods": {},
        "per_goal": [],
        "curves": {},
    }
    for method in gen.methods:
        per_goal, curves = adapt(method, training, unseen, gen, predicted)
        result["methods"][method] = summarise(per_goal, gen.budget)
        result["per_goal"].extend(per_goal)
        result["curves"][method] = curves
    prepare_out_dir(out)
    write_json(out / "generalization.json", result)
    if figures:
        from experiments import plots

        plots.generalization_figures(training.spec, result, out / "figures")
    return result


def format_table(result: dict) -> str:
    columns = ("zero-shot", "median eps", "solved", "final win", "path")
    lines = [f"{'method':<13}" + "".join(f"{c:>11}" for c in columns)]
    for method, s in result["methods"].items():
        med = (
            "n/a"
            if s["median_episodes_to_solve"] is None
            else f"{s['median_episodes_to_solve']:.0f}"
        )
        path = "n/a" if s["median_path_ratio"] is None else f"{s['median_path_ratio']:.2f}"
        lines.append(
            f"{method:<13}{s['zero_shot_win_rate']:>11.2f}{med:>11}"
            f"{s['solved_within_budget']:>11.2f}{s['final_win_rate']:>11.2f}{path:>11}"
        )
    return "\n".join(lines)
