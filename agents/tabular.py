"""Algorithm 1 on the grid: tabular master over codes, code-conditioned tabular worker.

Tables carry a leading *copy* axis: training uses one shared copy, while the generalisation
protocol adapts an independent copy per unseen goal, all stepped together in one batch.
"""

from __future__ import annotations

import numpy as np

from agents.assignment import equipartition_codes
from agents.episode import TERMS, Episode, Segment
from agents.params import TabularParams
from agents.posterior import PosteriorTrainer, SnippetPosterior
from agents.rewards import RewardTerms, planner_reward, posterior_reward, smdp_target
from envs.grid import BatchedGridMaze


class TabularHierarchy:
    """Master Q[p, s, g, h, c] and worker Q[p, s, c, a]; ``seen_next`` records observed moves.

    ``h`` is the code being followed when the master decides (``K`` at an episode's first
    step: none yet), so the planner's switch penalty is a function of the master's state.
    ``goal_slot`` maps goal ids to the master's goal axis: every goal has its own rows while
    training; a per-goal adaptation copy keeps only its own goal's rows (slot 0), so a maze
    with hundreds of unseen goals does not copy the whole table hundreds of times.
    """

    def __init__(
        self,
        n_states: int,
        n_goals: int,
        n_actions: int,
        n_codes: int,
        master_init: float = 0.0,
        worker_init: float = 0.0,
        copies: int = 1,
        switch_cost: float = 0.0,
    ) -> None:
        self.n_codes = n_codes
        self.master_q = np.full((copies, n_states, n_goals, n_codes + 1, n_codes), master_init)
        # optimism only for an episode's first choice (held = none): a decision while following
        # a code (re-select mode) starts from 0 for keeping it and from the planner's certain
        # -lambda for a switch, so a switch must earn its place. Optimistic switches would send
        # every goal's episodes through every other code's worker, which then learns the wrong
        # goal (win rate 0.375-0.625 on open_8goals).
        self.master_q[..., :n_codes, :] = -switch_cost * (1.0 - np.eye(n_codes))
        self.worker_q = np.full((copies, n_states, n_codes, n_actions), worker_init)
        self.worker_visits = np.zeros((copies, n_states, n_codes, n_actions), dtype=np.int64)
        self.seen_next = np.full((n_states, n_actions), -1, dtype=np.int64)
        self.goal_slot = np.arange(n_goals)

    TABLES = ("master_q", "worker_q", "worker_visits", "seen_next", "goal_slot")

    def state(self) -> dict:
        return {name: getattr(self, name) for name in self.TABLES}

    def load_state(self, state: dict) -> None:
        for name in self.TABLES:
            setattr(self, name, state[name])
        self.n_codes = self.worker_q.shape[2]

    def master_values(self, cp, s, g, held) -> np.ndarray:
        """(n, K) master values of deciding at state s for goal g while following ``held``."""
        return self.master_q[cp, s, self.goal_slot[g], held]

    def worker_update(
        self,
        cp,
        s,
        c,
        a,
        reward,
        s_next,
        terminated,
        gamma: float,
        lr: float,
        one_per_copy: bool = False,
    ) -> None:
        """One Q-learning step per transition (copy, state, code, action) -> next state, in
        batch order: a transition repeating an earlier one's entry waits for the next round,
        so every transition counts (a fancy-index write keeps one per entry).
        ``one_per_copy``: the caller knows every transition has its own copy, so no entry
        repeats (the check is skipped)."""
        q = self.worker_q
        rounds = (
            [slice(None)]
            if one_per_copy
            else sequential_rounds(np.ravel_multi_index((cp, s, c, a), q.shape))
        )
        for i in rounds:
            boot = q[cp[i], s_next[i], c[i]].max(axis=1) * (1.0 - terminated[i])
            target = reward[i] + gamma * boot
            q_sa = q[cp[i], s[i], c[i], a[i]]
            q[cp[i], s[i], c[i], a[i]] = q_sa + lr * (target - q_sa)
        if len(rounds) == 1:  # no entry repeats
            self.worker_visits[cp, s, c, a] += 1
        else:
            np.add.at(self.worker_visits, (cp, s, c, a), 1)

    def master_update(
        self, segments: tuple, lr: float, gamma: float, one_per_copy: bool = False
    ) -> None:
        """One SMDP Q-learning step per closed segment ``(cp, s0, g, h, c, ret, k, s1, term)``:
        code c, chosen at s0 for goal g while following h, ran k steps to s1 (``term``: the
        episode ended there, nothing to bootstrap) and earned discounted return ``ret``; at
        s1 the code being followed is c. Repeated entries are applied in turn, as above
        (``one_per_copy`` as there)."""
        cp, s0, g, h, c, ret, k, s1, term = segments
        q, slot = self.master_q, self.goal_slot[g]
        rounds = (
            [slice(None)]
            if one_per_copy
            else sequential_rounds(np.ravel_multi_index((cp, s0, slot, h, c), q.shape))
        )
        for i in rounds:
            boot = q[cp[i], s1[i], slot[i], c[i]].max(axis=1)
            target = smdp_target(ret[i], k[i], boot, term[i], gamma)
            entry = (cp[i], s0[i], slot[i], h[i], c[i])
            q[entry] += lr * (target - q[entry])

    def replicate(self, copies: int, goals: np.ndarray | None = None) -> TabularHierarchy:
        """``copies`` independent clones of copy 0; with ``goals`` (one per copy) copy j keeps
        only goal j's master rows."""
        clone = TabularHierarchy.__new__(TabularHierarchy)
        clone.n_codes = self.n_codes
        if goals is None:
            clone.master_q = np.repeat(self.master_q[:1], copies, axis=0)
            clone.goal_slot = self.goal_slot.copy()
        else:
            rows = self.master_q[0][:, self.goal_slot[np.asarray(goals)]]  # (S, copies, ...)
            clone.master_q = np.ascontiguousarray(np.moveaxis(rows, 1, 0)[:, :, None])
            clone.goal_slot = np.zeros_like(self.goal_slot)
        clone.worker_q = np.repeat(self.worker_q[:1], copies, axis=0)
        clone.worker_visits = np.repeat(self.worker_visits[:1], copies, axis=0)
        clone.seen_next = self.seen_next.copy()
        return clone


def sequential_rounds(keys: np.ndarray) -> list[np.ndarray | slice]:
    """Positions of a batch, split into rounds in which no key repeats, keeping batch order
    within each key: round r holds every key's (r + 1)-th occurrence. A batch without a
    repeat is one round, the whole batch (a slice: views, no copies)."""
    if distinct(keys):
        return [slice(None)]
    order = np.argsort(keys, kind="stable")
    ranked = keys[order]
    first = np.r_[True, ranked[1:] != ranked[:-1]]
    group_start = np.maximum.accumulate(np.where(first, np.arange(len(keys)), 0))
    rank = np.empty(len(keys), dtype=np.int64)
    rank[order] = np.arange(len(keys)) - group_start
    return [np.flatnonzero(rank == r) for r in range(rank.max() + 1)]


def increasing(keys: np.ndarray) -> bool:
    """Whether the keys are strictly increasing: distinct and already sorted, as a batch
    with one env per copy is."""
    return bool((keys[1:] > keys[:-1]).all())


def distinct(keys: np.ndarray) -> bool:
    """Whether no key repeats; a batch already in order needs no sort."""
    if increasing(keys):
        return True
    ranked = np.sort(keys)
    return not (ranked[1:] == ranked[:-1]).any()


def goals_per_copy(copy: np.ndarray, goals: np.ndarray, copies: int) -> list[np.ndarray]:
    """Each copy's distinct goals, sorted (one sort for all copies)."""
    pairs = np.unique(np.stack([copy, goals], axis=1), axis=0)  # sorted by copy, then goal
    return np.split(pairs[:, 1], np.searchsorted(pairs[:, 0], np.arange(1, copies)))


def epsilon_greedy(values: np.ndarray, epsilon: float, rng: np.random.Generator) -> np.ndarray:
    """Argmax over the last axis, uniformly random among exact ties, uniformly random with
    prob. epsilon. Ties are broken from ``rng`` (seeded) in every choice, greedy ones too:
    a first-index argmax would make untrained rows all pick action / code 0."""
    n, k = values.shape
    ties = values == values.max(axis=1, keepdims=True)
    best = (ties * (rng.random((n, k)) + 1e-12)).argmax(axis=1)
    if epsilon == 0.0:
        return best
    explore = rng.random(n) < epsilon
    return np.where(explore, rng.integers(k, size=n, dtype=np.int64), best)


def least_tried_first(values: np.ndarray, tries: np.ndarray) -> np.ndarray:
    """``values`` (n, K) with only each row's least tried (``tries``) of its highest values
    left highest, the others at -inf: among codes no value tells apart, a systematic search
    takes one not tried yet instead of drawing again at random."""
    best = values == values.max(axis=1, keepdims=True)
    fewest = np.where(best, tries, np.iinfo(np.int64).max).min(axis=1, keepdims=True)
    return np.where(best & (tries == fewest), values, -np.inf)


def visited_states(spec, ep: Episode) -> list[int]:
    """Every state of the episode in order, including the one its last move led to."""
    return [*ep.states, int(spec.transitions[ep.states[-1], ep.actions[-1]])]


class RunningEpisodes:
    """What the current episode of each of ``n`` batched envs has gathered so far: its step
    count, the window of the last (state, action) pairs the posterior reads, the summed
    reward terms and, when recording, the full trace."""

    FIELDS = ("t", "hist_s", "hist_a", "terms", "traces")

    def __init__(self, n: int, window: int, record: bool) -> None:
        self.record = record
        self.t = np.zeros(n, dtype=np.int64)
        self.hist_s = np.full((n, window), -1, dtype=np.int64)
        self.hist_a = np.full((n, window), -1, dtype=np.int64)
        self.terms = np.zeros((n, len(TERMS)))
        self.traces: list[list[tuple]] = [[] for _ in range(n)]  # (s, a, c, *rewards)

    def push_window(self, states: np.ndarray, actions: np.ndarray) -> None:
        for hist, latest in ((self.hist_s, states), (self.hist_a, actions)):
            hist[:, :-1] = hist[:, 1:]  # numpy buffers overlapping copies
            hist[:, -1] = latest

    def add(self, states, actions, codes, terms: RewardTerms) -> None:
        self.t += 1
        for column, term in enumerate((terms.env, terms.posterior, terms.planner)):
            self.terms[:, column] += term
        if self.record:
            learned = np.stack(terms.weighted(), axis=1)  # the terms as the worker adds them
            for i, trace in enumerate(self.traces):
                trace.append((int(states[i]), int(actions[i]), int(codes[i]), *learned[i]))

    def finish(self, idx: np.ndarray, goals, terminated, keep: np.ndarray) -> list[Episode]:
        """End the episodes of envs ``idx``; the ones in ``keep`` are returned as episodes."""
        kept = idx[keep[idx]]
        episodes = []
        if len(kept):
            columns = (kept, goals[kept], terminated[kept], self.t[kept], self.terms[kept])
            episodes = [
                Episode(
                    env=i, goal=g, success=ok, length=t, returns=dict(zip(TERMS, r, strict=True))
                )
                for i, g, ok, t, r in zip(*(c.tolist() for c in columns), strict=True)
            ]
        if self.record:
            for ep in episodes:
                states, actions, codes, *rewards = zip(*self.traces[ep.env], strict=True)
                ep.states, ep.actions, ep.codes = list(states), list(actions), list(codes)
                ep.rewards = [list(r) for r in zip(*rewards, strict=True)]
            for i in idx.tolist():
                self.traces[i] = []
        self.t[idx] = 0
        self.hist_s[idx] = -1
        self.hist_a[idx] = -1
        self.terms[idx] = 0.0
        return episodes

    def state(self) -> dict:
        return {name: getattr(self, name) for name in self.FIELDS}

    def load_state(self, state: dict) -> None:
        for name in self.FIELDS:
            setattr(self, name, state[name])
        self.traces = [[tuple(step) for step in trace] for trace in state["traces"]]


class HierarchyRunner:
    """Steps ``n`` batched grid envs with the hierarchy, composing rewards and learning online."""

    def __init__(
        self,
        agent: TabularHierarchy,
        env: BatchedGridMaze,
        params: TabularParams,
        posterior: SnippetPosterior | None,
        rng: np.random.Generator,
        goal_pool: np.ndarray,
        copy_of_env: np.ndarray | None = None,
        posterior_trainer: PosteriorTrainer | None = None,
        record: bool = False,
        starts: np.ndarray | None = None,
        count_bonus: float = 0.0,
        backward_sweep: bool = False,
        shared_counts: bool = False,
        report_episodes: bool = True,
        explore_beyond_experience: bool = False,
        least_tried_codes: bool = False,
        draw_rng: np.random.Generator | None = None,
        goal_reward: float = 1.0,
    ) -> None:
        """``count_bonus``, ``shared_counts``, ``explore_beyond_experience``,
        ``least_tried_codes`` and ``backward_sweep``: the adaptation's exploration and sweep (see
        :class:`experiments.settings.GeneralizeConfig`); off in training. Without
        ``report_episodes`` no finished episode is kept for :meth:`take_episodes` (a run that
        never reads them would hold every one, and the garbage collector would walk them all
        again and again). ``draw_rng``: the tie-breaks of the master's choices for envs that
        repeat another env's (copy, state), so repeated greedy draws of one goal choose their
        codes independently (default: ``rng``). ``goal_reward``: the env reward's scale (the
        adaptation's, for every learner alike; 1 in training)."""
        self.agent, self.env, self.params, self.rng = agent, env, params, rng
        self.draw_rng = rng if draw_rng is None else draw_rng
        self.posterior, self.posterior_trainer = posterior, posterior_trainer
        self.goal_pool = np.asarray(goal_pool, dtype=np.int64)
        n = env.n
        self.copy = np.zeros(n, dtype=np.int64) if copy_of_env is None else copy_of_env
        self.record = record
        self.report_episodes = report_episodes
        self.starts = starts
        self.window = params.window
        copies = 1 + int(self.copy.max())
        if copy_of_env is not None and len(self.goal_pool) == n:  # a copy: its envs' goals
            pools = goals_per_copy(self.copy, self.goal_pool, copies)
        else:
            pools = [np.unique(self.goal_pool)] * copies
        self._copy_goals = pools
        # each copy's only goal (the generalisation protocol), or None
        self._only_goal = np.concatenate(pools) if all(len(g) == 1 for g in pools) else None
        # one env per copy, in copy order (the protocol's adaptation): every set of decisions
        # is its own groups, in order, and no two envs share a table entry
        self._own_copies = increasing(self.copy)
        self._segments: list[tuple[np.ndarray, ...]] = []
        self.count_bonus, self.goal_reward = count_bonus, goal_reward
        # the bonus's counts: per (copy, state, code, action), or over every code (one slot)
        shape = agent.worker_q.shape
        counted = (shape[0], shape[1], 1, shape[3]) if shared_counts else shape
        self.tries = np.zeros(counted, dtype=np.int64) if count_bonus else None
        self._shared_slot = np.zeros(n, dtype=np.int64) if shared_counts else None
        # where each code's worker acted before this run (its training), and which episodes
        # have reached a state beyond it: only those get the bonus
        self._experienced = (
            agent.worker_visits.sum(axis=-1) > 0 if explore_beyond_experience else None
        )
        self._beyond = np.zeros(n, dtype=bool)
        # each copy's episodes so far under each code, for a master that tries the least tried
        self.code_tries = np.zeros((copies, params.codes), np.int64) if least_tried_codes else None
        self._moves: list[tuple[np.ndarray, ...]] | None = [] if backward_sweep else None
        self._vector_steps = 0
        self.episodes: list[Episode] = []
        self.reset_all()

    # ----------------------------------------------------------------- episode state
    def reset_all(self) -> None:
        n = self.env.n
        goals = self._draw_goals(n) if len(self.goal_pool) != n else self.goal_pool
        self.env.reset(goals=goals, starts=self.starts)
        self.running = RunningEpisodes(n, self.window, self.record)
        self.codes = np.zeros(n, dtype=np.int64)
        zeros = np.zeros(n, dtype=np.int64)
        self.seg = Segment(self.env.states.copy(), zeros.copy(), np.zeros(n), zeros.copy())
        self.seg.held = np.full(n, self.params.codes, dtype=np.int64)

    def state(self) -> dict:
        """The episodes in progress and the segments not yet learned from (exact resume)."""
        return {
            "running": self.running.state(),
            "codes": self.codes,
            "segment": vars(self.seg),
            "segments": list(self._segments),
            "vector_steps": self._vector_steps,
            "episodes": [vars(ep) for ep in self.episodes],
            "env": self.env.state(),
        }

    def load_state(self, state: dict) -> None:
        self.running.load_state(state["running"])
        self.codes = state["codes"]
        self.seg = Segment(**state["segment"])
        self._segments = list(state["segments"])
        self._vector_steps = state["vector_steps"]
        self.episodes = [Episode(**ep) for ep in state["episodes"]]
        self.env.load_state(state["env"])

    def _draw_goals(self, k: int) -> np.ndarray:
        return self.goal_pool[self.rng.integers(len(self.goal_pool), size=k)]

    # ----------------------------------------------------------------- one vector step
    def step(
        self,
        eps_master: float,
        eps_worker: float,
        learn_worker: bool = True,
        learn_master: bool = True,
        resample_goals: bool = True,
        active: np.ndarray | None = None,
        worker_lr: float | None = None,
    ) -> np.ndarray:
        """Advance every env by one step; returns the mask of envs whose episode ended.
        ``worker_lr``: the worker's step size now (default ``params.worker_lr``).

        Envs outside ``active`` still move but neither learn nor report episodes (the
        generalisation protocol uses this to give every goal exactly one episode per round).
        """
        env, run = self.env, self.running
        first = run.t == 0
        states = env.states.copy()
        live = np.ones(env.n, dtype=bool) if active is None else active
        previous = self.codes.copy()
        self._choose_codes(states, first, live, eps_master, learn_master)
        values = self.agent.worker_q[self.copy, states, self.codes]
        if self.tries is not None:  # optimism for what this adaptation has not tried yet
            slot = self.codes if self._shared_slot is None else self._shared_slot
            tried = (self.copy, states, slot)
            bonus = self.count_bonus / np.sqrt(1.0 + self.tries[tried])
            if self._experienced is not None:  # the code carries the episode where it knows
                self._beyond &= ~first
                self._beyond |= ~self._experienced[self.copy, states, self.codes]
                bonus = np.where(self._beyond[:, None], bonus, 0.0)
            values = values + bonus
        actions = epsilon_greedy(values, eps_worker, self.rng)
        if self.tries is not None:  # the moves of envs that are done this round do not count
            if self._own_copies:  # no two envs share an entry: a plain write counts each
                self.tries[(*tried, actions)] += live
            else:
                np.add.at(self.tries, tuple(v[live] for v in (*tried, actions)), 1)
        nxt, r_env, terminated, truncated = env.step(actions)
        if self.goal_reward != 1.0:
            r_env = r_env * self.goal_reward
        self.agent.seen_next[states, actions] = nxt
        if self.posterior is not None:  # the window is what the posterior reads
            run.push_window(states, actions)
        done = terminated | truncated
        terms = self._reward_terms(r_env, previous, self.codes, first, done)
        if learn_worker:
            moved = (self.copy, states, self.codes.copy(), actions, terms.total, nxt, terminated)
            if not live.all():
                i = np.flatnonzero(live)
                moved = tuple(v[i] for v in moved)
            lr = self.params.worker_lr if worker_lr is None else worker_lr
            self.agent.worker_update(*moved, self.params.gamma, lr, self._own_copies)
            if self._moves is not None:
                self._moves.append((*moved, lr))
        if learn_master:
            self.seg.add(terms.master, self.params.gamma)
        run.add(states, actions, self.codes, terms)
        if done.any():
            if learn_master:
                # fixed mode: a truncated episode is over for the master too; its end state
                # is never a decision state, so its values never train (nothing to bootstrap)
                ended = terminated | truncated if self.params.code_mode == "fixed" else terminated
                self._close_segments(done & live, nxt, terminal=ended)
            idx = np.flatnonzero(done)
            reported = live if self.report_episodes else np.zeros_like(live)
            self.episodes += run.finish(idx, env.goals, terminated, keep=reported)
            if resample_goals and len(self.goal_pool) != env.n:
                env.goals[idx] = self._draw_goals(len(idx))
        self._vector_steps += 1
        if learn_master and self._vector_steps % self.params.master_update_every == 0:
            self.update_master()
        return done

    def _choose_codes(self, states, first, live, eps_master: float, learn_master: bool) -> None:
        """At a decision point (an episode's first step, and every m steps in re-select mode)
        close the running segment and let the master pick the next code."""
        p = self.params
        boundary = first
        if p.code_mode == "reselect":
            boundary = first | (self.running.t % p.reselect_every == 0)
            if learn_master and (boundary & ~first & live).any():
                self._close_segments(boundary & ~first & live, states, np.zeros_like(first))
        idx = np.flatnonzero(boundary)
        if len(idx):
            held = np.where(first[idx], p.codes, self.codes[idx])
            # the equipartition balances the goals' assignment to codes at each episode's
            # start; a re-selection is the master's own choice given the code it follows
            balanced = first[idx] & (p.master_assign == "equipartition")
            if balanced.any():
                b = idx[balanced]
                self.codes[b] = self._equipartition(b, states[b], held[balanced], eps_master)
            if not balanced.all():
                own = idx[~balanced]
                goals = self.env.goals[own]
                q = self.agent.master_values(self.copy[own], states[own], goals, held[~balanced])
                if self.code_tries is not None:  # an episode's first choice
                    fresh = first[own]
                    q[fresh] = least_tried_first(q[fresh], self.code_tries[self.copy[own[fresh]]])
                self.codes[own] = epsilon_greedy(q, eps_master, self.rng)
            if self.code_tries is not None:
                chosen = idx[first[idx] & live[idx]]
                np.add.at(self.code_tries, (self.copy[chosen], self.codes[chosen]), 1)
            seg = self.seg
            seg.start[idx], seg.code[idx], seg.held[idx] = states[idx], self.codes[idx], held
            seg.ret[idx], seg.steps[idx] = 0.0, 0

    def _equipartition(self, idx, states, held, eps_master: float) -> np.ndarray:
        """Codes for the decisions ``idx``: per (copy, state, followed code), the best
        assignment of the copy's goals to codes with no code beyond its share; exact ties
        broken at random (seeded), a uniform code with prob. ``eps_master``."""
        cps, hs = self.copy[idx], held
        # each decision its own group, in order? (with one env per copy, the copy says so)
        keys = None if self._own_copies else self._decision_keys(cps, states, hs)
        in_order = increasing(cps if keys is None else keys)
        if in_order:
            which = np.arange(len(idx))
        else:
            if keys is None:
                keys = self._decision_keys(cps, states, hs)
            keys, which = np.unique(keys, return_inverse=True)  # sorted like (copy, state, held)
            cps, states, hs = np.unravel_index(keys, self._decision_shape)
        if self._only_goal is not None:
            # (the generalisation protocol) each group's best code, in one batch, with the
            # tie noise the loop below would draw, in the same order
            q = self.agent.master_values(cps, states, self._only_goal[cps], hs)
            noise = self.rng.random(q.shape)
            if self.code_tries is not None:
                q = least_tried_first(q, self.code_tries[cps])
            codes = (q + 1e-9 * noise).argmax(axis=1)
            codes = codes if in_order else codes[which]
            if len(which) > len(q):  # several envs of one copy decide at one state (repeated
                # greedy draws): each breaks the ties on its own; the first of each group
                # keeps what a lone env would draw, the others draw from ``draw_rng``
                _, first_of_group = np.unique(which, return_index=True)
                again = np.setdiff1d(np.arange(len(which)), first_of_group)
                own = self.draw_rng.random((len(again), q.shape[1]))
                codes[again] = (q[which[again]] + 1e-9 * own).argmax(axis=1)
        else:
            codes = np.empty(len(idx), dtype=np.int64)
            groups = zip(cps.tolist(), states.tolist(), hs.tolist(), strict=True)
            for i, (cp, s, h) in enumerate(groups):
                goals = self._copy_goals[cp]
                n = len(goals)
                q = self.agent.master_values(np.full(n, cp), np.full(n, s), goals, np.full(n, h))
                q = q + 1e-9 * self.rng.random(q.shape)  # random among exact ties
                assigned = equipartition_codes(q)
                rows = np.flatnonzero(which == i)
                codes[rows] = assigned[np.searchsorted(goals, self.env.goals[idx[rows]])]
        explore = self.rng.random(len(idx)) < eps_master
        # drawn at eps 0 too; the explicit dtype is the default's, without its lookup
        uniform = self.rng.integers(self.params.codes, size=len(idx), dtype=np.int64)
        return np.where(explore, uniform, codes) if eps_master else codes

    @property
    def _decision_shape(self) -> tuple[int, int, int]:
        return len(self._copy_goals), self.agent.worker_q.shape[1], self.params.codes + 1

    def _decision_keys(self, cps, states, held) -> np.ndarray:
        """One key per (copy, state, followed code): the groups of the equipartition."""
        return np.ravel_multi_index((cps, states, held), self._decision_shape)

    def _reward_terms(self, r_env, previous, codes, first, done) -> RewardTerms:
        p = self.params
        if self.posterior is not None and p.beta != 0.0:
            r_post = self._posterior_terms(codes, done)
        else:
            r_post = np.zeros_like(r_env)
        r_plan = planner_reward(previous, codes, first)
        return RewardTerms(r_env, r_post, r_plan, p.beta, p.lam)

    def _posterior_terms(self, codes, done) -> np.ndarray:
        """Each snippet's posterior reward, paid once, at the step that completes it: the
        window ending here. Ahead, a window is a step's snippet only once it is full (it
        starts L - 1 steps back), and an episode's last step also pays for the windows that
        start in its last L - 1 steps, padded after its end; every step's snippet of
        :func:`agents.metrics.snippets_of` is then paid exactly once."""
        run, posterior = self.running, self.posterior
        tokens = posterior.tokens(run.hist_s, run.hist_a)
        if not posterior.ahead:
            return self._score(tokens, codes)
        window, steps = self.window, run.t + 1  # each episode's steps, this one included
        rows = np.flatnonzero(steps >= window)
        snippets = tokens[rows]
        ended = np.flatnonzero(done)
        if len(ended) and window > 1:
            # the window starting j steps before the end: the last j pairs, then pads
            tails = np.full((len(ended), window - 1, window), posterior.pad, dtype=np.int64)
            for j in range(1, window):
                tails[:, j - 1, :j] = tokens[ended, window - j :]
            # (row, j - 1) of the windows that start inside their episode
            row, j = np.nonzero(np.arange(1, window) <= steps[ended, None])
            rows = np.concatenate([rows, ended[row]])
            snippets = np.concatenate([snippets, tails[row, j]])
        r_post = np.zeros(len(codes))
        np.add.at(r_post, rows, self._score(snippets, codes[rows]))
        return r_post

    def _score(self, tokens: np.ndarray, codes: np.ndarray) -> np.ndarray:
        """log q(c | snippet) - log p(c), capped (:func:`posterior_reward`); the snippets join
        the posterior's training data."""
        log_q = self.posterior.log_probs(tokens)[np.arange(len(codes)), codes]
        if self.posterior_trainer is not None:
            self.posterior_trainer.add(tokens, codes)
        return posterior_reward(log_q, self.posterior.log_marginal(codes), self.params.codes)

    def _close_segments(self, mask, end_states, terminal) -> None:
        """Queue the segments of envs in ``mask`` for the master's next update."""
        idx, seg = np.flatnonzero(mask), self.seg
        fields = (self.copy, seg.start, self.env.goals, seg.held, seg.code, seg.ret, seg.steps)
        fields += (end_states,)
        self._segments.append((*(f[idx] for f in fields), terminal[idx].astype(np.float64)))

    def sweep_backward(self) -> None:
        """Apply the worker transitions since the last sweep once more, latest first: a
        reward found at an episode's end reaches its first state in one sweep (nothing
        without ``backward_sweep``)."""
        if self._moves is None:
            return
        for *move, lr in reversed(self._moves):
            self.agent.worker_update(*move, self.params.gamma, lr, self._own_copies)
        self._moves.clear()

    def update_master(self) -> None:
        """SMDP Q-learning on the segments collected since the last update, in order."""
        for segments in self._segments:
            self.agent.master_update(
                segments, self.params.master_lr, self.params.gamma, self._own_copies
            )
        self._segments.clear()

    def take_episodes(self) -> list[Episode]:
        episodes, self.episodes = self.episodes, []
        return episodes


def greedy_episodes(
    agent: TabularHierarchy,
    spec,
    goals: np.ndarray,
    params: TabularParams,
    posterior: SnippetPosterior | None,
    max_steps: int,
    copy_of_env: np.ndarray | None = None,
    starts: np.ndarray | None = None,
    seed: int = 0,
    record: bool = True,
) -> list[Episode]:
    """One greedy episode per goal (no exploration, no learning), in order; with full traces
    unless ``record`` is off (outcomes only: several times faster).

    Episodes start at ``starts`` (state ids, one per goal) or at the maze's first start cell;
    ``seed`` draws the tie-breaks among equal values.
    """
    if starts is None:
        starts = np.full(len(goals), spec.index(spec.starts[0]))
    env = BatchedGridMaze(spec, len(goals), max_episode_steps=max_steps)
    runner = HierarchyRunner(
        agent,
        env,
        params,
        posterior,
        np.random.default_rng(seed),
        goal_pool=np.asarray(goals),
        copy_of_env=copy_of_env,
        record=record,
        starts=starts,
        draw_rng=np.random.default_rng([seed, 1]),  # a goal's repeated draws: their own codes
    )
    finished: dict[int, Episode] = {}
    pending = np.ones(len(goals), dtype=bool)  # an env that is done moves on, unreported
    for _ in range(max_steps):
        runner.step(
            0.0, 0.0, learn_worker=False, learn_master=False, resample_goals=False, active=pending
        )
        for rec in runner.take_episodes():
            finished[rec.env] = rec
            pending[rec.env] = False
        if not pending.any():
            break
    return [finished[i] for i in range(len(goals))]
