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
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3 import DDPG, DQN, SAC, HerReplayBuffer
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.save_util import load_from_zip_file, recursive_setattr
from stable_baselines3.common.vec_env import DummyVecEnv
from tqdm import tqdm

from agents.metrics import information
from agents.neural import CodeConditionedEnv, Hierarchy, IntrinsicReplayBuffer
from envs.goal_env import MultiGoalEnv, StepCost
from experiments import checkpoint, rundir
from experiments.config import ConfigError, from_dict
from experiments.rundir import append_jsonl, begin_run, read_config, rewrite_metrics
from experiments.settings import NeuralConfig
from experiments.worlds import make_world, optimal_length, reset_options

ALGOS: dict[str, type[BaseAlgorithm]] = {"dqn": DQN, "sac": SAC, "ddpg": DDPG}
KIND = "neural"


def algo_name(config: NeuralConfig, env: MultiGoalEnv) -> str:
    discrete = hasattr(env.action_space, "n")
    name = config.algo if config.algo != "auto" else ("dqn" if discrete else "sac")
    if discrete != (name == "dqn"):
        kind = "discrete" if discrete else "continuous"
        raise ConfigError(f"algo {name!r} does not fit the {kind} actions of {config.world!r}")
    return name


class NeuralTraining:
    """One run: the world, the hierarchy, the SB3 worker, the evaluation env and the history."""

    def __init__(self, config: NeuralConfig) -> None:
        self.config = c = config
        torch.set_num_threads(c.torch_threads)
        torch.manual_seed(c.seed)
        self.world = make_world(c.world_settings())  # fails here on a bad maze / goal / world
        self.algo = algo_name(c, self.world)
        self.hierarchy = Hierarchy(self.world, c, seed=c.seed)
        self.history: list[dict] = []
        self.snapshots: list = []  # (env steps, recorded greedy episodes) when recording
        self.wall_clock_s = 0.0
        self._episodes: list[dict] = []
        self.vec_env = DummyVecEnv([self._make_train_env])
        self.vec_env.seed(c.seed)
        self.model = self._new_model()
        self.eval_env = self._wrap(make_world(c.world_settings()), explore=False)

    @property
    def hierarchical(self) -> bool:
        return self.config.method == "ihrl"

    def _wrap(self, world: MultiGoalEnv, explore: bool):
        return CodeConditionedEnv(world, self.hierarchy, explore) if self.hierarchical else world

    def _make_train_env(self):
        world = make_world(self.config.world_settings())
        if self.config.step_cost:
            world = StepCost(world, self.config.step_cost)
        return Monitor(self._wrap(world, explore=True))

    def _algo_kwargs(self) -> dict[str, Any]:
        c = self.config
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
            "device": "cpu",
            "verbose": 0,
        }
        if self.algo == "dqn":
            kwargs.update(
                exploration_fraction=c.exploration_fraction,
                target_update_interval=c.target_update_interval,
            )
        if self.hierarchical:
            shape = (c.window, self.hierarchy.token_size)
            kwargs.update(
                replay_buffer_class=IntrinsicReplayBuffer,
                replay_buffer_kwargs={"snippet_shape": shape},
            )
        else:
            kwargs.update(
                replay_buffer_class=HerReplayBuffer,
                # every world's compute_reward ignores info: no per-transition info copies
                replay_buffer_kwargs={"n_sampled_goal": c.her_goals, "copy_info_dict": False},
            )
        return kwargs

    def _new_model(self) -> BaseAlgorithm:
        model = ALGOS[self.algo]("MultiInputPolicy", self.vec_env, **self._algo_kwargs())
        self._attach(model)
        return model

    def _attach(self, model: BaseAlgorithm) -> None:
        if self.hierarchical:
            model.replay_buffer.hierarchy = self.hierarchy

    @property
    def env_steps(self) -> int:
        return int(self.model.num_timesteps)

    # ----------------------------------------------------------------- evaluation
    def greedy(self, goals: list | None = None, code: int | None = None) -> list[dict]:
        """One deterministic episode per goal (default: the training goals), from the start;
        ``code`` forces the worker's code instead of the master's choice."""
        env = self.eval_env
        world: MultiGoalEnv = env.unwrapped
        episodes = []
        for goal in world.train_goals if goals is None else goals:
            options = reset_options(world, goal)
            if code is not None:
                options["code"] = code
            obs, _ = env.reset(options=options)
            positions = [np.asarray(obs["achieved_goal"]).copy()] if not self.hierarchical else []
            done, length, success = False, 0, False
            while not done:
                action, _ = self.model.predict(obs, deterministic=True)
                obs, _, terminated, truncated, info = env.step(action)
                length += 1
                done, success = terminated or truncated, bool(info.get("is_success", terminated))
                if not self.hierarchical:
                    positions.append(np.asarray(obs["achieved_goal"]).copy())
            if self.hierarchical:
                (ep,) = env.take_episodes()
            else:
                ep = {"codes": [0] * length, "snippets": [], "positions": positions}
            ep.update(goal=world.check_goal(goal), success=success, length=length)
            ep["optimal_length"] = optimal_length(world, ep["goal"])
            episodes.append(ep)
        return episodes

    def measure(self, episodes: list[dict] | None = None) -> dict:
        episodes = self.greedy() if episodes is None else episodes
        wins = [ep for ep in episodes if ep["success"]]
        optimal = [(ep["length"], ep["optimal_length"]) for ep in wins if ep["optimal_length"]]
        ratios = [length / best for length, best in optimal]
        row = {
            "win_rate": len(wins) / len(episodes),
            "median_path_ratio": float(np.median(ratios)) if ratios else None,
            "median_steps_to_goal": float(np.median([ep["length"] for ep in wins]))
            if wins
            else None,
            "single_code_share": float(np.mean([len(set(ep["codes"])) == 1 for ep in episodes])),
        }
        if self.hierarchical:
            snippets = np.concatenate([np.stack(ep["snippets"]) for ep in episodes])
            codes = np.concatenate([np.asarray(ep["codes"]) for ep in episodes])
            log_q = self.hierarchy.posterior.log_probs(snippets)
            row.update(information(log_q, codes, self.config.codes))
        else:
            row.update(posterior_accuracy=None, mutual_information_nats=None)
        return row

    def evaluate(self) -> dict:
        row = {"env_steps": self.env_steps, "master_eps": self.hierarchy.master_eps}
        episodes = self.greedy()
        row.update(self.measure(episodes))
        if self.config.record_training:
            from experiments.episodes import neural_recorded

            recorded = [vars(e) for e in neural_recorded(self, episodes)]
            self.snapshots.append((self.env_steps, recorded))
        eps = self._episodes
        for term in ("env", "posterior", "planner"):
            values = [ep.get(term, 0.0) for ep in eps]
            row[f"train_return_{term}"] = float(np.mean(values)) if values else 0.0
        row["train_success"] = float(np.mean([ep["success"] for ep in eps])) if eps else 0.0
        row["train_episodes"] = len(eps)
        self._episodes = []
        return row

    def collect_episodes(self) -> None:
        """Finished training episodes, with their posterior return computed in one batch each."""
        if not self.hierarchical:
            # SB3 appends to both buffers when an episode ends (Monitor's info, is_success)
            done = zip(self.model.ep_info_buffer, self.model.ep_success_buffer, strict=False)
            self._episodes.extend({"env": info["r"], "success": bool(ok)} for info, ok in done)
            self.model.ep_info_buffer.clear()
            self.model.ep_success_buffer.clear()
            return
        for env in self.vec_env.envs:
            for ep in _wrapper(env).take_episodes():
                snippets = np.stack(ep.pop("snippets"))
                bonus = self.hierarchy.intrinsic_reward(snippets, np.asarray(ep["codes"]))
                ep["posterior"] = float(bonus.sum())
                self._episodes.append(ep)

    def summary(self) -> dict:
        episodes = self.greedy()
        m = self.measure(episodes)
        world: MultiGoalEnv = self.eval_env.unwrapped
        goals = [world.goal_name(g) for g in world.train_goals]
        table = np.zeros((len(goals), self.config.codes), dtype=np.int64)
        for i, ep in enumerate(episodes):
            np.add.at(table[i], np.asarray(ep["codes"], dtype=np.int64), 1)
        return {
            "world": self.config.world,
            "method": self.config.method,
            "algo": self.algo,
            "train_goals": goals,
            "codes": self.config.codes,
            "train_win_rate": m["win_rate"],
            "median_path_ratio": m["median_path_ratio"],
            "median_steps_to_goal": m["median_steps_to_goal"],
            "single_code_share": m["single_code_share"],
            "posterior_accuracy": m["posterior_accuracy"],
            "mutual_information_nats": m["mutual_information_nats"],
            "mutual_information_max_nats": float(np.log(self.config.codes)),
            "code_goal_contingency": table.tolist(),
            "per_goal": [
                {
                    "goal": goals[i],
                    "success": ep["success"],
                    "steps": ep["length"],
                    "optimal_length": ep["optimal_length"],
                    "codes": sorted(set(ep["codes"])),
                }
                for i, ep in enumerate(episodes)
            ],
            "env_steps": self.env_steps,
            "wall_clock_s": self.wall_clock_s,
            **self._world_extras(episodes),
        }

    def _world_extras(self, episodes: list[dict]) -> dict:
        """World-specific tables. On the hand: how far each fingertip travels per episode when
        the worker is driven by each code in turn (every training goal, code forced), so every
        code gets a row, not only the ones the master picks."""
        if self.config.world != "hand" or not self.hierarchical:
            return {}
        from envs.hand import FINGERS, fingertip_motion

        forced = [ep for c in range(self.config.codes) for ep in self.greedy(code=c)]
        motion = fingertip_motion(
            [ep["positions"] for ep in forced], [ep["codes"] for ep in forced], self.config.codes
        )
        return {"fingertips": list(FINGERS), "fingertip_motion_m_per_code": motion.tolist()}

    # ----------------------------------------------------------------- checkpoints
    def state(self) -> dict:
        return {
            "hierarchy": self.hierarchy.state(),
            "history": self.history,
            "wall_clock_s": self.wall_clock_s,
            "episodes": self._episodes,
            "snapshots": self.snapshots,
            "model": {k: v for k, v in vars(self.model).items() if type(v) in (int, float, bool)},
            "replay": buffer_state(self.model.replay_buffer),
        }

    def save(self, run_dir: Path) -> None:
        """The checkpoint as data; the worker's weights in SB3's own zip (``model.save``)."""
        checkpoint.save(
            run_dir, KIND, self.state(), extra_files=lambda d: self.model.save(d / "worker.zip")
        )

    def load_state(self, state: dict, ckpt: Path) -> None:
        """Take a checkpoint (read by :func:`checkpoint.load`) without running code from it:
        the model is built from the config and gets the zip's tensors only (``load_data=False``,
        ``weights_only``)."""
        self.hierarchy.load_state(state["hierarchy"])
        self.history, self.wall_clock_s = state["history"], state["wall_clock_s"]
        self._episodes, self.snapshots = state["episodes"], state["snapshots"]
        try:
            _, params, variables = load_from_zip_file(
                ckpt / "worker.zip", device="cpu", load_data=False
            )
            self.model.set_parameters(params, exact_match=True, device="cpu")
        except (OSError, ValueError, RuntimeError, KeyError, zipfile.BadZipFile) as exc:
            raise ConfigError(f"worker {str(ckpt / 'worker.zip')!r} is damaged: {exc}") from None
        for name, value in (variables or {}).items():
            recursive_setattr(self.model, f"{name}.data", value.data)
        vars(self.model).update(state["model"])
        load_buffer_state(self.model.replay_buffer, state["replay"])


def _wrapper(env) -> CodeConditionedEnv:
    while not isinstance(env, CodeConditionedEnv):
        env = env.env
    return env


def buffer_state(buffer) -> dict:
    """A replay buffer's arrays (only the filled rows) and counters, as data."""
    filled = buffer.buffer_size if buffer.full else buffer.pos

    def rows(value):
        if isinstance(value, dict):
            return {k: rows(v) for k, v in value.items()}
        return value[:filled] if value.shape[:1] == (buffer.buffer_size,) else value

    arrays = {
        k: rows(v)
        for k, v in vars(buffer).items()
        if (isinstance(v, np.ndarray) and v.dtype != object)
        or (isinstance(v, dict) and all(isinstance(x, np.ndarray) for x in v.values()))
    }
    counters = {k: v for k, v in vars(buffer).items() if type(v) in (int, bool)}
    return {"arrays": arrays, "counters": counters}


def load_buffer_state(buffer, state: dict) -> None:
    def fill(target, value):
        if isinstance(target, dict):
            for k in target:
                fill(target[k], value[k])
        else:
            target[: len(value)] = value

    for k, value in state["arrays"].items():
        fill(getattr(buffer, k), value)
    vars(buffer).update(state["counters"])


class HierarchyCallback(BaseCallback):
    """Posterior every ``posterior_every`` steps, master every ``master_update_every`` steps,
    and ``on_eval(steps)`` every ``eval_every`` steps (training stops when it returns False).
    ``decay_master`` decays the master's exploration over ``config.steps``."""

    def __init__(
        self,
        training: NeuralTraining,
        eval_every: int,
        on_eval: Callable[[int], bool],
        decay_master: bool = True,
    ) -> None:
        super().__init__()
        self.training, self.eval_every, self.on_eval = training, eval_every, on_eval
        self.decay_master = decay_master

    def _on_step(self) -> bool:
        tr, c = self.training, self.training.config
        t = self.num_timesteps
        if tr.hierarchical:
            h = tr.hierarchy
            if self.decay_master:
                h.set_progress(t / c.steps)
            buffer = self.model.replay_buffer
            if t % c.posterior_every == 0 and buffer.size() >= c.posterior_batch:
                h.posterior_step(*buffer.recent(c.posterior_recent, c.posterior_batch, h.rng))
            if t % c.master_update_every == 0:
                h.master_update()
        if t % 1000 == 0:
            tr.collect_episodes()
        if t % self.eval_every == 0:
            return self.on_eval(t)
        return True


def run(
    training: NeuralTraining,
    run_dir: Path,
    progress: bool = True,
    stop_at: int | None = None,
) -> dict | None:
    """Train to ``config.steps``; ``stop_at`` ends early after a checkpoint (an interruption)."""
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

        def on_eval(t: int) -> bool:
            nonlocal started
            training.collect_episodes()
            training.wall_clock_s += time.perf_counter() - started
            row = training.evaluate()
            training.history.append(row)
            append_jsonl(run_dir / "metrics.jsonl", row)
            training.save(run_dir)
            started = time.perf_counter()
            bar.update(t - bar.n)
            bar.set_postfix(win=f"{row['win_rate']:.2f}")
            return stop_at is None or t < stop_at

        callback = HierarchyCallback(training, min(c.eval_every, c.steps), on_eval)
        training.model.learn(remaining, callback=callback, reset_num_timesteps=False)
        bar.close()
        if training.env_steps < c.steps:
            return None
        training.save(run_dir)  # SB3 takes one more gradient step after the last callback
    return rundir.write_summary(training, run_dir)


def start(config: NeuralConfig, out: Path) -> NeuralTraining:
    """Validate everything first, then create the run directory (nothing half-written)."""
    training = NeuralTraining(config)
    begin_run(out, config, KIND)
    return training


def load_run(run_dir: Path, overrides: dict | None = None) -> NeuralTraining:
    """Rebuild a run from its ``config.json`` (with ``overrides``), load its newest checkpoint."""
    run_dir = Path(run_dir)
    config = from_dict(NeuralConfig, {**read_config(run_dir, KIND), **(overrides or {})})
    state, ckpt = checkpoint.load(run_dir, KIND)  # a bad checkpoint fails before the build
    training = NeuralTraining(config)
    training.load_state(state, ckpt)
    return training


def resume(run_dir: Path) -> NeuralTraining:
    """Continue from the last checkpoint; metrics rows logged after it are redone."""
    training = load_run(run_dir)
    rewrite_metrics(run_dir, training.history)
    return training


SUMMARY_KEYS = (
    "train_win_rate",
    "median_path_ratio",
    "median_steps_to_goal",
    "single_code_share",
    "posterior_accuracy",
    "mutual_information_nats",
    "mutual_information_max_nats",
    "env_steps",
    "wall_clock_s",
)


def format_summary(summary: dict, run_dir: Path) -> str:
    return rundir.format_summary(summary, SUMMARY_KEYS, run_dir)
