"""The command line answers before the heavy stack loads: help, listings, input errors."""

import json
import subprocess
import sys

import pytest

HEAVY = ("torch", "stable_baselines3", "mujoco", "rerun", "dm_control", "matplotlib")

PROBE = """
import json, sys
from experiments.cli import main
try:
    code = main(sys.argv[1:])
except SystemExit as exc:
    code = exc.code
print(json.dumps({"code": code, "heavy": sorted(m for m in HEAVY if m in sys.modules)}))
"""


def run_probe(args: list[str]) -> dict:
    code = f"HEAVY = {HEAVY!r}\n{PROBE}"
    proc = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, check=False
    )
    return json.loads(proc.stdout.strip().splitlines()[-1]) | {"stderr": proc.stderr}


@pytest.mark.parametrize(
    "args, code",
    [
        (["--help"], 0),
        (["train", "point-maze", "--help"], 0),
        (["train", "hand", "--help"], 0),
        (["generalize", "grid", "--help"], 0),
        (["mazes"], 0),
        (["train", "point-maze", "--train-goals", "0,0"], 2),  # goal inside a wall
        (["train", "grid", "--maze", "four_rooms", "--train-goals", "0,0"], 2),
        (["train", "grid", "--beta", "nan"], 2),  # not finite
        (["train", "grid", "--codes", "0"], 2),  # out of range
        (["train", "grid", "--config", "no_such_config"], 2),  # unknown config
        (["train", "point-arena", "--code-mode", "sometimes"], 2),  # not a choice (argparse)
        (["train", "grid", "--maze", "no_such_maze"], 2),  # unknown maze
    ],
)
def test_paths_that_need_no_world_do_not_import_the_heavy_stack(args, code, tmp_path):
    result = run_probe([*args, *(["--out", str(tmp_path / "run")] if code == 2 else [])])
    assert result["code"] == code, result["stderr"]
    assert result["heavy"] == []
    assert not (tmp_path / "run").exists()


def test_every_config_option_is_described_with_its_choices():
    proc = subprocess.run(
        [sys.executable, "-m", "experiments.cli", "train", "point-maze", "--help"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "--algo {auto,dqn,sac,ddpg,tqc}" in proc.stdout
    assert "--posterior-arch {mlp,conv,gru}" in proc.stdout
    assert "TQC" in proc.stdout and "sac otherwise" in proc.stdout
    assert "(default: None)" not in proc.stdout
