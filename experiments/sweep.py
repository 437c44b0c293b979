"""``ihrl sweep CONFIG``: a neural config over seeds and methods, then held-out adaptation.

Every (method, seed) is its own run directory and one trial of the engine (Ray Tune by
default, one trial per core). The
summary reports median, IQM and a 95 % bootstrap CI over seeds per method, as JSON and Markdown.
"""

from __future__ import annotations

import time
from pathlib import Path

from experiments.engine import Engine, attempt, new_study, run_trials
from experiments.rundir import prepare_out_dir, write_results
from experiments.stats import aggregate, cell

METRICS = (
    "train_win_rate",
    "single_code_share",
    "mi_over_log_k",
    "median_steps_to_goal",
    "heldout_zero_shot",
    "heldout_after_adapt",
    "wall_clock_s",
)


def neural_trial(job: dict) -> dict:
    """One (method, seed) of a neural config: train (or resume) its run directory, then the
    held-out adaptation; returns its row."""
    from experiments import generalize_neural, train_neural
    from experiments.artifacts import write_artifacts
    from experiments.config import build_config
    from experiments.settings import AdaptConfig, NeuralConfig, config_path

    config = build_config(NeuralConfig, config_path(job["config"]), None)
    config.method, config.seed = job["method"], job["seed"]
    run_dir = Path(job["out"]) / job["method"] / f"seed{job['seed']}"
    training = attempt(
        run_dir,
        job["study"],
        lambda: train_neural.start(config, run_dir, overwrite=True),  # the study's own runs
        train_neural.resume,
    )
    summary = train_neural.run(training, run_dir, progress=False)
    write_artifacts(training, summary, run_dir)
    mi = summary["mutual_information_nats"]
    summary["mi_over_log_k"] = None if mi is None else mi / summary["mutual_information_max_nats"]
    if job["adapt_steps"] > 0:
        adapt = AdaptConfig(adapt_steps=job["adapt_steps"])
        result = generalize_neural.run(run_dir, adapt)
        summary["heldout_zero_shot"] = result["zero_shot_success"]
        summary["heldout_after_adapt"] = result["final_success"]
    else:
        summary["heldout_zero_shot"] = summary["heldout_after_adapt"] = None
    return {"method": job["method"], "seed": job["seed"], "summary": summary}


def markdown(name: str, rows: list[dict], adapt_steps: int) -> str:
    lines = [
        f"### {name} (median · IQM [95 % bootstrap CI] over seeds; held-out after "
        f"{adapt_steps} steps)",
        "",
        "| method | seeds | " + " | ".join(METRICS) + " |",
        "|---" * (len(METRICS) + 2) + "|",
    ]
    for method in dict.fromkeys(r["method"] for r in rows):
        sel = [r["summary"] for r in rows if r["method"] == method]
        cells = [cell(aggregate([s[m] for s in sel])) for m in METRICS]
        lines.append(f"| {method} | {len(sel)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def run(
    name: str,
    out: Path,
    seeds: int = 3,
    methods: tuple[str, ...] = ("ihrl", "flat_her"),
    adapt_steps: int = 10_000,
    engine: Engine | None = None,
    results: Path | None = None,
) -> list[dict]:
    prepare_out_dir(out)
    engine = engine or Engine()
    study = new_study(out, engine)
    base = {"config": name, "out": str(out), "adapt_steps": adapt_steps, "study": study}
    jobs = [{**base, "method": m, "seed": s} for m in methods for s in range(seeds)]
    started = time.perf_counter()
    rows = run_trials("sweep", jobs, neural_trial, out, engine)
    table = markdown(name, rows, adapt_steps)
    methods_stats = {
        method: {
            m: aggregate([r["summary"][m] for r in rows if r["method"] == method]) for m in METRICS
        }
        for method in dict.fromkeys(r["method"] for r in rows)
    }
    wall = time.perf_counter() - started
    summary = {"aggregates": methods_stats, "rows": rows, "wall_clock_s": wall}
    write_results(out, results, summary, table)
    print(table)
    print(f"written {out / 'summary.md'} in {wall:.0f} s")
    return rows
