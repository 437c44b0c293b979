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
from envs.maze import MazeSpec
from experiments.config import ConfigError
from experiments.rundir import prepare_out_dir, write_json
from experiments.settings import GeneralizeConfig
from experiments.train_grid import GridTraining
from uvfa.factorization import fit_uvfa, seeded_q, steps_to_go


def unseen_goal_ids(spec: MazeSpec) -> np.ndarray:
    """Every free cell reachable from the start that is neither a training goal (``spec``'s
    goals) nor a start: the protocol's goals."""
    excluded = {spec.index(c) for c in (*spec.goals, *spec.starts)}
    start = spec.index(spec.starts[0])
    return np.array(
        [i for i in range(spec.n_states) if i not in excluded and spec.distances[start, i] >= 0],
        dtype=np.int64,
    )


def require_unseen_goals(spec: MazeSpec) -> np.ndarray:
    """The protocol's goals; a maze without one (every reachable free cell a training goal or
    a start) is a one-line error."""
    unseen = unseen_goal_ids(spec)
    if len(unseen) == 0:
        raise ConfigError(
            f"maze {spec.name!r} has no unseen goal: every reachable free cell is a training "
            "goal or a start; give fewer --train-goals or a larger maze"
        )
    return unseen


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
    start, none = spec.index(spec.starts[0]), config.codes
    codes = agent.master_values(0, start, goals, none).argmax(axis=1)
    table = agent.master_q[0]  # (S, G, K + 1, K): training keeps every goal's own rows
    table[:, goals] = 0.0
    table[:, goals, :, codes] = 1.0
    starts = np.repeat(np.arange(n_states), len(goals))
    episodes = greedy_episodes(
        agent,
        spec,
        np.tile(goals, n_states),
        config,
        None,
        config.time_limit(spec),
        starts=starts,
        record=False,
    )
    steps = np.array([ep.length if ep.success else -1 for ep in episodes]).reshape(n_states, -1)
    observed = steps > 0
    values = np.where(observed, config.gamma ** (np.maximum(steps, 1) - 1.0), 0.0)
    return values, observed


def fit_training_uvfa(training: GridTraining, unseen: np.ndarray):
    spec, gamma = training.spec, training.config.gamma
    values, observed = training_value_table(training)
    cells = np.array(spec.free_cells, dtype=float)
    model = fit_uvfa(
        steps_to_go(values, gamma),
        observed,
        training.train_goal_ids,
        cells,
        training.config.seed,
        transitions=training.agent.seen_next,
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
def method_agent(
    method,
    training,
    unseen,
    predicted,
    master_init: float = 0.0,
    worker_lr: float = 0.0,
    fresh_code: bool = False,
) -> tuple[TabularHierarchy, TabularParams]:
    """The starting point of ``method``: one independent learner copy per unseen goal. The
    hierarchy's master starts every code of an unseen goal's first choice at ``master_init``;
    every method's worker learns at step size ``worker_lr`` (0: the training's); with
    ``fresh_code`` the adapting hierarchy gets one more code (:func:`add_fresh_code`; see
    :class:`GeneralizeConfig`)."""
    n_copies, spec, config = len(unseen), training.spec, training.config
    params = TabularParams(
        **{f.name: getattr(config, f.name) for f in dataclasses.fields(TabularParams)}
    )
    params.beta = 0.0
    params.worker_lr = worker_lr or params.worker_lr
    if method in ("scratch", "scratch_zero"):
        # a flat Q-learner: one code, no planner; `scratch` starts like the hierarchy's
        # worker (optimistic, the strongest fair baseline), `scratch_zero` from Q = 0
        params.codes, params.code_mode, params.lam = 1, "fixed", 0.0
        init = 0.0 if method == "scratch_zero" else config.worker_init
        agent = TabularHierarchy(spec.n_states, 1, 4, 1, init, init, copies=n_copies)
        agent.goal_slot = np.zeros(spec.n_states, dtype=np.int64)
        return agent, params
    agent = training.agent.replicate(n_copies, goals=unseen)
    agent.master_q[..., config.codes, :] = master_init  # held index K: no code followed yet
    if method == "ihrl_uvfa":
        seed_uvfa_code(agent, unseen, predicted, config.gamma, spec.free_cells)
        params.codes += 1
    if fresh_code and method != "mlsh_warmup":  # (its workers do not learn)
        add_fresh_code(agent, config.worker_init, master_init)
        params.codes += 1
    return agent, params


def append_worker_code(agent: TabularHierarchy, values: np.ndarray) -> None:
    """A new last code for every copy's worker, with ``values`` (copies, S, A), never visited."""
    agent.worker_q = np.concatenate([agent.worker_q, values[:, :, None, :]], axis=2)
    agent.worker_visits = np.pad(agent.worker_visits, ((0, 0), (0, 0), (0, 1), (0, 0)))


def add_fresh_code(agent: TabularHierarchy, worker_init: float, master_init: float) -> None:
    """A code no training shaped, the hierarchy's primitive option: its worker starts as
    ``scratch`` does (every value at ``worker_init``, nothing experienced, so the count bonus
    explores from the first step), and the master values choosing it as every other code for
    an unseen goal (``master_init``), so the least-tried master tries it like the others.
    Trained codes carry an episode along their old paths; a goal beside the start, off them,
    is found sooner by a walk that explores from there."""
    copies, states, _, actions = agent.worker_q.shape
    append_worker_code(agent, np.full((copies, states, actions), worker_init))
    old = agent.master_q  # (U, S, 1, K + 1, K); followed index K is "none"
    k = old.shape[-1]
    master = np.full((*old.shape[:3], k + 2, k + 1), master_init)
    master[..., :k, :k] = old[..., :k, :]  # following one of the old codes
    master[..., k + 1, :k] = old[..., k, :]  # following none
    agent.master_q, agent.n_codes = master, k + 1


def seed_uvfa_code(
    agent: TabularHierarchy,
    unseen: np.ndarray,
    predicted: np.ndarray,
    gamma: float,
    cells: list[tuple[int, int]],
) -> None:
    """One new code per unseen goal whose worker values are the UVFA prediction (``cells``:
    each state's (row, col), for a goal training never entered), and master values that
    prefer it wherever it is decided (whichever code is being followed); then the hierarchy
    adapts as usual."""
    cells = np.array(cells, dtype=float)
    seeds = np.stack(
        [seeded_q(predicted[:, j], g, agent.seen_next, gamma, cells) for j, g in enumerate(unseen)]
    )
    append_worker_code(agent, seeds)
    old = agent.master_q  # (U, S, 1, K + 1, K); held index K is "none"
    k = old.shape[-1]
    master = np.zeros((*old.shape[:3], k + 2, k + 1))  # the old codes: 0 for this goal
    master[..., k] = (gamma ** (np.maximum(predicted.T, 1.0) - 1.0))[:, :, None, None]
    agent.master_q, agent.n_codes = master, k + 1


def adapt(
    method: str, training: GridTraining, unseen: np.ndarray, gen: GeneralizeConfig, predicted
):
    """Every unseen goal's own copy: zero-shot, then one adaptation episode per round up to
    the budget, a greedy evaluation after each (from the maze's first start)."""
    spec, config = training.spec, training.config
    limit = config.time_limit(spec)
    agent, params = method_agent(
        method,
        training,
        unseen,
        predicted,
        gen.adapt_master_init,
        gen.adapt_lr,
        gen.adapt_fresh_code,
    )
    runner = adaptation_runner(training, agent, params, unseen, gen)
    start = spec.index(spec.starts[0])
    optimal = spec.distances[start, unseen]

    def evaluate(seed: int, draws: int = 1):
        return greedy_outcomes(agent, spec, unseen, params, limit, seed, draws)

    # zero-shot: the expected greedy success over the tie-breaking randomness
    draws, lengths = evaluate(config.seed, gen.zero_shot_draws)
    zero_shot, lengths = draws.mean(axis=0), lengths[0]
    success = np.zeros((gen.budget + 1, len(unseen)), dtype=bool)
    success[0] = draws[0]
    win_curve, path_curve = [], []
    for episode in range(gen.budget + 1):
        if episode > 0:  # one adaptation episode for every goal
            adaptation_episode(runner, gen, learn_worker=method != "mlsh_warmup")
            (success[episode],), (lengths,) = evaluate(config.seed + episode)
        ok = success[episode]
        win_curve.append(float(ok.mean()))
        path_curve.append(float(np.median(lengths[ok] / optimal[ok])) if ok.any() else None)
    first, stable = first_and_stable_success(success)
    per_goal = [
        {
            "goal": list(spec.free_cells[g]),
            "method": method,
            "zero_shot_success": float(zero_shot[j]),
            "episodes_to_solve": stable[j],
            "episodes_to_first_success": first[j],
            "final_win_rate": float(success[-1, j]),
            "path_length": int(lengths[j]) if success[-1, j] else None,
            "optimal_length": int(optimal[j]),
        }
        for j, g in enumerate(unseen)
    ]
    return per_goal, {"win_rate": win_curve, "median_path_ratio": path_curve}


def adaptation_runner(
    training: GridTraining,
    agent: TabularHierarchy,
    params: TabularParams,
    unseen: np.ndarray,
    gen: GeneralizeConfig,
    record: bool = False,
) -> HierarchyRunner:
    """The protocol's learner: one env per unseen goal on its own copy, with the
    adaptation's exploration and sweep. Only a ``record``-ing runner keeps its finished
    episodes (the protocol reads the greedy evaluations instead)."""
    spec, config = training.spec, training.config
    env = BatchedGridMaze(spec, len(unseen), config.time_limit(spec), seed=config.seed)
    return HierarchyRunner(
        agent,
        env,
        params,
        None,
        np.random.default_rng(config.seed),
        goal_pool=unseen,
        copy_of_env=np.arange(len(unseen)),
        record=record,
        count_bonus=gen.adapt_count_bonus,
        goal_reward=gen.adapt_goal_reward,
        backward_sweep=gen.adapt_backward_sweep,
        shared_counts=gen.adapt_shared_counts,
        explore_beyond_experience=gen.adapt_explore_beyond_experience,
        least_tried_codes=gen.adapt_master_least_tried,
        report_episodes=record,
    )


def adaptation_episode(runner: HierarchyRunner, gen: GeneralizeConfig, learn_worker=True) -> None:
    """One adaptation episode for every goal (an env that ends early moves on unlearned),
    then the backward sweep and the master's update."""
    active = np.ones(runner.env.n, dtype=bool)
    runner.reset_all()
    while active.any():
        active &= ~runner.step(0.0, gen.adapt_eps, learn_worker=learn_worker, active=active)
    runner.sweep_backward()
    runner.update_master()


def greedy_outcomes(agent, spec, unseen, params, limit: int, seed: int, draws: int = 1):
    """``draws`` greedy episodes per unseen goal from the first start, each goal on its own
    copy, all in one batch: (draws, goals) successes and lengths."""
    evals = greedy_episodes(
        agent,
        spec,
        np.tile(unseen, draws),
        params,
        None,
        limit,
        copy_of_env=np.tile(np.arange(len(unseen)), draws),
        starts=np.full(draws * len(unseen), spec.index(spec.starts[0])),
        seed=seed,
        record=False,
    )
    shape = (draws, len(unseen))
    success = np.array([ep.success for ep in evals]).reshape(shape)
    return success, np.array([ep.length for ep in evals]).reshape(shape)


def first_and_stable_success(success: np.ndarray) -> tuple[list, list]:
    """Per goal (columns of the (evaluations, goals) table): the first evaluation that
    succeeds, and the stable solve, the first after which every later one succeeds too
    (None where there is none)."""
    first = [int(np.argmax(col)) if col.any() else None for col in success.T]
    failing_after = np.flip(np.cumsum(np.flip(~success, axis=0), axis=0), axis=0)
    stable = [int(np.argmax(col == 0)) if col[-1] == 0 else None for col in failing_after.T]
    return first, stable


def summarise(per_goal: list[dict], budget: int) -> dict:
    """Medians over unseen goals; a goal not solved in the budget counts as 'more than budget'."""

    def median_of(key: str) -> float | None:
        values = [np.inf if g[key] is None else g[key] for g in per_goal]
        median = float(np.median(values))
        return median if np.isfinite(median) else None

    ratios = [g["path_length"] / max(g["optimal_length"], 1) for g in per_goal if g["path_length"]]
    return {
        "zero_shot_win_rate": float(np.mean([g["zero_shot_success"] for g in per_goal])),
        "median_episodes_to_solve": median_of("episodes_to_solve"),
        "median_episodes_to_first_success": median_of("episodes_to_first_success"),
        "solved_within_budget": float(
            np.mean([g["episodes_to_solve"] is not None for g in per_goal])
        ),
        "final_win_rate": float(np.mean([g["final_win_rate"] for g in per_goal])),
        "median_path_ratio": float(np.median(ratios)) if ratios else None,
        "budget": budget,
    }


def run_protocol(training: GridTraining, gen: GeneralizeConfig, out: Path, figures=True) -> dict:
    unseen = require_unseen_goals(training.spec)
    predicted, uvfa_report = fit_training_uvfa(training, unseen)
    result = {
        "maze": training.spec.name,
        "train_goals": [list(g) for g in training.spec.goals],
        "n_unseen_goals": len(unseen),
        "protocol": dataclasses.asdict(gen),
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
