"""``ihrl train grid-neural | point-maze | point-arena | hand``: the neural hierarchy with SB3.

One script for every world: an unmodified SB3 worker (DQN for discrete actions, SAC or DDPG
for continuous ones) learns on the code-conditioned view of the world; a callback trains the
posterior every few steps and the master at a slower timescale, evaluates greedily every
``eval_every`` env steps, appends a row to ``metrics.jsonl`` and checkpoints atomically.
``method = "flat_her"`` trains the goal-conditioned flat baseline (SB3 + HER) on the same world,
budget and seed instead.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from sb3_contrib import TQC
from stable_baselines3 import DDPG, DQN, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv
from tqdm import tqdm

from agents.episode import TERMS, Episode
from agents.inputs import InputStats, measure_input_stats
from agents.neural import Hierarchy, snippet_token_size
from agents.sb3 import (
    CodeConditionedEnv,
    HierarchyCallback,
    IntrinsicReplayBuffer,
    StandardizedInputs,
    TerminalHerReplayBuffer,
    buffer_state,
    code_wrapper,
    find_wrapper,
    load_buffer_state,
    load_worker,
    model_scalars,
)
from envs.goal_env import GoalCurriculum, MultiGoalEnv, TrainingReward
from experiments import checkpoint, evaluate_neural, inflight, rundir
from experiments.config import ConfigError, check_memory
from experiments.inflight import EpisodeLog
from experiments.rundir import (
    NonFiniteError,
    append_jsonl,
    load_run_of,
    resume_run,
    start_run,
)
from experiments.settings import NeuralConfig
from experiments.tblog import TensorBoardLog
from experiments.worlds import make_world

ALGOS: dict[str, type[BaseAlgorithm]] = {"dqn": DQN, "sac": SAC, "ddpg": DDPG, "tqc": TQC}
KIND = "neural"


def algo_name(config: NeuralConfig, env: MultiGoalEnv) -> str:
    discrete = hasattr(env.action_space, "n")
    name = config.algo if config.algo != "auto" else ("dqn" if discrete else "sac")
    if discrete != (name == "dqn"):
        kind = "discrete" if discrete else "continuous"
        raise ConfigError(f"algo {name!r} does not fit the {kind} actions of {config.world!r}")
    return name


def sb3_kwargs(
    c: NeuralConfig, algo: str, intrinsic: dict | None, stats: InputStats | None = None
) -> dict[str, Any]:
    """The SB3 algorithm's arguments; ``intrinsic`` (the hierarchy's buffer arguments) picks
    the intrinsic buffer, None the flat baseline's HER buffer. Both relabel with HER's
    ``her_goals`` (k relabelled per real transition: a share k / (k + 1)); ``stats``
    standardise the policy's inputs."""
    kwargs: dict[str, Any] = {
        "learning_rate": c.learning_rate,
        "buffer_size": c.buffer_size,
        "learning_starts": c.learning_starts,
        "batch_size": c.batch_size,
        "gamma": c.gamma,
        "train_freq": c.train_freq,
        "gradient_steps": c.gradient_steps,
        "policy_kwargs": {"net_arch": list(c.net_arch)},
        "seed": c.seed,
        "device": torch_device(c.device),
        "verbose": 0,
    }
    if stats is not None:
        kwargs["policy_kwargs"].update(
            features_extractor_class=StandardizedInputs,
            features_extractor_kwargs={"stats": stats},
        )
    if algo == "dqn":
        kwargs.update(
            exploration_fraction=c.exploration_fraction,
            target_update_interval=c.target_update_interval,
        )
    if intrinsic is not None:
        ratio = c.her_goals / (c.her_goals + 1) if c.worker_hindsight else 0.0
        kwargs.update(
            replay_buffer_class=IntrinsicReplayBuffer,
            replay_buffer_kwargs={**intrinsic, "relabel_ratio": ratio},
        )
    else:
        kwargs.update(
            replay_buffer_class=TerminalHerReplayBuffer,
            # every world's compute_reward ignores info, except for the action penalty's
            # charge: per-transition info copies only then
            replay_buffer_kwargs={
                "n_sampled_goal": c.her_goals,
                "copy_info_dict": c.action_penalty > 0.0,
            },
        )
    return kwargs


def torch_device(name: str) -> str:
    """``auto`` -> cuda where torch sees a GPU, else cpu; ``cuda`` without one is an error."""
    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda" and not torch.cuda.is_available():
        raise ConfigError(
            "device 'cuda' asked for, but torch sees no GPU; use --device auto or cpu"
        )
    return name


def check_buffer_memory(c: NeuralConfig, world: MultiGoalEnv) -> None:
    """Refuse, with the estimate, a replay buffer that will not fit (SB3 preallocates it):
    observations twice (obs and next obs), action, and the hierarchy's snippets."""
    obs = sum(int(np.prod(space.shape)) for space in world.observation_space.spaces.values())
    row = 2 * obs + int(np.prod(world.action_space.shape or (1,))) + 4
    if c.method == "ihrl":
        row += c.window * snippet_token_size(world) + 2
    check_memory(4 * row * c.buffer_size, f"replay buffer_size {c.buffer_size}", "lower it")


class NeuralTraining:
    """One run: the world, the hierarchy, the SB3 worker, the evaluation env and the history."""

    def __init__(self, config: NeuralConfig) -> None:
        self.config = c = config
        torch.set_num_threads(c.torch_threads)
        torch.manual_seed(c.seed)
        self.world = make_world(c.world_settings())  # fails here on a bad maze / goal / world
        self.algo = algo_name(c, self.world)
        check_buffer_memory(c, self.world)
        stats = measure_input_stats(self._world(), c.seed) if c.standardize_inputs else None
        device = torch_device(c.device)
        self.hierarchy = Hierarchy(
            self.world,
            c,
            seed=c.seed,
            device=device,
            stats=stats,
            goal_anchors=self.world.train_goal_vectors(),
        )
        self.history: list[dict] = []
        self.snapshots: list = []  # (env steps, recorded greedy episodes) when recording
        self.wall_clock_s = 0.0
        self._episodes: list[Episode] = []
        self.vec_env = DummyVecEnv([self._make_train_env])
        self.vec_env.seed(c.seed)
        intrinsic = None
        if self.hierarchical:
            goal_dim = int(np.prod(self.world.observation_space["achieved_goal"].shape))
            intrinsic = {
                "snippet_shape": (c.window, self.hierarchy.token_size),
                "goal_dim": goal_dim,
                "ahead": c.snippet_ahead,
            }
        self.model = ALGOS[self.algo](
            "MultiInputPolicy", self.vec_env, **sb3_kwargs(c, self.algo, intrinsic, stats)
        )
        if self.hierarchical:
            buffer = self.model.replay_buffer
            buffer.hierarchy = self.hierarchy
            world = find_wrapper(self.vec_env.envs[0], EpisodeLog).env  # step cost incl.
            buffer.use_world(world, c.action_penalty)
            self.set_relabel_targets()
        self.eval_env = self._wrap(self._world(), explore=False)

    def set_relabel_targets(self) -> None:
        """The training goals a code-only worker's hindsight relabels with (after a change)."""
        world: MultiGoalEnv = self.vec_env.envs[0].unwrapped
        self.model.replay_buffer.set_targets(world.train_goal_vectors(), world.is_success)

    @property
    def hierarchical(self) -> bool:
        return self.config.method == "ihrl"

    @property
    def env_steps(self) -> int:
        return int(self.model.num_timesteps)

    def _wrap(self, world: MultiGoalEnv, explore: bool):
        return CodeConditionedEnv(world, self.hierarchy, explore) if self.hierarchical else world

    def _world(self):
        """A fresh world with the rewards training sees (the step cost included)."""
        c = self.config
        world = make_world(c.world_settings())
        dense = c.reward == "dense"
        if not (c.step_cost or dense or c.action_penalty):
            return world
        return TrainingReward(world, c.step_cost, dense, c.dense_scale, c.action_penalty)

    def _make_train_env(self):
        world = EpisodeLog(self._world())
        if self.config.goal_curriculum:
            world = GoalCurriculum(world)
        return Monitor(self._wrap(world, explore=True))

    def greedy(self, goals: list | None = None, code: int | None = None) -> list[Episode]:
        return evaluate_neural.greedy(self, goals, code)

    def summary(self) -> dict:
        return evaluate_neural.summary(self)

    def callback(
        self, eval_every: int, on_eval, decay_master: bool = True, on_checkpoint=None
    ) -> HierarchyCallback:
        """The update schedule for ``model.learn`` (none but the hooks for the flat baseline)."""
        hierarchy = self.hierarchy if self.hierarchical else None
        steps = self.config.steps
        return HierarchyCallback(
            hierarchy,
            steps,
            eval_every,
            on_eval,
            self.collect_episodes,
            decay_master,
            on_checkpoint,
        )

    def evaluate(self) -> dict:
        """A metrics row: greedy measures plus the training episodes since the last row."""
        row = {"env_steps": self.env_steps, "master_eps": self.hierarchy.master_eps}
        episodes = evaluate_neural.evaluation(self)
        row.update(evaluate_neural.measure(self, episodes))
        n_goals = len(self.eval_env.unwrapped.train_goals)
        row["win_rate_per_goal"] = evaluate_neural.win_rate_per_goal(episodes, n_goals)
        if self.config.record_training:
            from experiments.episodes import neural_recorded

            recorded = [vars(e) for e in neural_recorded(self, episodes)]
            self.snapshots.append((self.env_steps, recorded))
        eps = self._episodes
        for term in TERMS:
            values = [ep.returns.get(term, 0.0) for ep in eps]
            row[f"train_return_{term}"] = float(np.mean(values)) if values else 0.0
        row["train_success"] = float(np.mean([ep.success for ep in eps])) if eps else 0.0
        row["train_episodes"] = len(eps)
        self._episodes = []
        return row

    def collect_episodes(self) -> None:
        """Finished training episodes, with their posterior return computed in one batch each."""
        if not self.hierarchical:
            # SB3 appends to both buffers when an episode ends (Monitor's info, is_success)
            done = zip(self.model.ep_info_buffer, self.model.ep_success_buffer, strict=False)
            self._episodes.extend(
                Episode(None, bool(ok), int(info["l"]), returns={"env": info["r"]})
                for info, ok in done
            )
            self.model.ep_info_buffer.clear()
            self.model.ep_success_buffer.clear()
            return
        for env in self.vec_env.envs:
            for ep in code_wrapper(env).take_episodes():
                snippets, ep.snippets = ep.snippets, None
                bonus = self.hierarchy.intrinsic_reward(snippets, np.asarray(ep.codes))
                ep.returns["posterior"] = float(bonus.sum())
                self._episodes.append(ep)

    def check_finite(self, run_dir: Path) -> None:
        """Stop on the first NaN / infinity, before it reaches a checkpoint or a metric."""
        nets = {"worker": self.model.policy, "master": self.hierarchy.master}
        nets["posterior"] = self.hierarchy.posterior
        for net_name, net in nets.items():
            for name, value in net.named_parameters():
                if not torch.isfinite(value).all():
                    raise NonFiniteError(
                        f"{net_name} parameter {name} is not finite at step {self.env_steps}; "
                        f"the last good checkpoint in {str(run_dir)!r} is kept (lower "
                        "learning_rate)"
                    )

    # ----------------------------------------------------------------- checkpoints
    def state(self) -> dict:
        return {
            "hierarchy": self.hierarchy.state(),
            "history": self.history,
            "wall_clock_s": self.wall_clock_s,
            "episodes": [vars(ep) for ep in self._episodes],
            "snapshots": self.snapshots,
            "model": model_scalars(self.model),
            "replay": buffer_state(self.model.replay_buffer),
            "inflight": inflight.capture(self),
        }

    def save(self, run_dir: Path) -> None:
        """The checkpoint as data; the worker's weights in SB3's own zip (``model.save``)."""
        checkpoint.save(
            run_dir, KIND, self.state(), extra_files=lambda d: self.model.save(d / "worker.zip")
        )

    def load_state(self, state: dict, ckpt: Path) -> None:
        """Take a checkpoint read by :func:`checkpoint.load`; runs no code from it."""
        self.hierarchy.load_state(state["hierarchy"])
        self.history, self.wall_clock_s = state["history"], state["wall_clock_s"]
        self._episodes = [Episode(**ep) for ep in state["episodes"]]
        self.snapshots = state["snapshots"]
        try:
            load_worker(self.model, ckpt / "worker.zip", state["model"])
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        load_buffer_state(self.model.replay_buffer, state["replay"])
        inflight.restore(self, state["inflight"])


def run(
    training: NeuralTraining,
    run_dir: Path,
    progress: bool = True,
    stop_at: int | None = None,
    on_row=None,
) -> dict | None:
    """Train to ``config.steps``; ``stop_at`` ends early after a checkpoint (an interruption);
    ``on_row(row)`` sees each evaluation (a search's early stopping)."""
    c = training.config
    remaining = c.steps - training.env_steps
    if remaining > 0:
        bar = tqdm(
            total=c.steps,
            initial=training.env_steps,
            disable=not progress,
            desc=f"train {c.world} {c.method}",
            unit="step",
        )
        started = time.perf_counter()
        log = TensorBoardLog(run_dir)  # the rows; SB3's own logger writes its losses beside
        training.model.set_logger(configure(str(run_dir / "tb" / "sb3"), ["tensorboard"]))

        def on_eval(t: int) -> None:
            nonlocal started
            training.collect_episodes()
            training.wall_clock_s += time.perf_counter() - started
            training.check_finite(run_dir)
            row = training.evaluate()
            training.history.append(row)
            append_jsonl(run_dir / "metrics.jsonl", row)
            log.row(row, t)
            training.model.logger.dump(t)
            if on_row is not None:
                on_row(row)
            started = time.perf_counter()
            bar.update(t - bar.n)
            bar.set_postfix(win=f"{row['win_rate']:.2f}")

        def on_checkpoint() -> bool:
            nonlocal started
            training.wall_clock_s += time.perf_counter() - started
            training.save(run_dir)
            started = time.perf_counter()
            return stop_at is None or training.env_steps < stop_at

        callback = training.callback(min(c.eval_every, c.steps), on_eval, True, on_checkpoint)
        training.model.learn(remaining, callback=callback, reset_num_timesteps=False)
        bar.close()
        log.close()
        if training.env_steps < c.steps:
            return None
        training.save(run_dir)  # the last evaluation's step, stored and trained on
    return rundir.write_summary(training, run_dir)


def start(config: NeuralConfig, out: Path, overwrite: bool = False) -> NeuralTraining:
    """Validate everything first, then create the run directory (nothing half-written)."""
    return start_run(NeuralTraining, config, out, KIND, overwrite)


def load_run(run_dir: Path, overrides: dict | None = None) -> NeuralTraining:
    """The run rebuilt from its ``config.json`` with its newest checkpoint (data only)."""
    return load_run_of(NeuralTraining, NeuralConfig, run_dir, KIND, overrides)


def resume(run_dir: Path, steps: int | None = None) -> NeuralTraining:
    """Continue from the last checkpoint (``steps``: a new total)."""
    return resume_run(run_dir, load_run, steps)
