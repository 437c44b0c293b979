"""The Shadow hand world: env contract, forced goals, the goal set, bad input, a smoke run."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import envs  # noqa: F401  (registers the ihrl ids)
from agents.metrics import fingertip_motion
from envs.hand import HandReach
from envs.maze import MazeError
from experiments.cli import main


@pytest.fixture(scope="module")
def hand():
    return HandReach()


def test_registered_hand_passes_check_env():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    check_env(gym.make("ihrl/HandReach-v0").unwrapped, skip_render_check=True)
    sb3_check_env(gym.make("ihrl/HandReach-v0").unwrapped, warn=False)


def test_goal_set_is_seeded_and_split_one_per_finger_for_training(hand):
    assert len(hand.goals) == 8 and len(hand.train_goals) == 4 and len(hand.heldout_goals) == 4
    assert hand.goal_fingers == ["first"] * 2 + ["middle"] * 2 + ["ring"] * 2 + ["little"] * 2
    again = HandReach()
    np.testing.assert_array_equal(np.stack(hand.goals), np.stack(again.goals))
    assert not np.allclose(np.stack(HandReach(goal_seed=1).goals), np.stack(hand.goals))


def test_forced_goal_appears_as_desired_goal_and_reward_is_batched(hand):
    goal = hand.heldout_goals[2]
    obs, _ = hand.reset(seed=0, options={"goal": goal})
    np.testing.assert_array_equal(obs["desired_goal"], goal)
    obs, *_ = hand.step(hand.action_space.sample())
    np.testing.assert_array_equal(obs["desired_goal"], goal)
    ag = np.stack([goal, goal + 0.1])
    np.testing.assert_array_equal(hand.compute_reward(ag, np.stack([goal, goal]), {}), [1, 0])


@pytest.mark.parametrize(
    ("goal", "match"), [(np.zeros(14), "15 numbers"), (np.full(15, np.nan), "finite")]
)
def test_bad_goals_are_one_line_errors(hand, goal, match):
    with pytest.raises(MazeError, match=match):
        hand.reset(options={"goal": goal})


def test_fingertip_motion_counts_each_fingers_travel_under_its_code():
    still = np.zeros((3, 15))
    moving = still.copy()
    moving[1:, 12] = [0.01, 0.03]  # the thumb moves 3 cm in two steps under code 1
    table = fingertip_motion([still, moving], [[0, 0], [1, 1]], 2)
    np.testing.assert_allclose(table[1], [0, 0, 0, 0, 0.03])
    np.testing.assert_allclose(table[0], 0)


TINY_RUN = ["--steps", "1000", "--eval-every", "500", "--learning-starts", "200"]
TINY_RUN += ["--net-arch", "32", "32", "--batch-size", "64", "--no-progress"]


def test_hand_smoke_run_writes_a_complete_run_directory(tmp_path):
    out = tmp_path / "hand"
    assert main(["train", "hand", *TINY_RUN, "--out", str(out)]) == 0
    summary = json.loads((out / "metrics.json").read_text())
    motion = np.array(summary["fingertip_motion_m_per_code"])
    assert motion.shape == (4, 5) and np.all(motion >= 0)
    fingers = ["first", "middle", "ring", "little"]  # the thumb is in every pinch
    expected = [fingers[int(np.argmax(row[:4]))] for row in motion]
    assert summary["dominant_finger_per_code"] == expected
    assert summary["distinct_dominant_fingers"] == len(set(expected))
    for name in (
        "learning_curves.png",
        "code_usage.png",
        "trajectories.png",
        "fingertip_motion.png",
    ):
        assert (out / "figures" / name).is_file()
    assert (out / "checkpoint" / "worker.zip").is_file()
    assert main(["record", str(out), "--episodes", "2"]) == 0
    assert (out / "trajectories.rrd").stat().st_size > 0


def test_goal_dropout_worker_has_its_codes_driven_with_the_goal_hidden(tmp_path):
    """A worker trained with goal dropout: the fingertip table says it hid the goal, and with
    the goal hidden a forced code moves the hand the same way whatever the goal (the hand's
    reset has no noise), where shown goals change its actions."""
    from experiments.evaluate_neural import greedy
    from experiments.train_neural import load_run

    out = tmp_path / "hand"
    dropout = ["--worker-goal", "--standardize-inputs", "--goal-dropout", "0.5"]
    assert main(["train", "hand", *TINY_RUN, *dropout, "--out", str(out)]) == 0
    assert json.loads((out / "metrics.json").read_text())["fingertip_motion_goal_hidden"]
    run = load_run(out)
    hidden = [np.asarray(ep.positions) for ep in greedy(run, code=0, hide_goal=True)]
    shown = [np.asarray(ep.positions) for ep in greedy(run, code=0)]
    for path in hidden[1:]:
        np.testing.assert_array_equal(path, hidden[0])
    assert any(not np.array_equal(path, shown[0]) for path in shown[1:])


def test_hand_bad_codes_exit_2(tmp_path, refused):
    out = tmp_path / "r"
    refused(["train", "hand", "--codes", "0", "--out", str(out)], "codes must be >= 1", out)


NAN_GOAL = "[" + ", ".join(["nan"] * 15) + "]"


@pytest.mark.parametrize(("goal", "match"), [("[0.1, 0.2]", "15 numbers"), (NAN_GOAL, "finite")])
def test_hand_bad_goal_in_a_config_file_exit_2(tmp_path, refused, goal, match):
    config = tmp_path / "bad.toml"
    config.write_text(f"train_goals = [{goal}]\n")
    out = tmp_path / "r"
    refused(["train", "hand", "--config", str(config), "--out", str(out)], match, out)
