"""Rerun recordings: read the written .rrd back and check what it must hold."""

from __future__ import annotations

import json
from collections import defaultdict

import numpy as np
import pytest
from rerun.chunk import RrdReader

from experiments import record, train_grid
from experiments.cli import main
from experiments.config import from_dict


@pytest.fixture(scope="module")
def grid_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("grid-run")
    config = from_dict(
        train_grid.GridConfig, {"maze": "open", "codes": 4, "steps": 1500, "eval_every": 500}
    )
    train_grid.run(train_grid.start(config, out), out, progress=False)
    return out


def read_rrd(path) -> dict[str, list]:
    """Entity path -> the record batches logged to it."""
    batches = defaultdict(list)
    for chunk in RrdReader(str(path)).stream():
        batches[chunk.entity_path].append(chunk.to_record_batch())
    return batches


def column(batches: list, name: str) -> list:
    return [v for b in batches if name in b.schema.names for v in b.column(name).to_pylist()]


def test_grid_recording_holds_world_goals_codes_and_time_series(grid_run, tmp_path):
    out = tmp_path / "grid.rrd"
    assert main(["record", str(grid_run), "--out", str(out), "--episodes", "7"]) == 0
    data = read_rrd(out)
    for path in (
        "/",
        "/world/walls",
        "/world/goals/train",
        "/agent",
        "/reward/env",
        "/reward/posterior",
        "/reward/planner",
        "/posterior/code_0",
        "/posterior/code_3",
    ):
        assert path in data, path
    episodes = sorted(p for p in data if p.count("/") == 2 and p.startswith("/trajectories/ep"))
    assert len(episodes) == 7
    # the class ids of every strip are the codes of the episode that produced it, recomputed
    _, expected, _ = record.grid_episodes(grid_run, 7, seed=0)
    for path, ep in zip(episodes, expected, strict=True):
        (ids,) = column(data[path], "LineStrips2D:class_ids")
        _, runs = record.code_runs(ep.points, ep.codes)
        assert ids == runs
        assert set(ids) <= set(ep.codes.tolist())
    labels = column(data["/world/goals/train"], "Points2D:labels")
    assert labels == [["(1, 1)", "(1, 9)", "(9, 1)", "(9, 9)"]]
    steps = sum(len(ep.codes) for ep in expected)
    assert len(column(data["/reward/env"], "Scalars:scalars")) == steps


def test_code_runs_split_at_switches_and_share_end_points():
    points = np.arange(12, dtype=float).reshape(6, 2)
    strips, ids = record.code_runs(points, np.array([1, 1, 0, 0, 2]))
    assert ids == [1, 0, 2]
    assert [len(s) for s in strips] == [3, 3, 2]
    np.testing.assert_array_equal(strips[0][-1], strips[1][0])


def test_neural_arena_recording(arena_run, tmp_path):
    out = tmp_path / "arena.rrd"
    assert main(["record", str(arena_run), "--out", str(out), "--episodes", "3"]) == 0
    data = read_rrd(out)
    assert "/world/arena" in data and "/world/goals/heldout" in data
    episodes = [p for p in data if p.count("/") == 2 and p.startswith("/trajectories/ep")]
    assert len(episodes) == 3


def test_bad_record_input_is_exit_2_with_nothing_written(grid_run, tmp_path, refused):
    refused(["record", str(tmp_path / "nope")], "not a run directory")
    half = tmp_path / "half"
    half.mkdir()
    (half / "config.json").write_text(json.dumps({"world": "point-maze"}))
    refused(["record", str(half)], "no manifest.json")
    blocker = tmp_path / "file"
    blocker.write_text("")
    refused(["record", str(grid_run), "--out", str(blocker / "x.rrd")], "cannot write")
    assert not list(tmp_path.rglob("*.rrd")) and not list(grid_run.glob("*.rrd"))


def test_recording_during_training_shows_every_evaluation(tmp_path):
    argv = ["train", "grid", "--steps", "600", "--eval-every", "200", "--record-training"]
    assert main([*argv, "--out", str(tmp_path), "--no-progress"]) == 0
    data = read_rrd(tmp_path / "training.rrd")
    strips = [b for p, bs in data.items() if p.startswith("/trajectories/goal") for b in bs]
    steps = {v for b in strips for v in b.column("train_step").to_pylist()}
    assert steps == {200 * 32, 400 * 32, 600 * 32}  # env steps = vector steps x 32 envs
    assert "/trajectories/goal03" in data and "/world/walls" in data
