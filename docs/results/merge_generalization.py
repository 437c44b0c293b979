"""Merge 5-seed studies of ``ihrl generalize grid`` into a results file, one entry per study.

Usage (from the repository root, the venv active; the file keeps the studies not given):
    python docs/results/merge_generalization.py OUT RESULTS.json
OUT holds one folder per study with one run directory per seed (each with its
``generalization.json``); every method's summary keys are aggregated over the seeds.
"""

import json
import sys
from pathlib import Path

from experiments.rundir import write_json
from experiments.stats import aggregate

KEYS = (
    "zero_shot_win_rate",
    "median_episodes_to_solve",
    "median_episodes_to_first_success",
    "solved_within_budget",
    "final_win_rate",
)


def merge(out: Path, results: Path) -> None:
    merged = json.loads(results.read_text()) if results.exists() else {}
    for study in sorted(out.iterdir()):
        seeds = sorted(study.iterdir())
        runs = [json.loads((d / "generalization.json").read_text()) for d in seeds]
        merged[study.name] = {
            "n_unseen_goals": runs[0]["n_unseen_goals"],
            **{
                method: {k: aggregate([r["methods"][method][k] for r in runs]) for k in KEYS}
                for method in runs[0]["methods"]
            },
        }
    write_json(results, dict(sorted(merged.items())))


if __name__ == "__main__":
    merge(Path(sys.argv[1]), Path(sys.argv[2]))
