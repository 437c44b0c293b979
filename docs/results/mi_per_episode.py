"""I(c; xi) per step and per episode of finished runs, from their final checkpoints, written
to docs/results/mi_per_episode.json. Run from the repository root with the venv active:

    python docs/results/mi_per_episode.py NAME RUN_DIR [RUN_DIR ...]

Each run is rebuilt from its run directory (data only), its final evaluation is run again
(the same seeded episodes its metrics.json was measured on: the per-step MI must come out as
recorded, which is checked), and both estimates are kept: per step (every step one snippet,
what the tables report) and per episode (every evaluated episode weighing the same,
:func:`agents.metrics.per_episode_weights`).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from experiments import evaluate_neural
from experiments.rundir import write_json
from experiments.train_neural import load_run

OUT = Path("docs/results/mi_per_episode.json")


def measure(run_dir: Path) -> dict:
    recorded = json.loads((run_dir / "metrics.json").read_text())
    training = load_run(run_dir)
    m = evaluate_neural.measure(training, evaluate_neural.evaluation(training))
    top = np.log(training.config.codes)
    if not np.isclose(m["mutual_information_nats"], recorded["mutual_information_nats"]):
        raise SystemExit(f"{run_dir}: the re-run evaluation differs from metrics.json")
    return {
        "run_dir": str(run_dir),
        "env_steps": training.env_steps,
        "train_win_rate": m["win_rate"],
        "posterior_accuracy": m["posterior_accuracy"],
        "mi_over_log_k": m["mutual_information_nats"] / top,
        "mi_per_episode_over_log_k": m["mutual_information_per_episode_nats"] / top,
        "code_entropy_over_log_k": m["code_entropy_nats"] / top,
    }


if __name__ == "__main__":
    name, runs = sys.argv[1], [Path(p) for p in sys.argv[2:]]
    out = json.loads(OUT.read_text()) if OUT.exists() else {}
    rows = [measure(r) for r in runs]
    for row in rows:
        print(json.dumps(row))
    per_episode = [r["mi_per_episode_over_log_k"] for r in rows]
    out[name] = {"runs": rows, "median_mi_per_episode_over_log_k": float(np.median(per_episode))}
    write_json(OUT, out)
