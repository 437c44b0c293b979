"""``ihrl reproduce``: the paper's 4-goal / 8-goal experiments and the generalisation study.

Every (config, seed) is an independent run directory; seeds run two at a time (one per core).
The summary reports the median and the range over seeds, printed and as Markdown.
"""

from __future__ import annotations

import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from experiments.rundir import prepare_out_dir, write_json

TRAIN_METRICS = (
    "train_win_rate",
    "median_path_ratio",
    "single_code_share",
    "posterior_accuracy",
    "mi_over_log_k",
    "wall_clock_s",
)
GEN_METRICS = (
    "zero_shot_win_rate",
    "median_episodes_to_solve",
    "final_win_rate",
    "median_path_ratio",
)


def _one_seed(job: tuple[str, int, Path, bool, int]) -> dict:
    import torch

    from experiments import generalize_grid, train_grid
    from experiments.artifacts import write_artifacts
    from experiments.config import build_config
    from experiments.settings import GeneralizeConfig, GridConfig, config_path

    torch.set_num_threads(1)
    name, seed, out, generalize, budget = job
    config = build_config(GridConfig, config_path(name), None)
    config.seed = seed
    run_dir = out / name / f"seed{seed}"
    training = train_grid.start(config, run_dir)
    summary = train_grid.run(training, run_dir, progress=False)
    write_artifacts(training, summary, run_dir)
    summary["mi_over_log_k"] = summary["mutual_information_nats"] / max(
        summary["mutual_information_max_nats"], 1e-12
    )
    row = {"config": name, "seed": seed, "train": summary}
    if generalize:
        gen = GeneralizeConfig(budget=budget)
        result = generalize_grid.run_protocol(training, gen, run_dir / "generalize")
        row["generalize"] = result["methods"]
        row["uvfa"] = result["uvfa"]
    return row


def _stat(values: list) -> str:
    vals = [v for v in values if v is not None]
    if not vals:
        return "n/a"
    med, lo, hi = np.median(vals), min(vals), max(vals)
    missing = f" ({len(values) - len(vals)} n/a)" if len(vals) < len(values) else ""
    return f"{med:.3g} [{lo:.3g}, {hi:.3g}]{missing}"


def markdown(rows: list[dict]) -> str:
    configs = list(dict.fromkeys(r["config"] for r in rows))
    lines = [
        "### Training (median [min, max] over seeds)",
        "",
        "| config | seeds | " + " | ".join(TRAIN_METRICS) + " |",
        "|---" * (len(TRAIN_METRICS) + 2) + "|",
    ]
    for name in configs:
        sel = [r for r in rows if r["config"] == name]
        cells = [_stat([r["train"][m] for r in sel]) for m in TRAIN_METRICS]
        lines.append(f"| {name} | {len(sel)} | " + " | ".join(cells) + " |")
    gen_rows = [r for r in rows if "generalize" in r]
    if gen_rows:
        lines += [
            "",
            "### Generalisation to unseen goals (median [min, max] over seeds)",
            "",
            "| config | method | " + " | ".join(GEN_METRICS) + " |",
            "|---" * (len(GEN_METRICS) + 2) + "|",
        ]
        for name in dict.fromkeys(r["config"] for r in gen_rows):
            sel = [r for r in gen_rows if r["config"] == name]
            for method in sel[0]["generalize"]:
                cells = [_stat([r["generalize"][method][m] for r in sel]) for m in GEN_METRICS]
                lines.append(f"| {name} | {method} | " + " | ".join(cells) + " |")
        errors = {}
        for r in gen_rows:
            errors.setdefault(r["config"], []).append(r["uvfa"]["heldout_goal_mae_steps"])
        summary = ", ".join(f"{name}: {np.median(v):.2f}" for name, v in errors.items())
        lines += ["", f"UVFA held-out-goal error (steps, median over seeds): {summary}"]
    return "\n".join(lines) + "\n"


def run(out: Path, maze: str = "open", seeds: int = 5, budget: int = 100, workers: int = 2):
    prepare_out_dir(out)
    jobs = [(f"{maze}_4goals", s, out, True, budget) for s in range(seeds)]
    jobs += [(f"{maze}_8goals", s, out, False, budget) for s in range(seeds)]
    started = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers) as pool:
        rows = list(pool.map(_one_seed, jobs))
    table = markdown(rows)
    write_json(out / "summary.json", {"rows": rows, "wall_clock_s": time.perf_counter() - started})
    (out / "summary.md").write_text(table)
    print(table)
    print(f"written {out / 'summary.md'} in {time.perf_counter() - started:.0f} s")
    return rows
