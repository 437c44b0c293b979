"""Merge 5-seed studies into a results file, one entry per study (the study scripts' last step).

Usage (from the repository root, the venv active; the file keeps the studies not given):
    python docs/results/merge_studies.py KIND OUT RESULTS.json
OUT holds one folder per study with one run directory per seed. KIND says what a seed's run
directory holds and what is aggregated over the seeds (median, IQM, bootstrap CI, range):
``generalization`` (``ihrl generalize grid``: every method's summary), ``by_distance`` (the
same runs' per-goal rows, by the goal's distance from the start), ``uvfa`` (the same run, its
training and the ``ihrl_uvfa`` method), ``training`` (``ihrl train grid``: the summary).
"""

import json
import sys
from pathlib import Path

import numpy as np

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
    """Every method's summary; with the training each seed's run did first (``train/``, absent
    where the study adapted earlier runs with ``--run``), its win rate, MI and env steps."""
    runs = read(seeds, "generalization.json")
    out = {
        "n_unseen_goals": runs[0]["n_unseen_goals"],
        **{
            method: {
                k: aggregate([r["methods"][method][k] for r in runs]) for k in GENERALIZATION_KEYS
            }
            for method in runs[0]["methods"]
        },
    }
    if all((d / "train" / "metrics.json").is_file() for d in seeds):
        trained = read(seeds, "train/metrics.json")
        out["training"] = {
            "train_win_rate": aggregate([t["train_win_rate"] for t in trained]),
            "mi_over_log_k": aggregate([mi_over_log_k(t) for t in trained]),
            "mi_ceiling_over_log_k": aggregate([mi_over_log_k(t, "_ceiling") for t in trained]),
            "env_steps": aggregate([t["env_steps"] for t in trained]),
        }
    return out


DISTANCE_BAND = 15  # moves from the start


def by_distance(seeds: list[Path]) -> dict:
    """Per method and band of the goals' shortest-path distance from the start (15 moves
    wide): how many goals, the share solved within the budget and the median stable solve
    (an unsolved goal counts as more than the budget; None where the median goal is one)."""
    runs = read(seeds, "generalization.json")
    bands = sorted({g["optimal_length"] // DISTANCE_BAND for g in runs[0]["per_goal"]})
    out: dict = {"band_moves": DISTANCE_BAND}
    for method in runs[0]["methods"]:
        out[method] = {}
        for band in bands:
            solves = [
                [
                    g["episodes_to_solve"]
                    for g in r["per_goal"]
                    if g["method"] == method and g["optimal_length"] // DISTANCE_BAND == band
                ]
                for r in runs
            ]
            medians = [np.median([np.inf if e is None else e for e in s]) for s in solves]
            low = band * DISTANCE_BAND
            out[method][f"{low}-{low + DISTANCE_BAND - 1}"] = {
                "goals": len(solves[0]),
                "solved_within_budget": aggregate(
                    [np.mean([e is not None for e in s]) for s in solves]
                ),
                "median_episodes_to_solve": aggregate(
                    [float(m) if np.isfinite(m) else None for m in medians]
                ),
            }
    return out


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


KINDS = {
    "generalization": generalization,
    "by_distance": by_distance,
    "uvfa": uvfa,
    "training": training,
}


def merge(kind: str, out: Path, results: Path) -> None:
    merged = json.loads(results.read_text()) if results.exists() else {}
    for study in sorted(out.iterdir()):
        merged[study.name] = KINDS[kind](sorted(study.iterdir()))
    write_json(results, dict(sorted(merged.items())))


if __name__ == "__main__":
    merge(sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3]))
