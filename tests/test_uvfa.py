import json

import numpy as np

from envs.maze import MazeSpec, load_maze
from experiments.cli import main
from uvfa.factorization import fit_uvfa, leave_one_goal_out, masked_als, seeded_q, steps_to_go


def test_masked_als_completes_a_low_rank_table():
    rng = np.random.default_rng(0)
    table = rng.normal(size=(40, 2)) @ rng.normal(size=(2, 8))
    mask = rng.random(table.shape) < 0.7
    mask[:, :3] = True  # every row keeps more observed entries than the rank
    u, v = masked_als(table, mask, rank=2, reg=1e-6, iters=60)
    assert np.abs(u @ v.T - table)[~mask].max() < 1e-3  # the entries it never saw


def test_steps_to_go_inverts_the_sparse_value():
    gamma = 0.9
    d = np.array([1.0, 2.0, 7.0])
    assert np.allclose(steps_to_go(gamma ** (d - 1), gamma), d)


def test_uvfa_predicts_unseen_goals_on_the_open_room():
    spec = load_maze("open")
    train = np.array([spec.index(g) for g in [(1, 1), (1, 9), (9, 1), (9, 9), (5, 1), (1, 5)]])
    distances = spec.distances[:, train].astype(float)
    mask = distances > 0
    cells = np.array(spec.free_cells, float)
    model = fit_uvfa(distances, mask, train, cells)
    unseen = np.array([spec.index(g) for g in [(3, 3), (7, 6), (2, 8)]])
    predicted = model.predict(unseen)
    true = spec.distances[:, unseen]
    assert np.abs(predicted - true).mean() < 1.5  # steps, over every state
    # the seeded values lead a greedy agent to each unseen goal along a shortest path
    for j, goal in enumerate(unseen):
        q = seeded_q(predicted[:, j], goal, spec.transitions, 0.95, cells)
        s, steps = spec.index(spec.starts[0]), 0
        while s != goal and steps < 40:
            s, steps = spec.transitions[s, q[s].argmax()], steps + 1
        assert s == goal and steps == spec.distances[spec.index(spec.starts[0]), goal]


def test_generalize_cli_writes_every_method(tmp_path):
    out = tmp_path / "gen"
    code = main(
        [
            "generalize",
            "grid",
            "--maze",
            "u_maze",
            "--train-goals",
            "3,1",
            "1,3",
            "--codes",
            "2",
            "--steps",
            "300",
            "--n-envs",
            "8",
            "--budget",
            "5",
            "--out",
            str(out),
            "--no-progress",
        ]
    )
    assert code == 0
    result = json.loads((out / "generalization.json").read_text())
    assert set(result["methods"]) == {"ihrl", "ihrl_uvfa", "mlsh_warmup", "scratch", "scratch_zero"}
    for summary in result["methods"].values():
        assert {
            "zero_shot_win_rate",
            "median_episodes_to_solve",
            "final_win_rate",
            "median_path_ratio",
        } <= set(summary)
    goals = {tuple(g["goal"]) for g in result["per_goal"]}
    assert goals == {(1, 2), (3, 2), (3, 3), (2, 3)}  # every free cell but S and the G cells
    row = result["per_goal"][0]
    assert set(row) >= {
        "goal",
        "method",
        "zero_shot_success",
        "episodes_to_solve",
        "final_win_rate",
        "path_length",
        "optimal_length",
    }
    assert (out / "figures" / "figure6_generalization.png").is_file()
    assert (out / "figures" / "episodes_to_solve_heatmaps.png").is_file()


def test_stable_solve_is_the_first_evaluation_after_which_every_one_succeeds():
    from experiments.generalize_grid import first_and_stable_success

    success = np.array(
        [[0, 0, 1], [1, 0, 1], [0, 1, 1], [1, 1, 0], [1, 1, 1]], dtype=bool
    )  # 5 evaluations (rows) of 3 goals
    first, stable = first_and_stable_success(success)
    assert first == [1, 2, 0]
    assert stable == [3, 2, 4]
    assert first_and_stable_success(np.array([[1], [0]], dtype=bool)) == ([0], [None])


def test_scratch_starts_like_the_hierarchys_worker_and_scratch_zero_from_zero():
    from experiments.generalize_grid import method_agent, unseen_goal_ids
    from experiments.settings import GridConfig
    from experiments.train_grid import GridTraining

    training = GridTraining(GridConfig(maze="open", worker_init=1.0, steps=10))
    unseen = unseen_goal_ids(training.spec)
    fair, params = method_agent("scratch", training, unseen, None)
    assert (fair.worker_q == 1.0).all() and params.codes == 1
    zero, params = method_agent("scratch_zero", training, unseen, None)
    assert (zero.worker_q == 0.0).all() and params.worker_lr == training.config.worker_lr


def test_every_method_adapts_at_the_adaptation_step_size():
    """``--adapt-lr 1``: one move into the goal from Q = 0 takes the whole reward (the
    training's 0.5 takes half), for the flat learner and the hierarchy alike."""
    from experiments.generalize_grid import method_agent, unseen_goal_ids
    from experiments.settings import GridConfig
    from experiments.train_grid import GridTraining

    training = GridTraining(GridConfig(maze="open", codes=2, steps=10, worker_lr=0.5))
    unseen = unseen_goal_ids(training.spec)[:1]
    z = np.zeros(1, dtype=np.int64)
    for method in ("scratch_zero", "ihrl"):
        agent, params = method_agent(method, training, unseen, None, worker_lr=1.0)
        agent.worker_q[:] = 0.0
        move = (z, z + 3, z, z + 1, np.ones(1), unseen, np.ones(1))  # into the goal, reward 1
        agent.worker_update(*move, gamma=params.gamma, lr=params.worker_lr)
        assert agent.worker_q[0, 3, 0, 1] == 1.0


def test_the_adapting_master_keeps_the_first_code_that_reaches_an_unseen_goal():
    """Every code of an unseen goal's first choice starts at ``adapt_master_init``: at 0 an
    episode that reached the goal with code 2 makes code 2 the choice; at the training's
    optimistic 1.0 the untried codes still look better and the master moves on."""
    from experiments.generalize_grid import method_agent, unseen_goal_ids
    from experiments.settings import GridConfig
    from experiments.train_grid import GridTraining

    training = GridTraining(GridConfig(maze="open", codes=4, steps=10))
    unseen = unseen_goal_ids(training.spec)[:1]
    start, none = training.spec.index(training.spec.starts[0]), 4
    chosen = []
    for init in (0.0, 1.0):
        agent, _ = method_agent("ihrl", training, unseen, None, master_init=init)
        assert (agent.master_values(0, start, unseen, none) == init).all()
        z = np.zeros(1, dtype=np.int64)
        reached = (z, z + start, unseen, z + none, z + 2, np.full(1, 0.9**5), z + 6, z, z + 1)
        agent.master_update(reached, lr=0.3, gamma=0.9)
        chosen.append(agent.master_values(0, start, unseen, none).argmax())
    assert chosen[0] == 2 and chosen[1] != 2


def test_uvfa_does_not_leak_held_out_values():
    spec = load_maze("four_rooms")
    train = np.array([spec.index(g) for g in spec.goals])
    distances = spec.distances[:, train].astype(float)
    mask = distances > 0
    coords = np.array(spec.free_cells, float)
    # the unobserved entries never reach the model
    noisy = distances.copy()
    noisy[~mask] = np.random.default_rng(0).normal(50, 10, size=(~mask).sum())
    a, b = fit_uvfa(distances, mask, train, coords), fit_uvfa(noisy, mask, train, coords)
    np.testing.assert_array_equal(a.predict(train), b.predict(train))
    # a left-out goal's own column never reaches the features it is predicted from
    perturbed = distances.copy()
    perturbed[:, 0] += np.random.default_rng(1).normal(0, 5, size=len(perturbed))
    phi_a, completed_a, _ = leave_one_goal_out(distances, mask, 3, 0)
    phi_b, completed_b, _ = leave_one_goal_out(perturbed, mask, 3, 0)
    np.testing.assert_array_equal(phi_a, phi_b)
    np.testing.assert_array_equal(completed_a, completed_b)


def test_landmark_bound_is_exact_behind_a_landmark_and_follows_the_walls():
    """On four rooms with exact distances the triangle bound never overestimates, is exact on
    cells whose shortest path to the goal passes a landmark, and a greedy agent on the seeded
    values reaches goals in other rooms."""
    from uvfa.factorization import landmark_bound

    spec = load_maze("four_rooms")
    cells = [(1, 1), (1, 11), (11, 1), (11, 11), (3, 9), (9, 3)]
    train = np.array([spec.index(g) for g in cells])
    table = spec.distances[:, train].astype(float)
    unseen = np.array([spec.index(g) for g in [(2, 10), (10, 2), (10, 10)]])
    bound = landmark_bound(table, unseen, np.array(spec.free_cells, float))
    true = spec.distances[:, unseen]
    assert (bound <= true + 1e-9).all()
    for j, goal in enumerate(unseen):
        q = seeded_q(bound[:, j], goal, spec.transitions, 0.95, np.array(spec.free_cells, float))
        s, steps = spec.index(spec.starts[0]), 0
        while s != goal and steps < 60:
            s = spec.transitions[s, int(np.argmax(q[s]))]
            steps += 1
        assert s == goal


def test_uvfa_chooses_a_map_free_predictor_where_a_bilinear_fit_is_underdetermined():
    """A 3-cell corridor, 2 training goals: 6 observed entries, fewer than the bilinear map's
    weights, so a ridge-free fit of it has no unique solution; the successor walk wins the
    leave-one-out and no map is fitted (the final model used to fit one at the winner's ridge,
    0, and a 21x21 labyrinth stopped there with 'Singular matrix')."""
    spec = MazeSpec.from_text("#####\n#S..#\n#####")
    train = np.array([1, 2])
    distances = spec.distances[:, train].astype(float)
    cells = np.array(spec.free_cells, float)
    model = fit_uvfa(distances, distances >= 0, train, cells, transitions=spec.transitions)
    assert model.feature_set == "successor" and model.weights is None
    np.testing.assert_array_equal(model.predict(np.array([0])), spec.distances[:, [0]])


def test_uvfa_with_one_training_goal_predicts_from_the_observed_moves_alone():
    """One training goal leaves no other column to fit a map or landmarks from (the fit used to
    stop with an internal reshape error on a maze with one G): the successor walk, which uses
    no training column, is the prediction, scored on the one goal it could leave out."""
    spec = MazeSpec.from_text("#######\n#S...G#\n#######")
    train = np.array([4])
    distances = spec.distances[:, train].astype(float)
    cells = np.array(spec.free_cells, float)
    model = fit_uvfa(distances, distances >= 0, train, cells, transitions=spec.transitions)
    assert model.feature_set == "successor" and model.loo_goal_mae == 0.0
    np.testing.assert_array_equal(model.predict(np.arange(5)), spec.distances)


def test_successor_walk_reaches_every_goal_and_uses_only_observed_moves():
    """Four rooms, every cell a goal: the greedy walk on the random walk's successor values
    reaches it from every state, never in fewer steps than the shortest path (and in exactly
    as many along a corridor); seeded as values, a greedy agent follows it. A move never
    observed is never taken, and a state the observed moves cut off is predicted unreachable."""
    from uvfa.factorization import greedy_reach, successor_steps

    spec = load_maze("four_rooms")
    goals = np.arange(spec.n_states)
    steps = successor_steps(spec.transitions, goals)
    true = spec.distances.astype(float)
    assert (steps >= true).all() and np.abs(steps - true).mean() < 0.5
    assert all(greedy_reach(steps[:, g], g, spec.transitions).all() for g in goals)
    corridor = MazeSpec.from_text("#######\n#S....#\n#######")
    np.testing.assert_array_equal(
        successor_steps(corridor.transitions, np.arange(5)), corridor.distances
    )
    seen = corridor.transitions.copy()
    seen[2] = -1  # nothing observed from the middle cell: it is a dead end
    walk = successor_steps(seen, np.array([4]))[:, 0]
    assert walk[3] == 1 and walk[2] == 2 * 5 and walk[0] == walk[1] == 2 * 5


def test_seeded_values_lead_past_what_training_saw_towards_the_goal():
    """A corridor training walked only up to its goal at cell 3: for a goal further on, which
    no observed move enters, the seed sends a greedy walk to cell 3, whose untried moves are
    worth gamma^(moves to the goal in a straight line - 1), instead of leaving it where the
    prediction is blind; a goal an observed move enters keeps the plain seed, gamma V_hat
    past each move."""
    from uvfa.factorization import successor_steps

    corridor = MazeSpec.from_text("#########\n#S......#\n#########")
    cells = np.array(corridor.free_cells, float)
    seen = corridor.transitions.copy()
    seen[3:] = -1  # nothing observed from the old goal on
    gamma, right = 0.9, 3
    far = seeded_q(successor_steps(seen, np.array([6]))[:, 0], 6, seen, gamma, cells)
    assert (far[:3].argmax(axis=1) == right).all()
    np.testing.assert_allclose(far[3], np.full(4, gamma**2))  # 3 moves from the goal
    np.testing.assert_allclose(far[2], np.array([gamma**4, gamma**4, gamma**5, gamma**3]))
    near = successor_steps(seen, np.array([2]))[:, 0]
    nxt = np.where(seen >= 0, seen, np.arange(len(seen))[:, None])
    plain = np.where(nxt == 2, 1.0, gamma * gamma ** (np.maximum(near, 1.0) - 1.0)[nxt])
    np.testing.assert_array_equal(seeded_q(near, 2, seen, gamma, cells), plain)
