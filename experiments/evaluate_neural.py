"""Greedy evaluation of a neural run: episodes per goal, their measures, the final summary.

Shared by training (every ``eval_every``), generalisation and recording; the measures are the
grid's (:mod:`agents.metrics`), so both hierarchies report the same quantities.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm

from agents.episode import Episode
from agents.metrics import (
    code_information,
    contingency,
    entropy_of,
    fingertip_motion,
    performance,
)
from agents.neural import Hierarchy
from envs.goal_env import MultiGoalEnv
from experiments.settings import NeuralConfig
from experiments.worlds import optimal_length, reset_options


class NeuralRun(Protocol):
    """What evaluation needs of a run (:class:`experiments.train_neural.NeuralTraining`)."""

    config: NeuralConfig
    history: list[dict]
    hierarchy: Hierarchy
    model: BaseAlgorithm
    eval_env: Any
    algo: str
    hierarchical: bool
    env_steps: int
    wall_clock_s: float


def eval_seeds(run: NeuralRun) -> list[int]:
    """The reset seeds of an evaluation's episodes per goal: drawn once from the run's seed,
    so every evaluation and both methods of a seed meet the same starts; a world whose resets
    repeat needs only one."""
    world: MultiGoalEnv = run.eval_env.unwrapped
    n = run.config.eval_episodes if world.start_noise > 0 else 1
    return np.random.SeedSequence([run.config.seed, 1]).generate_state(n).tolist()


def greedy(
    run: NeuralRun,
    goals: list | None = None,
    code: int | None = None,
    seeds: list[int] | None = None,
    hide_goal: bool = False,
) -> list[Episode]:
    """Deterministic episodes, per goal (default: the training goals) one per reset seed in
    ``seeds`` (default: one, the first evaluation draw); ``code`` forces the worker's code
    instead of the master's choice, ``hide_goal`` hides the goal from a worker trained with
    ``goal_dropout``. Episodes come goal-major: goal 0's seeds, goal 1's, ..."""
    env = run.eval_env
    world: MultiGoalEnv = env.unwrapped
    options = {"hide_goal": True} if hide_goal else {}
    if code is not None:
        options["code"] = code
    episodes = []
    for goal in world.train_goals if goals is None else goals:
        for seed in seeds or eval_seeds(run)[:1]:
            episodes.append(_episode(run, env, world, goal, options, seed))
    return episodes


def evaluation(run: NeuralRun, goals: list | None = None) -> list[Episode]:
    """The greedy episodes every reported number comes from: ``eval_episodes`` per goal."""
    return greedy(run, goals, seeds=eval_seeds(run))


def _episode(run: NeuralRun, env, world: MultiGoalEnv, goal, options: dict, seed: int):
    obs, _ = env.reset(seed=seed, options={**reset_options(world, goal), **options})
    positions = []  # the flat run's path (the hierarchy's wrapper keeps its own)
    if not run.hierarchical:
        positions.append(np.asarray(obs["achieved_goal"]).copy())
    done, length, success, rewards = False, 0, False, []
    while not done:
        action, _ = run.model.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, info = env.step(action)
        rewards.append([float(reward), 0.0, 0.0])
        length += 1
        done, success = terminated or truncated, bool(info.get("is_success", terminated))
        if not run.hierarchical:
            positions.append(np.asarray(obs["achieved_goal"]).copy())
    if run.hierarchical:
        (ep,) = env.take_episodes()
    else:
        ep = Episode(goal, success, length, [0] * length, rewards=rewards, positions=positions)
    ep.goal, ep.success, ep.length = world.check_goal(goal), success, length
    ep.optimal_length = optimal_length(world, ep.goal)
    return ep


def measure(run: NeuralRun, episodes: list[Episode]) -> dict:
    """Performance and, for the hierarchy, posterior accuracy, I(c; xi) of ``episodes`` and
    its bound H(c): every step counts, so codes whose episodes end sooner weigh less, and H(c)
    falls below log K where episode lengths differ (a posterior that names every step's code
    reaches H(c), not log K); and I(c; xi) per episode, every evaluated episode weighing the
    same (:func:`agents.metrics.code_information`)."""
    row = performance(episodes)
    if run.hierarchical:
        snippets = np.concatenate([ep.snippets for ep in episodes])
        codes = np.concatenate([np.asarray(ep.codes) for ep in episodes])
        log_q = run.hierarchy.posterior.log_probs(snippets)
        lengths = [len(ep.codes) for ep in episodes]
        row.update(code_information(log_q, codes, run.config.codes, lengths))
        row["code_entropy_nats"] = entropy_of(np.bincount(codes) / len(codes))
    else:
        row.update(
            posterior_accuracy=None,
            mutual_information_nats=None,
            mutual_information_per_episode_nats=None,
            code_entropy_nats=None,
        )
    return row


def by_goal(episodes: list[Episode], n_goals: int) -> list[list[Episode]]:
    """Goal-major evaluation episodes (:func:`evaluation`) split into each goal's."""
    repeats = len(episodes) // n_goals
    return [episodes[i * repeats : (i + 1) * repeats] for i in range(n_goals)]


def win_rate_per_goal(episodes: list[Episode], n_goals: int) -> list[float]:
    """Each training goal's greedy success rate, in the order of the run's training goals:
    which goal a method learns last (a metrics row's ``win_rate`` pools them)."""
    return [float(np.mean([ep.success for ep in eps])) for eps in by_goal(episodes, n_goals)]


def summary(run: NeuralRun) -> dict:
    """Final tables: the numbers ``metrics.json`` reports."""
    episodes = evaluation(run)
    m = measure(run, episodes)
    world: MultiGoalEnv = run.eval_env.unwrapped
    goals = [world.goal_name(g) for g in world.train_goals]
    per_goal = by_goal(episodes, len(goals))
    repeats = len(per_goal[0])
    rows = [i for i in range(len(goals)) for _ in range(repeats)]
    table = contingency(episodes, rows, run.config.codes)
    return {
        "world": run.config.world,
        "method": run.config.method,
        "algo": run.algo,
        "train_goals": goals,
        "codes": run.config.codes,
        "train_win_rate": m["win_rate"],
        "median_path_ratio": m["median_path_ratio"],
        "median_steps_to_goal": m["median_steps_to_goal"],
        "single_code_share": m["single_code_share"],
        "posterior_accuracy": m["posterior_accuracy"],
        "mutual_information_nats": m["mutual_information_nats"],
        "mutual_information_per_episode_nats": m["mutual_information_per_episode_nats"],
        "mutual_information_max_nats": float(np.log(run.config.codes)),
        "code_entropy_nats": m["code_entropy_nats"],
        "code_goal_contingency": table.tolist(),
        "eval_episodes_per_goal": repeats,
        "per_goal": [
            {
                "goal": goals[i],
                "success_rate": float(np.mean([ep.success for ep in eps])),
                "median_steps": float(np.median([ep.length for ep in eps])),
                "optimal_length": eps[0].optimal_length,
                "codes": sorted({c for ep in eps for c in ep.codes}),
            }
            for i, eps in enumerate(per_goal)
        ],
        "env_steps": run.env_steps,
        "steps_to_train_success_0_9": steps_to_success(run.history, "train_success", 0.9),
        "steps_to_eval_success_0_9": steps_to_success(run.history, "win_rate", 0.9),
        "wall_clock_s": run.wall_clock_s,
        **fingertip_table(run),
    }


def steps_to_success(history: list[dict], key: str, level: float) -> int | None:
    """Env steps at the first metrics row whose ``key`` is >= ``level``: ``train_success``,
    the exploring training episodes since the row before (the hierarchy's include its
    ``master_eps`` random codes, which the flat baseline does not have), or ``win_rate``, the
    greedy evaluation on the training goals (the same protocol for every method)."""
    return next((row["env_steps"] for row in history if row[key] >= level), None)


def forced_codes_hide_goal(config: NeuralConfig) -> bool:
    """Whether a forced code drives the worker with the goal hidden: a worker trained with
    ``goal_dropout`` can act on its code alone, and with the goal shown it follows the goal
    whatever the code (the fingertip table and the hand's frames)."""
    return config.goal_dropout > 0


def fingertip_table(run: NeuralRun) -> dict:
    """On the hand: how far each fingertip travels per episode when the worker is driven by
    each code in turn (every training goal, code forced), so every code gets a row, not only
    the ones the master picks; the goal hidden where :func:`forced_codes_hide_goal`. Empty
    elsewhere."""
    if run.config.world != "hand" or not run.hierarchical:
        return {}
    from envs.hand import FINGERS

    hide = forced_codes_hide_goal(run.config)
    forced = [ep for c in range(run.config.codes) for ep in greedy(run, code=c, hide_goal=hide)]
    motion = fingertip_motion(
        [ep.positions for ep in forced], [ep.codes for ep in forced], run.config.codes
    )
    # the thumb moves in every pinch: a code's finger is the other tip it moves most
    dominant = [FINGERS[int(row[: len(FINGERS) - 1].argmax())] for row in motion]
    return {
        "fingertips": list(FINGERS),
        "fingertip_motion_m_per_code": motion.tolist(),
        "dominant_finger_per_code": dominant,
        "distinct_dominant_fingers": len(set(dominant)),
        "fingertip_motion_goal_hidden": hide,
    }
