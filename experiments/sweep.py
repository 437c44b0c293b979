"""``ihrl sweep CONFIG``: a neural config over seeds and methods, then held-out adaptation.

Every (method, seed) is its own run directory; jobs run two at a time (one per core). The
summary reports median, IQM and a 95 % bootstrap CI over seeds per method, as JSON and Markdown.
"""

from __future__ import annotations

import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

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


def _one_job(job: tuple[str, str, int, Path, int]) -> dict:
    from experiments import generalize_neural, train_neural
    from experiments.artifacts import write_artifacts
    from experiments.config import build_config
    from experiments.settings import AdaptConfig, NeuralConfig, config_path

    name, method, seed, out, adapt_steps = job
    config = build_config(NeuralConfig, config_path(name), None)
    config.method, config.seed = method, seed
    run_dir = out / method / f"seed{seed}"
    training = train_neural.start(config, run_dir, overwrite=True)  # the study rebuilds its runs
    summary = train_neural.run(training, run_dir, progress=False)
    write_artifacts(training, summary, run_dir)
    mi = summary["mutual_information_nats"]
    summary["mi_over_log_k"] = None if mi is None else mi / summary["mutual_information_max_nats"]
    if adapt_steps > 0:
        adapt = AdaptConfig(adapt_steps=adapt_steps)
        result = generalize_neural.run(run_dir, adapt)
        summary["heldout_zero_shot"] = result["zero_shot_success"]
        summary["heldout_after_adapt"] = result["final_success"]
    else:
        summary["heldout_zero_shot"] = summary["heldout_after_adapt"] = None
    return {"method": method, "seed": seed, "summary": summary}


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
    workers: int = 2,
    results: Path | None = None,
) -> list[dict]:
    prepare_out_dir(out)
    jobs = [(name, m, s, out, adapt_steps) for m in methods for s in range(seeds)]
    started = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers) as pool:
        rows = list(pool.map(_one_job, jobs))
    table = markdown(name, rows, adapt_steps)
    methods_stats = {
        method: {
            m: aggregate([r["summary"][m] for r in rows if r["method"] == method]) for m in METRICS
        }
        for method in dict.fromkeys(r["method"] for r in rows)
    }
    summary = {
        "aggregates": methods_stats,
        "rows": rows,
        "wall_clock_s": time.perf_counter() - started,
    }
    write_results(out, results, summary, table)
    print(table)
    print(f"written {out / 'summary.md'} in {time.perf_counter() - started:.0f} s")
    return rows
