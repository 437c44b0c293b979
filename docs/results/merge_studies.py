"""Merge 5-seed studies into a results file, one entry per study (the study scripts' last step).

Usage (from the repository root, the venv active; the file keeps the studies not given):
    python docs/results/merge_studies.py KIND OUT RESULTS.json
OUT holds one folder per study with one run directory per seed. KIND says what a seed's run
directory holds and what is aggregated over the seeds (median, IQM, bootstrap CI, range):
``generalization`` (``ihrl generalize grid``: every method's summary), ``uvfa`` (the same run,
its training and the ``ihrl_uvfa`` method), ``training`` (``ihrl train grid``: the summary).
"""

import json
import sys
from pathlib import Path

from experiments.rundir import write_json
from experiments.stats import aggregate

GENERALIZATION_KEYS = (
    "zero_shot_win_rate",
    "median_episodes_to_solve",
    "median_episodes_to_first_success",
    "solved_within_budget",
    "final_win_rate",
)
TRAINING_KEYS = (
    "train_win_rate",
    "single_code_share",
    "mutual_information_nats",
    "mutual_information_max_nats",
    "mutual_information_ceiling_nats",
    "env_steps",
)
LATER_TRAINING_KEYS = ("mutual_information_per_episode_nats",)  # absent in earlier probes


def read(seeds: list[Path], name: str) -> list[dict]:
    return [json.loads((d / name).read_text()) for d in seeds]


def mi_over_log_k(run: dict, kind: str = "") -> float:
    return run[f"mutual_information{kind}_nats"] / run["mutual_information_max_nats"]


def generalization(seeds: list[Path]) -> dict:
    runs = read(seeds, "generalization.json")
    return {
        "n_unseen_goals": runs[0]["n_unseen_goals"],
        **{
            method: {
                k: aggregate([r["methods"][method][k] for r in runs]) for k in GENERALIZATION_KEYS
            }
            for method in runs[0]["methods"]
        },
    }


def uvfa(seeds: list[Path]) -> dict:
    runs, trained = read(seeds, "generalization.json"), read(seeds, "train/metrics.json")
    seeded = [r["methods"]["ihrl_uvfa"] for r in runs]
    return {
        "n_unseen_goals": runs[0]["n_unseen_goals"],
        "feature_sets": [r["uvfa"]["feature_set"] for r in runs],
        "train_win_rate": aggregate([t["train_win_rate"] for t in trained]),
        "train_mi_over_log_k": aggregate([mi_over_log_k(t) for t in trained]),
        "heldout_goal_mae_steps": aggregate([r["uvfa"]["heldout_goal_mae_steps"] for r in runs]),
        **{
            k: aggregate([m[k] for m in seeded])
            for k in ("zero_shot_win_rate", "median_episodes_to_solve", "final_win_rate")
        },
    }


def training(seeds: list[Path]) -> dict:
    runs = read(seeds, "metrics.json")
    keys = (*TRAINING_KEYS, *LATER_TRAINING_KEYS)
    return {
        "runs": [{k: r[k] for k in keys if k in r} for r in runs],
        "train_win_rate": aggregate([r["train_win_rate"] for r in runs]),
        **{
            f"{name}_over_log_k": aggregate([mi_over_log_k(r, kind) for r in runs])
            for name, kind in (
                ("mi", ""),
                ("mi_per_episode", "_per_episode"),
                ("mi_ceiling", "_ceiling"),
            )
        },
    }


KINDS = {"generalization": generalization, "uvfa": uvfa, "training": training}


def merge(kind: str, out: Path, results: Path) -> None:
    merged = json.loads(results.read_text()) if results.exists() else {}
    for study in sorted(out.iterdir()):
        merged[study.name] = KINDS[kind](sorted(study.iterdir()))
    write_json(results, dict(sorted(merged.items())))


if __name__ == "__main__":
    merge(sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3]))
