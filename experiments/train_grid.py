"""``ihrl train grid``: the tabular hierarchy (Algorithm 1) on a grid maze, with a run directory.

The loop is CleanRL-plain: step the batched envs, learn online, evaluate greedily every
``eval_every`` vector steps, checkpoint atomically, and write figures at the end.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from agents.metrics import contingency, interpretability, performance
from agents.posterior import PosteriorTrainer, SnippetPosterior
from agents.tabular import HierarchyParams, HierarchyRunner, TabularHierarchy, greedy_episodes
from envs.grid import BatchedGridMaze, default_time_limit
from envs.maze import DEFAULT_MAZE, MazeSpec, load_maze
from experiments import rundir
from experiments.config import ConfigError
from experiments.rundir import (
    append_jsonl,
    begin_run,
    load_checkpoint,
    rewrite_metrics,
    save_checkpoint,
)

CODE_MODES = ("fixed", "reselect")


@dataclass
class GridConfig(HierarchyParams):
    """Everything one grid run depends on (the agent's parameters are inherited)."""

    maze: str = DEFAULT_MAZE
    train_goals: list[list[int]] = field(default_factory=list)  # empty: the maze's G cells
    seed: int = 0
    n_envs: int = 32
    steps: int = 3000  # vector steps: env steps = steps * n_envs
    max_episode_steps: int = 0  # 0: four times the longest shortest path
    eps_start: float = 1.0
    eps_end: float = 0.02
    eps_decay_fraction: float = 0.6
    master_eps: float = 0.0  # the optimistic master does the code exploration; random codes
    # sent to the wrong goal pollute that code's worker (measured: win rate 0.5 at 0.05)
    posterior_lr: float = 3e-3
    posterior_hidden: int = 64
    posterior_batch: int = 256
    posterior_capacity: int = 4096  # recent rollouts only: early random-code data misleads
    posterior_every: int = 2
    eval_every: int = 250
    record_training: bool = False  # training.rrd: each evaluation's greedy paths over env steps

    def validate(self) -> None:
        if self.codes < 1:
            raise ConfigError(f"codes must be >= 1, got {self.codes}")
        if self.window < 1:
            raise ConfigError(f"window must be >= 1, got {self.window}")
        if self.code_mode not in CODE_MODES:
            raise ConfigError(
                f"code_mode {self.code_mode!r} unknown; choose one of {', '.join(CODE_MODES)}"
            )
        for name in ("n_envs", "steps", "eval_every", "reselect_every", "master_update_every"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")

    def resolve_maze(self) -> MazeSpec:
        spec = load_maze(self.maze)
        if self.train_goals:
            spec = spec.with_goals([tuple(g) for g in self.train_goals])
        if not spec.goals:
            raise ConfigError(f"maze {spec.name!r} has no G cell; give --train-goals R,C ...")
        return spec

    def time_limit(self, spec: MazeSpec) -> int:
        return self.max_episode_steps or default_time_limit(spec)


class GridTraining:
    """The whole state of one run, pickled as the checkpoint (so resume is exact)."""

    def __init__(self, config: GridConfig) -> None:
        self.config = config
        self.spec = config.resolve_maze()
        spec = self.spec
        torch.manual_seed(config.seed)
        self.rng = np.random.default_rng(config.seed)
        self.agent = TabularHierarchy(
            spec.n_states,
            spec.n_states,
            4,
            config.codes,
            master_init=config.master_init,
            worker_init=config.worker_init,
        )
        self.posterior = SnippetPosterior(
            spec.n_states, 4, config.window, config.codes, hidden=config.posterior_hidden
        )
        self.trainer = PosteriorTrainer(
            self.posterior,
            config.posterior_lr,
            config.posterior_capacity,
            config.posterior_batch,
            self.rng,
        )
        self.train_goal_ids = np.array([spec.index(g) for g in spec.goals], dtype=np.int64)
        env = BatchedGridMaze(
            spec, config.n_envs, config.time_limit(spec), seed=int(self.rng.integers(2**31))
        )
        self.runner = HierarchyRunner(
            self.agent,
            env,
            config,
            self.posterior,
            self.rng,
            goal_pool=self.train_goal_ids,
            posterior_trainer=self.trainer,
        )
        self.iteration = 0
        self.wall_clock_s = 0.0
        self.history: list[dict] = []
        self.snapshots: list = []  # (env steps, recorded greedy episodes) when recording
        self._window_returns: list[dict] = []

    # ----------------------------------------------------------------- schedule
    def epsilon(self) -> float:
        c = self.config
        frac = min(1.0, self.iteration / max(1.0, c.eps_decay_fraction * c.steps))
        return c.eps_start + frac * (c.eps_end - c.eps_start)

    def train_iteration(self) -> None:
        self.runner.step(self.config.master_eps, self.epsilon())
        if self.iteration % self.config.posterior_every == 0 and self.trainer.size > 0:
            self.trainer.train_step()
        self._window_returns.extend(ep.returns for ep in self.runner.take_episodes())
        self.iteration += 1

    # ----------------------------------------------------------------- evaluation
    def greedy(self):
        """One greedy episode per training goal from the maze's start."""
        return greedy_episodes(
            self.agent,
            self.spec,
            self.train_goal_ids,
            self.config,
            self.posterior,
            self.config.time_limit(self.spec),
        )

    def measure(self) -> tuple[list, dict]:
        """Fresh greedy episodes and their performance and interpretability measures."""
        episodes = self.greedy()
        start = self.spec.index(self.spec.starts[0])
        return episodes, {
            **performance(episodes, self.spec.distances, start),
            **interpretability(episodes, self.posterior, self.config.codes),
        }

    def evaluate(self) -> dict:
        episodes, measures = self.measure()
        env_steps = self.iteration * self.config.n_envs
        row = {"iteration": self.iteration, "env_steps": env_steps, "epsilon": self.epsilon()}
        row.update(measures)
        if self.config.record_training:
            from experiments.record import tabular_recorded

            self.snapshots.append((env_steps, tabular_recorded(self, episodes)))
        for term in ("env", "posterior", "planner"):
            values = [r[term] for r in self._window_returns]
            row[f"train_return_{term}"] = float(np.mean(values)) if values else 0.0
        row["train_episodes"] = len(self._window_returns)
        self._window_returns = []
        return row

    def summary(self) -> dict:
        """Final tables: the numbers ``metrics.json`` reports."""
        episodes, measures = self.measure()
        start = self.spec.index(self.spec.starts[0])
        table = contingency(episodes, self.train_goal_ids.tolist(), self.config.codes)
        return {
            "maze": self.spec.name,
            "train_goals": [list(g) for g in self.spec.goals],
            "codes": self.config.codes,
            "train_win_rate": measures["win_rate"],
            "median_path_ratio": measures["median_path_ratio"],
            "single_code_share": measures["single_code_share"],
            "posterior_accuracy": measures["posterior_accuracy"],
            "mutual_information_nats": measures["mutual_information_nats"],
            "mutual_information_max_nats": float(np.log(self.config.codes)),
            "code_goal_contingency": table.tolist(),
            "per_goal": [
                {
                    "goal": list(self.spec.free_cells[ep.goal]),
                    "success": ep.success,
                    "path_length": ep.length,
                    "optimal_length": int(self.spec.distances[start, ep.goal]),
                    "codes": sorted(set(ep.codes)),
                }
                for ep in episodes
            ],
            "env_steps": self.iteration * self.config.n_envs,
            "wall_clock_s": self.wall_clock_s,
        }


def run(
    training: GridTraining,
    run_dir: Path,
    progress: bool = True,
    stop_at: int | None = None,
    figures: bool = True,
) -> dict | None:
    """Train to ``config.steps``, evaluating and checkpointing every ``eval_every`` steps.

    ``stop_at`` ends the call early after a checkpoint (as an interruption would).
    """
    config = training.config
    bar = tqdm(
        total=config.steps,
        initial=training.iteration,
        disable=not progress,
        desc=f"train grid {training.spec.name}",
        unit="step",
    )
    while training.iteration < config.steps:
        started = time.perf_counter()
        for _ in range(min(config.eval_every, config.steps - training.iteration)):
            training.train_iteration()
        training.wall_clock_s += time.perf_counter() - started
        row = training.evaluate()
        training.history.append(row)
        append_jsonl(run_dir / "metrics.jsonl", row)
        save_checkpoint(run_dir, training)
        bar.update(row["iteration"] - bar.n)
        bar.set_postfix(win=f"{row['win_rate']:.2f}", mi=f"{row['mutual_information_nats']:.2f}")
        if stop_at is not None and training.iteration >= stop_at < config.steps:
            bar.close()
            return None
    bar.close()
    from experiments import plots

    return rundir.finish_run(training, run_dir, plots.training_figures if figures else None)


SUMMARY_KEYS = (
    "train_win_rate",
    "median_path_ratio",
    "single_code_share",
    "posterior_accuracy",
    "mutual_information_nats",
    "mutual_information_max_nats",
    "wall_clock_s",
)


def format_summary(summary: dict, run_dir: Path) -> str:
    return rundir.format_summary(summary, SUMMARY_KEYS, run_dir)


def start(config: GridConfig, out: Path) -> GridTraining:
    """Validate everything first, then create the run directory (nothing half-written)."""
    training = GridTraining(config)
    begin_run(out, config)
    return training


def load_grid_run(run_dir: Path) -> GridTraining:
    training = load_checkpoint(run_dir)
    if not isinstance(training, GridTraining):
        raise ConfigError(f"{str(run_dir)!r} holds no grid run checkpoint")
    return training


def resume_finished(run_dir: Path) -> GridTraining:
    """A finished run's trained state (for evaluation, generalisation, recording)."""
    training = load_grid_run(run_dir)
    if training.iteration < training.config.steps:
        raise ConfigError(
            f"run {str(run_dir)!r} stopped at step {training.iteration} of "
            f"{training.config.steps}; finish it with: ihrl train grid --resume {run_dir}"
        )
    return training


def resume(run_dir: Path) -> GridTraining:
    """Load the last checkpoint; metrics rows logged after it are dropped (they are redone)."""
    training = load_grid_run(run_dir)
    rewrite_metrics(run_dir, training.history)
    return training
