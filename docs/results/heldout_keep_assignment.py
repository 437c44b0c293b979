"""Held-out adaptation of finished hierarchy sweeps with the master's training assignment kept
(``adapt_keep_assignment``, the default since it exists), beside the sweep's own adaptation of
the same trained runs, which replaced the equipartition's recent decisions with the new goal's
(the protocol before the option). Run from the repository root with the venv active, on the
machine that holds the sweeps' run directories:

    python docs/results/heldout_keep_assignment.py ADAPT_STEPS docs/results/sweep_X.json ...

Each ``ihrl`` row's run is adapted again to every held-out goal (``ihrl generalize``'s
protocol, ``ADAPT_STEPS`` env steps, the sweep's own step count) into
``RUN/generalize-keep-assignment``; the file docs/results/heldout_keep_assignment.json gains
one entry per study: per seed, zero-shot and after adapting under both protocols, and their
aggregates. A run directory not on this machine stops the script (nothing is written).
"""

from __future__ import annotations

import sys
from pathlib import Path

from experiments import generalize_neural
from experiments.rundir import read_json, sweep_histories, write_json
from experiments.settings import AdaptConfig
from experiments.stats import aggregate, cell

OUT = Path("docs/results/heldout_keep_assignment.json")


def study(path: Path, adapt_steps: int) -> dict:
    rows = [row for row, _ in sweep_histories(path) if row["method"] == "ihrl"]
    config = AdaptConfig(adapt_steps=adapt_steps)
    seeds: dict[str, list] = {
        k: [] for k in ("zero_shot", "after_replaced", "after_kept", "zero_shot_check")
    }
    for row in rows:
        run_dir = Path(row["run_dir"])
        kept = generalize_neural.run(run_dir, config, run_dir / "generalize-keep-assignment")
        seeds["zero_shot"].append(row["summary"]["heldout_zero_shot"])
        seeds["after_replaced"].append(row["summary"]["heldout_after_adapt"])
        seeds["after_kept"].append(kept["final_success"])
        seeds["zero_shot_check"].append(kept["zero_shot_success"])
    return {
        "adapt_steps": adapt_steps,
        "seeds": [row["seed"] for row in rows],
        **{k: {"per_seed": v, **aggregate(v)} for k, v in seeds.items()},
    }


def main(adapt_steps: int, paths: list[str]) -> None:
    out = read_json(OUT) if OUT.exists() else {}
    for path in map(Path, paths):
        out[path.stem] = result = study(path, adapt_steps)
        cells = ", ".join(
            f"{k} {cell(result[k])}" for k in ("zero_shot", "after_replaced", "after_kept")
        )
        print(f"{path.stem}: {cells}")
    write_json(OUT, out)


if __name__ == "__main__":
    main(int(sys.argv[1]), sys.argv[2:])
