import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from agents.rewards import RewardTerms, planner_reward, posterior_reward
from experiments.cli import main
from experiments.train_grid import GridConfig, GridTraining, resume, run, start

ROOT = Path(__file__).resolve().parents[1]
CORRIDOR = "#########\n#G..S..G#\n#########"


def tiny_config(**kw) -> GridConfig:
    base = dict(maze=CORRIDOR, codes=2, n_envs=16, steps=1000, eval_every=100, seed=3)
    base.update(kw)
    return GridConfig(**base)


def test_reward_composition_sums_exactly_the_logged_terms():
    rng = np.random.default_rng(0)
    env, post, plan = rng.random(50), rng.normal(size=50), -(rng.random(50) < 0.2).astype(float)
    terms = RewardTerms(env, post, plan.astype(float), beta=0.3, lam=0.7)
    assert np.array_equal(terms.total, env + 0.3 * post + 0.7 * plan)
    assert np.array_equal(terms.master, env + 0.7 * plan)


def test_posterior_reward_never_pays_and_is_zero_when_the_code_is_recognised():
    k = 4
    prior = np.log(np.full(3, 1 / k))
    assert posterior_reward(prior, prior, k) == pytest.approx(np.zeros(3))
    # sure of the right code: 0 (no pay for staying); sure of another: -log K at the most
    assert posterior_reward(np.array([0.0, -50.0]), prior[:2], k).tolist() == [0.0, -np.log(k)]
    rng = np.random.default_rng(0)
    log_q = np.log(rng.dirichlet(np.ones(k), size=200))
    assert (
        posterior_reward(log_q[:, 0], np.log(rng.dirichlet(np.ones(k), 200)[:, 0]), k) <= 0
    ).all()


def test_planner_reward_zero_for_one_code_negative_with_switches():
    first = np.array([True, False, False, False])
    codes = np.array([2, 2, 2, 2])
    assert planner_reward(np.roll(codes, 1), codes, first).sum() == 0.0
    switching = np.array([1, 1, 3, 1])
    assert planner_reward(np.array([0, 1, 1, 3]), switching, first).tolist() == [0, 0, -1, -1]


def test_two_goals_two_codes_are_recovered_and_separated(tmp_path):
    training = start(tiny_config(), tmp_path)
    summary = run(training, tmp_path, progress=False)
    assert summary["train_win_rate"] == 1.0
    assert summary["median_path_ratio"] == 1.0
    table = np.array(summary["code_goal_contingency"])
    assert table.argmax(axis=1).tolist() in ([0, 1], [1, 0])  # one distinct code per goal
    assert summary["posterior_accuracy"] >= 0.9
    assert summary["mutual_information_nats"] >= 0.5 * np.log(2)


def _strip_clock(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k != "wall_clock_s"}


def test_same_seed_same_metrics_and_resume_matches(tmp_path):
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    full = run(start(tiny_config(steps=300), a), a, progress=False)
    again = run(start(tiny_config(steps=300), b), b, progress=False)
    assert _strip_clock(full) == _strip_clock(again)
    assert run(start(tiny_config(steps=300), c), c, progress=False, stop_at=100) is None
    resumed = run(resume(c), c, progress=False)
    assert _strip_clock(resumed) == _strip_clock(full)
    rows = [json.loads(line) for line in (c / "metrics.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in rows] == [100, 200, 300]


def test_run_directory_is_complete(tmp_path):
    out = tmp_path / "run"
    code = main(
        [
            "train",
            "grid",
            "--maze",
            "u_maze",
            "--codes",
            "2",
            "--steps",
            "200",
            "--eval-every",
            "100",
            "--n-envs",
            "8",
            "--out",
            str(out),
            "--no-progress",
        ]
    )
    assert code == 0
    for name in (
        "config.json",
        "metrics.jsonl",
        "metrics.json",
        "manifest.json",
        "checkpoint/state.json",
        "checkpoint/arrays.npz",
        "figures/learning_curves.png",
        "figures/code_usage.png",
        "figures/trajectories.png",
    ):
        assert (out / name).is_file(), name
    metrics = json.loads((out / "metrics.json").read_text())
    for key in (
        "train_win_rate",
        "median_path_ratio",
        "single_code_share",
        "posterior_accuracy",
        "mutual_information_nats",
        "mutual_information_max_nats",
    ):
        assert key in metrics


def test_discount_and_posterior_weight_follow_the_longest_shortest_path(tmp_path):
    """gamma max(0.95, 1 - 1/D), beta scaled by 20 / D beyond 20 moves (BFS lengths): a
    20-move maze keeps both, a 50-move corridor gets 0.98 and 0.4 beta; resolving is a fixed
    point and the run directory records the values used."""
    from envs.maze import load_maze

    four_rooms = load_maze("four_rooms")
    assert int(four_rooms.distances.max()) == 20
    kept = GridConfig(maze="four_rooms", beta=0.15).for_maze(four_rooms)
    assert (kept.gamma, kept.beta) == (0.95, 0.15)
    line = "#" + "." * 50 + "S" + "#"  # the farthest cell is 50 moves from the other end
    maze = "\n".join(["#" * 53, line, "#" * 53])
    resolved = GridConfig(maze=maze).for_maze(load_maze(maze))
    assert (resolved.gamma, resolved.beta) == pytest.approx((0.98, 0.004))
    assert resolved.for_maze(load_maze(maze)) == resolved
    explicit = GridConfig(maze=maze, gamma=0.9, beta_horizon=0).for_maze(load_maze(maze))
    assert (explicit.gamma, explicit.beta) == (0.9, 0.01)
    start(tiny_config(maze=maze, codes=1, train_goals=[[1, 1]]), tmp_path / "run")
    recorded = json.loads((tmp_path / "run" / "config.json").read_text())
    assert (recorded["gamma"], recorded["beta"], recorded["beta_horizon"]) == (
        0.98,
        pytest.approx(0.004),
        0,
    )


def test_step_cap_grows_with_the_cells_and_with_every_goal_s_longest_path():
    """100 vector steps per free cell (four rooms: 104 cells), unless a few cells make long
    paths: a 50-move corridor's 51 cells with 8 goals get 25 x 50 x 8; an explicit ``steps``
    wins."""
    from envs.maze import load_maze

    assert GridConfig(maze="four_rooms").step_cap(load_maze("four_rooms")) == 10_400
    line = "#" + "." * 50 + "S" + "#"
    corridor = load_maze("\n".join(["#" * 53, line, "#" * 53]))
    assert corridor.longest_path == 50 and corridor.n_states == 51
    assert GridConfig().step_cap(corridor.with_goals([(1, 1)])) == 5_100
    eight = corridor.with_goals([(1, c) for c in range(1, 50, 6)][:8])
    assert len(eight.goals) == 8 and GridConfig().step_cap(eight) == 10_000
    assert GridConfig(steps=7).step_cap(eight) == 7


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--train-goals", "0,0"], "inside a wall"),
        (["--train-goals", "40,1"], "outside maze"),
        (["--maze", "nowhere"], "unknown maze"),
        (["--codes", "0"], "codes must be >= 1"),
        (["--code-mode", "sometimes"], "--code-mode: invalid choice"),
        (["--config", "no_such_config"], "unknown config"),
    ],
)
def test_bad_training_input_exits_2_and_writes_nothing(tmp_path, refused, argv, words):
    out = tmp_path / "never"
    refused(["train", "grid", "--out", str(out), "--no-progress", *argv], words, out)


def test_unknown_config_key_in_file(tmp_path, refused):
    cfg = tmp_path / "bad.toml"
    cfg.write_text('maze = "open"\nlearning_rate = 0.1\n')
    out = tmp_path / "x"
    argv = ["train", "grid", "--config", str(cfg), "--out", str(out)]
    refused(argv, "unknown config key 'learning_rate'", out)


def test_a_config_based_on_another_says_only_what_it_changes(tmp_path):
    from experiments.config import build_config, config_path, load_toml
    from experiments.settings import NeuralConfig

    shipped = build_config(NeuralConfig, config_path("point_maze_plus_4goals"), None)
    variant = tmp_path / "sub" / "mine.toml"
    variant.parent.mkdir()
    variant.write_text(
        'base = "point_maze_plus_4goals"\n'
        "worker_goal = false\nhindsight_keeps_code = 0\ncodes = 2\n"
    )
    again = tmp_path / "again.toml"  # a base given as a file, relative to the including one
    again.write_text('base = "sub/mine.toml"\nseed = 7\n')
    config = build_config(NeuralConfig, again, None)
    got = (config.worker_goal, config.hindsight_keeps_code, config.codes, config.seed)
    assert got == (False, 0, 2, 7)
    changed = {"worker_goal", "hindsight_keeps_code", "codes", "seed"}
    for f in dataclasses.fields(NeuralConfig):
        if f.name not in changed:
            assert getattr(config, f.name) == getattr(shipped, f.name), f.name
    assert "base" not in load_toml(again)


def test_a_config_s_training_goals_stay_with_its_maze(tmp_path):
    """The U-maze default config names four of its cells as goals; another maze, from the
    command line or a variant, takes its own G cells unless it names goals too."""
    from argparse import Namespace

    from experiments.config import build_config, config_path
    from experiments.settings import NeuralConfig

    u_maze = config_path("point_maze_4goals")
    default = build_config(NeuralConfig, u_maze, None).train_goals
    assert default == [[1, 3], [2, 3], [3, 3], [3, 1]]
    other = tmp_path / "mine.txt"
    other.write_text("#######\n#G...G#\n#..S..#\n#G...G#\n#######\n")

    def goals(path, **flags):
        return build_config(NeuralConfig, path, Namespace(**flags)).train_goals

    assert goals(u_maze, maze=str(other)) == []  # the world then takes mine.txt's G cells
    assert goals(u_maze, maze=str(other), train_goals=[[1, 1]]) == [[1, 1]]
    assert goals(u_maze, maze="u_maze") == default  # the same maze keeps them
    assert goals(u_maze, codes=2) == default
    variant = tmp_path / "variant.toml"
    variant.write_text(f'base = "point_maze_4goals"\nmaze = "{other}"\n')
    assert goals(variant) == []
    variant.write_text(f'base = "point_maze_4goals"\nmaze = "{other}"\ntrain_goals = [[3, 5]]\n')
    assert goals(variant) == [[3, 5]]
    variant.write_text('base = "point_maze_4goals"\nmaze = "u_maze"\ncodes = 2\n')
    assert goals(variant) == default
    middle = tmp_path / "middle.toml"  # a base that changes only the goals keeps its own
    middle.write_text('base = "point_maze_4goals"\ntrain_goals = [[3, 3]]\n')
    variant.write_text(f'base = "{middle}"\nmaze = "u_maze"\n')
    assert goals(variant) == [[3, 3]]
    variant.write_text(f'base = "{middle}"\nmaze = "{other}"\n')
    assert goals(variant) == []


def shipped_configs() -> list:
    """The shipped configs and the study variants whose summaries are committed under
    docs/results/ (their commands must keep running as the code changes)."""
    from experiments.config import CONFIG_DIR

    return sorted(CONFIG_DIR.glob("*.toml")) + sorted((ROOT / "docs" / "results").glob("*.toml"))


@pytest.mark.parametrize("path", shipped_configs(), ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_every_shipped_config_builds(path, monkeypatch):
    """Each shipped config, merged with its base, passes every field's check and its class's
    cross-field validation (a neural config names its world, a grid one does not); a study
    variant's maze path is relative to the repository root, where its command runs."""
    from experiments.config import build_config, load_toml
    from experiments.settings import NeuralConfig

    monkeypatch.chdir(ROOT)
    neural = "world" in load_toml(path)
    config = build_config(NeuralConfig if neural else GridConfig, path, None)
    assert config.codes >= 1


@pytest.mark.parametrize(
    "text, words",
    [
        ('base = "nowhere_4goals"\n', "base 'nowhere_4goals' is not a shipped config"),
        ('base = "loop.toml"\n', "config bases form a cycle"),
        ("base = 3\n", "base must be a config name or file"),
    ],
)
def test_a_bad_config_base_is_one_line_and_exit_2(tmp_path, refused, text, words):
    cfg = tmp_path / "loop.toml"
    cfg.write_text(text)
    out = tmp_path / "never"
    refused(["train", "grid", "--config", str(cfg), "--out", str(out)], words, out)


def test_greedy_training_is_deterministic_given_state():
    training = GridTraining(tiny_config(steps=50))
    for _ in range(50):
        training.train_iteration()
    first = [(e.states, e.codes) for e in training.greedy()]
    second = [(e.states, e.codes) for e in training.greedy()]
    assert first == second


def test_reselect_mode_learns_and_logs_the_planner_term(tmp_path):
    """Explored switches are charged lambda; the learned master keeps one code per episode."""
    config = tiny_config(code_mode="reselect", reselect_every=2, master_eps=0.2)
    summary = run(start(config, tmp_path), tmp_path, progress=False)
    assert summary["train_win_rate"] == 1.0
    assert summary["single_code_share"] == 1.0
    rows = [json.loads(line) for line in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert min(r["train_return_planner"] for r in rows) < 0.0  # switches were charged
    assert all(r["train_return_planner"] <= 0.0 for r in rows)


def test_a_larger_posterior_weight_no_longer_costs_the_goals(tmp_path):
    """beta = 0.05 made the old, positive bonus pay for staying alive (win rate < 1)."""
    from experiments.config import build_config, config_path

    config = build_config(GridConfig, config_path("open_4goals"), None)
    config.beta = 0.05
    summary = run(start(config, tmp_path), tmp_path, progress=False)
    assert summary["train_win_rate"] == 1.0


def test_slow_saves_are_paced_yet_a_stop_and_the_end_checkpoint_and_resume_is_exact(
    tmp_path, monkeypatch
):
    """A save that costs more than the training between evaluations (a large maze's master
    table) is skipped until it is due, but never at a stop or at the end, and resume still
    gives the uninterrupted run's numbers."""
    from experiments import checkpoint, train_grid

    class SlowSaves(checkpoint.Pacer):  # each save looks like 1000 s; training takes none
        def __init__(self):
            self.now = 0.0
            super().__init__(clock=lambda: self.now)

        def save(self, write):
            super().save(lambda: (write(), setattr(self, "now", self.now + 1000.0)))

    saved_at, real_save = [], checkpoint.save

    def counted_save(run_dir, kind, state):  # the evaluations each checkpoint holds
        saved_at.append(len(state["history"]))
        real_save(run_dir, kind, state)

    monkeypatch.setattr(train_grid.checkpoint, "Pacer", SlowSaves)
    monkeypatch.setattr(train_grid.checkpoint, "save", counted_save)
    a, c = tmp_path / "a", tmp_path / "c"
    full = run(start(tiny_config(steps=500, solved_patience=0), a), a, progress=False)
    assert saved_at == [1, 5]  # the first evaluation and the end, none of the three between
    saved_at.clear()
    config = tiny_config(steps=500, solved_patience=0)
    assert run(start(config, c), c, progress=False, stop_at=300) is None
    assert saved_at == [1, 3]  # the first evaluation and the stop
    resumed = run(resume(c), c, progress=False)
    assert saved_at == [1, 3, 4, 5]  # a call saves at its first evaluation, as a start does
    assert _strip_clock(resumed) == _strip_clock(full)
