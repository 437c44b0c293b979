"""Env steps to training success 0.9 by both readings, for sweeps run before metrics.json had
``steps_to_eval_success_0_9``, written to docs/results/steps_to_success.json. Run from the
repository root with the venv active, on the machine that holds the sweeps' run directories:

    python docs/results/steps_to_success.py docs/results/sweep_point_maze_plus_ihrl.json ...

Each run's ``metrics.jsonl`` (the row at every evaluation) gives the first evaluation at which
the exploring training episodes since the previous row succeed >= 0.9 (``train_success``, the
sweep tables' ``steps_to_train_success_0_9``) and the first at which the greedy evaluation on
the training goals does (``win_rate``, ``steps_to_eval_success_0_9``). The hierarchy's
exploring episodes include its ``master_eps`` random codes, which the flat baseline does not
have; the greedy evaluation is the same protocol for both methods. A run whose directory is
not on this machine stops the script (nothing is written).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from experiments.evaluate_neural import steps_to_success
from experiments.rundir import sweep_histories, write_json
from experiments.stats import aggregate, cell

READINGS = {"steps_to_train_success_0_9": "train_success", "steps_to_eval_success_0_9": "win_rate"}
OUT = Path("docs/results/steps_to_success.json")


def study(path: Path) -> dict:
    """Per method: each seed's steps by both readings, and their aggregates."""
    runs: dict[str, dict[str, list]] = {}
    for row, history in sweep_histories(path):
        method = runs.setdefault(row["method"], {name: [] for name in READINGS})
        for name, key in READINGS.items():
            method[name].append(steps_to_success(history, key, 0.9))
    return {
        method: {name: {"seeds": v, **aggregate(v)} for name, v in values.items()}
        for method, values in runs.items()
    }


def main(paths: list[str]) -> None:
    out = json.loads(OUT.read_text()) if OUT.exists() else {}
    for path in map(Path, paths):
        out[path.stem] = study(path)
        for method, readings in out[path.stem].items():
            cells = " | ".join(f"{name}: {cell(stats)}" for name, stats in readings.items())
            print(f"{path.stem} {method}: {cells}")
    write_json(OUT, out)


if __name__ == "__main__":
    main(sys.argv[1:])
