"""One ``ihrl train`` command's wall clock at an earlier commit and at this working tree.

    python docs/results/train_speed.py BASE_COMMIT OUT.json [--rounds N] -- TRAIN_ARGS...

Runs ``ihrl train TRAIN_ARGS --out DIR`` at BASE_COMMIT (a temporary git worktree, imported
first through PYTHONPATH) and at the working tree, alternating for N rounds; nothing else
should run beside it. The run's own ``metrics.json`` must be identical but for its clock (a
speed change that alters a result is a defect): the script stops with exit 1 where it is not.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from reproduce_speed import ROOT, back_to_back  # this folder is the script's import path


def train(tree: Path, args: list[str], out: Path) -> tuple[float, dict]:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    # -P: the working directory (this tree, where relative paths in the arguments resolve)
    # must not come before PYTHONPATH's tree on the import path
    command = [sys.executable, "-P", "-m", "experiments.cli", "train", *args, "--no-progress"]
    started = time.perf_counter()
    subprocess.run([*command, "--out", str(out)], cwd=ROOT, env=env, check=True)
    wall = time.perf_counter() - started
    summary = json.loads((out / "metrics.json").read_text())
    return wall, {k: v for k, v in summary.items() if k != "wall_clock_s"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("base", help="the commit to compare with")
    parser.add_argument("out", type=Path, help="where the timings go (JSON)")
    parser.add_argument("--rounds", type=int, default=1, help="alternating pairs of runs")
    parser.add_argument("train_args", nargs="+", help="after --: the ihrl train arguments")
    args = parser.parse_args()
    back_to_back(
        args.base,
        args.rounds,
        lambda tree, tmp, name, r: train(tree, args.train_args, tmp / f"{name}{r}"),
        args.out,
        train_args=args.train_args,
    )


if __name__ == "__main__":
    main()
