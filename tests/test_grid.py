import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import envs
from envs.goal_env import GoalCurriculum
from envs.grid import BatchedGridMaze, GridMaze
from envs.maze import MazeError

UP, DOWN, LEFT, RIGHT = range(4)


@pytest.mark.parametrize("env_id", list(envs.ENV_IDS))
def test_every_registered_id_makes_with_no_argument(env_id):
    env = gym.make(env_id)
    obs, _info = env.reset(seed=0)
    assert set(obs) == {"observation", "achieved_goal", "desired_goal"}
    env.step(env.action_space.sample())


@pytest.mark.parametrize("obs_mode", ["index", "coords", "onehot"])
def test_check_env(obs_mode):
    check_env(gym.make("ihrl/GridMaze-v0", maze="four_rooms", obs_mode=obs_mode).unwrapped)


def test_walls_block_and_goal_terminates_with_success():
    env = GridMaze("u_maze")
    env.reset(seed=0, options={"goal": (1, 3)})
    assert env.cell == (1, 1)
    env.step(UP)
    assert env.cell == (1, 1)  # wall above
    env.step(DOWN)
    assert env.cell == (1, 1)  # wall below
    _, r, term, trunc, info = env.step(RIGHT)
    assert (r, term, info["is_success"]) == (0.0, False, False)
    _, r, term, trunc, info = env.step(RIGHT)
    assert (r, term, trunc, info["is_success"]) == (1.0, True, False, True)


def test_goal_from_options_and_changeable_mid_episode():
    env = GridMaze("open", obs_mode="coords")
    obs, _ = env.reset(seed=0, options={"goal": (2, 3)})
    assert env.goal == (2, 3)
    env.set_goal((5, 6))
    obs, _r, term, *_ = env.step(RIGHT)  # centre (5, 5) -> (5, 6)
    assert term and np.array_equal(obs["desired_goal"], obs["achieved_goal"])
    with pytest.raises(MazeError, match="inside a wall"):
        env.reset(options={"goal": (0, 0)})


def test_goal_list_split_and_batched_compute_reward():
    env = GridMaze("open")
    assert len(env.goals) == 81 and len(env.train_goals) == 4
    assert len(env.heldout_goals) == 77
    assert not set(env.heldout_goals) & set(env.train_goals)
    achieved = np.array([0, 3, 7])
    desired = np.array([0, 4, 7])
    assert env.compute_reward(achieved, desired, {}).tolist() == [1.0, 0.0, 1.0]


def test_time_limit_truncates():
    env = GridMaze("open", max_episode_steps=3)
    env.reset(seed=0)
    results = [env.step(UP)[3] for _ in range(3)]
    assert results == [False, False, True]


def test_single_and_batched_give_identical_trajectories():
    spec = envs.load_maze("four_rooms")
    rng = np.random.default_rng(1)
    goals = [spec.free_cells[i] for i in rng.choice(spec.n_states, size=8)]
    batched = BatchedGridMaze(spec, n=len(goals), max_episode_steps=40)
    batched.reset(goals=np.array(goals))
    singles = [GridMaze(spec, max_episode_steps=40) for _ in goals]
    for env, goal in zip(singles, goals, strict=True):
        env.reset(seed=0, options={"goal": goal})
    for _ in range(200):
        actions = rng.integers(4, size=len(goals))
        nxt, rew, term, trunc = batched.step(actions)
        for i, env in enumerate(singles):
            obs, r, te, tr, _ = env.step(int(actions[i]))
            assert (obs["observation"], r, te, tr) == (nxt[i], rew[i], term[i], trunc[i])
            if te or tr:
                env.reset(options={"goal": goals[i]})
            assert env.state == batched.states[i]


@pytest.mark.parametrize("env_id", ["ihrl/GridMaze-v0", "ihrl/PointMaze-v0", "ihrl/PointArena-v0"])
def test_sb3_check_env_passes_on_every_registered_world(env_id):
    """SB3's own checker (the vectorised compute_reward shape HER relies on included);
    ihrl/HandReach-v0 runs it in tests/test_hand.py."""
    import warnings

    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sb3_check_env(gym.make(env_id).unwrapped)


def draw_shares(curriculum: bool, episodes: int = 3000) -> np.ndarray:
    """Each training goal's share of the draws when only (5, 6), one move right of the start,
    is ever reached: every episode moves right once and ends (the time limit is 1 step)."""
    goals = [(5, 6), (1, 1), (1, 9), (9, 1)]
    env = GridMaze("open", train_goals=goals, max_episode_steps=1)
    if curriculum:
        env = GoalCurriculum(env)
    env.reset(seed=0)
    drawn = []
    for _ in range(episodes):
        env.step(RIGHT)
        drawn.append(goals.index(env.unwrapped.goal))
        env.reset()
    return np.bincount(drawn, minlength=len(goals)) / episodes


def test_the_goal_curriculum_draws_a_failing_goal_twice_as_often_as_a_solved_one():
    # weights 2 - success: 1 for the goal always reached, 2 for each goal never reached
    np.testing.assert_allclose(draw_shares(True), [1 / 7, 2 / 7, 2 / 7, 2 / 7], atol=0.025)
    np.testing.assert_allclose(draw_shares(False), [1 / 4] * 4, atol=0.025)


def test_the_goal_curriculum_keeps_a_named_goal_and_weighs_the_recent_episodes_only():
    goals = [(1, 1), (1, 9), (9, 1), (9, 9)]
    env = GoalCurriculum(GridMaze("open", train_goals=goals, max_episode_steps=1), window=3)
    env.outcomes = {(1.0, 9.0): [False, False, True, True, True]}
    np.testing.assert_allclose(env.weights(), [2 / 7, 1 / 7, 2 / 7, 2 / 7])
    env.reset(seed=0, options={"goal": (1, 9)})
    assert env.unwrapped.goal == (1, 9)
    env.step(UP)  # missed once more: only the newest 3 outcomes count
    assert env.outcomes[(1.0, 9.0)] == [True, True, False]
    np.testing.assert_allclose(env.weights(), np.array([6, 4, 6, 6]) / 22)
