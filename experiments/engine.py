"""Where a study's trials run: Ray Tune (local cores by default, any cluster with ``address``)
or serially in this process. One trial = one job dict, run by a module-level function that
writes its own run directory and returns its summary row, so both engines give the same rows.

Ray adds what a home-made pool lacked: retries of a failed trial (``max_failures``; the trial
resumes from its run directory's checkpoint), resuming an interrupted study without re-running
finished trials (``resume``), placement by ``cpus_per_trial`` / ``gpus_per_trial``, clusters.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from experiments.config import ConfigError
from experiments.rundir import LOCK, Interrupted, lock_run, prepare_out_dir, write_json


class TrialsFailed(RuntimeError):
    """Trials failed after their retries; the study's other trials finished."""


@dataclass
class Engine:
    """How to run a study's trials (the ``--engine`` ... ``--resume`` flags)."""

    name: str = "ray"  # "ray" or "serial"
    address: str | None = None  # an existing Ray cluster; None: start one on this machine
    cpus_per_trial: float = 1.0
    gpus_per_trial: float = 0.0
    max_failures: int = 2
    resume: bool = False  # continue the study in --out
    overwrite: bool = False  # replace the study in --out


STUDY = "study.json"  # a study's id, in its --out and in each of its trials' run directories


RESUME_HINT = "continue the study with --resume and the same --out"


def run_trials(
    study: str, jobs: list[dict], trial: Callable[[dict], dict], out: Path, engine: Engine
) -> list[dict]:
    """Every job's row, in job order. Interrupted (Ctrl+C), it raises :class:`Interrupted`:
    the finished trials' run directories are complete, the others keep their last
    checkpoint, and ``--resume`` runs only what did not finish."""
    with resumable_on_interrupt():
        if engine.name == "serial":
            return [trial(job) for job in jobs]
        return _ray_trials(study, jobs, trial, out, engine)


@contextmanager
def resumable_on_interrupt():
    """Ctrl+C as :class:`Interrupted`, whose line says how to continue (Tune's own handler is
    off, see :func:`ray_session`)."""
    try:
        yield
    except KeyboardInterrupt:
        raise Interrupted(f"interrupted before every trial finished; {RESUME_HINT}") from None


def _ray_trials(
    study: str, jobs: list[dict], trial: Callable[[dict], dict], out: Path, engine: Engine
) -> list[dict]:
    with ray_session(engine) as tune:
        tuner = new_or_restored_tuner(
            tune,
            study,
            trial,
            out,
            engine,
            param_space={"job": tune.grid_search(jobs)},
            tune_config=tune.TuneConfig(reuse_actors=True),  # torch imports once per worker
        )
        results = tuner.fit()
        failed = [r for r in results if r.error is not None]
        if failed:
            first = str(failed[0].error).strip().splitlines()[-1]
            raise TrialsFailed(
                f"{len(failed)} trial(s) failed after {engine.max_failures} retries (the others "
                f"finished; continue with --resume): {first}"
            )
        rows = {_key(r.config["job"]): r.metrics["row"] for r in results}
    return [rows[_key(job)] for job in jobs]


def new_or_restored_tuner(tune, study: str, trial: Callable, out: Path, engine: Engine, **fresh):
    """The study's Tune experiment under ``OUT/ray/STUDY``: restored where ``--resume`` finds
    it (its trials, and a search's sampler, as they were saved), else a new one with
    ``fresh``'s ``param_space`` and ``tune_config``."""
    storage = str((Path(out) / "ray").resolve())
    trainable = tune.with_resources(_reporting(trial), resources(engine))
    path = os.path.join(storage, study)
    if engine.resume and tune.Tuner.can_restore(path):
        return tune.Tuner.restore(path, trainable, resume_errored=True)
    run_config = tune.RunConfig(
        name=study,
        storage_path=storage,
        failure_config=tune.FailureConfig(max_failures=engine.max_failures),
        verbose=0,
    )
    return tune.Tuner(trainable, run_config=run_config, **fresh)


@contextmanager
def ray_session(engine: Engine):
    """Ray started for one study (or joined at ``engine.address``); yields ``ray.tune``."""
    # the runs write their own metrics, TensorBoard events and checkpoints: Tune's per-trial
    # CSV / JSON / TensorBoard copies would only cost time
    os.environ.setdefault("TUNE_DISABLE_AUTO_CALLBACK_LOGGERS", "1")
    logging.getLogger("ray.tune.analysis.experiment_analysis").addFilter(_without_metric_files)
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")
    # Tune runs each trial in its own directory by default, where a relative config or maze
    # path (`ihrl sweep my.toml`, `maze = "mazes/x.txt"`) names nothing: trials started here
    # keep this process's working directory, as serial ones do (every output path is absolute)
    os.environ.setdefault("RAY_CHDIR_TO_TRIAL_DIR", "0")
    # Ctrl+C stays Python's KeyboardInterrupt: Tune's handler would stop the trials and return
    # them as finished, without rows (a search: with the best of what had finished). The
    # trials' run directories keep their checkpoints and Tune's state is saved as it goes, so
    # --resume continues either way
    os.environ.setdefault("TUNE_DISABLE_SIGINT_HANDLER", "1")
    try:
        import ray
        from ray import tune
    except ImportError:
        raise ConfigError(
            "Ray is not installed: pip install 'ihrl[sweep]', or --engine serial"
        ) from None
    # "local": a Ray of its own even where another study's Ray already runs on this machine
    # (without an address ray.init joins the latest one, and then refuses num_cpus)
    ray.init(
        address=engine.address or "local",
        num_cpus=None if engine.address else os.cpu_count(),
        include_dashboard=False,
        log_to_driver=False,
        configure_logging=False,
    )
    try:
        yield tune
    finally:
        ray.shutdown()


def _without_metric_files(record: logging.LogRecord) -> bool:
    """Drops Tune's warning that a finished trial has no ``result.json`` or ``progress.csv``:
    those are the copies switched off above, and the rows come from the trials' reports,
    which the result grid holds in memory (one warning line per trial at every study's end)."""
    return not record.getMessage().startswith("Failed to fetch metrics for")


def resources(engine: Engine) -> dict:
    return {"cpu": engine.cpus_per_trial, "gpu": engine.gpus_per_trial}


def open_study(out: Path, engine: Engine, plan: list[dict]) -> tuple[Path, str]:
    """``out`` resolved (Ray's workers run in another directory), created and held (its
    ``run.lock``, as a run's: a second driver is refused), and the study's id, kept in
    ``OUT/study.json`` with its ``plan`` (the jobs it runs, without ``out`` and ``study``). A
    study already in ``out`` is continued with ``resume`` (keeping its id; only with the plan
    it was started with) or cleared with ``overwrite``, never silently rebuilt; a folder
    holding anything but a study is never written into."""
    import json
    import shutil
    import uuid

    out = Path(out).resolve()
    marker = out / STUDY
    held = out.is_dir() and any(out.iterdir())
    if held and not marker.is_file():
        raise ConfigError(
            f"--out {str(out)!r} holds files but no ihrl study ({STUDY}); choose another --out"
        )
    if held and not (engine.resume or engine.overwrite):
        raise ConfigError(
            f"--out {str(out)!r} holds a study; continue it with --resume, replace it with "
            "--overwrite, or choose another --out"
        )
    plan = json.loads(json.dumps(plan))  # as stored: lists for tuples
    if held and engine.resume:
        stored = json.loads(marker.read_text())
        if stored.get("plan", plan) != plan:  # a study from before plans were kept: as given
            raise ConfigError(
                f"--out {str(out)!r} holds a study of other trials or options; resume it with "
                "the ones that started it, or choose another --out (more seeds in another "
                "--out: ihrl compare merges the summaries)"
            )
    prepare_out_dir(out)
    lock_run(out)
    if held and engine.resume:
        return out, stored["study"]
    for entry in out.iterdir():  # only a study's folder, and only with ``overwrite``
        if entry.name != LOCK:
            shutil.rmtree(entry) if entry.is_dir() else entry.unlink()
    study = uuid.uuid4().hex
    write_json(marker, {"study": study, "plan": plan})
    return out, study


def attempt(run_dir: Path, study: str, start: Callable, resume: Callable):
    """A trial's training: resumed from its checkpoint when an earlier attempt of this same
    study left one (a retried trial, a resumed study), otherwise started afresh."""
    import json

    marker = Path(run_dir) / STUDY
    ours = marker.is_file() and json.loads(marker.read_text()).get("study") == study
    if ours and (Path(run_dir) / "checkpoint" / "state.json").is_file():
        return resume(run_dir)
    training = start()
    write_json(marker, {"study": study})
    return training


def trial_dir(job: dict, *parts: str) -> Path:
    """``OUT/CONFIG/.../seedS`` (``-SAMPLE`` in a search): a config file's stem names it."""
    name = f"seed{job['seed']}" + (f"-{job['sample']}" if "sample" in job else "")
    return Path(job["out"]).joinpath(Path(job["config"]).stem, *parts, name)


def _key(job: dict) -> str:
    return repr(sorted(job.items()))


def _reporting(trial: Callable[..., dict]):
    """The trial as a Tune function: every evaluation row is reported (``win_rate`` at
    ``env_steps``, what ASHA stops on), then the trial's own row."""

    def run(config: dict) -> None:
        from ray import tune

        job, searching = {**config["job"]}, "overrides" in config
        if searching:  # every sample gets its own run directory
            job["overrides"] = {**job.get("overrides", {}), **config["overrides"]}
            job["sample"] = tune.get_context().get_trial_id()

        def report(row: dict) -> None:  # what ASHA stops on
            tune.report({"win_rate": row["win_rate"], "env_steps": row["env_steps"]})

        row = trial(job, report if searching else None)
        tune.report({"row": row, "win_rate": _final_win_rate(row)})

    run.__name__ = getattr(trial, "__name__", "trial")
    return run


def _final_win_rate(row: dict) -> float:
    summary = row.get("train") or row.get("summary") or {}
    return float(summary.get("train_win_rate", 0.0))


SPACES = ("uniform", "loguniform", "randint", "choice")


def read_space(path: Path, fields: set[str]) -> dict:
    """A search space TOML: ``key = {uniform = [low, high]}`` (or ``loguniform``, ``randint``,
    ``choice = [values]``) for any config key, as Tune distributions."""
    import tomllib

    try:
        from ray import tune
    except ImportError:
        raise ConfigError("--search needs Ray: pip install 'ihrl[sweep]'") from None
    try:
        raw = tomllib.loads(Path(path).read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"cannot read search space {str(path)!r}: {exc}") from None
    space = {}
    for key, spec in raw.items():
        if key not in fields:
            raise ConfigError(f"search space key {key!r} is not a config key")
        if not (isinstance(spec, dict) and len(spec) == 1 and next(iter(spec)) in SPACES):
            raise ConfigError(f"search space {key!r}: write {key} = {{uniform = [low, high]}} ...")
        kind, args = next(iter(spec.items()))
        space[key] = getattr(tune, kind)(args) if kind == "choice" else getattr(tune, kind)(*args)
    return space


def search(
    study: str,
    job: dict,
    space: dict,
    trial: Callable[..., dict],
    out: Path,
    engine: Engine,
    algorithm: str,
    samples: int,
) -> tuple[dict, list[dict]]:
    """``samples`` configurations drawn from ``space`` (random, or Optuna's TPE), stopped early
    by ASHA on evaluation success; returns the best overrides and every finished row."""
    from ray.tune.schedulers import ASHAScheduler

    with resumable_on_interrupt(), ray_session(engine) as tune:
        search_alg = None
        if algorithm == "optuna":
            from ray.tune.search.optuna import OptunaSearch

            search_alg = OptunaSearch(seed=0)
        tuner = new_or_restored_tuner(
            tune,
            study,
            trial,
            out,
            engine,
            param_space={"job": job, "overrides": space},
            tune_config=tune.TuneConfig(
                metric="win_rate",
                mode="max",
                num_samples=samples,
                search_alg=search_alg,
                scheduler=ASHAScheduler(time_attr="training_iteration", grace_period=2),
            ),
        )
        results = tuner.fit()
        best = results.get_best_result(metric="win_rate", mode="max")
        rows = [r.metrics["row"] for r in results if r.error is None and "row" in r.metrics]
        return dict(best.config["overrides"]), rows
