"""Point-maze speed: what the hierarchy's env side and buffer cost over the raw PointMaze.

Every entry runs in the same process, one after the other, with random actions, so the ratios
compare like with like: raw gymnasium-robotics ``PointMazeEnv``; our :class:`PointMaze`; the
full env side of a hierarchy run (the vec env, wrappers and intrinsic replay buffer its
training builds) against the flat baseline's (its HER buffer, no code wrapper); and SAC
gradient updates per second.
"""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from stable_baselines3 import SAC

from envs.point import PointMaze
from experiments.settings import NeuralConfig
from experiments.train_neural import NeuralTraining


def raw_point_maze(maze: str):
    from gymnasium_robotics.envs.maze.point_maze import PointMazeEnv

    from envs.maze import load_maze

    return PointMazeEnv(maze_map=load_maze(maze).to_maze_map(), continuing_task=False)


def bench_env(env, steps: int, seed: int) -> float:
    """Random actions through the gymnasium API (continuous actions drawn up front)."""
    env.reset(seed=seed)
    actions = np.random.default_rng(seed).uniform(-1, 1, size=(steps, 2)).astype(np.float32)
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def env_side(
    maze: str, method: str, seed: int, capacity: int
) -> tuple[Callable[[int], float], NeuralTraining]:
    """A training run's own env side (its vec env, wrappers and replay buffer, built by
    :class:`NeuralTraining`), stepped with random actions and stored through SB3's own
    ``_store_transition``, as SB3's collection loop does. Returns a function that runs ``n``
    more steps and gives their rate, so one env side can be measured again and again, and
    the training it belongs to."""
    config = NeuralConfig(world="point-maze", maze=maze, method=method, seed=seed, steps=capacity)
    config.eval_every = capacity
    training = NeuralTraining(config)
    model, vec = training.model, training.vec_env
    model._last_obs = vec.reset()
    rng = np.random.default_rng(seed)

    def turn(n: int) -> float:
        actions = rng.uniform(-1, 1, size=(n, 1, 2)).astype(np.float32)
        start = time.perf_counter()
        for a in actions:
            new_obs, rewards, dones, infos = vec.step(a)
            model._store_transition(model.replay_buffer, a, new_obs, rewards, dones, infos)
        return n / (time.perf_counter() - start)

    return turn, training


def bench_sac_updates(net_arch: list[int], batch_size: int, updates: int, seed: int) -> float:
    model = SAC(
        "MultiInputPolicy",
        PointMaze("u_maze"),
        batch_size=batch_size,
        learning_starts=0,
        policy_kwargs={"net_arch": net_arch},
        seed=seed,
        device="cpu",
    )
    model.learn(batch_size)  # fill the buffer with a first batch
    start = time.perf_counter()
    model.train(gradient_steps=updates, batch_size=batch_size)
    return updates / (time.perf_counter() - start)


def paired_env_sides(maze: str, steps: int, seed: int, pairs: int) -> dict:
    """Flat and hierarchy env sides, both built once, warmed up until the master's window of
    recent decisions is full (the steady state of a long run: the master's choice at a reset
    weighs all of it), then run in alternation, ``steps`` at a time, ``pairs`` times. On a
    shared machine the speed drifts by tens of per cent between seconds, so each hierarchy
    turn is compared with the flat turn beside it (which goes first alternates) and the
    median of those ratios is reported; short turns keep the two of a pair close in time."""
    max_warmup = 200 * steps
    capacity = max_warmup + pairs * steps
    (flat, _), (hierarchy, training) = (
        env_side(maze, m, seed, capacity) for m in ("flat_her", "ihrl")
    )
    decisions, warmup = training.hierarchy.decisions, 0
    while len(decisions) < decisions.maxlen and warmup < max_warmup:
        hierarchy(steps)
        warmup += steps
    flat(warmup)
    turns = {"flat_env_side": flat, "hierarchy_env_side": hierarchy}
    rates = {name: [] for name in turns}
    for i in range(pairs):
        for name in list(turns) if i % 2 else reversed(turns):  # who goes first alternates
            rates[name].append(turns[name](steps))
    ratios = np.asarray(rates["hierarchy_env_side"]) / np.asarray(rates["flat_env_side"])
    return {
        "steps_per_turn": steps,
        "warmup_steps": warmup,
        **rates,
        "paired_ratios": ratios.tolist(),
        "median_ratio": float(np.median(ratios)),
    }


def run(out: Path, maze: str = "u_maze", seed: int = 0, pairs: int = 200) -> dict:
    """Best of three repeats per world entry (the least disturbed measurement); the two env
    sides in ``pairs`` alternating turns of 300 steps (:func:`paired_env_sides`)."""
    torch.set_num_threads(1)
    steps = 20_000
    sides = paired_env_sides(maze, 300, seed, pairs)
    rates = {
        "raw_gymnasium_robotics": max(bench_env(raw_point_maze(maze), steps, seed) for _ in "123"),
        "ihrl_point_maze": max(bench_env(PointMaze(maze), steps, seed) for _ in "123"),
        "flat_env_side": float(np.median(sides["flat_env_side"])),
        "hierarchy_env_side": float(np.median(sides["hierarchy_env_side"])),
    }
    updates = {
        f"sac_{'x'.join(map(str, arch))}_batch{bs}": bench_sac_updates(arch, bs, 300, seed)
        for arch, bs in (([256, 256], 256), ([64, 64], 128))
    }
    report = {
        "maze": maze,
        "env_steps_per_second": rates,
        "sac_updates_per_second": updates,
        "ratios": {
            "ihrl_point_maze_over_raw": rates["ihrl_point_maze"] / rates["raw_gymnasium_robotics"],
            "hierarchy_env_side_over_raw": rates["hierarchy_env_side"]
            / rates["raw_gymnasium_robotics"],
            "hierarchy_env_side_over_flat_env_side": sides["median_ratio"],
        },
        "env_side_pairs": sides,
        "machine": {"python": platform.python_version(), "torch_threads": 1},
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench_point.json").write_text(json.dumps(report, indent=2))
    print(f"{'entry':<28}{'per second':>14}")
    for name, rate in {**rates, **updates}.items():
        print(f"{name:<28}{rate:>14,.0f}")
    for name, ratio in report["ratios"].items():
        print(f"{name:<40}{ratio:>8.3f}x")
    print(f"written {out / 'bench_point.json'}")
    return report
