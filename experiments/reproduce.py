"""``ihrl reproduce``: the paper's 4-goal / 8-goal experiments and the generalisation study.

Every (config, seed) is an independent run directory and one trial of the engine (Ray Tune by
default, one trial per core).
The summary reports median, IQM and a 95 % bootstrap CI over seeds, as JSON and Markdown.
"""

from __future__ import annotations

import time
from pathlib import Path

from experiments.engine import Engine, open_study, run_trials
from experiments.rundir import write_results
from experiments.stats import aggregate, cell
from experiments.trials import grid_trial

TRAIN_METRICS = (
    "train_win_rate",
    "median_path_ratio",
    "single_code_share",
    "posterior_accuracy",
    "mi_over_log_k",
    "mi_per_episode_over_log_k",
    "mi_ceiling_over_log_k",
    "wall_clock_s",
)
GEN_METRICS = (
    "zero_shot_win_rate",
    "median_episodes_to_solve",
    "median_episodes_to_first_success",
    "solved_within_budget",
    "final_win_rate",
    "median_path_ratio",
)


def aggregates(rows: list[dict]) -> dict:
    """Per config (and method): every metric's median, IQM and bootstrap CI over seeds."""
    out: dict = {}
    for name in dict.fromkeys(r["config"] for r in rows):
        sel = [r for r in rows if r["config"] == name]
        entry = {"train": {m: aggregate([r["train"][m] for r in sel]) for m in TRAIN_METRICS}}
        if "generalize" in sel[0]:
            entry["generalize"] = {
                method: {
                    m: aggregate([r["generalize"][method][m] for r in sel]) for m in GEN_METRICS
                }
                for method in sel[0]["generalize"]
            }
            entry["uvfa_heldout_goal_mae_steps"] = aggregate(
                [r["uvfa"]["heldout_goal_mae_steps"] for r in sel]
            )
        out[name] = entry
    return out


def markdown(stats: dict, seeds: int) -> str:
    head = f"median · IQM [95 % bootstrap CI] (min–max) over {seeds} seeds"
    lines = [
        f"### Training ({head})",
        "",
        "| config | " + " | ".join(TRAIN_METRICS) + " |",
        "|---" * (len(TRAIN_METRICS) + 1) + "|",
    ]
    for name, entry in stats.items():
        cells = [cell(entry["train"][m]) for m in TRAIN_METRICS]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    gen = {name: e for name, e in stats.items() if "generalize" in e}
    if gen:
        lines += [
            "",
            f"### Generalisation to unseen goals ({head})",
            "",
            "| config | method | " + " | ".join(GEN_METRICS) + " |",
            "|---" * (len(GEN_METRICS) + 2) + "|",
        ]
        for name, entry in gen.items():
            for method, metrics in entry["generalize"].items():
                cells = [cell(metrics[m]) for m in GEN_METRICS]
                lines.append(f"| {name} | {method} | " + " | ".join(cells) + " |")
        errors = ", ".join(f"{n}: {cell(e['uvfa_heldout_goal_mae_steps'])}" for n, e in gen.items())
        lines += ["", f"UVFA held-out-goal error (steps): {errors}"]
    return "\n".join(lines) + "\n"


STUDY_MAZES = ("open", "four_rooms")


def check_study_mazes(mazes: tuple[str, ...]) -> None:
    """The study reads each maze's shipped ``MAZE_4goals`` and ``MAZE_8goals`` configs; any
    other maze (a file too) is a one-line error that names the command which takes it."""
    from experiments.config import CONFIG_DIR, ConfigError

    def shipped(maze: str) -> bool:
        return all((CONFIG_DIR / f"{maze}_{g}goals.toml").is_file() for g in (4, 8))

    for maze in mazes:
        if not shipped(maze):
            names = sorted(p.stem[: -len("_4goals")] for p in CONFIG_DIR.glob("*_4goals.toml"))
            raise ConfigError(
                f"--mazes {maze!r}: reproduce runs the mazes with shipped 4- and 8-goal configs "
                f"({', '.join(m for m in names if shipped(m))}); for any other maze run: "
                f"ihrl generalize grid --maze {maze}"
            )


def expected_cost(job: dict) -> tuple[int, bool]:
    """What orders a study's trials, longest first: the maze's size, then the generalisation
    protocol (measured: four rooms' 4-goal trials 25-44 s, its 8-goal ones 20-22 s, the open
    grid's 15-20 s and 8-14 s)."""
    from envs.maze import load_maze
    from experiments.config import build_config, config_path
    from experiments.settings import GridConfig

    config = build_config(GridConfig, config_path(job["config"]), None)
    return load_maze(config.maze).n_states, job["generalize"]


def run(
    out: Path,
    mazes: tuple[str, ...] = STUDY_MAZES,
    seeds: int = 5,
    budget: int = 100,
    engine: Engine | None = None,
    results: Path | None = None,
):
    """Every maze's 4-goal (with the generalisation study) and 8-goal config, ``seeds`` each."""
    check_study_mazes(mazes)
    jobs = [
        {"config": f"{m}_{goals}goals", "seed": s, "generalize": goals == 4, "budget": budget}
        for goals in (4, 8)
        for m in mazes
        for s in range(seeds)
    ]
    engine = engine or Engine()
    out, study = open_study(out, engine, jobs)
    jobs = [{**job, "out": str(out), "study": study} for job in jobs]
    started = time.perf_counter()
    # the engine starts trials in the order given: the longest first (the larger maze, and
    # its 4-goal config, which also runs the generalisation protocol), so the study ends on
    # short trials instead of one long trial with the other cores idle; the tables keep
    # their order
    longest_first = sorted(range(len(jobs)), key=lambda i: expected_cost(jobs[i]), reverse=True)
    started_rows = run_trials(
        "reproduce", [jobs[i] for i in longest_first], grid_trial, out, engine
    )
    rows = [row for _, row in sorted(zip(longest_first, started_rows, strict=True))]
    stats = aggregates(rows)
    table = markdown(stats, seeds)
    wall = time.perf_counter() - started
    summary = {"aggregates": stats, "rows": rows, "wall_clock_s": wall, "engine": engine.name}
    write_results(out, results, summary, table)
    from experiments.plots import study_curves

    study_curves(rows, "config", out / "learning_curves.png")
    print(table)
    print(f"written {out / 'summary.md'} in {wall:.0f} s")
    return rows
