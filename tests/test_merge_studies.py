"""The study scripts' merge step: what a results file says is what the seeds' runs said."""

import importlib.util
import json
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "docs" / "results" / "merge_studies.py"


@pytest.fixture(scope="module")
def merge_studies():
    spec = importlib.util.spec_from_file_location("merge_studies", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def goal(distance: int, solve: int | None) -> dict:
    return {"method": "ihrl", "optimal_length": distance, "episodes_to_solve": solve}


def write_seed(seed_dir: Path, per_goal: list[dict], trained: dict | None = None) -> None:
    seed_dir.mkdir(parents=True)
    summary = {
        "zero_shot_win_rate": 0.0,
        "median_episodes_to_solve": 1.0,
        "median_episodes_to_first_success": 1.0,
        "solved_within_budget": 1.0,
        "final_win_rate": 1.0,
    }
    result = {"n_unseen_goals": len(per_goal), "methods": {"ihrl": summary}, "per_goal": per_goal}
    (seed_dir / "generalization.json").write_text(json.dumps(result))
    if trained is not None:
        (seed_dir / "train").mkdir()
        (seed_dir / "train" / "metrics.json").write_text(json.dumps(trained))


def test_by_distance_bands_goals_by_their_distance_from_the_start(merge_studies, tmp_path):
    # seed 0: near goals solved in 2 and 4 episodes, far goals in 30 and never;
    # seed 1: near 6 and 8, far never and never (its far median is "more than the budget")
    studies = tmp_path / "studies"
    write_seed(studies / "s" / "seed0", [goal(3, 2), goal(14, 4), goal(15, 30), goal(29, None)])
    write_seed(studies / "s" / "seed1", [goal(3, 6), goal(14, 8), goal(15, None), goal(29, None)])
    out = tmp_path / "by_distance.json"
    merge_studies.merge("by_distance", studies, out)
    bands = json.loads(out.read_text())["s"]["ihrl"]
    assert list(bands) == ["0-14", "15-29"]
    near, far = bands["0-14"], bands["15-29"]
    assert near["goals"] == far["goals"] == 2
    assert near["solved_within_budget"]["median"] == 1.0
    assert far["solved_within_budget"]["min"] == 0.0 and far["solved_within_budget"]["max"] == 0.5
    assert near["median_episodes_to_solve"]["min"] == 3.0  # median of 2 and 4
    assert near["median_episodes_to_solve"]["max"] == 7.0  # median of 6 and 8
    assert far["median_episodes_to_solve"]["n"] == 0  # both seeds' median goal is unsolved
    assert far["median_episodes_to_solve"]["missing"] == 2


def test_a_study_entry_keeps_its_seeds_training_only_where_every_seed_trained(
    merge_studies, tmp_path
):
    trained = {
        "train_win_rate": 1.0,
        "mutual_information_nats": 1.0,
        "mutual_information_ceiling_nats": 1.5,
        "mutual_information_max_nats": 2.0,
        "env_steps": 1000,
    }
    studies = tmp_path / "studies"
    for seed in (0, 1):
        write_seed(studies / "trained" / f"seed{seed}", [goal(3, 1)], trained)
    write_seed(studies / "adapted" / "seed0", [goal(3, 1)], trained)
    write_seed(studies / "adapted" / "seed1", [goal(3, 1)])  # adapted an earlier run (--run)
    out = tmp_path / "generalization.json"
    out.write_text(json.dumps({"kept": {"n_unseen_goals": 7}}))
    merge_studies.merge("generalization", studies, out)
    merged = json.loads(out.read_text())
    assert merged["kept"] == {"n_unseen_goals": 7}  # studies not given stay as they were
    assert merged["trained"]["training"]["mi_over_log_k"]["median"] == 0.5
    assert merged["trained"]["training"]["mi_ceiling_over_log_k"]["median"] == 0.75
    assert merged["trained"]["training"]["env_steps"]["median"] == 1000
    assert "training" not in merged["adapted"]
