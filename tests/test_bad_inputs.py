"""The CLI against a table of bad inputs: every row exits with its code, one line on stderr
naming the field or file, no traceback, and leaves the directory it was given unchanged."""

import json
import os
from pathlib import Path

import pytest

from experiments.cli import main

CORRIDOR = "#######\n#G.S.G#\n#######\n"
GRID = ["train", "grid", "--maze", "{maze}", "--n-envs", "4", "--steps", "40", "--no-progress"]
ARENA = ["train", "point-arena", "--steps", "300", "--eval-every", "300", "--no-progress"]


@pytest.fixture(scope="module")
def files(tmp_path_factory, arena_run):
    """Inputs the rows refer to: mazes, configs, a finished grid run, broken checkpoints."""
    d = tmp_path_factory.mktemp("inputs")
    (d / "maze.txt").write_text(CORRIDOR)
    (d / "binary.txt").write_bytes(bytes(range(256)))
    (d / "ragged.txt").write_text("#####\n#S.G\n#####\n")
    (d / "walls.txt").write_text("###\n###\n")
    (d / "no-unseen.txt").write_text("####\n#SG#\n####\n")  # every free cell: start or goal
    (d / "bad.toml").write_text("codes = [\n")
    (d / "unknown.toml").write_text("no_such_key = 1\n")
    (d / "string.toml").write_text('codes = "four"\n')
    (d / "float.toml").write_text("codes = 2.5\n")
    (d / "bool.toml").write_text('record_training = "yes"\n')
    (d / "netarch.toml").write_text('net_arch = ["big"]\n')
    (d / "neural-range.toml").write_text('world = "point-arena"\nsteps = -5\n')
    (d / "neural-goal.toml").write_text(
        'base = "point_maze_plus_4goals"\ntrain_goals = [[0, 0], [1, 3]]\n'
    )
    (d / "arena-goal.toml").write_text('world = "point-arena"\ntrain_goals = [[5.0, 5.0]]\n')
    (d / "maze-dqn.toml").write_text('base = "point_maze_plus_4goals"\nalgo = "dqn"\n')
    (d / "space.toml").write_text("no_such_key = {uniform = [0, 1]}\n")
    run = d / "run"
    assert main([*[a.format(maze=d / "maze.txt") for a in GRID], "--out", str(run)]) == 0
    for name in ("empty", "random", "truncated"):
        broken = d / f"ckpt-{name}"
        os.system(f"cp -r {run} {broken}")
        tree = broken / "checkpoint" / "state.json"
        if name == "empty":
            tree.write_text("")
        elif name == "random":
            tree.write_bytes(os.urandom(300))
        else:
            tree.write_text(tree.read_text()[:200])
    for name, part, damage in (
        ("neural-empty", "state.json", b""),
        ("neural-arrays", "arrays.npz", b"PK\x03\x04 truncated"),
        ("neural-worker", "worker.zip", os.urandom(500)),
    ):
        os.system(f"cp -r {arena_run} {d / name}")
        (d / name / "checkpoint" / part).write_bytes(damage)
    os.system(f"cp -r {arena_run} {d / 'arena'}")
    trained = json.loads((d / "arena" / "config.json").read_text())
    stored = json.dumps({"trained_config": trained, "adapt": {"adapt_steps": 5}, "per_goal": []})
    for name, result in (
        ("gen-done", "generalization.json"),
        ("gen-partial", "generalization.partial.json"),
    ):
        (d / name).mkdir()
        (d / name / result).write_text(stored)
    (d / "gen-trained" / "train").mkdir(parents=True)
    (d / "gen-trained" / "train" / "manifest.json").write_text("{}")
    (d / "a-study").mkdir()
    (d / "a-study" / "study.json").write_text('{"study": "0"}')
    (d / "own-folder").mkdir()
    (d / "own-folder" / "notes.txt").write_text("mine")
    (d / "plainfile").write_text("x")
    return d


def listing(path: Path) -> dict:
    if not path.exists():
        return {}
    return {str(p.relative_to(path)): p.stat().st_mtime_ns for p in sorted(path.rglob("*"))}


ROWS = [
    # --- grid mazes and goals
    (GRID, ["--maze", "nowhere"], 2, "unknown maze"),
    (GRID, ["--maze", "{d}/binary.txt"], 2, "not text"),
    (GRID, ["--maze", "{d}/ragged.txt"], 2, "ragged"),
    (GRID, ["--maze", "{d}/walls.txt"], 2, "no free cell"),
    (GRID, ["--maze", "{d}/missing.txt"], 2, "unknown maze"),
    (GRID, ["--train-goals", "0,0"], 2, "inside a wall"),
    (GRID, ["--train-goals", "40,1"], 2, "outside"),
    (GRID, ["--train-goals", "1,1", "1,1"], 2, "listed twice"),
    (GRID, ["--train-goals", "1,3"], 2, "start cell"),
    (GRID, ["--train-goals", "a,b"], 2, "--train-goals"),
    # --- grid types and ranges
    (GRID, ["--codes", "0"], 2, "codes must be >= 1"),
    (GRID, ["--codes", "2.5"], 2, "--codes"),
    (GRID, ["--codes", "1000"], 2, "codes must be >= 1 and <= 256"),
    (GRID, ["--seed", "-1"], 2, "seed must be >= 0"),
    (GRID, ["--beta", "nan"], 2, "beta"),
    (GRID, ["--beta", "-1"], 2, "beta must be >= 0"),
    (GRID, ["--worker-lr", "inf"], 2, "worker_lr"),
    (GRID, ["--worker-lr", "0"], 2, "worker_lr must be > 0"),
    (GRID, ["--gamma", "1.5"], 2, "gamma must be >= 0.0 and <= 1.0"),
    (GRID, ["--beta-horizon", "-1"], 2, "beta_horizon must be >= 0"),
    (GRID, ["--eps-start", "-1"], 2, "eps_start must be >= 0"),
    (GRID, ["--posterior-batch", "0"], 2, "posterior_batch must be >= 1"),
    (GRID, ["--n-envs", "100000000"], 2, "n_envs must be >= 1 and <= 65536"),
    (GRID, ["--window", "0"], 2, "window must be >= 1"),
    (GRID, ["--code-mode", "sometimes"], 2, "--code-mode: invalid choice"),
    (GRID, ["--eval-every", "0"], 2, "eval_every must be >= 1"),
    (GRID, ["--steps", "-5"], 2, "steps must be >= 0"),
    (GRID, ["--solved-patience", "-1"], 2, "solved_patience must be >= 0"),
    (GRID, ["--max-episode-steps", "-1"], 2, "max_episode_steps must be >= 0"),
    (GRID, ["--lam", "1e9"], 2, "lam must be >= 0.0 and <= 100.0"),
    (GRID, ["--no-such-flag"], 2, "unrecognized arguments"),
    # --- configs
    (GRID, ["--config", "no_such_config"], 2, "unknown config"),
    (GRID, ["--config", "{d}/bad.toml"], 2, "not valid TOML"),
    (GRID, ["--config", "{d}/unknown.toml"], 2, "unknown config key 'no_such_key'"),
    (GRID, ["--config", "{d}/string.toml"], 2, "codes"),
    (GRID, ["--config", "{d}/float.toml"], 2, "codes"),
    (GRID, ["--config", "{d}/bool.toml"], 2, "record_training"),
    (GRID, ["--snippet-ahead", "--code-mode", "reselect"], 2, "use code_mode fixed"),
    (ARENA, ["--snippet-ahead", "--code-mode", "reselect"], 2, "use code_mode fixed"),
    # --- outputs
    (GRID, ["--out", "{d}/own-folder"], 2, "not empty"),
    (GRID, ["--out", "{d}/own-folder", "--overwrite"], 2, "no ihrl run"),
    (GRID, ["--out", "{d}/run"], 2, "not empty"),
    (GRID, ["--out", "{d}/plainfile"], 2, "is a file"),
    # --- resume
    (["train", "grid", "--no-progress"], ["--resume", "{d}/own-folder"], 2, "not an ihrl run"),
    (["train", "grid", "--no-progress"], ["--resume", "{d}/nowhere"], 2, "not a run directory"),
    (["train", "grid", "--no-progress"], ["--resume", "{d}/run", "--codes", "3"], 2, "--codes"),
    (["train", "grid", "--no-progress"], ["--resume", "{d}/run", "--seed", "9"], 2, "--seed"),
    (["train", "grid", "--no-progress"], ["--resume", "{d}/run", "--steps", "10"], 2, "below"),
    (["train", "grid", "--no-progress"], ["--resume", "{d}/ckpt-empty"], 2, "state.json"),
    (["train", "grid", "--no-progress"], ["--resume", "{d}/ckpt-random"], 2, "state.json"),
    (["train", "grid", "--no-progress"], ["--resume", "{d}/ckpt-truncated"], 2, "state.json"),
    (["train", "point-arena", "--no-progress"], ["--resume", "{d}/run"], 2, "grid run"),
    (["train", "point-arena", "--no-progress"], ["--resume", "{d}/neural-empty"], 2, "state.json"),
    (["train", "point-arena", "--no-progress"], ["--resume", "{d}/neural-arrays"], 2, "damaged"),
    (["train", "point-arena", "--no-progress"], ["--resume", "{d}/neural-worker"], 2, "worker.zip"),
    (["record"], ["{d}/neural-worker"], 2, "worker.zip"),
    # --- neural configs
    (ARENA, ["--learning-rate", "1e8"], 2, "learning_rate must be > 0.0 and <= 1.0"),
    (ARENA, ["--learning-rate", "nan"], 2, "learning_rate"),
    (ARENA, ["--algo", "dqn"], 2, "does not fit"),
    (ARENA, ["--algo", "ppo"], 2, "--algo: invalid choice"),
    (ARENA, ["--train-goals", "0.1,0.1", "0.1,0.1"], 2, "goal [0.1, 0.1] is listed twice"),
    (ARENA, ["--batch-size", "0"], 2, "batch_size must be >= 1"),
    (ARENA, ["--action-penalty", "-1"], 2, "action_penalty must be >= 0"),
    (ARENA, ["--config", "{d}/netarch.toml"], 2, "net_arch"),
    (ARENA, ["--buffer-size", "100000000"], 2, "buffer_size must be >= 1 and <="),
    (["train", "point-arena", "--steps", "40"], ["--eval-every", "7"], 2, "eval_every"),
    (ARENA, ["--her-goals", "0"], 2, "her_goals must be >= 1"),
    (["train", "point-maze"], ["--train-goals", "0,0"], 2, "inside a wall"),
    (["train", "point-maze"], ["--maze", "nowhere"], 2, "unknown maze"),
    # --- the other commands
    (["record"], ["{d}/own-folder"], 2, "not an ihrl run"),
    (["record"], ["{d}/run", "--out", "{d}/own-folder"], 2, "ending in .rrd"),
    (["record"], ["{d}/run", "--out", "{d}/x.png"], 2, "ending in .rrd"),
    (["record"], ["{d}/run", "--episodes", "0"], 2, "--episodes must be >= 1"),
    (["record"], ["{d}/ckpt-random"], 2, "state.json"),
    (["generalize", "grid"], ["--run", "{d}/own-folder"], 2, "not an ihrl run"),
    (["generalize", "grid"], ["--run", "{d}/run", "--budget", "0"], 2, "budget must be >= 1"),
    (["generalize", "grid"], ["--run", "{d}/run", "--methods", "magic"], 2, "methods"),
    (["generalize", "grid"], ["--run", "{d}/run", "--seed", "3"], 2, "--seed is a training"),
    (["generalize", "grid"], ["--run", "{d}/run", "--config", "open_8goals"], 2, "--config is"),
    (
        ["generalize", "grid"],
        ["--run", "{d}/run", "--adapt-shared-counts", "--adapt-count-bonus", "0"],
        2,
        "shapes the count bonus",
    ),
    (["generalize", "point-arena"], ["--run", "{d}/run"], 2, "grid run"),
    (["generalize", "grid"], ["--maze", "{d}/no-unseen.txt", "--out", "{d}/g"], 2, "no unseen"),
    (["generalize", "grid"], ["--run", "{d}/run", "--out", "{d}/gen-done"], 2, "holds a result"),
    (
        ["generalize", "grid", "--maze", "{maze}", "--codes", "2", "--no-progress"],
        ["--out", "{d}/gen-trained"],
        2,
        "holds a trained run; adapt it with --run",
    ),
    (["generalize", "point-arena"], ["--run", "{d}/arena", "--out", "{d}/gen-done"], 2, "result"),
    (
        ["generalize", "point-arena", "--run", "{d}/arena"],
        ["--out", "{d}/gen-partial"],
        2,
        "interrupted adaptation; continue it with --resume",
    ),
    (
        ["generalize", "point-arena", "--run", "{d}/arena"],
        ["--out", "{d}/gen-partial", "--resume"],
        2,
        "other options (adapt_eval_every, adapt_keep_assignment",
    ),
    (["sweep"], ["no_such_config"], 2, "unknown config"),
    (["sweep"], ["point_arena_4goals", "--methods", "magic"], 2, "invalid choice"),
    # a sweep checks every trial's config before it writes or starts a worker
    (["sweep", "--out", "{d}/sweep"], ["{d}/unknown.toml"], 2, "unknown config key 'no_such_key'"),
    (["sweep", "--out", "{d}/sweep"], ["{d}/neural-range.toml"], 2, "steps must be >= 1"),
    (["sweep", "--out", "{d}/sweep"], ["{d}/neural-goal.toml"], 2, "(0, 0) is inside a wall"),
    (["sweep", "--out", "{d}/sweep"], ["{d}/arena-goal.toml"], 2, "outside the arena"),
    (["sweep", "--out", "{d}/sweep"], ["{d}/maze-dqn.toml"], 2, "'dqn' does not fit"),
    (
        ["sweep", "--out", "{d}/sweep"],
        ["open_4goals", "--seeds", "2", "--first-seed", "2147483647"],
        2,
        "seed must be >= 0 and <= 2147483647, got 2147483648",
    ),
    # a study's --out: never a folder of other files, never a study rebuilt silently
    (["sweep", "open_4goals", "--out"], ["{d}/own-folder"], 2, "holds files but no ihrl study"),
    (["sweep", "open_4goals", "--out"], ["{d}/run", "--overwrite"], 2, "no ihrl study"),
    (["sweep", "open_4goals", "--out"], ["{d}/a-study"], 2, "holds a study; continue it with"),
    (["reproduce", "--out"], ["{d}/own-folder", "--resume"], 2, "no ihrl study"),
    (["reproduce", "--out"], ["{d}/a-study"], 2, "replace it with --overwrite"),
    (["reproduce", "--out"], ["{d}/a-study", "--resume", "--overwrite"], 2, "not allowed with"),
    (
        ["sweep", "--out", "{d}/sweep", "--search", "random", "--space", "{d}/space.toml"],
        ["open_4goals"],
        2,
        "search space key 'no_such_key' is not a config key",
    ),
    (["reproduce"], ["--mazes", "nowhere"], 2, "unknown maze"),
    (["reproduce"], ["--mazes", "nine_rooms"], 2, "shipped 4- and 8-goal configs"),
    (["mazes"], ["nowhere"], 2, "unknown maze"),
    (["bench"], ["moon"], 2, "invalid choice"),
]


@pytest.mark.parametrize("base, extra, code, words", ROWS)
def test_bad_input_is_one_line_with_its_exit_code_and_writes_nothing(
    files, tmp_path, capsys, base, extra, code, words
):
    out = tmp_path / "out"
    argv = [a.format(maze=files / "maze.txt", d=files) for a in [*base, *extra]]
    if "train" in argv and "--out" not in argv and "--resume" not in argv:
        argv += ["--out", str(out)]
    before = listing(files), listing(tmp_path)
    assert main(argv) == code
    err = capsys.readouterr().err.strip()
    assert words in err, err
    assert "\n" not in err and "Traceback" not in err
    assert (listing(files), listing(tmp_path)) == before


def test_the_table_covers_every_command():
    assert len(ROWS) >= 60
    commands = {row[0][0] for row in ROWS}
    assert commands >= {"train", "record", "generalize", "sweep", "reproduce", "mazes", "bench"}


def test_a_second_writer_of_a_run_is_refused_naming_the_holder(files, tmp_path, capsys):
    from experiments.rundir import lock_run

    run = tmp_path / "held"
    os.system(f"cp -r {files / 'run'} {run}")
    lock_run(run)  # this process holds it; another process must be refused
    import subprocess
    import sys

    code = (
        "import sys; from experiments.cli import main; "
        f"sys.exit(main(['train', 'grid', '--no-progress', '--resume', {str(run)!r}]))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 2
    assert f"in use by pid {os.getpid()}" in done.stderr
