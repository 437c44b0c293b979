"""Checkpoints are data: they round-trip exactly, and loading a crafted file runs nothing."""

import base64
import json
import pickle
import shutil
import zipfile

import numpy as np
import pytest
import torch

from experiments import checkpoint
from experiments.cli import main


class Payload:
    """Unpickling this creates the marker file: proof that loading ran code."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def test_tree_round_trips_exactly(tmp_path):
    state = {
        "array": np.arange(6, dtype=np.float32).reshape(2, 3),
        "tensor": torch.randn(3, dtype=torch.float64),
        "optimizer": {0: {"step": torch.tensor(5.0)}, 1: {}},  # int keys
        "tuple": (1, 2.5, None, "x"),
        "rng": np.random.default_rng(7).bit_generator.state,  # 128-bit ints
        "scalar": np.int64(3),
    }
    checkpoint.save(tmp_path, "grid", state)
    loaded, _ = checkpoint.load(tmp_path, "grid")
    assert np.array_equal(loaded["array"], state["array"])
    assert loaded["array"].dtype == np.float32
    assert torch.equal(loaded["tensor"], state["tensor"])
    assert torch.equal(loaded["optimizer"][0]["step"], torch.tensor(5.0))
    assert loaded["tuple"] == (1, 2.5, None, "x") and loaded["scalar"] == 3
    rng = np.random.default_rng(0)
    rng.bit_generator.state = loaded["rng"]
    assert rng.random() == np.random.default_rng(7).random()
    assert not list(tmp_path.glob("checkpoint.*"))  # no temp or old directory left


@pytest.fixture
def grid_run_copy(tmp_path):
    out = tmp_path / "run"
    argv = ["train", "grid", "--steps", "40", "--eval-every", "20", "--n-envs", "4"]
    assert main([*argv, "--out", str(out), "--no-progress"]) == 0
    return out


def crafted_state_json(run, marker):
    (run / "checkpoint" / "state.json").write_bytes(pickle.dumps(Payload(marker)))


def crafted_npz(run, marker):
    with (run / "checkpoint" / "arrays.npz").open("wb") as f:
        np.savez(f, a0=np.array([Payload(marker)], dtype=object))


def foreign_version(run, marker):
    path = run / "checkpoint" / "state.json"
    tree = json.loads(path.read_text())
    path.write_text(json.dumps({**tree, "format_version": 1}))


def truncated_npz(run, marker):
    path = run / "checkpoint" / "arrays.npz"
    path.write_bytes(path.read_bytes()[:100])


def legacy_pickle(run, marker):
    shutil.rmtree(run / "checkpoint")
    (run / "checkpoint.pkl").write_bytes(pickle.dumps(Payload(marker)))


@pytest.mark.parametrize(
    "damage, words",
    [
        (crafted_state_json, "not an ihrl checkpoint"),
        (crafted_npz, "damaged"),
        (foreign_version, "format 1"),
        (truncated_npz, "damaged"),
        (legacy_pickle, "no checkpoint"),
    ],
)
def test_a_crafted_or_foreign_grid_checkpoint_runs_nothing_and_exits_2(
    grid_run_copy, tmp_path, refused, damage, words
):
    marker = tmp_path / "pwned"
    damage(grid_run_copy, marker)
    refused(["record", str(grid_run_copy), "--episodes", "2"], words)
    assert not marker.exists()
    assert not list(grid_run_copy.glob("*.rrd"))


def test_a_crafted_sb3_worker_zip_runs_nothing(arena_run, tmp_path):
    """SB3's ``load`` would unpickle the zip's ``data``; the loader reads tensors only."""
    run = tmp_path / "arena"
    shutil.copytree(arena_run, run)
    marker = tmp_path / "pwned"
    worker = run / "checkpoint" / "worker.zip"
    with zipfile.ZipFile(worker) as z:
        files = {name: z.read(name) for name in z.namelist()}
    data = json.loads(files["data"])
    blob = base64.b64encode(pickle.dumps(Payload(marker))).decode()
    data["policy_class"] = {":type:": "<class 'type'>", ":serialized:": blob}
    files["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(worker, "w") as z:
        for name, content in files.items():
            z.writestr(name, content)
    assert main(["record", str(run), "--episodes", "1", "--out", str(tmp_path / "r.rrd")]) == 0
    assert not marker.exists()


def test_a_run_on_a_maze_file_keeps_it_and_resumes_from_anywhere(tmp_path, monkeypatch):
    """A relative maze path names another file, or none, from another working directory,
    and the file may change after the run: the run keeps a copy, which resuming reads; its
    config still says what the user gave."""
    work, layout = tmp_path / "work", "#######\n#S...G#\n#######\n"
    work.mkdir()
    (work / "tiny.txt").write_text(layout)
    monkeypatch.chdir(work)
    argv = ["train", "grid", "--eval-every", "20", "--n-envs", "4", "--no-progress"]
    assert main([*argv, "--maze", "tiny.txt", "--steps", "40", "--out", "run"]) == 0
    run = work / "run"
    assert (run / "maze" / "tiny.txt").read_text() == layout
    (work / "tiny.txt").write_text("#####\n#S.G#\n#####\n")  # edited after the run
    monkeypatch.chdir(tmp_path)
    assert main(["train", "grid", "--no-progress", "--resume", str(run), "--steps", "80"]) == 0
    config = json.loads((run / "config.json").read_text())
    assert (config["maze"], config["steps"]) == ("tiny.txt", 80)
    assert json.loads((run / "metrics.json").read_text())["env_steps"] == 80 * 4


def test_the_pacer_saves_every_time_while_cheap_and_an_expensive_save_a_tenth_of_the_time():
    now = [0.0]
    pacer = checkpoint.Pacer(share=0.1, clock=lambda: now[0])

    def write(cost):
        return lambda: now.__setitem__(0, now[0] + cost)

    assert pacer.due()  # the first evaluation always saves
    pacer.save(write(0.0))
    assert pacer.due()  # a free save: at every evaluation
    pacer.save(write(2.0))  # a save of 2 s: the next after 20 s of training
    now[0] += 19.9
    assert not pacer.due()
    now[0] += 0.1
    assert pacer.due()
