"""What any posterior could read from one set of greedy rollouts, by the snippet's alignment
and length, written to docs/results/snippet_ceiling.json. Run from the repository root with the
venv active:

    python docs/results/snippet_ceiling.py

Trains ``four_rooms_8goals`` as it was before its snippets read ahead (behind, L = 4) for
seeds 0-4, takes each run's greedy rollouts on its training goals and computes the plug-in
I(c; xi) of their snippets (``agents.metrics.rollout_information``: the most the best posterior
of exactly those snippets reaches) read behind and ahead with L = 1, 4, 6 and 8. The rollouts
stay the same, so the differences are the estimator's, not the learner's.
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
from pathlib import Path

from agents.metrics import rollout_information, snippets_of
from experiments.config import build_config, config_path
from experiments.rundir import write_json
from experiments.settings import GridConfig
from experiments.stats import aggregate, cell
from experiments.train_grid import run, start

CONFIG = "four_rooms_8goals"
OUT = Path("docs/results/snippet_ceiling.json")
WINDOWS = (1, 4, 6, 8)


def ceilings(training) -> dict[str, float]:
    """The rollouts' ceiling over log K for every alignment and window."""
    episodes, posterior = training.greedy(), training.posterior
    log_k = math.log(training.config.codes)
    out = {}
    for ahead in (False, True):
        for window in WINDOWS:
            states, actions, codes = snippets_of(episodes, window, ahead)
            info = rollout_information(posterior.tokens(states, actions), codes)
            name = f"{'ahead' if ahead else 'behind'}_window{window}"
            out[name] = info["mutual_information_ceiling_nats"] / log_k
    out["code_entropy"] = info["code_entropy_nats"] / log_k
    return out


def main() -> None:
    runs = []
    shipped = build_config(GridConfig, config_path(CONFIG), None)
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(5):
            config = dataclasses.replace(shipped, seed=seed, snippet_ahead=False, window=4)
            run_dir = Path(tmp) / f"seed{seed}"
            training = start(config, run_dir)
            run(training, run_dir, progress=False)
            runs.append({"seed": seed, **ceilings(training)})
    keys = [k for k in runs[0] if k != "seed"]
    summary = {k: cell(aggregate([r[k] for r in runs])) for k in keys}
    write_json(OUT, {"config": CONFIG, "trained": "behind, window 4", "runs": runs, **summary})
    for k in keys:
        print(f"{k:>16}: {summary[k]}")


if __name__ == "__main__":
    main()
