"""The Ray Tune engine: same rows as serial, a real multi-node cluster through an address,
retries of a killed trial, and a resumed study that re-runs only what did not finish."""

import json
import os
import signal
import threading
import time
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")

from experiments.engine import STUDY, Engine, open_study, run_trials  # noqa: E402
from experiments.trials import grid_trial  # noqa: E402

FAST = {"steps": 300, "eval_every": 50, "solved_patience": 0, "n_envs": 8}


def jobs(out: Path, study: str, seeds=(0, 1)) -> list[dict]:
    base = {"out": str(out), "study": study, "budget": 5, "generalize": False}
    return [{**base, "config": "open_4goals", "seed": s, "overrides": FAST} for s in seeds]


PLAN = [{"config": "open_4goals", "seed": 0}, {"config": "open_4goals", "seed": 1}]


def without_clock(rows: list[dict]) -> list[dict]:
    """Sweep rows' summaries without their wall clocks, the one thing a re-run changes."""
    return [{k: v for k, v in r["summary"].items() if k != "wall_clock_s"} for r in rows]


def strip(row: dict) -> dict:
    return {k: v for k, v in row["train"].items() if k != "wall_clock_s"}


def tiny_grid_config(tmp_path: Path) -> Path:
    corridor = tmp_path / "corridor.txt"
    corridor.write_text("#########\n#G..S..G#\n#########\n")
    config = tmp_path / "corridor.toml"
    config.write_text(
        f'maze = "{corridor}"\ncodes = 2\nn_envs = 8\nsteps = 200\neval_every = 50\n'
        "solved_patience = 0\n"
    )
    return config


def test_a_sweep_through_address_on_a_two_node_cluster_gives_the_serial_rows(tmp_path):
    """Through ``--address`` on a running cluster, and beside it without one: a study that
    names no address starts a Ray of its own (it used to join the cluster already running on
    the machine, and stop with an internal error)."""
    from ray.cluster_utils import Cluster

    from experiments.cli import main

    config = tiny_grid_config(tmp_path)
    sweep = ["sweep", str(config), "--seeds", "2", "--adapt-steps", "0"]
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    cluster.add_node(num_cpus=1)
    try:
        assert main([*sweep, "--address", cluster.address, "--out", str(tmp_path / "ray")]) == 0
        assert main([*sweep, "--out", str(tmp_path / "beside")]) == 0
    finally:
        cluster.shutdown()
    assert main([*sweep, "--engine", "serial", "--out", str(tmp_path / "serial")]) == 0
    ray_rows, beside_rows, serial_rows = (
        json.loads((tmp_path / name / "summary.json").read_text())["rows"]
        for name in ("ray", "beside", "serial")
    )

    assert without_clock(ray_rows) == without_clock(serial_rows) == without_clock(beside_rows)
    assert (tmp_path / "ray" / "corridor" / "seed1" / "metrics.json").is_file()
    assert (tmp_path / "ray" / "learning_curves.png").is_file()  # IQM and bootstrap band


def kill_first_writer(run_dir: Path, killed: list) -> None:
    """Kill the process that holds ``run_dir``'s lock once its first checkpoint is written."""
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        lock, ckpt = run_dir / "run.lock", run_dir / "checkpoint" / "state.json"
        if ckpt.is_file() and lock.is_file() and lock.read_text().strip():
            os.kill(int(lock.read_text()), signal.SIGKILL)
            killed.append(True)
            return
        time.sleep(0.05)


def test_a_killed_trial_is_retried_and_resumes_its_run(tmp_path):
    out, killed = tmp_path / "study", []
    job = jobs(out, "c", seeds=(0,))
    watcher = threading.Thread(
        target=kill_first_writer, args=(out / "open_4goals" / "seed0", killed)
    )
    watcher.start()
    rows = run_trials("t", job, grid_trial, out, Engine(max_failures=2))
    watcher.join()
    assert killed and rows[0]["train"]["env_steps"] == 300 * 8
    serial = run_trials(
        "t", jobs(tmp_path / "s", "d", seeds=(0,)), grid_trial, tmp_path / "s", Engine("serial")
    )
    assert strip(rows[0]) == strip(serial[0])  # the resumed run ends where an unbroken one does


def test_a_resumed_study_runs_only_the_unfinished_trials(tmp_path):
    out, killed = tmp_path / "study", []
    engine = Engine(max_failures=0)
    _, study = open_study(out, engine, PLAN)
    watcher = threading.Thread(
        target=kill_first_writer, args=(out / "open_4goals" / "seed1", killed)
    )
    watcher.start()
    with pytest.raises(RuntimeError, match="failed after 0 retries"):
        run_trials("t", jobs(out, study), grid_trial, out, engine)
    watcher.join()
    done = out / "open_4goals" / "seed0" / "metrics.json"
    finished_at = done.stat().st_mtime_ns
    engine.resume = True
    assert open_study(out, engine, PLAN)[1] == study
    rows = run_trials("t", jobs(out, study), grid_trial, out, engine)
    assert done.stat().st_mtime_ns == finished_at  # the finished trial was not run again
    assert [r["seed"] for r in rows] == [0, 1]
    assert json.loads((out / "open_4goals" / "seed1" / "metrics.json").read_text())


def interrupt_once_checkpointed(out: Path, sent: list) -> None:
    """Ctrl+C to this process once a run under ``out`` has written its first checkpoint."""
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not any(out.glob("corridor/*/checkpoint/state.json")):
        time.sleep(0.05)
    os.kill(os.getpid(), signal.SIGINT)
    sent.append(True)


@pytest.mark.parametrize("study", ["ray", "serial", "search"])
def test_an_interrupted_study_says_how_to_resume_and_resumes(tmp_path, capsys, study):
    """Ctrl+C in a study: exit 130 and one line naming --resume (through Tune the study used
    to end with an internal error ``KeyError: 'row'``, and a search with the best of what had
    finished); the resumed study finishes every trial."""
    from experiments.cli import main

    config = tiny_grid_config(tmp_path)
    out, sent = tmp_path / "study", []
    config.write_text(config.read_text().replace("steps = 200", "steps = 1500"))
    space = tmp_path / "space.toml"
    space.write_text("beta = {uniform = [0.01, 0.1]}\n")
    seeds = ["--seeds", "2", "--adapt-steps", "0"]
    sweep = ["sweep", str(config)] + {
        "ray": seeds,
        "serial": [*seeds, "--engine", "serial"],
        "search": ["--search", "random", "--samples", "2", "--space", str(space)],
    }[study]
    watcher = threading.Thread(target=interrupt_once_checkpointed, args=(out, sent))
    # Python's own Ctrl+C, as a fresh `ihrl` process has it (an earlier Tune run in this
    # process leaves its handler behind)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        watcher.start()
        code = main([*sweep, "--out", str(out)])
        watcher.join()
    finally:
        signal.signal(signal.SIGINT, previous)
    assert sent and code == 130
    assert "--resume and the same --out" in capsys.readouterr().err
    assert main([*sweep, "--out", str(out), "--resume"]) == 0
    rows = json.loads((out / "summary.json").read_text())["rows"]
    if study == "search":  # ASHA may stop a sample early: it has no final row
        assert rows and (out / "best.toml").is_file()
    else:
        assert [r["seed"] for r in rows] == [0, 1]


def test_a_search_writes_a_best_config_that_trains(tmp_path):
    from experiments.cli import main

    config = tiny_grid_config(tmp_path)
    space = tmp_path / "space.toml"
    space.write_text("beta = {loguniform = [0.001, 0.1]}\nlam = {uniform = [0.0, 0.2]}\n")
    out = tmp_path / "search"
    argv = ["sweep", str(config), "--search", "random", "--samples", "3", "--space", str(space)]
    assert main([*argv, "--out", str(out)]) == 0
    best = out / "best.toml"
    text = best.read_text()
    assert "beta = " in text and "lam = " in text and "codes = 2" in text
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["best_overrides"]) == {"beta", "lam"} and summary["samples"] == 3
    run = tmp_path / "best-run"
    assert main(["train", "grid", "--config", str(best), "--no-progress", "--out", str(run)]) == 0


def test_a_ray_sweep_finds_a_config_and_maze_given_relative_to_the_working_directory(
    tmp_path, monkeypatch, capfd
):
    from experiments.cli import main

    (tmp_path / "mazes").mkdir()
    (tmp_path / "mazes" / "corridor.txt").write_text("#########\n#G..S..G#\n#########\n")
    (tmp_path / "corridor.toml").write_text(
        'maze = "mazes/corridor.txt"\ncodes = 2\nn_envs = 8\nsteps = 200\neval_every = 50\n'
        "solved_patience = 0\n"
    )
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("RAY_CHDIR_TO_TRIAL_DIR", raising=False)
    assert main(["sweep", "corridor.toml", "--seeds", "1", "--out", "study"]) == 0
    rows = json.loads((tmp_path / "study" / "summary.json").read_text())["rows"]
    assert rows[0]["summary"]["train_win_rate"] is not None
    # Tune's result grid warned of every trial's missing result.json (the copies the engine
    # switches off): a study's end printed one alarming line per trial
    assert "Failed to fetch metrics" not in capfd.readouterr().err


@pytest.mark.parametrize("keep", [True, False])
def test_a_neural_sweep_adapts_every_trial_with_the_protocol_it_was_given(
    monkeypatch, tmp_path, keep
):
    """``ihrl sweep --no-adapt-keep-assignment`` reaches each trial's held-out adaptation
    (the protocol of the results measured before the option)."""
    from experiments import generalize_neural, sweep, trials

    seen = []

    def adapted(run_dir, config, resume):
        assert resume  # a retried trial keeps the goals it has adapted to
        seen.append((config.adapt_steps, config.adapt_keep_assignment))
        return {"zero_shot_success": 0.25, "final_success": 0.75}

    monkeypatch.setattr(trials, "train_trial", lambda *args: (None, {}))
    monkeypatch.setattr(generalize_neural, "run", adapted)
    base, trial = sweep.trial_of("point_arena_4goals", 100, keep)
    row = trial({**base, "out": str(tmp_path), "study": "study", "method": "ihrl", "seed": 0})
    assert seen == [(100, keep)]
    assert row["summary"] == {"heldout_zero_shot": 0.25, "heldout_after_adapt": 0.75}


def test_a_trial_worker_does_not_import_the_statistics():
    """A worker imports the trial functions and what training needs; SciPy's ``stats`` (2 s
    of import, once per worker) is only the summaries' (the driver's)."""
    import subprocess
    import sys

    code = (
        "import sys, experiments.trials, experiments.train_grid, experiments.generalize_grid, "
        "experiments.artifacts, experiments.plots; print('scipy.stats' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_reproduce_starts_the_longest_trials_first_and_keeps_the_tables_order(
    tmp_path, monkeypatch
):
    from experiments import reproduce

    started = []

    def run_trials(study, jobs, trial, out, engine):
        started.extend((j["config"], j["seed"]) for j in jobs)
        return [{"config": j["config"], "seed": j["seed"]} for j in jobs]

    monkeypatch.setattr(reproduce, "run_trials", run_trials)
    monkeypatch.setattr(reproduce, "aggregates", lambda rows: rows)
    monkeypatch.setattr(reproduce, "markdown", lambda stats, seeds: "")
    monkeypatch.setattr(reproduce, "write_results", lambda *args: None)
    monkeypatch.setattr("experiments.plots.study_curves", lambda *args: None)
    rows = reproduce.run(tmp_path / "out", seeds=2)
    # four rooms (104 cells) before the open grid (81), each maze's 4-goal config first
    configs = ["four_rooms_4goals", "four_rooms_8goals", "open_4goals", "open_8goals"]
    assert started == [(c, s) for c in configs for s in (0, 1)]
    table = ["open_4goals", "four_rooms_4goals", "open_8goals", "four_rooms_8goals"]
    assert [(r["config"], r["seed"]) for r in rows] == [(c, s) for c in table for s in (0, 1)]


def test_first_seed_adds_the_seeds_a_longer_sweep_would_have_run(tmp_path, refused):
    """``--first-seed 1 --seeds 1`` runs seed 1 as ``--seeds 2`` does, so a finished study's
    seeds can be extended (or split over machines) and merged by ``ihrl compare``."""
    from experiments.cli import main

    config = tiny_grid_config(tmp_path)
    sweep = ["sweep", str(config), "--adapt-steps", "0", "--engine", "serial"]
    assert main([*sweep, "--seeds", "2", "--out", str(tmp_path / "both")]) == 0
    assert main([*sweep, "--seeds", "1", "--first-seed", "1", "--out", str(tmp_path / "more")]) == 0
    both, more = (
        json.loads((tmp_path / name / "summary.json").read_text())["rows"]
        for name in ("both", "more")
    )
    assert [r["seed"] for r in more] == [1] and (tmp_path / "more" / "corridor" / "seed1").is_dir()
    assert without_clock(more) == without_clock(both[1:])
    space = tmp_path / "space.toml"
    space.write_text("lr = {uniform = [0.1, 0.5]}\n")
    search = [*sweep, "--search", "random", "--space", str(space), "--first-seed", "2"]
    refused(search, "--search trains seed 0 only: drop --first-seed")


def test_a_study_in_out_is_continued_or_replaced_never_rebuilt_silently(tmp_path):
    from experiments.config import ConfigError

    out = tmp_path / "study"
    _, study = open_study(out, Engine(), PLAN)
    (out / "open_4goals").mkdir()
    (out / "open_4goals" / "metrics.json").write_text("{}")
    with pytest.raises(ConfigError, match="holds a study; continue it with --resume"):
        open_study(out, Engine(), PLAN)
    for other in (PLAN[:1], [*PLAN, {"config": "open_4goals", "seed": 2}]):
        with pytest.raises(ConfigError, match="holds a study of other trials or options"):
            open_study(out, Engine(resume=True), other)  # Ray would restore the old trials
    assert open_study(out, Engine(resume=True), PLAN)[1] == study
    assert (out / "open_4goals" / "metrics.json").is_file()  # resuming keeps the trials
    _, replaced = open_study(out, Engine(overwrite=True), PLAN[:1])
    assert replaced != study and sorted(p.name for p in out.iterdir()) == ["run.lock", STUDY]
    assert (out / "run.lock").read_text() == f"{os.getpid()}\n"  # held: a second driver fails
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    for engine in (Engine(), Engine(resume=True), Engine(overwrite=True)):
        with pytest.raises(ConfigError, match="holds files but no ihrl study"):
            open_study(mine, engine, PLAN)
    assert [p.name for p in mine.iterdir()] == ["notes.txt"]


def test_a_second_driver_of_a_study_is_refused_naming_the_holder(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "study"
    open_study(out, Engine(), PLAN)  # this process holds it
    code = (
        "from experiments.engine import Engine, open_study; "
        f"open_study({str(out)!r}, Engine(resume=True), {PLAN!r})"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode != 0
    assert f"is in use by pid {os.getpid()}" in done.stderr
