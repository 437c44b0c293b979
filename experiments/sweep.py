"""``ihrl sweep CONFIG``: a neural config over seeds and methods, then held-out adaptation.

Every (method, seed) is its own run directory and one trial of the engine (Ray Tune by
default, one trial per core). The
summary reports median, IQM and a 95 % bootstrap CI over seeds per method, as JSON and Markdown.
"""

from __future__ import annotations

import time
from pathlib import Path

from experiments.engine import (
    Engine,
    open_study,
    read_space,
    run_trials,
    search,
)
from experiments.rundir import write_results
from experiments.stats import aggregate, cell
from experiments.trials import KEEP_ASSIGNMENT, check_job, grid_row, is_grid_config, neural_trial

METRICS = (
    "train_win_rate",
    "single_code_share",
    "mi_over_log_k",
    "mi_per_episode_over_log_k",
    "median_steps_to_goal",
    "steps_to_train_success_0_9",
    "steps_to_eval_success_0_9",
    "heldout_zero_shot",
    "heldout_after_adapt",
    "wall_clock_s",
)


BASELINE = "flat_her"  # a study with it reports every other method's steps over its own


def markdown(name: str, rows: list[dict], adapt_steps: int) -> str:
    lines = [
        f"### {name} (median · IQM [95 % bootstrap CI] (min–max) over seeds; held-out after "
        f"{adapt_steps} steps)",
        "",
        "| method | seeds | " + " | ".join(METRICS) + " |",
        "|---" * (len(METRICS) + 2) + "|",
    ]
    by_method = {
        m: [r["summary"] for r in rows if r["method"] == m]
        for m in dict.fromkeys(r["method"] for r in rows)
    }
    for method, sel in by_method.items():
        cells = [cell(aggregate([s.get(m) for s in sel])) for m in METRICS]
        lines.append(f"| {method} | {len(sel)} | " + " | ".join(cells) + " |")
    if BASELINE in by_method and len(by_method) > 1:
        from experiments.compare import ratio_line

        lines.append("")
        for method, sel in by_method.items():
            if method != BASELINE:
                lines.append(ratio_line(method, sel, BASELINE, by_method[BASELINE]))
    return "\n".join(lines) + "\n"


def trial_of(
    name: str, adapt_steps: int, keep_assignment: bool = KEEP_ASSIGNMENT
) -> tuple[dict, object]:
    """The base job (without the study's ``out`` and id) and the trial function of a config's
    world."""
    base = {"config": name}
    if is_grid_config(name):
        return {**base, "generalize": False, "budget": 1}, grid_row
    adapt = {"adapt_steps": adapt_steps, "adapt_keep_assignment": keep_assignment}
    return {**base, **adapt}, neural_trial


def run(
    name: str,
    out: Path,
    seeds: int = 3,
    methods: tuple[str, ...] = ("ihrl", "flat_her"),
    first_seed: int = 0,
    adapt_steps: int = 10_000,
    engine: Engine | None = None,
    results: Path | None = None,
    keep_assignment: bool = KEEP_ASSIGNMENT,
) -> list[dict]:
    """Every (method, seed) of a config, seeds ``first_seed`` on; a grid config trains the
    tabular hierarchy only. ``keep_assignment``: the held-out adaptation's
    ``adapt_keep_assignment``. Every trial's config is checked before anything is written."""
    base, trial = trial_of(name, adapt_steps, keep_assignment)
    if trial is grid_row:
        methods = ("ihrl",)
    seed_range = range(first_seed, first_seed + seeds)
    jobs = [{**base, "method": m, "seed": s} for m in methods for s in seed_range]
    for i, job in enumerate(jobs):
        check_job(job, build_world=i == 0)  # one world: the seeds and methods share it
    engine = engine or Engine()
    out, study = open_study(out, engine, jobs)
    jobs = [{**job, "out": str(out), "study": study} for job in jobs]
    started = time.perf_counter()
    rows = run_trials("sweep", jobs, trial, out, engine)
    extra = {"adapt_keep_assignment": keep_assignment} if trial is neural_trial else None
    write_study(name, out, rows, adapt_steps, time.perf_counter() - started, results, extra)
    return rows


def write_study(name, out, rows, adapt_steps, wall, results, extra=None) -> None:
    table = markdown(name, rows, adapt_steps)
    methods_stats = {
        method: {
            m: aggregate([r["summary"].get(m) for r in rows if r["method"] == method])
            for m in METRICS
        }
        for method in dict.fromkeys(r["method"] for r in rows)
    }
    summary = {"aggregates": methods_stats, "rows": rows, "wall_clock_s": wall, **(extra or {})}
    write_results(out, results, summary, table)
    from experiments.plots import study_curves

    study_curves(rows, "method", out / "learning_curves.png")
    print(table)
    print(f"written {out / 'summary.md'} in {wall:.0f} s")


def run_search(
    name: str,
    out: Path,
    space_file: Path,
    algorithm: str = "random",
    samples: int = 8,
    method: str = "ihrl",
    engine: Engine | None = None,
    results: Path | None = None,
) -> dict:
    """A hyper-parameter search over ``space_file``'s config keys (seed 0), ASHA stopping on
    evaluation success; writes ``OUT/best.toml``, a config for ``ihrl train --config``."""
    import dataclasses

    from experiments.config import build_config, config_path
    from experiments.settings import GridConfig, NeuralConfig

    base, trial = trial_of(name, 0)
    job = {**base, "method": method, "seed": 0}
    check_job(job, build_world=True)
    cls = GridConfig if trial is grid_row else NeuralConfig
    space = read_space(space_file, {f.name for f in dataclasses.fields(cls)})
    engine = engine or Engine()
    searched = {"space": Path(space_file).read_text(), "algorithm": algorithm, "samples": samples}
    out, study = open_study(out, engine, [{**job, "search": searched}])
    job = {**job, "out": str(out), "study": study}
    started = time.perf_counter()
    best, rows = search("search", job, space, trial, out, engine, algorithm, samples)
    config = dataclasses.asdict(build_config(cls, config_path(name), None))
    write_toml(out / "best.toml", {**config, **best})
    extra = {"best_overrides": best, "algorithm": algorithm, "samples": samples}
    write_study(name, out, rows, 0, time.perf_counter() - started, results, extra)
    print(f"best config: {out / 'best.toml'} ({best})")
    return best


def write_toml(path: Path, values: dict) -> None:
    """A flat config as TOML (numbers, strings, booleans, lists of them)."""
    import json

    from experiments.rundir import atomic_write_bytes

    lines = [f"{key} = {json.dumps(value)}" for key, value in values.items() if value is not None]
    atomic_write_bytes(path, ("\n".join(lines) + "\n").encode())
