"""Grid world speed: the gymnasium API env, the batched env, a bare numpy step and MiniGrid.

Every number is measured in the same run, so the ratios compare like with like.
"""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import envs
from envs.grid import BatchedGridMaze


def _rate(steps: int, seconds: float) -> float:
    return steps / seconds


def bench_gym_env(env: gym.Env, n_actions: int, steps: int, seed: int) -> float:
    """Random actions through the gymnasium API, resetting at episode ends."""
    env.reset(seed=seed)
    actions = np.random.default_rng(seed).integers(n_actions, size=steps).tolist()
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return _rate(steps, time.perf_counter() - start)


def bench_single(maze: str, steps: int, seed: int) -> float:
    return bench_gym_env(gym.make("ihrl/GridMaze-v0", maze=maze), 4, steps, seed)


def bench_batched(maze: str, n_envs: int, steps: int, seed: int) -> float:
    env = BatchedGridMaze(maze, n_envs, seed=seed)
    env.reset(goals=np.full(n_envs, env.spec.n_states - 1))
    actions = np.random.default_rng(seed).integers(4, size=(steps, n_envs))
    start = time.perf_counter()
    for a in actions:
        env.step(a)
    return _rate(steps * n_envs, time.perf_counter() - start)


def bench_bare_numpy(maze: str, n_envs: int, steps: int, seed: int) -> float:
    """The floor: one table lookup per env and step, no goals, no time limit, no resets."""
    table = envs.load_maze(maze).transitions.reshape(-1)
    states = np.zeros(n_envs, dtype=np.int64)
    actions = np.random.default_rng(seed).integers(4, size=(steps, n_envs))
    start = time.perf_counter()
    for a in actions:
        states = table[states * 4 + a]
    return _rate(steps * n_envs, time.perf_counter() - start)


def bench_minigrid(steps: int, seed: int) -> float | None:
    try:
        import minigrid  # noqa: F401  (registers the MiniGrid ids)
    except ImportError:
        return None
    # actions 0-2: turn left, turn right, forward (the moves; the rest are no-ops here)
    return bench_gym_env(gym.make("MiniGrid-FourRooms-v0"), 3, steps, seed)


def run(out: Path, maze: str = "four_rooms", n_envs: int = 4096, seed: int = 0) -> dict:
    """Best of three repeats for each entry (the least disturbed measurement)."""
    results = {
        "single_gym_api": max(bench_single(maze, 200_000, seed) for _ in range(3)),
        "batched_4096": max(bench_batched(maze, n_envs, 1_000, seed) for _ in range(3)),
        "bare_numpy_4096": max(bench_bare_numpy(maze, n_envs, 1_000, seed) for _ in range(3)),
    }
    minigrid_rate = bench_minigrid(20_000, seed)
    if minigrid_rate is not None:
        results["minigrid_fourrooms"] = minigrid_rate
    report = {
        "maze": maze,
        "n_envs": n_envs,
        "steps_per_second": results,
        "ratios": {
            "batched_over_bare_numpy": results["batched_4096"] / results["bare_numpy_4096"],
            **(
                {"single_over_minigrid": results["single_gym_api"] / minigrid_rate}
                if minigrid_rate
                else {}
            ),
        },
        "machine": {"python": platform.python_version(), "processor": platform.processor()},
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench_grid.json").write_text(json.dumps(report, indent=2))
    print(f"{'entry':<22}{'steps/s':>16}")
    for name, rate in results.items():
        print(f"{name:<22}{rate:>16,.0f}")
    for name, ratio in report["ratios"].items():
        print(f"{name:<28}{ratio:>10.2f}x")
    print(f"written {out / 'bench_grid.json'}")
    return report
