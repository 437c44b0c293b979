"""Killed at random moments, a grid run resumes to the uninterrupted result and leaves no temp
files; a full disk ends with exit 1, one line, and the last good checkpoint intact."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from experiments import checkpoint
from experiments.cli import main

CORRIDOR = "#########\n#G..S..G#\n#########\n"
ARGS = ["--n-envs", "8", "--steps", "900", "--eval-every", "30", "--solved-patience", "0"]


def train_cli(maze: Path, out: Path, *extra: str) -> list[str]:
    code = "import sys; from experiments.cli import main; sys.exit(main(sys.argv[1:]))"
    base = [sys.executable, "-c", code, "train", "grid", "--no-progress"]
    return [*base, "--maze", str(maze), "--out", str(out), *ARGS, *extra]


def strip(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k != "wall_clock_s"}


def rows(run: Path) -> list[dict]:
    lines = (run / "metrics.jsonl").read_text().splitlines()
    return [strip(json.loads(line)) for line in lines]


def test_killed_at_random_moments_the_run_resumes_to_the_uninterrupted_result(tmp_path):
    maze = tmp_path / "corridor.txt"
    maze.write_text(CORRIDOR)
    reference = tmp_path / "reference"
    subprocess.run(train_cli(maze, reference), check=True, capture_output=True)
    run, rng, kills = tmp_path / "killed", np.random.default_rng(0), 0
    resume = [sys.executable, "-c", train_cli(maze, run)[2], "train", "grid", "--no-progress"]
    while not (run / "metrics.json").is_file():
        started = (run / "checkpoint" / "state.json").is_file()
        argv = [*resume, "--resume", str(run)] if started else train_cli(maze, run, "--overwrite")
        proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        if kills < 4:
            time.sleep(rng.uniform(1.0, 3.0))  # past start-up, somewhere inside training
            if proc.poll() is None:
                os.kill(proc.pid, signal.SIGKILL)
                kills += 1
        proc.wait()
    assert kills >= 2
    final = json.loads((run / "metrics.json").read_text())
    assert strip(final) == strip(json.loads((reference / "metrics.json").read_text()))
    assert rows(run) == rows(reference)
    leftovers = [p.name for p in run.rglob("*") if p.name.endswith((".tmp", ".old"))]
    assert not leftovers


@pytest.fixture
def small_disk(tmp_path):
    """``make(bytes)``: a tmpfs of that size, removed afterwards (the test is skipped where
    mounting is not allowed)."""
    mount = tmp_path / "disk"
    mount.mkdir()

    def make(size: int) -> Path:
        made = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(mount)],
            capture_output=True,
        )
        if made.returncode != 0:
            pytest.skip(f"cannot mount a small tmpfs here: {made.stderr.decode().strip()}")
        return mount

    yield make
    # lazily: this process may still hold the run's lock file open on it
    subprocess.run(["umount", "-l", str(mount)], check=False, capture_output=True)


def test_a_full_disk_exits_1_with_one_line_and_keeps_the_last_checkpoint(
    small_disk, tmp_path, capsys
):
    argv = ["train", "grid", "--maze", "open", "--n-envs", "4", "--no-progress"]
    argv += ["--steps", "40", "--eval-every", "20", "--solved-patience", "0", "--out"]
    assert main([*argv, str(tmp_path / "measure")]) == 0
    size = sum(p.stat().st_size for p in (tmp_path / "measure").rglob("*") if p.is_file())
    capsys.readouterr()
    run = small_disk(int(1.5 * size)) / "run"  # one checkpoint fits, a second beside it not
    assert main([*argv, str(run)]) == 1
    err = capsys.readouterr().err.strip()
    assert "No space left on device" in err and "\n" not in err
    state, _ = checkpoint.load(run, "grid")  # the first checkpoint, intact
    assert state["iteration"] == 20
    assert not (run / "checkpoint.tmp").exists()


def test_a_non_finite_table_stops_with_exit_3_and_keeps_the_last_good_state(
    tmp_path, monkeypatch, capsys
):
    from experiments.train_grid import GridTraining

    honest = GridTraining.train_iteration

    def diverging(self):
        honest(self)
        if self.iteration == 30:
            self.agent.worker_q[0, 0, 0, 0] = np.nan

    monkeypatch.setattr(GridTraining, "train_iteration", diverging)
    maze = tmp_path / "corridor.txt"
    maze.write_text(CORRIDOR)
    run = tmp_path / "run"
    argv = ["train", "grid", "--maze", str(maze), "--n-envs", "4", "--steps", "60"]
    argv += ["--eval-every", "20", "--solved-patience", "0", "--no-progress", "--out", str(run)]
    assert main(argv) == 3
    err = capsys.readouterr().err.strip()
    assert "worker_q is not finite at step 40" in err and "\n" not in err
    state, _ = checkpoint.load(run, "grid")
    assert state["iteration"] == 20 and np.isfinite(state["agent"]["worker_q"]).all()
    assert len(rows(run)) == 1 and not (run / "metrics.json").exists()


def test_outputs_follow_the_users_umask(tmp_path):
    maze = tmp_path / "corridor.txt"
    maze.write_text(CORRIDOR)
    run = tmp_path / "run"
    old = os.umask(0o027)
    try:
        argv = ["train", "grid", "--maze", str(maze), "--n-envs", "4", "--steps", "20"]
        assert main([*argv, "--eval-every", "20", "--no-progress", "--out", str(run)]) == 0
    finally:
        os.umask(old)
    for name in ("config.json", "metrics.json", "checkpoint/state.json", "checkpoint/arrays.npz"):
        assert (run / name).stat().st_mode & 0o777 == 0o640, name


def test_a_killed_neural_run_leaves_a_loadable_checkpoint_and_resumes(tmp_path):
    run = tmp_path / "arena"
    code = "import sys; from experiments.cli import main; sys.exit(main(sys.argv[1:]))"
    argv = [sys.executable, "-c", code, "train", "point-arena", "--no-progress", "--out", str(run)]
    argv += ["--codes", "2", "--steps", "3000", "--eval-every", "150", "--learning-starts", "100"]
    argv += ["--net-arch", "16", "16", "--batch-size", "32", "--max-episode-steps", "40"]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while not (run / "checkpoint" / "state.json").is_file() and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(1.0)  # somewhere inside training, between checkpoints or inside one
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    from experiments import train_neural

    loaded = train_neural.load_run(run)  # the last complete checkpoint
    assert 0 < loaded.env_steps < 3000 and loaded.env_steps % 150 == 0
    resume = [sys.executable, "-c", code, "train", "point-arena", "--no-progress"]
    done = subprocess.run([*resume, "--resume", str(run)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert json.loads((run / "metrics.json").read_text())["env_steps"] == 3000
    assert not [p.name for p in run.rglob("*") if p.name.endswith((".tmp", ".old"))]
