"""Env steps until each training goal's greedy success first reaches 0.9, per run, written to
docs/results/per_goal_steps.json. Run from the repository root with the venv active, on the
machine that holds the sweeps' run directories:

    python docs/results/per_goal_steps.py docs/results/sweep_A.json [docs/results/sweep_B.json ...]

Each run's ``metrics.jsonl`` has ``win_rate_per_goal`` at every evaluation (each training goal's
success over its greedy episodes, in ``train_goals`` order), so this tells whether a method that
is slower to 0.9 overall is slow on one goal (a goal without a code of its own, say) or on all.
A run whose directory is not on this machine stops the script (nothing is written); a run
recorded before ``win_rate_per_goal`` existed does too.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from experiments.rundir import sweep_histories, write_json

OUT = Path("docs/results/per_goal_steps.json")
LEVEL = 0.9


def goal_steps(history: list[dict]) -> list[int | None]:
    """Per training goal: env steps at the first row whose success on it is >= LEVEL."""
    if "win_rate_per_goal" not in history[0]:
        raise SystemExit("a run was recorded before win_rate_per_goal existed")
    goals = len(history[0]["win_rate_per_goal"])
    return [
        next((r["env_steps"] for r in history if r["win_rate_per_goal"][g] >= LEVEL), None)
        for g in range(goals)
    ]


def main(paths: list[str]) -> None:
    out = json.loads(OUT.read_text()) if OUT.exists() else {}
    for path in map(Path, paths):
        runs = []
        for row, history in sweep_histories(path):
            steps = goal_steps(history)
            runs.append({"method": row["method"], "seed": row["seed"], "per_goal": steps})
            print(f"{path.stem} {row['method']} seed {row['seed']}: {steps}")
        out[path.stem] = runs
    write_json(OUT, out)


if __name__ == "__main__":
    main(sys.argv[1:])
