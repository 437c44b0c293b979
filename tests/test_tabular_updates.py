"""The tabular algorithm against answers known by hand: applied updates, SMDP targets,
random tie-breaks, mutual information, snippet alignment."""

import numpy as np
import pytest

from agents.episode import Episode
from agents.metrics import information, per_episode_weights, rollout_information, snippets_of
from agents.params import TabularParams
from agents.tabular import (
    HierarchyRunner,
    TabularHierarchy,
    epsilon_greedy,
    greedy_episodes,
    sequential_rounds,
)
from envs.grid import BatchedGridMaze
from envs.maze import MazeSpec

OPEN = "#####\n#S..#\n#...#\n#..G#\n#####"


def test_every_repeated_worker_transition_is_applied_in_turn():
    agent = TabularHierarchy(4, 4, 2, 1)
    n = 32  # 32 envs making the same move from the same state with the same code
    same = np.zeros(n, dtype=np.int64)
    agent.worker_update(same, same, same, same, np.ones(n), same + 1, np.ones(n), 0.9, 0.5)
    # sequentially: q <- q + 0.5 (1 - q), 32 times from 0
    assert agent.worker_q[0, 0, 0, 0] == pytest.approx(1 - 0.5**n)
    assert agent.worker_visits.sum() == n


def test_training_decays_the_worker_step_size_and_the_runner_applies_it():
    """worker_lr at the start, worker_lr * worker_lr_decay from the end of the exploration
    decay on; one step's update moves Q by exactly that share of its error."""
    from experiments.settings import GridConfig
    from experiments.train_grid import GridTraining

    training = GridTraining(GridConfig(maze="open", steps=400, worker_lr=0.5, worker_lr_decay=0.2))
    assert training.worker_lr() == 0.5
    training.iteration = int(training.config.eps_decay_fraction * training.step_cap) // 2
    assert training.worker_lr() == pytest.approx(0.3)
    training.iteration = training.step_cap
    assert training.worker_lr() == pytest.approx(0.1)
    seen, step = [], training.runner.step  # and training hands it to the runner
    training.runner.step = lambda *a, **k: seen.append(k.get("worker_lr")) or step(*a, **k)
    training.train_iteration()
    assert seen == [pytest.approx(0.1)]

    spec = MazeSpec.from_text(OPEN)
    agent = TabularHierarchy(spec.n_states, spec.n_states, 4, 1, 1.0, 1.0)
    env = BatchedGridMaze(spec, 1, max_episode_steps=50)
    params = TabularParams(codes=1, beta=0.0, gamma=0.9, worker_lr=0.5)
    goal = spec.index(spec.goals[0])
    runner = HierarchyRunner(agent, env, params, None, np.random.default_rng(0), [goal])
    start = spec.index(spec.starts[0])
    runner.step(0.0, 0.0, worker_lr=0.25)
    moved = agent.worker_visits[0, start, 0].argmax()
    # reward 0 away from the goal, bootstrap 0.9 * 1.0 (optimistic): 1 + 0.25 (0.9 - 1)
    assert agent.worker_q[0, start, 0, moved] == pytest.approx(0.975)


def test_every_repeated_master_segment_is_applied_and_the_target_is_smdp():
    agent = TabularHierarchy(4, 4, 2, 2, master_init=0.0)
    agent.master_q[0, 3, 1, 0, :] = [2.0, 5.0]  # the value at the end state (held code 0)
    n, gamma, k = 8, 0.9, 3
    z = np.zeros(n, dtype=np.int64)
    segs = (z, z, z + 1, z + 2, z, np.full(n, 1.0), np.full(n, k), z + 3, np.zeros(n))
    agent.master_update(segs, lr=0.5, gamma=gamma)
    target = 1.0 + gamma**k * 5.0  # return + gamma^k max_c Q(s', g, held = c, .)
    assert agent.master_q[0, 0, 1, 2, 0] == pytest.approx(target * (1 - 0.5**n))
    terminal = TabularHierarchy(4, 4, 2, 2)
    terminal.master_q[0, 3, 1, 0, :] = 5.0
    terminal.master_update((*segs[:-1], np.ones(n)), lr=1.0, gamma=gamma)
    assert terminal.master_q[0, 0, 1, 2, 0] == pytest.approx(1.0)  # no bootstrap after the end


def test_sequential_rounds_hold_each_key_once_in_batch_order():
    keys = np.array([5, 3, 5, 5, 3, 7])
    rounds = sequential_rounds(keys)
    assert [r.tolist() for r in rounds] == [[0, 1, 5], [2, 4], [3]]
    for unrepeated in ([4, 1, 9], [1, 4, 9], [2]):  # one round of all, in or out of order
        (whole,) = sequential_rounds(np.array(unrepeated))
        assert np.arange(len(unrepeated))[whole].tolist() == list(range(len(unrepeated)))


def test_ties_are_broken_at_random_and_seeded():
    values = np.zeros((2000, 4))
    picks = epsilon_greedy(values, 0.0, np.random.default_rng(0))
    assert np.bincount(picks, minlength=4).min() > 400  # not always index 0
    again = epsilon_greedy(values, 0.0, np.random.default_rng(0))
    assert np.array_equal(picks, again)
    values[:, 2] = 1.0
    assert (epsilon_greedy(values, 0.0, np.random.default_rng(1)) == 2).all()


def test_mutual_information_matches_the_analytic_value_and_is_signed():
    k, n = 4, 400
    codes = np.arange(n) % k
    perfect = np.log(np.eye(k)[codes] * (1 - 1e-12) + 1e-12 / k)
    assert information(perfect, codes, k)["mutual_information_nats"] == pytest.approx(np.log(k))
    uniform = np.log(np.full((n, k), 1 / k))
    assert information(uniform, codes, k)["mutual_information_nats"] == pytest.approx(0.0)
    wrong = np.log(np.eye(k)[(codes + 1) % k] * 0.7 + 0.3 / k)  # worse than the prior
    assert information(wrong, codes, k)["mutual_information_nats"] < 0.0


def test_per_episode_information_gives_every_episode_the_same_weight():
    """Episodes of lengths 1 (code 0) and 3 (code 1), a posterior that names every code: per
    step I = H(1/4, 3/4) < log 2; per episode the codes weigh the same, I = log 2. A coin flip
    on the short episode and 0.75 on the long one: log 2 - (log 2 - log 0.75) / 2 by hand."""
    codes = np.array([0, 1, 1, 1])
    weights = per_episode_weights([1, 3])
    assert weights == pytest.approx([1.0, 1 / 3, 1 / 3, 1 / 3])
    perfect = np.log(np.eye(2)[codes] * (1 - 1e-12) + 1e-12 / 2)
    h = -(0.25 * np.log(0.25) + 0.75 * np.log(0.75))
    assert information(perfect, codes, 2)["mutual_information_nats"] == pytest.approx(h)
    per_episode = information(perfect, codes, 2, weights)
    assert per_episode["mutual_information_nats"] == pytest.approx(np.log(2))
    assert per_episode["posterior_accuracy"] == 1.0
    half = np.log(np.array([[0.5, 0.5]] + [[0.25, 0.75]] * 3))  # coin flip on the short one
    expected = np.log(2) - 0.5 * (np.log(2) - np.log(0.75))
    assert information(half, codes, 2, weights)["mutual_information_nats"] == pytest.approx(
        expected
    )


def test_the_rollouts_ceiling_is_the_plug_in_information_of_their_snippets():
    def episode(code, states):
        return Episode(
            goal=code,
            success=True,
            length=len(states),
            codes=[code] * len(states),
            states=states,
            actions=[0] * len(states),
        )

    def ceiling(episodes, window):
        states, actions, codes = snippets_of(episodes, window)
        return rollout_information(states * 4 + actions, codes)

    same = ceiling([episode(0, [1, 2, 3]), episode(1, [1, 2, 3])], window=1)
    assert same["code_entropy_nats"] == pytest.approx(np.log(2))
    assert same["mutual_information_ceiling_nats"] == pytest.approx(0.0)
    # lengths 1 and 3, nothing shared: I = H(c) = H(1/4, 3/4) < log 2
    apart = ceiling([episode(0, [5]), episode(1, [1, 2, 3])], window=1)
    h = -(0.25 * np.log(0.25) + 0.75 * np.log(0.75))
    assert apart["mutual_information_ceiling_nats"] == pytest.approx(h)
    # a shared first step: one of 4 snippets is a coin flip; a window of 2 cannot help it
    fork = [episode(0, [1, 2]), episode(1, [1, 3])]
    for window in (1, 2):
        info = ceiling(fork, window)
        assert info["mutual_information_ceiling_nats"] == pytest.approx(np.log(2) / 2)
    # a shared middle entered from different cells: a window of 2 tells them apart
    middle = [episode(0, [1, 7, 4]), episode(1, [2, 7, 5])]
    assert ceiling(middle, 1)["mutual_information_ceiling_nats"] < np.log(2) - 0.1
    assert ceiling(middle, 2)["mutual_information_ceiling_nats"] == pytest.approx(np.log(2))


def test_snippets_align_each_step_with_its_last_l_moves():
    ep = Episode(
        goal=0, success=True, length=3, codes=[1, 1, 0], states=[4, 5, 6], actions=[0, 1, 2]
    )
    states, actions, codes = snippets_of([ep], window=2)
    assert states.tolist() == [[-1, 4], [4, 5], [5, 6]]
    assert actions.tolist() == [[-1, 0], [0, 1], [1, 2]]
    assert codes.tolist() == [1, 1, 0]


def test_snippets_ahead_align_each_step_with_its_next_l_moves():
    ep = Episode(
        goal=0, success=True, length=3, codes=[1, 1, 1], states=[4, 5, 6], actions=[0, 1, 2]
    )
    states, actions, codes = snippets_of([ep], window=2, ahead=True)
    assert states.tolist() == [[4, 5], [5, 6], [6, -1]]
    assert actions.tolist() == [[0, 1], [1, 2], [2, -1]]
    assert codes.tolist() == [1, 1, 1]


def test_a_shared_first_step_is_told_apart_by_a_window_ahead():
    """Two codes leave the start by the same move and part at the second: behind, the first
    step is a coin flip (log 2 / 2 of log 2 per step); ahead, it holds the parting move."""
    fork = [
        Episode(goal=c, success=True, length=2, codes=[c, c], states=[1, 2], actions=[0, c])
        for c in (0, 1)
    ]
    for ahead, expected in ((False, np.log(2) / 2), (True, np.log(2))):
        states, actions, codes = snippets_of(fork, window=2, ahead=ahead)
        info = rollout_information(np.where(states < 0, 99, states * 4 + actions), codes)
        assert info["mutual_information_ceiling_nats"] == pytest.approx(expected)


@pytest.mark.parametrize("ahead", [False, True])
@pytest.mark.parametrize("length", [3, 7])
def test_every_step_snippet_is_paid_once_with_its_capped_reward(ahead, length):
    """One episode, truncated after 3 or 7 steps (shorter and longer than the window of 4),
    with a fixed posterior: the snippets the runner pays for and hands the posterior's
    trainer are exactly the episode's snippets of :func:`snippets_of`, and its posterior
    return is their capped rewards' sum."""
    from agents.posterior import PosteriorTrainer, SnippetPosterior
    from agents.rewards import posterior_reward

    spec = MazeSpec.from_text("##############\n#S..........G#\n##############")
    params = TabularParams(codes=2, window=4, beta=1.0, snippet_ahead=ahead, worker_init=0.0)
    posterior = SnippetPosterior(spec.n_states, 4, 4, 2, hidden=8, ahead=ahead)
    trainer = PosteriorTrainer(posterior, 1e-3, 1000, 8, np.random.default_rng(0))
    agent = TabularHierarchy(spec.n_states, spec.n_states, 4, 2, 1.0, 0.0)
    env = BatchedGridMaze(spec, 1, max_episode_steps=length)
    goal = np.array([spec.index(spec.goals[0])])
    rng = np.random.default_rng(0)
    runner = HierarchyRunner(
        agent, env, params, posterior, rng, goal, posterior_trainer=trainer, record=True
    )
    for _ in range(length):
        runner.step(0.0, 0.5, learn_master=False)
    (episode,) = runner.take_episodes()
    assert episode.length == length
    states, actions, codes = snippets_of([episode], 4, ahead)
    tokens = posterior.tokens(states, actions)
    paid = trainer.tokens[: trainer.size]
    assert sorted(map(tuple, paid.tolist())) == sorted(map(tuple, tokens.tolist()))
    log_q = posterior.log_probs(tokens)[np.arange(length), codes]
    expected = posterior_reward(log_q, posterior.log_marginal(codes), 2).sum()
    assert episode.returns["posterior"] == pytest.approx(expected)


def test_fixed_mode_truncation_does_not_bootstrap_the_master():
    spec = MazeSpec.from_text(OPEN)
    params = TabularParams(codes=2, master_init=1.0, worker_init=0.0, master_lr=1.0)
    agent = TabularHierarchy(spec.n_states, spec.n_states, 4, 2, 1.0, 0.0)
    env = BatchedGridMaze(spec, 1, max_episode_steps=1)  # every episode truncated at once
    goal = spec.index(spec.goals[0])
    runner = HierarchyRunner(agent, env, params, None, np.random.default_rng(0), np.array([goal]))
    runner.step(0.0, 0.0, learn_worker=False)
    runner.update_master()
    start = spec.index(spec.starts[0])
    chosen = agent.master_q[0, start, goal, 2]
    assert sorted(chosen.tolist()) == [0.0, 1.0]  # target 0 (no reward, nothing after), not 0.95


def test_only_the_first_choice_is_optimistic_and_an_untried_switch_costs_the_penalty():
    agent = TabularHierarchy(3, 2, 4, 3, master_init=1.0, switch_cost=0.05)
    held = agent.master_q[0, 0, 0]  # (K + 1, K): rows = the code being followed
    assert np.allclose(np.diag(held[:3]), 0.0)  # keeping the code
    assert np.allclose(held[:3][~np.eye(3, dtype=bool)], -0.05)  # switching costs lambda
    assert np.allclose(held[3], 1.0)  # an episode's first choice switches nothing


def test_a_reselection_keeps_the_code_unless_a_switch_has_earned_more():
    """Re-select mode: the equipartition picks each episode's first code; at a re-selection
    the master's own values decide: a learned keep value (0.5) beats every untried switch
    (optimistic switches, 1 - lambda, did not), one below the switch penalty loses to them."""
    spec = MazeSpec.from_text("#########\n#S.....G#\n#########")
    goal = spec.index(spec.goals[0])
    params = TabularParams(codes=3, code_mode="reselect", reselect_every=2, lam=0.05)
    for keep_value, expect_switch in ((0.5, False), (-1.0, True)):
        agent = TabularHierarchy(spec.n_states, spec.n_states, 4, 3, 1.0, 1.0, switch_cost=0.05)
        agent.master_q[0, :, goal, np.arange(3), np.arange(3)] = keep_value
        env = BatchedGridMaze(spec, 8, max_episode_steps=20)
        runner = HierarchyRunner(agent, env, params, None, np.random.default_rng(0), [goal])
        runner.step(0.0, 0.0, learn_worker=False, learn_master=False)
        first = runner.codes.copy()
        for _ in range(2):
            runner.step(0.0, 0.0, learn_worker=False, learn_master=False)
        assert (runner.codes != first).all() == expect_switch


@pytest.mark.parametrize("assign", ["greedy", "equipartition"])
def test_equipartition_master_gives_distinct_goals_distinct_codes(assign):
    """Values that prefer code 0 for every goal: the greedy master sends all four goals to
    code 0, the equipartition master one goal per code (code 0 to one of them)."""
    spec = MazeSpec.from_text("#######\n#G...G#\n#..S..#\n#G...G#\n#######")
    goals = np.array([spec.index(g) for g in spec.goals])
    agent = TabularHierarchy(spec.n_states, spec.n_states, 4, 4)
    agent.master_q[..., 0] = 2.0
    env = BatchedGridMaze(spec, 64, max_episode_steps=5)
    params = TabularParams(codes=4, master_assign=assign)
    runner = HierarchyRunner(agent, env, params, None, np.random.default_rng(0), goals)
    runner.step(0.0, 0.0, learn_worker=False)  # the first step decides every env's code
    by_goal = {int(g): set(runner.codes[env.goals == g].tolist()) for g in goals}
    assert all(len(codes) == 1 for codes in by_goal.values())
    used = {c for codes in by_goal.values() for c in codes}
    assert used == ({0} if assign == "greedy" else {0, 1, 2, 3})


def test_one_goal_per_copy_batch_gives_the_assignment_loops_codes_and_random_stream():
    """The generalisation protocol's fast path (every copy holds one goal) picks what the
    per-group assignment picks and leaves the generator where the loop leaves it."""
    spec = MazeSpec.from_text("#######\n#G...G#\n#..S..#\n#G...G#\n#######")
    goals = np.array([spec.index(g) for g in spec.goals])
    agent = TabularHierarchy(spec.n_states, spec.n_states, 4, 4, copies=4)
    agent.master_q = np.random.default_rng(1).integers(0, 3, agent.master_q.shape).astype(float)
    env = BatchedGridMaze(spec, 4, max_episode_steps=5)
    params = TabularParams(codes=4)
    picked = []
    for fast in (True, False):
        runner = HierarchyRunner(
            agent, env, params, None, np.random.default_rng(0), goals, copy_of_env=np.arange(4)
        )
        assert runner._only_goal is not None
        if not fast:
            runner._only_goal = None
        idx = np.arange(4)
        states = np.array([spec.index(spec.starts[0])] * 2 + [goals[0]] * 2)
        codes = runner._equipartition(idx, states, np.full(4, 4), 0.0)
        picked.append((codes.tolist(), runner.rng.random()))
    assert picked[0] == picked[1]
    # decisions out of (copy, state, followed code) order take the sorting path: each group
    # gets the noise it gets in order, so each env its code, and the generator ends alike
    runner = HierarchyRunner(
        agent, env, params, None, np.random.default_rng(0), goals, copy_of_env=np.arange(4)
    )
    reverse = runner._equipartition(idx[::-1], states[::-1], np.full(4, 4), 0.0)
    assert (reverse[::-1].tolist(), runner.rng.random()) == picked[0]


def four_goal_adaptation(steps: int, forced_general_path: bool = False, **options):
    """Four envs, each on its own copy with one of the maze's four goals (the protocol's
    adaptation), stepped ``steps`` times in rounds (an env that ends waits for the others;
    each round ends with the backward sweep, a no-op without it); the agent, env and runner.
    ``forced_general_path``: the runner's one-env-per-copy shortcuts off."""
    spec = MazeSpec.from_text("#######\n#G...G#\n#..S..#\n#G...G#\n#######")
    goals = np.array([spec.index(g) for g in spec.goals])
    agent = TabularHierarchy(spec.n_states, 1, 4, 2, 1.0, 1.0, copies=4)
    env = BatchedGridMaze(spec, 4, max_episode_steps=6)
    params = TabularParams(codes=2, beta=0.0, gamma=0.9)
    runner = HierarchyRunner(
        agent,
        env,
        params,
        None,
        np.random.default_rng(3),
        goals,
        copy_of_env=np.arange(4),
        count_bonus=0.3,
        **options,
    )
    assert runner._own_copies
    runner._own_copies = not forced_general_path
    agent.goal_slot = np.zeros(spec.n_states, dtype=np.int64)  # one goal per copy
    active = np.ones(4, dtype=bool)
    for _ in range(steps):
        active &= ~runner.step(0.1, 0.3, active=active)
        if not active.any():
            runner.sweep_backward()
            active[:] = True
    return agent, env, runner


def test_a_run_that_reports_no_episode_learns_exactly_what_a_reporting_one_learns():
    """The adaptation reads no finished episode: without reports nothing is kept, and the
    tables, the envs and the generator end where a reporting run leaves them."""
    ends = []
    for report in (True, False):
        agent, env, runner = four_goal_adaptation(40, report_episodes=report)
        episodes = runner.take_episodes()
        assert bool(episodes) == report
        ends.append((agent.worker_q, agent.master_q, env.states, runner.rng.random()))
    for reported, silent in zip(*ends, strict=True):
        assert np.array_equal(reported, silent)


def test_one_env_per_copy_shortcuts_learn_exactly_what_the_general_path_learns():
    """With one env per copy no two envs share a table entry or a decision group, so the
    runner skips those checks; forced through the general path (repeat checks, sorting,
    ``np.add.at``) the same run ends with the same tables, counts, envs and generator."""
    ends = []
    for forced in (False, True):
        agent, env, runner = four_goal_adaptation(60, forced, backward_sweep=True)
        tables = (agent.worker_q, agent.worker_visits, agent.master_q, runner.tries)
        ends.append((*tables, env.states, runner.codes, runner.rng.random()))
    for fast, general in zip(*ends, strict=True):
        assert np.array_equal(fast, general)


CORRIDOR = "#######\n#S...G#\n#######"


def corridor_episode(backward_sweep: bool):
    """One episode from Q = 0 at step size 1 along a 5-cell corridor (a random walk: every
    value ties), ended at the goal; the runner and its agent."""
    spec = MazeSpec.from_text(CORRIDOR)
    agent = TabularHierarchy(spec.n_states, spec.n_states, 4, 1)
    env = BatchedGridMaze(spec, 1, max_episode_steps=10_000)
    params = TabularParams(codes=1, beta=0.0, gamma=0.9, worker_lr=1.0)
    goal = [spec.index(spec.goals[0])]
    runner = HierarchyRunner(
        agent,
        env,
        params,
        None,
        np.random.default_rng(0),
        goal,
        backward_sweep=backward_sweep,
    )
    while not runner.step(0.0, 0.0)[0]:
        pass
    if backward_sweep:
        runner.sweep_backward()
    return spec, agent, runner


def test_the_backward_sweep_carries_the_goal_reward_to_the_start_in_one_episode():
    """Online one-step Q-learning values only the last move (the walk met the reward once,
    at its end); the sweep, latest move first at step size 1, gives the start exactly
    gamma^(d - 1), d = 4 moves to the goal, and a greedy walk that takes them."""
    spec, online, _ = corridor_episode(backward_sweep=False)
    start = spec.index(spec.starts[0])
    assert online.worker_q[0, start, 0].max() == 0.0
    spec, swept, runner = corridor_episode(backward_sweep=True)
    assert swept.worker_q[0, start, 0].max() == pytest.approx(0.9**3)
    assert runner._moves == []  # each transition is swept once
    state = start
    for _ in range(4):
        state = spec.transitions[state, swept.worker_q[0, state, 0].argmax()]
    assert state == spec.index(spec.goals[0])


def test_the_count_bonus_prefers_what_the_adaptation_has_not_tried_and_only_when_acting():
    """k / sqrt(1 + n) on top of the values: of two moves 0.01 apart, the better is taken
    first and the other next time (0.3 / sqrt(2) < 0.3 - 0.01); the counts are the moves
    taken; the values learn nothing of the bonus."""
    spec = MazeSpec.from_text(OPEN)
    start = spec.index(spec.starts[0])
    agent = TabularHierarchy(spec.n_states, spec.n_states, 4, 1, 0.0, 0.0)
    agent.worker_q[0, start, 0] = [0.0, 0.5, 0.49, 0.0]
    env = BatchedGridMaze(spec, 1, max_episode_steps=1)
    params = TabularParams(codes=1, beta=0.0, gamma=0.9, worker_lr=0.5)
    goal = [spec.index(spec.goals[0])]
    rng = np.random.default_rng(0)
    runner = HierarchyRunner(agent, env, params, None, rng, goal, count_bonus=0.3)
    runner.step(0.0, 0.0, learn_worker=False)  # one-step episodes from the start
    assert runner.tries[0, start, 0].tolist() == [0, 1, 0, 0]
    runner.step(0.0, 0.0, learn_worker=False)
    assert runner.tries[0, start, 0].tolist() == [0, 1, 1, 0]
    assert agent.worker_q[0, start, 0].tolist() == [0.0, 0.5, 0.49, 0.0]
    plain = HierarchyRunner(agent, env, params, None, np.random.default_rng(0), goal)
    assert plain.tries is None  # training and evaluations act on the values alone
    # an env whose episode is over this round still moves; its moves are not counted
    pair = BatchedGridMaze(spec, 2, max_episode_steps=1)
    runner = HierarchyRunner(agent, pair, params, None, rng, goal * 2, count_bonus=0.3)
    runner.step(0.0, 0.0, learn_worker=False, active=np.array([True, False]))
    assert runner.tries[0, start, 0].tolist() == [0, 1, 0, 0]


@pytest.mark.parametrize("shared", [False, True])
def test_shared_counts_let_a_code_skip_what_another_code_has_tried(shared):
    """Code 0 takes the better of two moves 0.01 apart; then code 1, whose values are the
    same, takes it again when each code counts its own tries, and the other move when the
    codes share one count (0.3 / sqrt(2) < 0.3 - 0.01)."""
    spec = MazeSpec.from_text(OPEN)
    start, goal = spec.index(spec.starts[0]), spec.index(spec.goals[0])
    agent = TabularHierarchy(spec.n_states, spec.n_states, 4, 2, 0.0, 0.0)
    agent.worker_q[0, start] = [0.0, 0.5, 0.49, 0.0]
    env = BatchedGridMaze(spec, 1, max_episode_steps=1)
    params = TabularParams(codes=2, beta=0.0, gamma=0.9, worker_lr=0.5)
    rng = np.random.default_rng(0)
    runner = HierarchyRunner(
        agent, env, params, None, rng, [goal], count_bonus=0.3, shared_counts=shared
    )
    taken = []
    for code in (0, 1):  # one-step episodes from the start, the master made to pick `code`
        agent.master_q[0, start, goal, 2] = np.eye(2)[code]
        counts = runner.tries[0, start, 0 if shared else code]
        before = counts.copy()
        runner.step(0.0, 0.0, learn_worker=False, learn_master=False)
        assert runner.codes[0] == code
        taken.append(int(np.argmax(counts - before)))
    assert taken == ([1, 2] if shared else [1, 1])
    assert runner.tries.shape[2] == (1 if shared else 2)


@pytest.mark.parametrize("beyond", [False, True])
def test_exploring_beyond_experience_follows_the_code_until_it_knows_no_more(beyond):
    """A corridor whose first three cells the code's worker acted in before adapting, every
    value "right" 0.5 and "left" 0.49. Episode 1 walks right to the goal either way (every
    move untried). In episode 2 the plain bonus turns back at once (right tried: 0.5 + 0.3 /
    sqrt(2) < 0.49 + 0.3); beyond experience the code walks right where it knows the way,
    without the bonus, and from the first cell it never acted in the bonus stays on, back
    over the known cells too."""
    spec = MazeSpec.from_text("#########\n#S.....G#\n#########")
    agent = TabularHierarchy(spec.n_states, spec.n_states, 4, 1, 0.0, 0.0)
    agent.worker_q[0, :, 0] = [0.0, 0.0, 0.49, 0.5]  # up, down, left, right
    agent.worker_visits[0, :3, 0, 3] = 5  # its experience: cells 0-2
    env = BatchedGridMaze(spec, 1, max_episode_steps=6)
    params = TabularParams(codes=1, beta=0.0, gamma=0.9)
    goal = [spec.index(spec.goals[0])]
    runner = HierarchyRunner(
        agent,
        env,
        params,
        None,
        np.random.default_rng(0),
        goal,
        record=True,
        count_bonus=0.3,
        explore_beyond_experience=beyond,
    )
    walks = []
    for _ in range(2):
        while not runner.step(0.0, 0.0, learn_worker=False, learn_master=False)[0]:
            pass
        (episode,) = runner.take_episodes()
        walks.append(episode.actions)
    right, left = 3, 2
    assert walks[0] == [right] * 6
    if beyond:
        assert walks[1] == [right, right, right, left, left, left]
    else:
        assert walks[1][0] == left


@pytest.mark.parametrize("least_tried", [False, True])
def test_a_least_tried_master_tries_every_code_once_before_any_twice(least_tried):
    """An unseen goal's codes all at value 0: the least-tried master takes each of the 4
    codes once in 4 one-step episodes and each twice in 8, where random draws (seed 0) take
    one code 4 times in 8 and two codes once; once a code is worth more, it is taken whatever
    its count."""
    spec = MazeSpec.from_text(OPEN)
    start, goal = spec.index(spec.starts[0]), spec.index(spec.goals[0])
    agent = TabularHierarchy(spec.n_states, spec.n_states, 4, 4, 0.0, 0.0)
    env = BatchedGridMaze(spec, 1, max_episode_steps=1)
    params = TabularParams(codes=4, beta=0.0, gamma=0.9)
    runner = HierarchyRunner(
        agent, env, params, None, np.random.default_rng(0), [goal], least_tried_codes=least_tried
    )
    chosen = []
    for _ in range(8):
        runner.step(0.0, 0.0, learn_worker=False, learn_master=False)
        chosen.append(int(runner.codes[0]))
    if least_tried:
        assert sorted(chosen[:4]) == [0, 1, 2, 3] and sorted(chosen[4:]) == [0, 1, 2, 3]
        assert runner.code_tries.tolist() == [[2, 2, 2, 2]]
        agent.master_q[0, start, goal, 4, 1] = 0.1  # code 1 has reached the goal
        for _ in range(3):
            runner.step(0.0, 0.0, learn_worker=False, learn_master=False)
            assert runner.codes[0] == 1
    else:
        assert sorted(np.bincount(chosen, minlength=4).tolist()) == [1, 1, 2, 4]
        assert runner.code_tries is None


def test_repeated_greedy_draws_of_a_goal_choose_their_codes_independently():
    """Zero-shot is averaged over 20 greedy draws per goal: with every code of the goal at
    the same value, the draws must not share one code (they did: envs of one copy at one
    state were one decision). The first draw keeps what a lone draw with the seed chooses."""
    from agents.tabular import greedy_episodes

    spec = MazeSpec.from_text(OPEN)
    goal = spec.index(spec.goals[0])
    agent = TabularHierarchy(spec.n_states, 1, 4, 4, 0.0, 1.0)
    agent.goal_slot = np.zeros(spec.n_states, dtype=np.int64)  # one goal's copy
    params = TabularParams(codes=4, beta=0.0, gamma=0.9)

    def first_codes(draws: int) -> list[int]:
        episodes = greedy_episodes(
            agent, spec, np.full(draws, goal), params, None, 3, copy_of_env=np.zeros(draws, int)
        )
        return [ep.codes[0] for ep in episodes]

    codes = first_codes(40)
    assert sorted(set(codes)) == [0, 1, 2, 3]
    assert codes[0] == first_codes(1)[0]


@pytest.mark.parametrize("seed", [0, 1])
def test_a_goal_reward_above_the_optimism_keeps_the_path_found_once(seed):
    """An optimistic learner (every value 1) walks a 4 x 5 room until it meets the goal; the
    sweep at step size 1 values that walk's moves at gamma^d times the goal's reward. At a
    reward of 1 every untried move beside the path (still 1) outbids them and the greedy
    walk leaves the path; at 100 it keeps it, the shortest one (7 moves)."""
    spec = MazeSpec.from_text("#######\n#S....#\n#.....#\n#.....#\n#....G#\n#######")
    goal = np.array([spec.index(spec.goals[0])])
    params = TabularParams(codes=1, beta=0.0, gamma=0.9, worker_lr=1.0)
    outcomes = []
    for reward in (1.0, 100.0):
        agent = TabularHierarchy(spec.n_states, spec.n_states, 4, 1, 1.0, 1.0)
        env = BatchedGridMaze(spec, 1, max_episode_steps=1000)
        rng = np.random.default_rng(seed)
        runner = HierarchyRunner(
            agent, env, params, None, rng, goal, backward_sweep=True, goal_reward=reward
        )
        while not runner.step(0.0, 0.0)[0]:
            pass
        runner.sweep_backward()
        (walk,) = greedy_episodes(agent, spec, goal, params, None, 14, seed=seed, record=False)
        outcomes.append((walk.success, walk.length))
    assert outcomes == [(False, 14), (True, 7)]


def protocol_runner(method: str, goals: int, record: bool = False, **protocol):
    """The generalisation protocol's runner for ``method`` on the first ``goals`` unseen goals
    of an untrained open-grid run, with ``protocol`` overriding the GeneralizeConfig defaults."""
    from experiments.generalize_grid import adaptation_runner, method_agent, unseen_goal_ids
    from experiments.settings import GeneralizeConfig, GridConfig
    from experiments.train_grid import GridTraining

    training = GridTraining(GridConfig(maze="open", steps=10))
    unseen = unseen_goal_ids(training.spec)[:goals]
    agent, params = method_agent(method, training, unseen, None)
    gen = GeneralizeConfig(**protocol)
    return adaptation_runner(training, agent, params, unseen, gen, record=record)


def test_the_protocol_pays_its_goal_reward_to_every_learner():
    """The protocol's runner scales the env reward by ``adapt_goal_reward``: a recorded
    adaptation episode that reaches its goal returns exactly that reward (the master and
    worker learn from the same terms)."""
    runner = protocol_runner("scratch", 1, record=True, adapt_goal_reward=7.0)
    ended = []
    while not ended:
        runner.step(0.0, 0.0)
        ended = [ep for ep in runner.take_episodes() if ep.success]
    assert ended[0].returns["env"] == 7.0


@pytest.mark.parametrize("on", [True, False])
def test_the_protocol_hands_its_two_rules_to_the_hierarchy(on):
    """Both rules are the protocol's defaults and reach the hierarchy's runner; ``--no-...``
    turns each off (the committed studies pin them off)."""
    rules = (
        {} if on else {"adapt_master_least_tried": False, "adapt_explore_beyond_experience": False}
    )
    runner = protocol_runner("ihrl", 2, **rules)
    assert (runner.code_tries is not None) is on
    assert (runner._experienced is not None) is on


def test_the_fresh_code_is_scratchs_learner_tried_among_the_trained_codes():
    """``--adapt-fresh-code``: one more code, whose worker starts as ``scratch``'s (every value
    at ``worker_init``, nothing experienced, so its episodes explore from the first step) and
    whose master value is every trained code's for the unseen goal, so the least-tried master
    tries each of the K + 1 codes once in the first K + 1 episodes (none reaches a goal 2 moves
    cannot). The trained codes and the master's other values are untouched."""
    from experiments.generalize_grid import (
        adaptation_episode,
        adaptation_runner,
        method_agent,
        unseen_goal_ids,
    )
    from experiments.settings import GeneralizeConfig, GridConfig
    from experiments.train_grid import GridTraining

    training = GridTraining(GridConfig(maze="open", codes=3, steps=10, max_episode_steps=2))
    spec, k = training.spec, training.config.codes
    unseen = unseen_goal_ids(spec)
    unseen = unseen[np.argsort(spec.distances[spec.index(spec.starts[0]), unseen])[-2:]]
    plain, _ = method_agent("ihrl", training, unseen, None)
    agent, params = method_agent("ihrl", training, unseen, None, fresh_code=True)
    assert params.codes == agent.n_codes == k + 1
    np.testing.assert_array_equal(agent.worker_q[:, :, :k], plain.worker_q)
    assert (agent.worker_q[:, :, k] == training.config.worker_init).all()
    assert not agent.worker_visits[:, :, k].any()
    np.testing.assert_array_equal(agent.master_q[..., :k, :k], plain.master_q[..., :k, :])
    np.testing.assert_array_equal(agent.master_q[..., k + 1, :k], plain.master_q[..., k, :])
    assert (agent.master_q[..., k] == 0.0).all()  # adapt_master_init's default
    gen = GeneralizeConfig()
    runner = adaptation_runner(training, agent, params, unseen, gen)
    for _ in range(k + 1):
        adaptation_episode(runner, gen)
    np.testing.assert_array_equal(runner.code_tries, np.ones((2, k + 1)))
    _, mlsh = method_agent("mlsh_warmup", training, unseen, None, fresh_code=True)
    assert mlsh.codes == k  # its workers do not learn while adapting: no fresh code
