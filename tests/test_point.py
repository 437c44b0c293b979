"""MuJoCo point-mass worlds: env contract, goal placement, physics scaling, bad input."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import envs
from envs.maze import MazeError, load_maze
from envs.point import PointArena, PointMaze


@pytest.mark.parametrize("env_id", ["ihrl/PointMaze-v0", "ihrl/PointArena-v0"])
def test_registered_worlds_make_with_no_arguments_and_pass_check_env(env_id):
    assert env_id in envs.ENV_IDS
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)


def test_goal_set_at_reset_lands_on_the_cell_centre_and_start_has_no_noise():
    spec = load_maze("u_maze")
    env = PointMaze("u_maze", train_goals=[(1, 3), (3, 1)])
    for goal in [(3, 3), (1, 2), (2, 3)]:
        obs, _ = env.reset(seed=1, options={"goal": goal})
        np.testing.assert_allclose(obs["desired_goal"], spec.cell_to_xy(goal))
        np.testing.assert_allclose(obs["achieved_goal"], spec.cell_to_xy(spec.starts[0]))
    assert sorted(env.heldout_goals) == [(1, 2), (2, 3), (3, 2), (3, 3)]


def test_a_maze_open_at_its_border_keeps_the_mass_inside_as_the_grid_does(tmp_path):
    """A maze file without a wall ring: the grid's border is a wall, so the point mass must
    not roll off either; cells keep their positions (and the bordered maps stay as they are)."""
    path = tmp_path / "open_edge.txt"
    path.write_text(".....\n.S.G.\n.....\n")
    spec = load_maze(str(path))
    env = PointMaze(spec)
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs["achieved_goal"], spec.cell_to_xy(spec.starts[0]))
    np.testing.assert_allclose(obs["desired_goal"], spec.cell_to_xy((1, 3)))
    half = np.array(spec.shape[::-1]) / 2  # (x, y) half extents of the maze
    for push in ([1.0, 0.3], [-1.0, -0.3]):
        for _ in range(300):
            obs, *_ = env.step(np.array(push, dtype=np.float32))
        assert np.all(np.abs(obs["achieved_goal"]) < half)
    check_env(env, skip_render_check=True)
    assert PointMaze("u_maze")._env.maze.maze_map == load_maze("u_maze").to_maze_map()


def test_point_maze_reward_is_batched_and_terminates_on_success():
    env = PointMaze("u_maze")
    ag = np.array([[0.0, 0.0], [1.0, 1.0]])
    dg = np.array([[0.1, 0.0], [-1.0, 1.0]])
    np.testing.assert_array_equal(env.compute_reward(ag, dg, {}), [1.0, 0.0])


def test_arena_goals_ring_and_split():
    env = PointArena()
    assert len(env.goals) == 8 and len(env.train_goals) == 4 and len(env.heldout_goals) == 4
    np.testing.assert_allclose([np.linalg.norm(g) for g in env.goals], 0.2)
    obs, _ = env.reset(seed=0, options={"goal": env.heldout_goals[1]})
    np.testing.assert_allclose(obs["desired_goal"], env.heldout_goals[1])
    np.testing.assert_allclose(obs["achieved_goal"], [0.0, 0.0])


def test_arena_moves_towards_the_pushed_direction():
    env = PointArena()
    env.reset(seed=0)
    for _ in range(30):
        obs, *_ = env.step(np.array([1.0, 0.0], dtype=np.float32))
    assert obs["achieved_goal"][0] > 0.02 and abs(obs["achieved_goal"][1]) < 1e-6


def test_heavier_point_mass_moves_less():
    def distance(mass: float) -> float:
        env = PointArena(physics={"mass": mass})
        env.reset(seed=0)
        for _ in range(20):
            obs, *_ = env.step(np.array([1.0, 0.0], dtype=np.float32))
        return float(obs["achieved_goal"][0])

    assert distance(3.0) < 0.6 * distance(1.0)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: PointArena(train_goals=[[0.5, 0.0]]), "outside the arena"),
        (lambda: PointArena(train_goals=[[np.nan, 0.0]]), "finite"),
        (lambda: PointMaze("u_maze", train_goals=[(2, 1)]), "wall"),
        (lambda: PointMaze("u_maze", train_goals=[(1, 1)]), "start"),
        (lambda: PointArena(physics={"mass": -1.0}), "positive"),
    ],
)
def test_bad_goals_and_physics_raise_one_line_errors(make, match):
    with pytest.raises(MazeError, match=match) as info:
        make()
    assert "\n" not in str(info.value)


def test_step_cost_shifts_step_and_relabelled_rewards_alike():
    from envs.goal_env import TrainingReward

    env = TrainingReward(PointMaze("u_maze"), 1.0)
    env.reset(seed=0)
    _, reward, *_ = env.step(np.zeros(2, dtype=np.float32))
    assert reward == -1.0
    ag = np.array([[0.0, 0.0], [1.0, 1.0]])
    relabelled = env.get_wrapper_attr("compute_reward")(ag, np.zeros((2, 2)), {})
    np.testing.assert_array_equal(relabelled, [0.0, -1.0])


def test_action_penalty_charges_step_and_relabelled_rewards_the_same_and_passes_check_env():
    from stable_baselines3.common.env_checker import check_env

    from envs.goal_env import TrainingReward

    env = TrainingReward(PointMaze("u_maze"), 0.25, action_penalty=2.0)
    check_env(env, skip_render_check=True)  # SB3's: compute_reward with one and many infos
    env.reset(seed=0)
    action = np.array([0.5, -1.0], dtype=np.float32)  # the mass's actions span [-1, 1]
    _, reward, _, _, info = env.step(action)
    assert info["action_charge"] == pytest.approx(2.0 * (0.25 + 1.0) / 2)
    assert reward == pytest.approx(-0.25 - 1.25)
    ag = np.array([[0.0, 0.0], [1.0, 1.0]])
    compute = env.get_wrapper_attr("compute_reward")
    infos = np.array([info, {**info, "action_charge": 0.0}])
    np.testing.assert_allclose(compute(ag, np.zeros((2, 2)), infos), [1 - 0.25 - 1.25, -0.25])
    assert compute(ag[0], np.zeros(2), info) == pytest.approx(1 - 0.25 - 1.25)
    # no infos (the hierarchy's buffer): the caller charges the stored actions
    np.testing.assert_allclose(compute(ag, np.zeros((2, 2)), None), [0.75, -0.25])


def test_dense_reward_is_minus_the_distance_in_step_and_relabelling_success_unchanged():
    from envs.goal_env import TrainingReward

    env = TrainingReward(PointMaze("u_maze"), 0.5, dense=True)
    obs, _ = env.reset(seed=0)
    obs, reward, terminated, _, info = env.step(np.zeros(2, dtype=np.float32))
    distance = np.linalg.norm(obs["achieved_goal"] - obs["desired_goal"])
    assert reward == pytest.approx(-distance - 0.5)
    assert terminated == info["is_success"] == bool(distance <= 0.45)
    ag = np.array([[0.0, 0.0], [3.0, 4.0]])
    relabelled = env.get_wrapper_attr("compute_reward")(ag, np.zeros((2, 2)), {})
    np.testing.assert_allclose(relabelled, [-0.5, -5.5])
    in_radii = TrainingReward(PointMaze("u_maze"), 0.5, dense=True, scale=0.5)
    relabelled = in_radii.get_wrapper_attr("compute_reward")(ag, np.zeros((2, 2)), {})
    np.testing.assert_allclose(relabelled, [-0.5, -10.5])
