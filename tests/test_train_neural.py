"""Smoke runs of the neural training scripts: run directory, resume, save -> load, bad input."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch

from agents.sb3 import find_wrapper
from envs.goal_env import GoalCurriculum
from experiments import train_neural
from experiments.cli import main
from experiments.config import ConfigError, from_dict

TINY = [
    "--steps",
    "1000",
    "--eval-every",
    "500",
    "--learning-starts",
    "200",
    "--net-arch",
    "32",
    "32",
    "--batch-size",
    "64",
    "--max-episode-steps",
    "60",
    "--no-progress",
]
WORLD_ARGS = {
    "point-maze": ["--train-goals", "1,3", "3,1", "--codes", "2"],
    "point-arena": ["--codes", "2"],
    "grid-neural": ["--codes", "2", "--maze", "u_maze", "--train-goals", "1,3", "3,1"],
}


@pytest.mark.parametrize("world", list(WORLD_ARGS))
def test_smoke_run_writes_a_complete_run_directory(tmp_path, world):
    out = tmp_path / world
    assert main(["train", world, *TINY, *WORLD_ARGS[world], "--out", str(out)]) == 0
    for name in ("config.json", "metrics.jsonl", "metrics.json"):
        assert (out / name).is_file(), name
    for name in ("worker.zip", "arrays.npz", "state.json"):
        assert (out / "checkpoint" / name).is_file(), name
    for name in ("learning_curves.png", "code_usage.png", "trajectories.png"):
        assert (out / "figures" / name).stat().st_size > 0, name
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r["env_steps"] for r in rows] == [500, 1000]
    summary = json.loads((out / "metrics.json").read_text())
    n_goals = 4 if world == "point-arena" else 2  # the arena's default: 4 ring goals train
    assert summary["env_steps"] == 1000 and len(summary["per_goal"]) == n_goals
    assert summary["mutual_information_max_nats"] == pytest.approx(np.log(2))
    if summary["method"] == "ihrl":  # H(c) of the evaluated steps bounds the MI estimate
        table = np.array(summary["code_goal_contingency"]).sum(axis=0)
        p = table[table > 0] / table.sum()
        assert summary["code_entropy_nats"] == pytest.approx(-(p * np.log(p)).sum())
        assert summary["mutual_information_nats"] <= summary["code_entropy_nats"] + 1e-9
    for key, name in (("train_success", "train"), ("win_rate", "eval")):
        first = next((r["env_steps"] for r in rows if r[key] >= 0.9), None)
        assert summary[f"steps_to_{name}_success_0_9"] == first
    for r in rows:  # each goal's share of the pooled greedy success, every goal as often
        assert len(r["win_rate_per_goal"]) == n_goals
        assert np.mean(r["win_rate_per_goal"]) == pytest.approx(r["win_rate"])


def test_win_rate_per_goal_reads_the_goal_major_evaluation_in_training_goal_order():
    from agents.episode import Episode
    from experiments.evaluate_neural import win_rate_per_goal

    outcomes = [True, True, False, False, False, False, True, False, True]  # 3 goals x 3
    episodes = [Episode(goal=i // 3, success=ok, length=1) for i, ok in enumerate(outcomes)]
    assert win_rate_per_goal(episodes, 3) == pytest.approx([2 / 3, 0.0, 2 / 3])


def tiny_config(**overrides) -> train_neural.NeuralConfig:
    values = {
        "world": "point-arena",
        "codes": 2,
        "steps": 1000,
        "eval_every": 500,
        "learning_starts": 200,
        "net_arch": [32, 32],
        "batch_size": 64,
        "max_episode_steps": 60,
        "eval_episodes": 3,  # start noise stays on; 10 (the default) doubles a tiny run
    }
    return from_dict(train_neural.NeuralConfig, {**values, **overrides})


def rows_without_clock(run_dir) -> list[dict]:
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    return [{k: v for k, v in r.items() if k != "wall_clock_s"} for r in rows]


@pytest.mark.parametrize(
    "world",
    [
        {"world": "point-arena"},
        {"world": "point-maze", "train_goals": [[1, 3], [3, 1]]},
        {"world": "point-maze", "train_goals": [[1, 3], [3, 1]], "method": "flat_her"},
        {"world": "point-maze", "train_goals": [[1, 3], [3, 1]], "code_mode": "reselect"},
        # the kept-code share of hindsight draws from the buffer's RNG too
        {
            "world": "point-maze",
            "train_goals": [[1, 3], [3, 1]],
            "worker_goal": True,
            "hindsight_keeps_code": 0.5,
        },
        # DQN: its epsilon-greedy actions come from the action space's RNG
        {"world": "grid", "maze": "u_maze", "train_goals": [[1, 2], [3, 1]]},
        # one goal next to the start, one never reached: unequal weights when it stops
        {
            "world": "grid",
            "maze": "u_maze",
            "train_goals": [[1, 2], [3, 1]],
            "goal_curriculum": True,
        },
        {
            "world": "point-arena",
            "standardize_inputs": True,
            "worker_goal": True,
            "goal_dropout": 0.5,
        },
    ],
    ids=[
        "arena",
        "maze",
        "maze-flat",
        "maze-reselect",
        "maze-goal-keep-code",
        "grid-dqn",
        "grid-goal-curriculum",
        "arena-standardized-goal-dropout",
    ],
)
def test_interrupted_run_resumes_to_the_uninterrupted_numbers(tmp_path, world):
    """Stopped mid-episode at step 500 and resumed, every metrics row (start noise on, the
    master's sampling, SAC's, HER's) equals the uninterrupted run's, and so does the end."""
    config = {**world, "eval_every": 250, "max_episode_steps": 70}
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    uninterrupted = train_neural.start(tiny_config(**config), whole)
    done = train_neural.run(uninterrupted, whole, False)
    training = train_neural.start(tiny_config(**config), cut)
    assert train_neural.run(training, cut, progress=False, stop_at=500) is None
    if training.config.goal_curriculum:  # the draw's weights are part of what is restored
        weights = find_wrapper(training.vec_env.envs[0], GoalCurriculum).weights()
        assert weights.max() > weights.min()
    resumed = train_neural.resume(cut)
    assert resumed.env_steps == 500 and len(resumed.history) == 2
    again = train_neural.run(resumed, cut, progress=False)
    assert rows_without_clock(cut) == rows_without_clock(whole)
    drop = ("wall_clock_s",)
    assert {k: v for k, v in again.items() if k not in drop} == {
        k: v for k, v in done.items() if k not in drop
    }
    # the rows of a tiny run are coarse; the learned weights and the stored data are not
    for a, b in zip(
        uninterrupted.model.policy.parameters(), resumed.model.policy.parameters(), strict=True
    ):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    ours, theirs = uninterrupted.model.replay_buffer, resumed.model.replay_buffer
    assert ours.pos == theirs.pos
    np.testing.assert_array_equal(ours.actions[: ours.pos], theirs.actions[: theirs.pos])


def test_save_then_load_gives_identical_actions_and_codes(tmp_path):
    training = train_neural.start(tiny_config(), tmp_path)
    train_neural.run(training, tmp_path, progress=False)
    loaded = train_neural.load_run(tmp_path)
    rng = np.random.default_rng(0)
    obs = {
        "observation": rng.uniform(-0.3, 0.3, size=(16, 4)),
        "code": rng.integers(2, size=16),
    }
    a, _ = training.model.predict(obs, deterministic=True)
    b, _ = loaded.model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(a, b)
    x = torch.randn(8, training.hierarchy.master.net[0].in_features)
    torch.testing.assert_close(training.hierarchy.master(x), loaded.hierarchy.master(x))
    snippets = rng.normal(size=(8, 1, training.hierarchy.token_size))
    np.testing.assert_array_equal(
        training.hierarchy.posterior.log_probs(snippets),
        loaded.hierarchy.posterior.log_probs(snippets),
    )
    assert [ep.codes for ep in training.greedy()] == [ep.codes for ep in loaded.greedy()]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["point-arena", "--train-goals", "0.5,0"], "outside the arena"),
        (["point-maze", "--train-goals", "2,1"], "wall"),
        (["point-maze", "--algo", "ppo"], "invalid choice: 'ppo'"),
        (["point-maze", "--algo", "dqn"], "does not fit"),
        (["point-arena", "--codes", "0"], "codes must be >= 1"),
        (["point-arena", "--posterior-arch", "lstm"], "--posterior-arch"),
        (["point-arena", "--steps", "1500"], "multiple of eval_every (6000): use --steps 6000"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, refused, argv, message):
    out = tmp_path / "run"
    refused(["train", *argv, "--out", str(out), "--no-progress"], message, out)


def test_resume_of_a_directory_that_is_not_a_run_fails_cleanly(tmp_path, refused):
    refused(["train", "point-maze", "--resume", str(tmp_path)], "not an ihrl run directory")


def test_heldout_adaptation_writes_a_curve_per_heldout_goal(arena_run, tmp_path):
    out = tmp_path / "gen"
    argv = ["generalize", "point-arena", "--run", str(arena_run), "--out", str(out)]
    assert main([*argv, "--adapt-steps", "200", "--adapt-eval-every", "100"]) == 0
    result = json.loads((out / "generalization.json").read_text())
    assert len(result["per_goal"]) == 4  # the arena's 4 held-out ring goals
    for goal in result["per_goal"]:
        assert [t for t, _ in goal["curve"]] == [0, 100, 200]


def test_an_interrupted_heldout_adaptation_resumes_to_the_uninterrupted_result(
    arena_run, tmp_path, monkeypatch, capsys
):
    """Each held-out goal adapts a fresh copy of the checkpoint, so the goals finished before
    an interruption are kept and ``--resume`` adapts only the others: the same result."""
    from experiments import generalize_neural

    argv = ["generalize", "point-arena", "--run", str(arena_run), "--no-progress"]
    argv += ["--adapt-steps", "100", "--adapt-eval-every", "50"]
    assert main([*argv, "--out", str(tmp_path / "whole")]) == 0
    whole = json.loads((tmp_path / "whole" / "generalization.json").read_text())

    adapt_to_goal, calls = generalize_neural.adapt_to_goal, []

    def interrupted(*args):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(args)
        return adapt_to_goal(*args)

    out = tmp_path / "split"
    monkeypatch.setattr(generalize_neural, "adapt_to_goal", interrupted)
    capsys.readouterr()
    assert main([*argv, "--out", str(out)]) == 130
    assert "run the same command with --resume" in capsys.readouterr().err
    partial = json.loads((out / "generalization.partial.json").read_text())
    assert not (out / "generalization.json").exists() and len(partial["per_goal"]) == 2
    monkeypatch.setattr(generalize_neural, "adapt_to_goal", adapt_to_goal)
    refused = main([*argv, "--out", str(out)])  # neither --resume nor --overwrite
    assert refused == 2 and not (out / "generalization.json").exists()
    assert main([*argv, "--out", str(out), "--adapt-steps", "50", "--resume"]) == 2  # other options
    other = tmp_path / "other-run"  # the same run elsewhere, trained on one seed more
    shutil.copytree(arena_run, other)
    config = json.loads((other / "config.json").read_text())
    (other / "config.json").write_text(json.dumps({**config, "seed": config["seed"] + 1}))
    moved = [a if a != str(arena_run) else str(other) for a in argv]
    assert main([*moved, "--out", str(out), "--resume"]) == 2  # another trained run
    assert main([*argv, "--out", str(out), "--resume"]) == 0
    assert json.loads((out / "generalization.json").read_text()) == whole
    assert not (out / "generalization.partial.json").exists()


def test_a_finished_adaptation_is_replaced_only_with_overwrite(arena_run, tmp_path, capsys):
    out = tmp_path / "gen"
    argv = ["generalize", "point-arena", "--run", str(arena_run), "--out", str(out)]
    argv += ["--adapt-steps", "50", "--adapt-eval-every", "50", "--no-progress"]
    assert main(argv) == 0
    written = (out / "generalization.json").read_text()
    capsys.readouterr()
    assert main([*argv, "--adapt-steps", "100"]) == 2
    assert "holds a result, replace it with --overwrite" in capsys.readouterr().err
    assert (out / "generalization.json").read_text() == written
    assert main([*argv, "--resume"]) == 0  # finished: shown as it is, nothing adapted again
    assert (out / "generalization.json").read_text() == written
    assert main([*argv, "--adapt-steps", "100", "--overwrite"]) == 0
    assert json.loads((out / "generalization.json").read_text())["adapt_steps"] == 100


def test_a_balanced_window_groups_a_point_mazes_noisy_goals_by_its_training_goals():
    """PointMaze draws every goal with noise, so no two decisions' goals are equal: the run
    gives its master the training goals, and the balanced window holds each one's newest
    share (2 goals: 32 each of the 64) however the draws fell."""
    config = tiny_config(
        world="point-maze", train_goals=[[1, 3], [3, 1]], assign_balanced_window=True
    )
    training = train_neural.NeuralTraining(config)
    world = training.world
    anchors = np.stack([world.goal_vector(g) for g in world.train_goals])
    np.testing.assert_array_equal(training.hierarchy.goal_anchors, anchors)
    env = training.vec_env.envs[0]
    for seed in range(120):  # every reset is one exploring decision of the master
        env.reset(seed=seed)
    h = training.hierarchy
    drawn = np.stack(h.decisions)[:, h._goal_part]
    assert len(np.unique(drawn, axis=0)) == len(drawn), "every goal drawn with noise"
    window, _ = h.assignment_window()
    nearest = ((window[:, None, h._goal_part] - anchors[None]) ** 2).sum(-1).argmin(1)
    assert np.bincount(nearest, minlength=2).tolist() == [32, 32]


@pytest.mark.parametrize("keep", [True, False])
def test_heldout_adaptation_keeps_the_masters_training_decisions(arena_run, keep):
    """The equipartition's recent decisions stay the training's while adapting to a lone new
    goal (``adapt_keep_assignment``); without it the new goal's decisions replace them."""
    from experiments.generalize_neural import adapt
    from experiments.settings import AdaptConfig
    from experiments.train_neural import load_run

    training = load_run(arena_run)
    trained = np.stack(training.hierarchy.decisions)
    goal = training.eval_env.unwrapped.heldout_goals[0]
    config = AdaptConfig(adapt_steps=200, adapt_eval_every=100, adapt_keep_assignment=keep)
    adapt(training, [goal], config)
    after = np.stack(training.hierarchy.decisions)
    assert np.array_equal(after, trained) == keep


def test_physics_transfer_reports_success_before_and_after_the_change(arena_run, tmp_path):
    out = tmp_path / "transfer"
    argv = ["generalize", "point-arena", "--run", str(arena_run), "--out", str(out)]
    argv += ["--mass-scale", "3", "--adapt-steps", "200", "--adapt-eval-every", "100"]
    assert main(argv) == 0
    result = json.loads((out / "transfer.json").read_text())
    assert result["physics"]["mass_scale"] == 3.0
    assert {"success_before_change", "success_after_change", "steps_to_recover"} <= set(result)
    assert json.loads((arena_run / "config.json").read_text())["mass_scale"] == 1.0


@pytest.mark.parametrize(
    "extra",
    [
        ["--algo", "ddpg", "--posterior-arch", "gru", "--window", "4", "--code-mode", "reselect"],
        ["--posterior-arch", "conv", "--window", "3", "--worker-goal"],
        ["--algo", "tqc", "--reward", "dense", "--posterior-arch", "mlp", "--device", "auto"],
    ],
)
def test_ddpg_worker_recurrent_posterior_and_goal_conditioned_worker_run(tmp_path, extra):
    argv = ["train", "point-arena", "--steps", "600", "--eval-every", "300"]
    argv += ["--learning-starts", "200", "--net-arch", "16", "16", "--no-progress"]
    assert main([*argv, *extra, "--out", str(tmp_path)]) == 0
    config = json.loads((tmp_path / "config.json").read_text())
    assert config["posterior_arch"] == extra[extra.index("--posterior-arch") + 1]
    assert json.loads((tmp_path / "metrics.json").read_text())["env_steps"] == 600
    if "--reward" in extra:  # dense: the training returns are minus distances, not 0 / 1
        rows = [json.loads(r) for r in (tmp_path / "metrics.jsonl").read_text().splitlines()]
        assert all(r["train_return_env"] < 0 for r in rows if r["train_episodes"])


def test_device_cuda_without_a_gpu_is_a_one_line_error(tmp_path, refused):
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU")
    out = tmp_path / "run"
    refused(
        ["train", "point-arena", "--device", "cuda", "--out", str(out)], "torch sees no GPU", out
    )


def test_same_seed_gives_identical_metrics(tmp_path):
    summaries = []
    for name in ("a", "b"):
        out = tmp_path / name
        train_neural.run(train_neural.start(tiny_config(seed=3), out), out, False)
        summary = json.loads((out / "metrics.json").read_text())
        summary.pop("wall_clock_s")
        summaries.append((summary, (out / "metrics.jsonl").read_text()))
    assert summaries[0] == summaries[1]


@pytest.mark.parametrize(
    "overrides",
    [
        {"goal_dropout": 0.5, "standardize_inputs": True},
        {"goal_dropout": 0.5, "worker_goal": True},
    ],
    ids=["code-only", "unstandardised"],
)
def test_goal_dropout_needs_a_goal_seeing_standardised_worker(overrides):
    with pytest.raises(ConfigError, match="goal_dropout"):
        tiny_config(**overrides)


@pytest.mark.parametrize(
    "overrides",
    [{"worker_goal": False}, {"worker_goal": True, "worker_hindsight": False}],
    ids=["code-only", "no-hindsight"],
)
def test_hindsight_keeps_code_needs_a_goal_seeing_worker_with_hindsight(overrides):
    with pytest.raises(ConfigError, match="hindsight_keeps_code"):
        tiny_config(hindsight_keeps_code=0.5, **overrides)


@pytest.mark.parametrize("method", ["ihrl", "flat_her"])
def test_standardized_inputs_reach_every_network_and_only_with_the_flag(tmp_path, method):
    """With ``standardize_inputs`` the worker's extractor, the master and the posterior map
    the measured centre of their inputs to 0 (one-hot parts pass unchanged); without it no
    network holds statistics, so every other config keeps its numbers and state dicts."""
    plain = train_neural.start(tiny_config(method=method), tmp_path / "plain")
    assert not any("centre" in k for k in plain.model.policy.state_dict())
    assert not any("centre" in k for k in plain.hierarchy.master.state_dict())
    training = train_neural.start(
        tiny_config(method=method, standardize_inputs=True), tmp_path / "std"
    )
    extractor = training.model.policy.actor.features_extractor
    assert extractor.inputs["observation"].centre.abs().max() > 0  # measured, not identity
    obs, standardized = {}, []
    for key, space in training.vec_env.observation_space.items():  # the extractor's order
        width = space.n if hasattr(space, "n") else int(np.prod(space.shape))
        if key in extractor.inputs:
            obs[key] = extractor.inputs[key].centre[None]
            standardized.append(torch.ones(width, dtype=torch.bool))
        else:
            obs[key] = torch.zeros(1, width)
            standardized.append(torch.zeros(width, dtype=torch.bool))
    features = extractor(obs)[0]
    torch.testing.assert_close(
        features[torch.cat(standardized)], torch.zeros(int(sum(map(sum, standardized))))
    )
    master = training.hierarchy.master.inputs
    torch.testing.assert_close(master(master.centre[None])[0], torch.zeros_like(master.centre))
    codes = training.hierarchy.params.codes + 1
    assert (master.centre[-codes:] == 0).all() and (master.scale[-codes:] == 1).all()
    posterior = training.hierarchy.posterior.inputs
    goal = training.world.observation_space["achieved_goal"].shape[0]
    desired = master.centre[-codes - goal : -codes]  # goals share the achieved goal's statistics
    torch.testing.assert_close(posterior.centre[:goal], desired)
    assert (posterior.centre[goal:] == 0).all()  # the action and the valid flag pass unchanged


def test_steps_to_success_reads_exploring_episodes_or_the_greedy_evaluation():
    from experiments.evaluate_neural import steps_to_success

    history = [
        {"env_steps": 1000, "train_success": 0.5, "win_rate": 0.95},
        {"env_steps": 2000, "train_success": 0.92, "win_rate": 0.8},
        {"env_steps": 3000, "train_success": 1.0, "win_rate": 1.0},
    ]
    assert steps_to_success(history, "win_rate", 0.9) == 1000
    assert steps_to_success(history, "train_success", 0.9) == 2000
    assert steps_to_success(history, "win_rate", 1.01) is None


@pytest.mark.parametrize("method", ["ihrl", "flat_her"])
def test_action_penalty_reaches_every_relabelled_reward(tmp_path, method):
    """Both methods' buffers: a hindsight reward is the new goal's reward minus the stored
    action's charge (flat HER through the copied infos, the hierarchy's buffer from the
    stored actions), the charge the step itself paid."""
    from envs.goal_env import action_charge

    config = tiny_config(method=method, action_penalty=2.0, worker_hindsight=True)
    training = train_neural.start(config, tmp_path / "run")
    training.model.learning_starts = 10_000  # collect only
    training.model.learn(300)
    buffer = training.model.replay_buffer
    compute = training.vec_env.envs[0].get_wrapper_attr("compute_reward")
    np.random.seed(0)
    samples = buffer.sample(256)
    nxt = samples.next_observations
    assert (action_charge(samples.actions.numpy(), 2.0) > 0).all()
    if method == "flat_her":
        goals, reached = nxt["desired_goal"].numpy(), nxt["achieved_goal"].numpy()
        base = compute(reached, goals, None)
        charges = action_charge(samples.actions.numpy(), 2.0)
        np.testing.assert_allclose(samples.rewards.view(-1).numpy(), base - charges, rtol=1e-5)
    else:  # the buffer's own relabelling: tests/test_neural.py
        assert buffer.action_penalty == 2.0


def test_a_checkpoint_from_before_the_action_space_rng_was_kept_still_resumes(tmp_path):
    training = train_neural.start(tiny_config(), tmp_path)
    assert train_neural.run(training, tmp_path, progress=False, stop_at=500) is None
    path = tmp_path / "checkpoint" / "state.json"
    tree = json.loads(path.read_text())
    del tree["state"]["__dict__"]["inflight"]["__dict__"]["action_space"]
    path.write_text(json.dumps(tree))
    resumed = train_neural.resume(tmp_path)
    assert train_neural.run(resumed, tmp_path, progress=False)["env_steps"] == 1000
