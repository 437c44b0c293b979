"""The exploring episodes' mean env return (``train_return_env``) of every run of some sweeps,
at 40k, 100k and 200k env steps where a run has that row, written to
docs/results/train_returns.json. Run from the repository root with the venv active, on the
machine that holds the sweeps' run directories:

    python docs/results/train_returns.py docs/results/sweep_hand_code_only_any.json ...

A row at N steps holds the mean over the training episodes since the row before; on the hand
(dense reward in success radii, a step cost of 1, 50 steps an episode) -50 * (1 + d) is a mean
distance of d cm from the pose. A run whose directory is not on this machine stops the script
(nothing is written).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from experiments.rundir import sweep_histories, write_json
from experiments.stats import aggregate

STEPS = (40_000, 100_000, 200_000)
OUT = Path("docs/results/train_returns.json")


def study(path: Path) -> dict:
    """Per env steps: each seed's return, in the sweep's row order, and their aggregate."""
    returns: dict[str, list] = {str(n): [] for n in STEPS}
    for _, history in sweep_histories(path):
        at = {r["env_steps"]: r["train_return_env"] for r in history}
        for n in STEPS:
            if n in at:
                returns[str(n)].append(at[n])
    return {n: {"seeds": v, **aggregate(v)} for n, v in returns.items() if v}


def main(paths: list[str]) -> None:
    out = json.loads(OUT.read_text()) if OUT.exists() else {}
    for path in map(Path, paths):
        out[path.stem] = study(path)
    write_json(OUT, out)
    print(f"written {OUT}")


if __name__ == "__main__":
    main(sys.argv[1:])
