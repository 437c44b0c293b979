"""What one trial of a study runs, in the engine's worker (Ray's or this process): train or
resume its run directory, evaluate, and return the row the study's tables are made of.

Kept apart from the studies' summaries (:mod:`experiments.reproduce`,
:mod:`experiments.sweep`), so a worker imports only what training needs, not the statistics
(SciPy's ``stats`` alone takes 2 s to import, once per worker).
"""

from __future__ import annotations

from pathlib import Path

from experiments.engine import attempt, trial_dir
from experiments.settings import AdaptConfig

KEEP_ASSIGNMENT = AdaptConfig.adapt_keep_assignment  # the held-out adaptation's default


def train_trial(trainer, config, run_dir: Path, job: dict, report=None):
    """A study trial's training, for either trainer module: the search's sampled values
    applied, the run started (or resumed, see :func:`attempt`), trained, its figures written;
    returns the training and its summary with ``mi_over_log_k``."""
    from experiments.artifacts import write_artifacts

    for key, value in job.get("overrides", {}).items():  # a search's sampled values
        setattr(config, key, value)
    training = attempt(
        run_dir,
        job["study"],
        lambda: trainer.start(config, run_dir, overwrite=True),  # the study's own runs
        trainer.resume,
    )
    summary = trainer.run(training, run_dir, progress=False, on_row=report)
    write_artifacts(training, summary, run_dir)
    top = max(summary["mutual_information_max_nats"], 1e-12)
    for name in ("", "_per_episode", "_ceiling"):  # the ceiling: the grid's rollouts only
        value = summary.get(f"mutual_information{name}_nats")
        summary[f"mi{name}_over_log_k"] = None if value is None else value / top
    return training, summary


def is_grid_config(name: str) -> bool:
    """A shipped config or TOML file without a ``world`` key is a tabular grid config."""
    from experiments.config import config_path, load_toml

    return "world" not in load_toml(config_path(name))


def job_config(job: dict):
    """The config a trial of ``job`` trains: its file's values with the job's seed (and, for a
    neural config, method), every value checked as ``ihrl train`` checks it."""
    from argparse import Namespace

    from experiments.config import build_config, config_path
    from experiments.settings import GridConfig, NeuralConfig

    cls = GridConfig if is_grid_config(job["config"]) else NeuralConfig
    given = Namespace(seed=job["seed"], method=job.get("method"))
    return build_config(cls, config_path(job["config"]), given)


def check_job(job: dict, build_world: bool = False) -> None:
    """Everything of ``job`` a usage error can name, before any worker starts: its config's
    keys and values, its maze and goals; with ``build_world`` (once a study: it loads the
    physics) a neural job's world is built too, which checks goals off a maze (the arena's,
    the hand's) and that the algorithm fits its actions."""
    from experiments.settings import GridConfig
    from experiments.worlds import check_maze_goals

    config = job_config(job)
    if isinstance(config, GridConfig):
        config.resolve_maze()
        return
    check_maze_goals(config.world_settings())
    if build_world:
        from experiments.train_neural import algo_name
        from experiments.worlds import make_world

        world = make_world(config.world_settings())
        try:
            algo_name(config, world)
        finally:
            world.close()


def grid_trial(job: dict, report=None) -> dict:
    """One (config, seed): train (or resume) its run directory, then the generalisation
    protocol for the 4-goal configs; returns the row the tables are made of."""
    import torch

    from experiments import generalize_grid, train_grid
    from experiments.settings import GeneralizeConfig

    torch.set_num_threads(1)
    name, seed = job["config"], job["seed"]
    config = job_config(job)
    run_dir = trial_dir(job)
    training, summary = train_trial(train_grid, config, run_dir, job, report)
    row = {"config": name, "seed": seed, "train": summary, "run_dir": str(run_dir)}
    if job["generalize"]:
        gen = GeneralizeConfig(budget=job["budget"])
        result = generalize_grid.run_protocol(training, gen, run_dir / "generalize")
        row["generalize"] = result["methods"]
        row["uvfa"] = result["uvfa"]
    return row


def neural_trial(job: dict, report=None) -> dict:
    """One (method, seed) of a neural config: train (or resume) its run directory, then the
    held-out adaptation; returns its row."""
    from experiments import generalize_neural, train_neural

    config = job_config(job)
    run_dir = trial_dir(job, job["method"])
    _, summary = train_trial(train_neural, config, run_dir, job, report)
    if job["adapt_steps"] > 0:
        adapt = AdaptConfig(
            adapt_steps=job["adapt_steps"],
            # a study started before the option (resumed) adapts with its default
            adapt_keep_assignment=job.get("adapt_keep_assignment", KEEP_ASSIGNMENT),
        )
        result = generalize_neural.run(run_dir, adapt, resume=True)  # a retried trial goes on
        summary["heldout_zero_shot"] = result["zero_shot_success"]
        summary["heldout_after_adapt"] = result["final_success"]
    else:
        summary["heldout_zero_shot"] = summary["heldout_after_adapt"] = None
    return {
        "method": job["method"],
        "seed": job["seed"],
        "summary": summary,
        "run_dir": str(run_dir),
    }


def grid_row(job: dict, report=None) -> dict:
    """A tabular grid trial in the sweep's row format (method ``ihrl``, its summary)."""
    row = grid_trial(job, report)
    return {
        "method": "ihrl",
        "seed": job["seed"],
        "summary": row["train"],
        "run_dir": row["run_dir"],
    }
