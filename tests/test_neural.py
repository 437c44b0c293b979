"""The neural hierarchy's parts: code-conditioned view, sample-time intrinsic reward, posterior."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.vec_env import DummyVecEnv

from agents.assignment import equipartition_codes
from agents.neural import FeaturePosterior, Hierarchy, NeuralParams
from agents.rewards import posterior_reward
from agents.sb3 import CodeConditionedEnv, IntrinsicReplayBuffer
from envs.grid import GridMaze
from envs.point import PointArena


def arena_hierarchy(seed: int = 0, **overrides) -> tuple[PointArena, Hierarchy]:
    """A small arena hierarchy whose networks start the same in every run of a test (they
    draw from torch's global RNG, which training seeds and a test must too)."""
    world = PointArena(max_episode_steps=30)
    torch.manual_seed(seed)
    return world, Hierarchy(world, NeuralParams(**overrides), seed=seed)


def test_code_is_in_the_worker_observation_and_wrapper_passes_check_env():
    world, h = arena_hierarchy(codes=3)
    env = CodeConditionedEnv(world, h)
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=0, options={"code": 2})
    assert obs["code"] == 2 and set(obs) == {"observation", "code"}
    obs, _, _, _, info = env.step(env.action_space.sample())
    assert obs["code"] == 2 and info["code"] == 2
    assert info["snippet"].shape == (1, h.token_size)


def test_worker_goal_switch_adds_the_goal_key():
    world, h = arena_hierarchy(worker_goal=True)
    obs, _ = CodeConditionedEnv(world, h).reset(seed=0)
    np.testing.assert_allclose(obs["desired_goal"], world.goal)


def test_reselect_mode_charges_the_planner_term_exactly_on_switches():
    world = GridMaze("open", obs_mode="onehot", max_episode_steps=40)
    params = NeuralParams(codes=4, code_mode="reselect", reselect_every=2, lam=0.5, window=3)
    h = Hierarchy(world, params, seed=1)  # master_eps = 1: random codes, so switches happen
    env = CodeConditionedEnv(world, h)
    env.reset(seed=0)
    previous, switches = None, 0
    for _ in range(39):
        _, reward, term, trunc, info = env.step(int(env.np_random.integers(4)))
        switched = previous is not None and info["code"] != previous
        switches += switched
        assert reward == pytest.approx(info["env_reward"] - 0.5 * switched)
        previous = info["code"]
        if term or trunc:
            break
    assert switches > 0


def fill_buffer(
    h: Hierarchy, env: CodeConditionedEnv, n: int, relabel_ratio: float = 0.0, capacity: int = 64
) -> IntrinsicReplayBuffer:
    vec = DummyVecEnv([lambda: env])
    buffer = IntrinsicReplayBuffer(
        capacity,
        vec.observation_space,
        vec.action_space,
        snippet_shape=(h.params.window, h.token_size),
        goal_dim=2,
        relabel_ratio=relabel_ratio,
        ahead=h.params.snippet_ahead,
    )
    buffer.hierarchy = h
    buffer.use_world(env.env)
    vec.action_space.seed(0)  # the same random actions in every run of a test
    obs = vec.reset()
    for _ in range(n):
        action = np.array([vec.action_space.sample()])
        next_obs, reward, done, infos = vec.step(action)
        buffer.add(obs, next_obs, action, reward, done, infos)
        obs = next_obs
    return buffer


def sample_with_rows(buffer: IntrinsicReplayBuffer, n: int, seed: int):
    """The rows SB3 picks for ``buffer.sample(n)`` (drawn first from numpy's global RNG, so
    the same seed replays them), and the samples."""
    np.random.seed(seed)
    rows = np.random.randint(0, buffer.size(), size=n)
    np.random.seed(seed)
    return rows, buffer.sample(n)


def test_intrinsic_reward_is_computed_at_sample_time_from_the_current_posterior():
    world, h = arena_hierarchy(codes=4, beta=0.5)
    buffer = fill_buffer(h, CodeConditionedEnv(world, h), 50)

    def sample():
        np.random.seed(3)  # SB3 draws rows and envs from numpy's global RNG
        return buffer.sample(32).rewards.view(-1).numpy().astype(np.float64)

    before = sample()
    np.random.seed(3)
    rows = np.random.randint(0, buffer.size(), size=32)
    codes = buffer.codes[rows, 0]
    log_q = h.posterior.log_probs(buffer.snippets[rows, 0])[np.arange(32), codes]
    base = buffer.env_rewards[rows, 0] + buffer.planner_terms(rows, 0)
    expected = base + 0.5 * posterior_reward(log_q, h.posterior.log_marginal(codes), 4)
    np.testing.assert_allclose(before, expected, rtol=1e-5, atol=1e-6)
    with torch.no_grad():
        for p in h.posterior.parameters():
            p.add_(torch.randn_like(p))
    after = sample()
    assert not np.allclose(before, after), "the posterior changed but the rewards did not"


@pytest.mark.parametrize("arch", ["mlp", "conv", "gru"])
def test_posterior_learns_to_tell_two_codes_apart(arch):
    """Code 0 pushes +x, code 1 pushes -x: any posterior architecture must separate them."""
    rng = np.random.default_rng(0)
    torch.manual_seed(0)
    n, window, token = 512, 4, 5
    codes = rng.integers(2, size=n)
    snippets = rng.normal(0, 0.3, size=(n, window, token)).astype(np.float32)
    snippets[:, :, 2] += np.where(codes == 1, -1.0, 1.0)[:, None]  # the action's x
    post = FeaturePosterior(token, window, 2, arch, hidden=32)
    opt = torch.optim.Adam(post.parameters(), lr=1e-2)
    for _ in range(150):
        loss = torch.nn.functional.cross_entropy(
            post(torch.as_tensor(snippets)), torch.as_tensor(codes)
        )
        opt.zero_grad()
        loss.backward()
        opt.step()
    accuracy = (post.log_probs(snippets).argmax(1) == codes).mean()
    assert accuracy > 0.95


def collapsed_master(h: Hierarchy) -> None:
    """Make the master's last layer prefer code 0 for every input, by a wide margin."""
    with torch.no_grad():
        last = h.master.net[-1]
        last.weight.zero_()
        last.bias.copy_(torch.tensor([10.0, 0.0, 0.0, 0.0]))


def test_equipartition_master_keeps_every_code_in_use_where_the_greedy_one_collapses():
    """Four arena goals, a master whose values pick code 0 for all of them: the greedy
    master at epsilon 0 sends every goal to code 0; the equipartition master uses every code,
    and differently for different goals."""
    world = PointArena()
    goals = world.goals[::2]
    used = {}
    for assign in ("greedy", "equipartition"):
        h = Hierarchy(world, NeuralParams(codes=4, master_assign=assign), seed=0)
        h.master_eps = 0.0
        with torch.no_grad():  # values differ per goal only slightly: still collapsed on 0
            h.master.net[-1].weight.mul_(0.01)
            h.master.net[-1].bias.copy_(torch.tensor([1.0, 0.0, 0.0, 0.0]))
        env = CodeConditionedEnv(world, h)
        picks = []
        for i in range(200):
            env.reset(seed=i, options={"goal": goals[i % 4]})
            picks.append(env._code)
        used[assign] = set(picks)
    assert used["greedy"] == {0}
    assert used["equipartition"] == {0, 1, 2, 3}


def test_exploring_master_follows_the_codes_evaluation_and_hindsight_give():
    """At epsilon 0 a training episode takes exactly the code evaluation gives its goal, and
    hindsight relabels a goal with that code too: the posterior learns the mapping that is
    evaluated (a soft training assignment taught it another: MI below 0 with a bijection)."""
    world = PointArena()
    goals = world.goals[::2]
    h = Hierarchy(world, NeuralParams(codes=4), seed=0)
    with torch.no_grad():  # collapsed on code 0, as a young network's values can be
        h.master.net[-1].weight.mul_(0.01)
        h.master.net[-1].bias.copy_(torch.tensor([1.0, 0.0, 0.0, 0.0]))
    h.master_eps = 0.0
    train, greedy = CodeConditionedEnv(world, h), CodeConditionedEnv(world, h, explore=False)
    targets = np.stack([world.goal_vector(g) for g in goals])
    for i in range(128):
        goal = goals[i % 4]
        obs, _ = greedy.reset(seed=i, options={"goal": goal})
        evaluated = greedy._code
        relabelled = h.codes_for(h.start_inputs(obs["observation"][None], targets[i % 4][None]))[0]
        train.reset(seed=i, options={"goal": goal})
        if i >= 64:  # the decision window is full
            assert train._code == evaluated == relabelled
    codes = []
    for goal in goals:
        greedy.reset(seed=0, options={"goal": goal})
        codes.append(greedy._code)
    assert sorted(codes) == [0, 1, 2, 3]


def test_greedy_master_is_unchanged_by_the_assignment_rule():
    _, h = arena_hierarchy(codes=4)
    collapsed_master(h)
    x = np.zeros(h.master.net[0].in_features, dtype=np.float32)
    assert h.choose_code(x, explore=False, rng=np.random.default_rng(0)) == 0


def test_hindsight_with_a_goal_seeing_worker_relabels_with_any_point_reached_later():
    """Every sampled transition of a finished episode (ratio 1) gets a goal the episode
    reached at or after it, the master's code for that goal and its env reward."""
    world, h = arena_hierarchy(codes=4, beta=0.0, master_assign="greedy", worker_goal=True)
    world.max_episode_steps = 10
    env = CodeConditionedEnv(world, h)
    buffer = fill_buffer(h, env, 40, relabel_ratio=1.0)  # 4 finished episodes of 10
    rows, samples = sample_with_rows(buffer, 64, seed=0)
    codes = samples.observations["code"].view(-1).numpy().astype(np.int64)
    np.testing.assert_array_equal(codes, samples.next_observations["code"].view(-1).numpy())
    goals = samples.observations["desired_goal"].numpy()
    rewards = samples.rewards.view(-1).numpy()
    for row, code, goal, reward in zip(rows, codes, goals, rewards, strict=True):
        start = row - row % 10
        futures = buffer.next_achieved[row : start + 10, 0]
        (hit,) = np.flatnonzero(np.all(np.isclose(futures, goal, atol=1e-6), axis=1))[:1]
        first = buffer.observations["observation"][start, 0]
        x = np.concatenate([first, futures[hit], np.eye(5, dtype=np.float32)[4]])
        assert code == h.values(x[None])[0].argmax()
        planner = float(buffer.planner_terms(row, 0))
        expected = float(world.compute_reward(buffer.next_achieved[row, 0], goal, None))
        assert reward == pytest.approx(expected + planner)
    assert (rewards == 1.0).any(), "the transition that reached its own future goal is rewarded"
    # ...and terminal there, as the episode would have been with that goal; the others were
    # truncated at 10 steps (no done)
    np.testing.assert_array_equal(samples.dones.view(-1).numpy(), rewards == 1.0)


@pytest.mark.parametrize("share", [1.0, 0.5])
def test_hindsight_that_keeps_the_code_relabels_the_goal_alone(share):
    """``hindsight_keeps_code``: at that share a relabelled transition keeps the code its
    episode acted with (HER inside the code), goal and reward relabelled as ever; the others
    take the master's code for the new goal."""
    world, h = arena_hierarchy(
        codes=4, beta=0.0, master_assign="greedy", worker_goal=True, hindsight_keeps_code=share
    )
    world.max_episode_steps = 10
    buffer = fill_buffer(h, CodeConditionedEnv(world, h), 40, relabel_ratio=1.0)
    rows, samples = sample_with_rows(buffer, 256, seed=0)
    codes = samples.observations["code"].view(-1).numpy().astype(np.int64)
    goals = samples.observations["desired_goal"].numpy().astype(np.float64)
    first = buffer.observations["observation"][rows - rows % 10, 0]
    master = h.codes_for(h.start_inputs(first, goals))
    own = buffer.codes[rows, 0]
    kept = (codes == own) & (codes != master)
    assert np.all((codes == own) | (codes == master))
    assert (master != own).sum() > 50  # the two rules disagree often enough to tell apart
    if share == 1.0:
        np.testing.assert_array_equal(codes, own)
    else:
        assert 0.3 < kept.sum() / (master != own).sum() < 0.7
        assert ((codes == master) & (codes != own)).any()
    moved = np.any(~np.isclose(goals, buffer.observations["desired_goal"][rows, 0]), axis=1)
    assert moved.any(), "the goal is still relabelled"
    rewards = samples.rewards.view(-1).numpy()
    for i, row in enumerate(rows):
        expected = float(world.compute_reward(buffer.next_achieved[row, 0], goals[i], None))
        assert rewards[i] == pytest.approx(expected + buffer.planner_terms(row, 0), abs=1e-6)


def test_hindsight_charges_the_action_penalty_of_the_stored_action():
    """A relabelled reward is the new goal's reward minus the penalty of the action taken,
    the same charge the step paid (the penalty does not depend on the goal)."""
    from envs.goal_env import TrainingReward, action_charge

    world, h = arena_hierarchy(codes=4, beta=0.0, master_assign="greedy", worker_goal=True)
    world.max_episode_steps = 10
    charged = TrainingReward(world, action_penalty=0.5)
    buffer = fill_buffer(h, CodeConditionedEnv(charged, h), 40, relabel_ratio=1.0)
    buffer.use_world(charged, 0.5)
    rows, samples = sample_with_rows(buffer, 64, seed=0)
    goals = samples.observations["desired_goal"].numpy()
    for row, goal, reward in zip(rows, goals, samples.rewards.view(-1).numpy(), strict=True):
        goal_term = float(world.compute_reward(buffer.next_achieved[row, 0], goal, None))
        charge = float(action_charge(buffer.actions[row, 0], 0.5))
        assert charge > 0.0
        planner = float(buffer.planner_terms(row, 0))
        assert reward == pytest.approx(goal_term - charge + planner, abs=1e-6)


def test_hindsight_of_a_code_only_worker_relabels_with_training_goals_reached_later():
    """Without the goal in its view a code means one goal: a transition relabels only when its
    episode reached a training goal later, with that goal's code (balanced over the goals)."""
    world, h = arena_hierarchy(codes=4, beta=0.0)
    world.max_episode_steps = 10
    buffer = fill_buffer(h, CodeConditionedEnv(world, h), 40, relabel_ratio=1.0)
    targets = np.array([[0.2, 0.0], [-0.2, 0.0]])  # far from where random actions go
    buffer.next_achieved[3, 0], buffer.next_achieved[25, 0] = targets
    buffer.set_targets(targets, world.is_success)
    for start in (0, 10, 20, 30):
        buffer._mark_reached(start, 10, 0)
    assert buffer.reached[:, 0].tolist()[:40] == [0] * 4 + [-1] * 16 + [1] * 6 + [-1] * 14
    rows, samples = sample_with_rows(buffer, 128, seed=1)
    codes = samples.observations["code"].view(-1).numpy().astype(np.int64)
    rewards = samples.rewards.view(-1).numpy()
    first = buffer.observations["observation"][rows - rows % 10, 0]
    for i, row in enumerate(rows):
        target = buffer.reached[row, 0]
        if target < 0:
            assert codes[i] == buffer.codes[row, 0]
            continue
        assert codes[i] == h.codes_for(h.start_inputs(first[i : i + 1], targets[target][None]))[0]
        expected = float(world.compute_reward(buffer.next_achieved[row, 0], targets[target], None))
        assert rewards[i] == pytest.approx(expected + buffer.planner_terms(row, 0))


def test_hindsight_of_a_code_only_worker_can_relabel_with_any_training_goal():
    """``code_hindsight = "any"``: every sampled transition of a finished episode (ratio 1)
    takes a training goal whether reached or not, that goal's code from the episode's start
    and its (dense) reward recomputed; every goal is drawn, so codes change."""
    from envs.goal_env import TrainingReward

    world, h = arena_hierarchy(codes=4, beta=0.0, code_hindsight="any")
    world.max_episode_steps = 10
    dense = TrainingReward(world, dense=True)
    buffer = fill_buffer(h, CodeConditionedEnv(dense, h), 40, relabel_ratio=1.0)
    buffer.use_world(dense)
    targets = np.array([[0.2, 0.0], [-0.2, 0.0], [0.0, 0.2]])  # none of them reached
    buffer.set_targets(targets, world.is_success)
    rows, samples = sample_with_rows(buffer, 128, seed=2)
    codes = samples.observations["code"].view(-1).numpy().astype(np.int64)
    rewards = samples.rewards.view(-1).numpy()
    first = buffer.observations["observation"][rows - rows % 10, 0]
    drawn = []
    for i, row in enumerate(rows):
        achieved, planner = buffer.next_achieved[row, 0], buffer.planner_terms(row, 0)
        (goal,) = [
            j
            for j, t in enumerate(targets)
            if rewards[i] == pytest.approx(dense.compute_reward(achieved, t, None) + planner)
        ]
        assert codes[i] == h.codes_for(h.start_inputs(first[i : i + 1], targets[goal][None]))[0]
        drawn.append(goal)
    assert set(drawn) == {0, 1, 2}
    assert (codes != buffer.codes[rows, 0]).any()


def test_goal_dropout_hides_the_goal_from_the_worker_and_names_it_by_a_training_goals_code():
    """``goal_dropout``: an exploring episode hides the goal at that share (evaluation only
    when asked), the extractor then zeroes the standardised goal, and a hidden sampled row
    takes a training goal at random with its code and reward; a shown row keeps its own."""
    from agents.inputs import InputStats
    from agents.sb3 import StandardizedInputs

    world, h = arena_hierarchy(codes=4, beta=0.0, worker_goal=True, goal_dropout=1.0)
    explore, evaluate = CodeConditionedEnv(world, h), CodeConditionedEnv(world, h, explore=False)
    assert explore.reset(seed=0)[0]["goal_seen"] == 0.0
    assert evaluate.reset(seed=0)[0]["goal_seen"] == 1.0
    assert evaluate.reset(seed=0, options={"hide_goal": True})[0]["goal_seen"] == 0.0
    stats = InputStats(
        {"observation": np.zeros(4), "desired_goal": np.zeros(2)},
        {"observation": np.ones(4), "desired_goal": np.full(2, 0.1)},
    )
    extractor = StandardizedInputs(explore.observation_space, stats)

    def features(goal: list[float], seen: float) -> torch.Tensor:
        obs = {
            "observation": torch.zeros(1, 4),
            "code": torch.eye(4)[None, 1],
            "desired_goal": torch.tensor([goal]),
            "goal_seen": torch.tensor([[seen]]),
        }
        return extractor(obs)

    torch.testing.assert_close(features([0.3, -0.2], 0.0), features([-0.1, 0.1], 0.0))
    assert not torch.equal(features([0.3, -0.2], 1.0), features([-0.1, 0.1], 1.0))

    h.params.goal_dropout = 0.5
    world.max_episode_steps = 10
    buffer = fill_buffer(h, CodeConditionedEnv(world, h), 40)  # no HER: shown rows keep theirs
    targets = np.array([[0.2, 0.0], [-0.2, 0.0], [0.0, 0.2]])
    buffer.set_targets(targets, world.is_success)
    rows, samples = sample_with_rows(buffer, 256, seed=1)
    seen = samples.observations["goal_seen"].view(-1).numpy()
    np.testing.assert_array_equal(seen, samples.next_observations["goal_seen"].view(-1).numpy())
    assert 0.3 < seen.mean() < 0.7
    codes = samples.observations["code"].view(-1).numpy().astype(np.int64)
    goals = samples.observations["desired_goal"].numpy()
    rewards = samples.rewards.view(-1).numpy()
    first = buffer.observations["observation"][rows - rows % 10, 0]
    drawn = set()
    for i, row in enumerate(rows):
        if seen[i]:
            assert codes[i] == buffer.codes[row, 0]
            np.testing.assert_array_equal(goals[i], buffer.observations["desired_goal"][row, 0])
            continue
        (goal,) = np.flatnonzero(np.all(np.isclose(targets, goals[i]), axis=1))
        assert codes[i] == h.codes_for(h.start_inputs(first[i : i + 1], targets[goal][None]))[0]
        expected = float(world.compute_reward(buffer.next_achieved[row, 0], targets[goal], None))
        assert rewards[i] == pytest.approx(expected + buffer.planner_terms(row, 0))
        drawn.add(int(goal))
    assert drawn == {0, 1, 2}


def test_ahead_snippets_are_each_steps_own_and_next_tokens_padded_after_the_end():
    """The buffer's sampled windows, the episode's (MI, master bonus) and the tokens the
    wrapper handed over agree: step t reads steps t .. t + L - 1 of its episode; a running
    episode pads after its newest stored step."""
    window, length = 3, 5
    world, h = arena_hierarchy(codes=4, window=window, snippet_ahead=True)
    world.max_episode_steps = length
    env = CodeConditionedEnv(world, h)
    buffer = fill_buffer(h, env, 3 * length + 2)  # three whole episodes, then two steps
    episodes = env.take_episodes()
    assert [ep.length for ep in episodes] == [length] * 3
    tokens = buffer.tokens[: 3 * length + 2, 0]
    assert (tokens[:, -1] == 1.0).all()  # every stored token is a step's, flag set
    for t in range(3 * length + 2):
        end = min((t // length + 1) * length, 3 * length + 2)  # its episode's (stored) end
        expected = np.zeros((window, h.token_size), dtype=np.float32)
        steps = tokens[t : min(t + window, end)]
        expected[: len(steps)] = steps
        (got,) = buffer.snippets_at(np.array([t]), np.array([0]))
        np.testing.assert_array_equal(got, expected)
        if t < 3 * length:
            np.testing.assert_array_equal(episodes[t // length].snippets[t % length], expected)


def test_ahead_snippets_survive_the_buffer_overwriting_their_episodes_start():
    """8 rows, 17 steps of 5-step episodes: row r holds the newest step g with g % 8 == r.
    Step 9 ends an episode whose start was overwritten; 10-14 are a whole one; 15 and 16
    run. Each row's window is its step's, as the episode (or the steps so far) has it."""
    window, length, steps = 3, 5, 17
    world, h = arena_hierarchy(codes=4, window=window, snippet_ahead=True)
    world.max_episode_steps = length
    env = CodeConditionedEnv(world, h)
    buffer = fill_buffer(h, env, steps, capacity=8)
    episodes = env.take_episodes()
    running = buffer.tokens[[15 % 8, 16 % 8], 0]
    for g in range(steps - 8, steps):
        (got,) = buffer.snippets_at(np.array([g % 8]), np.array([0]))
        if g < 3 * length:
            np.testing.assert_array_equal(got, episodes[g // length].snippets[g % length])
        else:
            expected = np.zeros_like(got)
            expected[: steps - g] = running[g - 15 :]
            np.testing.assert_array_equal(got, expected)


def test_hindsight_skips_the_running_episode():
    world, h = arena_hierarchy(codes=4, beta=0.0)
    world.max_episode_steps = 100
    buffer = fill_buffer(h, CodeConditionedEnv(world, h), 20, relabel_ratio=1.0)
    assert (buffer.ep_length[:20, 0] == 0).all()
    samples = buffer.sample(32)
    rows = samples.observations["code"].view(-1).numpy()
    assert set(rows.astype(int)) <= set(buffer.codes[:20, 0].tolist())


def test_master_segment_return_holds_the_posterior_term_the_worker_is_paid():
    # seeded networks and actions: the bonus is clipped at 0, and some untrained posteriors
    # rate a random path's code above the prior at every step (unseeded, this test was flaky)
    world, h = arena_hierarchy(seed=1, codes=4, beta=0.5, master_gamma=0.9)
    world.max_episode_steps = 12
    env = CodeConditionedEnv(world, h)
    env.reset(seed=0)
    env.action_space.seed(0)
    env_rewards, done = [], False
    while not done:
        _, _, term, trunc, info = env.step(env.action_space.sample())
        env_rewards.append(info["env_reward"])
        done = term or trunc
    ((_, code, ret, steps, _, _),) = h.segments
    (episode,) = env.take_episodes()
    bonus = h.intrinsic_reward(episode.snippets, np.full(steps, code))
    discount = 0.9 ** np.arange(steps)
    assert ret == pytest.approx(float(discount @ np.asarray(env_rewards) + 0.5 * discount @ bonus))
    assert (bonus != 0).any()


def test_step_info_deep_copy_shares_the_never_written_arrays():
    """SB3's DummyVecEnv deep-copies every info; ours copies the dict, not its arrays."""
    import copy

    world, h = arena_hierarchy(codes=2)
    env = CodeConditionedEnv(world, h)
    env.reset(seed=0)
    *_, info = env.step(env.action_space.sample())
    clone = copy.deepcopy([info])[0]
    assert clone is not info and clone == info
    assert clone["snippet"] is info["snippet"]


def test_equipartition_gives_each_code_its_share_at_the_best_total_value():
    from agents.assignment import equipartition_codes

    values = np.array([[5.0, 4.0], [5.0, 1.0], [5.0, 0.0], [5.0, 4.5]])  # all prefer code 0
    codes = equipartition_codes(values)
    assert np.bincount(codes, minlength=2).tolist() == [2, 2]
    assert codes.tolist() == [1, 0, 0, 1]
    total = values[np.arange(4), codes].sum()
    assert total == 5 + 5 + 4.0 + 4.5  # the two that lose least by moving take code 1


def test_greedy_equipartition_master_sends_distinct_goals_to_distinct_codes():
    """Four goals, a master whose values prefer code 0 for all of them: after training
    decisions, the greedy codes of the four goals are four different codes."""
    world = PointArena()
    goals = world.goals[::2]
    for seed in range(4):
        h = Hierarchy(world, NeuralParams(codes=4), seed=seed)
        h.master_eps = 0.0
        with torch.no_grad():
            h.master.net[-1].weight.mul_(0.01)
            h.master.net[-1].bias.copy_(torch.tensor([1.0, 0.0, 0.0, 0.0]))
        env = CodeConditionedEnv(world, h)
        for i in range(64):
            env.reset(seed=i, options={"goal": goals[i % 4]})
        greedy = CodeConditionedEnv(world, h, explore=False)
        codes = set()
        for goal in goals:
            greedy.reset(seed=0, options={"goal": goal})
            codes.add(greedy._code)
        assert codes == {0, 1, 2, 3}


def test_greedy_code_is_the_vote_of_a_goals_rows_when_exact_shares_split_them():
    """Identical decision inputs per goal (a grid start), one goal over-represented among
    the recent decisions: the exact shares must move some of its rows to another code, yet
    the greedy code of each goal is the one most of its rows got, four goals four codes."""
    world = PointArena()
    goals = world.goals[::2]
    h = Hierarchy(world, NeuralParams(codes=4), seed=0)
    with torch.no_grad():
        h.master.net[-1].weight.mul_(0.01)
        h.master.net[-1].bias.copy_(torch.tensor([1.0, 0.0, 0.0, 0.0]))
    env = CodeConditionedEnv(world, h, explore=False)
    rows = {}
    for i, goal in enumerate(goals):
        env.reset(seed=0, options={"goal": goal})
        rows[i] = env._seg.start
    counts = [22, 14, 14, 14]  # goal 0 holds more than a code's share of 64
    h.decisions.extend(rows[i] for i, n in enumerate(counts) for _ in range(n))
    codes = equipartition_codes(h.values(np.stack(h.decisions)))
    assert len(set(codes[:22].tolist())) > 1, "the shares split goal 0's rows"
    greedy = [h.choose_code(rows[i], explore=False, rng=np.random.default_rng(0)) for i in rows]
    assert sorted(greedy) == [0, 1, 2, 3]
    assert greedy[0] == np.bincount(codes[:22]).argmax()


def test_flat_her_ends_a_relabelled_transition_where_it_reaches_its_new_goal():
    """SB3's HER keeps the stored done; on a grid, where an agent bumping into a corner stays
    on it, that bootstraps a reached goal's value towards 1 / (1 - gamma) (the flat DQN + HER
    baseline then unlearnt three of four corners)."""
    from stable_baselines3 import DQN

    from agents.sb3 import TerminalHerReplayBuffer

    world = GridMaze("open", obs_mode="onehot", max_episode_steps=30)
    model = DQN(
        "MultiInputPolicy",
        DummyVecEnv([lambda: world]),
        learning_starts=10_000,  # collect only
        replay_buffer_class=TerminalHerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": 4, "copy_info_dict": False},
        seed=0,
    )
    model.learn(600)
    buffer = model.replay_buffer
    rng = np.random.default_rng(0)
    rows, envs = rng.integers(buffer.size(), size=512), np.zeros(512, dtype=np.int64)
    keep = buffer.ep_length[rows, envs] > 0  # finished episodes, as HER samples them
    samples = buffer._get_virtual_samples(rows[keep], envs[keep])
    nxt = samples.next_observations
    reached = world.is_success(nxt["achieved_goal"].numpy(), nxt["desired_goal"].numpy())
    assert reached.sum() > 10
    np.testing.assert_array_equal(samples.dones.view(-1).numpy().astype(bool), reached)
    np.testing.assert_array_equal(samples.rewards.view(-1).numpy(), reached.astype(np.float32))


def test_greedy_code_of_a_goal_drawn_beyond_its_share_is_its_majority_code_from_every_start():
    """Start noise, one goal drawn more often than a code's share among the recent decisions:
    the exact shares move the rows that lose least to another code, and those lie together
    (their starts are alike), so a vote over half a share of neighbours gave starts near them
    the other code (plus maze: one goal's evaluation episodes split over two codes, MI 0.55
    log K). Voting over a whole share, every start of that goal gets its majority code."""
    world = PointArena()
    h = Hierarchy(world, NeuralParams(codes=4), seed=0)
    goals = np.stack([world.goal_vector(g) for g in world.goals[::2]])
    obs_dim = world.observation_space["observation"].shape[0]
    counts = [22, 16, 16, 10]  # the only free slots are code 3's
    which = np.repeat(np.arange(4), counts)
    starts = np.zeros((len(which), obs_dim), dtype=np.float32)
    starts[:, 0] = np.concatenate([np.linspace(0.0, 0.1, n) for n in counts])  # start noise
    x = h.start_inputs(starts, goals[which]).astype(np.float32)

    def values(inputs):  # goal i prefers code i; goal 0 less so the further its start
        near = ((inputs[:, None, obs_dim : obs_dim + 2] - goals[None]) ** 2).sum(-1).argmin(1)
        return 5.0 * np.eye(4)[near] - np.outer(inputs[:, 0] * (near == 0), [1, 0, 0, 0])

    h.values = values
    h.decisions.extend(x)
    assigned = equipartition_codes(values(x))
    assert np.bincount(assigned[:22]).tolist() == [16, 0, 0, 6], "6 of goal 0's rows move"
    greedy = [h.choose_code(row, explore=False, rng=None) for row in x[:22]]
    assert greedy == [0] * 22


@pytest.mark.parametrize("goal_noise", [0.0, 0.01])
def test_a_balanced_window_keeps_a_goal_drawn_less_than_its_share_on_its_own_code(goal_noise):
    """The hand's collapse (goal dropout, 200k steps, seed 0): the newest 64 decisions held
    17, 11, 25 and 11 of the four goals. The exact shares pushed part of the third goal onto
    the second goal's code, which split the second goal's rows, and its vote over a share of
    neighbours took the code of the fourth goal's rows beside it: two goals on one code, one
    code unused. A balanced window gives each goal its newest 16 (of 256 decisions kept) and
    the four goals four codes. The values are the master's, traced from that run. With goals
    drawn with noise (PointMaze's) no two decisions share a goal, so the window groups them by
    the nearest training goal (``goal_anchors``); grouped by equal goals it would be plain."""
    world = PointArena()
    obs_dim = world.observation_space["observation"].shape[0]
    goals = np.array([[0.2, 0.0], [0.0, 0.2], [-0.2, 0.0], [0.0, 0.24]], dtype=np.float32)
    means = np.array(
        [
            [-285, -162, -264, -100],
            [-23, -114, -58, -439],
            [-140, -119, -371, -487],
            [-100, -164, -21, -337],
        ],
        dtype=np.float64,
    )

    def nearest(inputs):
        return ((inputs[:, None, obs_dim : obs_dim + 2] - goals[None]) ** 2).sum(-1).argmin(1)

    def values(inputs):  # each goal's traced mean values
        return means[nearest(inputs)]

    rng = np.random.default_rng(0)
    older = rng.permutation(np.repeat(np.arange(4), 48))
    newest = rng.permutation(np.repeat(np.arange(4), [17, 11, 25, 11]))
    which = np.concatenate([older, newest])
    drawn = goals[which] + rng.uniform(-goal_noise, goal_noise, size=(len(which), 2))
    codes = {}
    for name, balanced, anchors in [
        ("plain", False, None),
        ("by equal goals", True, None),
        ("by training goals", True, goals),
    ]:
        params = NeuralParams(codes=4, assign_balanced_window=balanced)
        h = Hierarchy(world, params, seed=0, goal_anchors=anchors)
        h.values = values
        x = h.start_inputs(np.zeros((len(which), obs_dim), dtype=np.float32), drawn)
        h.decisions.extend(x.astype(np.float32))
        h.decision_codes.extend([-1] * len(x))
        window, _ = h.assignment_window()
        held = np.bincount(nearest(window), minlength=4).tolist()
        queries = h.start_inputs(np.zeros((4, obs_dim), dtype=np.float32), goals)
        codes[name] = h.codes_for(queries).tolist()
        if name == "plain" or (name == "by equal goals" and goal_noise):
            assert held == [17, 11, 25, 11]
            assert codes[name] == [3, 2, 1, 2], "goals 1 and 3 on one code"
        else:
            assert held == [16] * 4
            assert codes[name] == [3, 0, 1, 2]


def test_a_balanced_window_of_goals_never_repeated_is_the_newest_decisions():
    """Where every decision has a goal of its own (goals drawn from a continuum) the balanced
    window takes one of each, the newest ``assign_window``: the plain window."""
    world = PointArena()
    obs_dim = world.observation_space["observation"].shape[0]
    h = Hierarchy(world, NeuralParams(codes=4, assign_balanced_window=True), seed=0)
    goals = np.random.default_rng(0).uniform(-0.3, 0.3, size=(200, 2)).astype(np.float32)
    x = h.start_inputs(np.zeros((200, obs_dim), dtype=np.float32), goals)
    h.decisions.extend(x)
    h.decision_codes.extend(range(200))
    window, own = h.assignment_window()
    np.testing.assert_array_equal(window, x[-64:])
    assert own.tolist() == list(range(136, 200))


def test_assign_memory_keeps_the_mapping_through_a_small_swap_of_values():
    """A goal-seeing worker's values hardly tell codes apart, and while the master relearns
    they swap (arena: every goal's code reshuffled twice in 30k steps, posterior accuracy
    0.94 -> 0.35). With ``assign_memory`` the decisions keep the codes they were given until
    another code's value is clearly better; without it the swap moves the mapping."""
    world = PointArena()
    goals = np.stack([world.goal_vector(g) for g in world.goals[::2]])
    obs_dim = world.observation_space["observation"].shape[0]
    which = np.tile(np.arange(4), 16)
    h0 = Hierarchy(world, NeuralParams(codes=4), seed=0)
    x = h0.start_inputs(np.zeros((64, obs_dim), dtype=np.float32), goals[which])

    def preferring(order):  # goal i's best code is order[i], by 0.1; returns differ by goal
        def values(inputs):
            g = ((inputs[:, None, obs_dim : obs_dim + 2] - goals[None]) ** 2).sum(-1).argmin(1)
            return -10.0 * g[:, None] + 0.1 * np.eye(4)[np.asarray(order)[g]]

        return values

    def codes_after_swap(memory: float) -> list[int]:
        h = Hierarchy(world, NeuralParams(codes=4, assign_memory=memory), seed=0)
        h.master_eps = 0.0
        h.values = preferring([0, 1, 2, 3])
        for row in x:
            h.choose_code(row, explore=True, rng=np.random.default_rng(0))
        assert list(h.decision_codes)[-4:] == [0, 1, 2, 3]
        h.values = preferring([1, 0, 2, 3])  # goals 0 and 1 now prefer each other's code
        return [int(c) for c in h.codes_for(x[:4])]

    assert codes_after_swap(0.0) == [1, 0, 2, 3]
    assert codes_after_swap(0.5) == [0, 1, 2, 3]


def test_adapting_keeps_the_training_assignment_of_goals_to_codes():
    """While adapting to one new goal, its exploring decisions would fill the equipartition's
    recent decisions and be split over every code, so the training goals (whose codes the
    hindsight relabelling asks for) lose theirs. With ``keep_assignment`` the decisions stay
    the training's and so does every goal's code."""
    world = PointArena()
    goals = np.stack([world.goal_vector(g) for g in world.goals[::2]])
    obs_dim = world.observation_space["observation"].shape[0]
    h = Hierarchy(world, NeuralParams(codes=4), seed=0)
    h.master_eps = 0.0
    x = h.start_inputs(np.zeros((64, obs_dim), dtype=np.float32), goals[np.tile(np.arange(4), 16)])

    def values(inputs):  # goal i prefers code i
        near = ((inputs[:, None, obs_dim : obs_dim + 2] - goals[None]) ** 2).sum(-1).argmin(1)
        return np.eye(4)[near]

    h.values = values
    for row in x:
        h.choose_code(row, explore=True, rng=np.random.default_rng(0))
    trained = h.codes_for(x[:4])
    assert sorted(trained.tolist()) == [0, 1, 2, 3]
    new_goal = h.start_inputs(np.zeros((1, obs_dim), dtype=np.float32), goals[:1] + 0.05)[0]

    def after_adapting(keep: bool) -> np.ndarray:
        h.keep_assignment = keep
        window = list(h.decisions)
        for _ in range(64):
            h.choose_code(new_goal, explore=True, rng=np.random.default_rng(0))
        codes = h.codes_for(x[:4])
        h.decisions.clear()
        h.decisions.extend(window)
        return codes

    np.testing.assert_array_equal(after_adapting(keep=True), trained)
    assert len(set(after_adapting(keep=False).tolist())) < 4, "without it the goals lose codes"
