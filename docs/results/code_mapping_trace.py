"""How the master's mapping of goals to codes moves during one training run, written to
docs/results/code_mapping_trace.json. Run from the repository root with the venv active:

    python docs/results/code_mapping_trace.py point_arena_4goals_gear5 0 0.0
    python docs/results/code_mapping_trace.py point_arena_4goals_gear5 0 0.5

(config, seed, ``assign_memory``). At every evaluation of an otherwise ordinary run it keeps
each training goal's greedy codes (its evaluation episodes' first codes), the posterior's
accuracy and MI, and the spread of the master's values across codes over the recent
decisions (median of max - min per decision): where the worker sees the goal, the values
hardly tell codes apart, and a mapping recomputed from them alone moves whenever the master
relearns them.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from experiments import evaluate_neural, train_neural
from experiments.config import build_config, config_path
from experiments.rundir import write_json
from experiments.settings import NeuralConfig

OUT = Path("docs/results/code_mapping_trace.json")


def trace(name: str, seed: int, memory: float) -> list[dict]:
    config = build_config(NeuralConfig, config_path(name), None)
    config.seed, config.assign_memory = seed, memory
    rows: list[dict] = []
    evaluate, evaluation = train_neural.NeuralTraining.evaluate, evaluate_neural.evaluation
    last: list = []  # the episodes the metrics row was measured on

    def recorded(training, goals=None):
        last[:] = evaluation(training, goals)
        return list(last)

    def traced(training: train_neural.NeuralTraining) -> dict:
        row = evaluate(training)
        world = training.eval_env.unwrapped
        codes: dict[str, list[int]] = {}
        for ep in last:
            codes.setdefault(world.goal_name(ep.goal), []).append(int(ep.codes[0]))
        values = training.hierarchy.values(np.stack(training.hierarchy.decisions))
        rows.append(
            {
                "env_steps": row["env_steps"],
                "win_rate": row["win_rate"],
                "posterior_accuracy": row["posterior_accuracy"],
                "mi_over_log_k": row["mutual_information_nats"] / np.log(config.codes),
                "codes_per_goal": codes,
                "value_spread_across_codes": float(np.median(np.ptp(values, axis=1))),
                "mean_value": float(values.mean()),
            }
        )
        print(json.dumps(rows[-1]), flush=True)
        return row

    train_neural.NeuralTraining.evaluate, evaluate_neural.evaluation = traced, recorded
    try:
        with tempfile.TemporaryDirectory() as tmp:
            run_dir = Path(tmp) / "run"
            train_neural.run(train_neural.start(config, run_dir), run_dir, progress=False)
    finally:
        train_neural.NeuralTraining.evaluate, evaluate_neural.evaluation = evaluate, evaluation
    return rows


if __name__ == "__main__":
    name, seed, memory = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
    out = json.loads(OUT.read_text()) if OUT.exists() else {}
    out[f"{name} seed {seed} assign_memory {memory}"] = trace(name, seed, memory)
    write_json(OUT, out)
