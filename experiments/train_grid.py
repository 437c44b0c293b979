"""``ihrl train grid``: the tabular hierarchy (Algorithm 1) on a grid maze, with a run directory.

The loop is CleanRL-plain: step the batched envs, learn online, evaluate greedily every
``eval_every`` vector steps, checkpoint atomically (paced, see :class:`checkpoint.Pacer`), and
write the summary at the end.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from agents.episode import TERMS
from agents.metrics import contingency, interpretability, performance
from agents.posterior import PosteriorTrainer, SnippetPosterior
from agents.tabular import HierarchyRunner, TabularHierarchy, greedy_episodes
from envs.grid import BatchedGridMaze
from experiments import checkpoint, rundir
from experiments.config import ConfigError
from experiments.rundir import (
    NonFiniteError,
    append_jsonl,
    load_run_of,
    resume_run,
    start_run,
)
from experiments.settings import GridConfig
from experiments.tblog import TensorBoardLog

KIND = "grid"


class GridTraining:
    """The whole state of one run; :meth:`state` is the checkpoint (so resume is exact)."""

    def __init__(self, config: GridConfig) -> None:
        self.spec = spec = config.resolve_maze()
        self.config = config = config.for_maze(spec)
        torch.set_num_threads(1)  # a small posterior: more threads only contend (4.6x slower)
        torch.manual_seed(config.seed)
        self.rng = np.random.default_rng(config.seed)
        self.agent = TabularHierarchy(
            spec.n_states,
            spec.n_states,
            4,
            config.codes,
            master_init=config.master_init,
            worker_init=config.worker_init,
            switch_cost=config.lam,
        )
        self.posterior = SnippetPosterior(
            spec.n_states,
            4,
            config.window,
            config.codes,
            hidden=config.posterior_hidden,
            ahead=config.snippet_ahead,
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
        self._posterior_losses: list[float] = []  # since the last evaluation

    # ----------------------------------------------------------------- checkpoint
    def state(self) -> dict:
        """Everything that changes while training, as data (arrays, numbers, strings)."""
        return {
            "maze": self.spec.to_text(),
            "iteration": self.iteration,
            "wall_clock_s": self.wall_clock_s,
            "history": self.history,
            "snapshots": self.snapshots,
            "window_returns": self._window_returns,
            "posterior_losses": self._posterior_losses,
            "rng": self.rng.bit_generator.state,
            "torch_rng": torch.get_rng_state(),
            "agent": self.agent.state(),
            "posterior": self.trainer.state(),
            "runner": self.runner.state(),
        }

    def load_state(self, state: dict, _ckpt: Path | None = None) -> None:
        if state["maze"] != self.spec.to_text():
            raise ConfigError(
                f"maze {self.config.maze!r} changed since the run was checkpointed; "
                "restore the maze file the run was trained on"
            )
        self.iteration, self.wall_clock_s = state["iteration"], state["wall_clock_s"]
        self.history, self.snapshots = state["history"], state["snapshots"]
        self._window_returns = state["window_returns"]
        self._posterior_losses = state["posterior_losses"]
        self.rng.bit_generator.state = state["rng"]
        torch.set_rng_state(state["torch_rng"])
        self.agent.load_state(state["agent"])
        self.trainer.load_state(state["posterior"])
        self.runner.load_state(state["runner"])

    # ----------------------------------------------------------------- schedule
    @property
    def step_cap(self) -> int:
        return self.config.step_cap(self.spec)

    @property
    def finished(self) -> bool:
        """At the step cap, or solved: every training goal reached at the last
        ``solved_patience`` evaluations in a row."""
        k = self.config.solved_patience
        recent = self.history[-k:] if k else []
        solved = len(recent) == k > 0 and all(row["win_rate"] == 1.0 for row in recent)
        return solved or self.iteration >= self.step_cap

    def _decayed(self, start: float, end: float) -> float:
        """Linear from ``start`` to ``end`` over the first ``eps_decay_fraction`` of the cap."""
        c = self.config
        frac = min(1.0, self.iteration / max(1.0, c.eps_decay_fraction * self.step_cap))
        return start + frac * (end - start)

    def epsilon(self) -> float:
        return self._decayed(self.config.eps_start, self.config.eps_end)

    def worker_lr(self) -> float:
        """The worker's step size, decayed with its exploration by ``worker_lr_decay``: where
        a large beta makes the posterior term move (four rooms, beta 0.15), values at a constant
        0.5 keep chasing it, and a greedy path that looped in a shared doorway at one
        evaluation and not the next left a training goal unreached at the step cap in 1 of
        seeds 5-9 on four_rooms_4goals and 4 of them on four_rooms_8goals."""
        lr = self.config.worker_lr
        return self._decayed(lr, lr * self.config.worker_lr_decay)

    def train_iteration(self) -> None:
        self.runner.step(self.config.master_eps, self.epsilon(), worker_lr=self.worker_lr())
        if self.iteration % self.config.posterior_every == 0 and self.trainer.size > 0:
            self._posterior_losses.append(self.trainer.train_step())
        self._window_returns.extend(ep.returns for ep in self.runner.take_episodes())
        self.iteration += 1

    def check_finite(self, run_dir: Path) -> None:
        """Stop on the first NaN / infinity, before it reaches a checkpoint or a metric."""
        tables = {**self.agent.state(), **dict(self.posterior.named_parameters())}
        for name, table in tables.items():
            if not np.isfinite(
                np.asarray(table.detach() if hasattr(table, "detach") else table)
            ).all():
                raise NonFiniteError(
                    f"{name} is not finite at step {self.iteration}; the last good checkpoint "
                    f"in {str(run_dir)!r} is kept (lower the learning rates or rewards)"
                )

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
        for ep in episodes:
            ep.optimal_length = int(self.spec.distances[start, ep.goal])
        return episodes, {
            **performance(episodes),
            **interpretability(episodes, self.posterior, self.config.codes),
        }

    def evaluate(self) -> dict:
        episodes, measures = self.measure()
        env_steps = self.iteration * self.config.n_envs
        row = {"iteration": self.iteration, "env_steps": env_steps, "epsilon": self.epsilon()}
        row.update(measures)
        if self.config.record_training:
            from experiments.episodes import tabular_recorded

            self.snapshots.append((env_steps, [vars(e) for e in tabular_recorded(self, episodes)]))
        for term in TERMS:
            values = [r[term] for r in self._window_returns]
            row[f"train_return_{term}"] = float(np.mean(values)) if values else 0.0
        row["train_episodes"] = len(self._window_returns)
        losses = self._posterior_losses
        row["posterior_loss"] = float(np.mean(losses)) if losses else None
        codes = np.concatenate([ep.codes for ep in episodes]).astype(np.int64)
        row["code_share"] = (np.bincount(codes, minlength=self.config.codes) / len(codes)).tolist()
        self._window_returns, self._posterior_losses = [], []
        return row

    def summary(self) -> dict:
        return grid_summary(self)


def grid_summary(training: GridTraining) -> dict:
    """Final tables: the numbers ``metrics.json`` reports."""
    episodes, measures = training.measure()
    table = contingency(episodes, list(range(len(episodes))), training.config.codes)
    return {
        "maze": training.spec.name,
        "train_goals": [list(g) for g in training.spec.goals],
        "codes": training.config.codes,
        "train_win_rate": measures["win_rate"],
        "median_path_ratio": measures["median_path_ratio"],
        "single_code_share": measures["single_code_share"],
        "posterior_accuracy": measures["posterior_accuracy"],
        "mutual_information_nats": measures["mutual_information_nats"],
        "mutual_information_per_episode_nats": measures["mutual_information_per_episode_nats"],
        "mutual_information_max_nats": float(np.log(training.config.codes)),
        "mutual_information_ceiling_nats": measures["mutual_information_ceiling_nats"],
        "code_entropy_nats": measures["code_entropy_nats"],
        "code_goal_contingency": table.tolist(),
        "per_goal": [
            {
                "goal": list(training.spec.free_cells[ep.goal]),
                "success": ep.success,
                "path_length": ep.length,
                "optimal_length": ep.optimal_length,
                "codes": sorted(set(ep.codes)),
            }
            for ep in episodes
        ],
        "env_steps": training.iteration * training.config.n_envs,
        "wall_clock_s": training.wall_clock_s,
    }


def run(
    training: GridTraining,
    run_dir: Path,
    progress: bool = True,
    stop_at: int | None = None,
    on_row=None,
) -> dict | None:
    """Train until solved or at the step cap, evaluating every ``eval_every`` steps
    (``on_row(row)`` sees each evaluation: a search's early stopping) and checkpointing after
    an evaluation as often as :class:`checkpoint.Pacer` allows, and at the end.

    ``stop_at`` ends the call early after a checkpoint (as an interruption would).
    """
    config = training.config
    bar = tqdm(
        total=training.step_cap,
        initial=training.iteration,
        disable=not progress,
        desc=f"train grid {training.spec.name}",
        unit="step",
    )
    log = TensorBoardLog(run_dir)
    pacer = checkpoint.Pacer()
    while not training.finished:
        started = time.perf_counter()
        for _ in range(min(config.eval_every, training.step_cap - training.iteration)):
            training.train_iteration()
        training.wall_clock_s += time.perf_counter() - started
        training.check_finite(run_dir)
        row = training.evaluate()
        training.history.append(row)
        append_jsonl(run_dir / "metrics.jsonl", row)
        log.row(row, row["env_steps"])
        stopping = stop_at is not None and training.iteration >= stop_at
        if training.finished or stopping or pacer.due():
            pacer.save(lambda: checkpoint.save(run_dir, KIND, training.state()))
        if on_row is not None:
            on_row(row)
        bar.update(row["iteration"] - bar.n)
        bar.set_postfix(win=f"{row['win_rate']:.2f}", mi=f"{row['mutual_information_nats']:.2f}")
        if stopping and not training.finished:
            bar.close()
            log.close()
            return None
    bar.close()
    log.close()
    return rundir.write_summary(training, run_dir)


def start(config: GridConfig, out: Path, overwrite: bool = False) -> GridTraining:
    """Validate everything first, then create the run directory (nothing half-written)."""
    return start_run(GridTraining, config, out, KIND, overwrite)


def load_run(run_dir: Path, overrides: dict | None = None) -> GridTraining:
    """The run rebuilt from its ``config.json`` with its newest checkpoint (data only)."""
    return load_run_of(GridTraining, GridConfig, run_dir, KIND, overrides)


def resume_finished(run_dir: Path) -> GridTraining:
    """A finished run's trained state (for evaluation, generalisation, recording)."""
    training = load_run(run_dir)
    if not training.finished:
        raise ConfigError(
            f"run {str(run_dir)!r} stopped at step {training.iteration} of "
            f"{training.step_cap}; finish it with: ihrl train grid --resume {run_dir}"
        )
    return training


def resume(run_dir: Path, steps: int | None = None) -> GridTraining:
    """Continue from the last checkpoint (``steps``: a new total)."""
    return resume_run(run_dir, load_run, steps)
