"""Algorithm 1 on the grid: tabular master over codes, code-conditioned tabular worker.

Tables carry a leading *copy* axis: training uses one shared copy, while the generalisation
protocol adapts an independent copy per unseen goal, all stepped together in one batch.
"""

from __future__ import annotations

import numpy as np

from agents.episode import TERMS, Episode, Segment
from agents.params import TabularParams
from agents.posterior import PosteriorTrainer, SnippetPosterior
from agents.rewards import RewardTerms, planner_reward, posterior_reward, smdp_target
from envs.grid import BatchedGridMaze


class TabularHierarchy:
    """Master Q[p, s, g, c] and worker Q[p, s, c, a]; ``seen_next`` records observed moves."""

    def __init__(
        self,
        n_states: int,
        n_goals: int,
        n_actions: int,
        n_codes: int,
        master_init: float = 0.0,
        worker_init: float = 0.0,
        copies: int = 1,
    ) -> None:
        self.master_q = np.full((copies, n_states, n_goals, n_codes), master_init)
        self.worker_q = np.full((copies, n_states, n_codes, n_actions), worker_init)
        self.worker_visits = np.zeros((copies, n_states, n_codes, n_actions), dtype=np.int64)
        self.seen_next = np.full((n_states, n_actions), -1, dtype=np.int64)

    TABLES = ("master_q", "worker_q", "worker_visits", "seen_next")

    def state(self) -> dict:
        return {name: getattr(self, name) for name in self.TABLES}

    def load_state(self, state: dict) -> None:
        for name in self.TABLES:
            setattr(self, name, state[name])

    def worker_update(self, cp, s, c, a, reward, s_next, terminated, p: TabularParams) -> None:
        """One Q-learning step per transition (copy, state, code, action) -> next state."""
        q = self.worker_q
        boot = q[cp, s_next, c].max(axis=1) * (1.0 - terminated)
        target = reward + p.gamma * boot
        q_sa = q[cp, s, c, a]
        q[cp, s, c, a] = q_sa + p.worker_lr * (target - q_sa)
        self.worker_visits[cp, s, c, a] += 1

    def master_update(self, cp, s0, g, c, ret, k, s1, term, lr: float, gamma: float) -> None:
        """One SMDP Q-learning step per closed segment: code c taken at s0 for goal g ran k
        steps to s1 (``term``: the episode ended there) and earned discounted return ``ret``."""
        q = self.master_q
        target = smdp_target(ret, k, q[cp, s1, g].max(axis=1), term, gamma)
        q[cp, s0, g, c] += lr * (target - q[cp, s0, g, c])

    def replicate(self, copies: int) -> TabularHierarchy:
        """``copies`` independent clones of copy 0 (one per goal to adapt on)."""
        clone = TabularHierarchy.__new__(TabularHierarchy)
        clone.master_q = np.repeat(self.master_q[:1], copies, axis=0)
        clone.worker_q = np.repeat(self.worker_q[:1], copies, axis=0)
        clone.worker_visits = np.repeat(self.worker_visits[:1], copies, axis=0)
        clone.seen_next = self.seen_next.copy()
        return clone


def epsilon_greedy(values: np.ndarray, epsilon: float, rng: np.random.Generator) -> np.ndarray:
    """Argmax over the last axis, random among ties, uniformly random with prob. epsilon.

    With epsilon == 0 the choice is the plain first-index argmax: greedy evaluation stays
    deterministic and independent of the RNG.
    """
    n, k = values.shape
    if epsilon == 0.0:
        return values.argmax(axis=1)
    best = (values + rng.random((n, k)) * 1e-9).argmax(axis=1)
    explore = rng.random(n) < epsilon
    return np.where(explore, rng.integers(k, size=n), best)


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
        self.traces: list[list[tuple[int, int, int]]] = [[] for _ in range(n)]

    def push_window(self, states: np.ndarray, actions: np.ndarray) -> None:
        self.hist_s = np.roll(self.hist_s, -1, axis=1)
        self.hist_a = np.roll(self.hist_a, -1, axis=1)
        self.hist_s[:, -1], self.hist_a[:, -1] = states, actions

    def add(self, states, actions, codes, terms: RewardTerms) -> None:
        self.t += 1
        self.terms += np.stack([terms.env, terms.posterior, terms.planner], axis=1)
        if self.record:
            for i, trace in enumerate(self.traces):
                trace.append((int(states[i]), int(actions[i]), int(codes[i])))

    def finish(self, idx: np.ndarray, goals, terminated, keep: np.ndarray) -> list[Episode]:
        """End the episodes of envs ``idx``; the ones in ``keep`` are returned as episodes."""
        episodes = []
        for i in idx[keep[idx]]:
            ep = Episode(
                env=int(i),
                goal=int(goals[i]),
                success=bool(terminated[i]),
                length=int(self.t[i]),
                returns=dict(zip(TERMS, self.terms[i].tolist(), strict=True)),
            )
            if self.record:
                ep.states, ep.actions, ep.codes = (
                    list(v) for v in zip(*self.traces[i], strict=True)
                )
            episodes.append(ep)
        for i in idx:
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
    ) -> None:
        self.agent, self.env, self.params, self.rng = agent, env, params, rng
        self.posterior, self.posterior_trainer = posterior, posterior_trainer
        self.goal_pool = np.asarray(goal_pool, dtype=np.int64)
        n = env.n
        self.copy = np.zeros(n, dtype=np.int64) if copy_of_env is None else copy_of_env
        self.record = record
        self.starts = starts
        self.window = params.window
        self._segments: list[tuple[np.ndarray, ...]] = []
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
    ) -> np.ndarray:
        """Advance every env by one step; returns the mask of envs whose episode ended.

        Envs outside ``active`` still move but neither learn nor report episodes (the
        generalisation protocol uses this to give every goal exactly one episode per round).
        """
        env, run = self.env, self.running
        first = run.t == 0
        states, goals = env.states.copy(), env.goals.copy()
        live = np.ones(env.n, dtype=bool) if active is None else active
        previous = self.codes.copy()
        self._choose_codes(states, first, live, eps_master, learn_master)
        actions = epsilon_greedy(
            self.agent.worker_q[self.copy, states, self.codes], eps_worker, self.rng
        )
        nxt, r_env, terminated, truncated = env.step(actions)
        self.agent.seen_next[states, actions] = nxt
        run.push_window(states, actions)
        terms = self._reward_terms(r_env, previous, self.codes, first)
        if learn_worker:
            i = np.flatnonzero(live)
            moved = (self.copy, states, self.codes, actions, terms.total, nxt, terminated)
            self.agent.worker_update(*(v[i] for v in moved), self.params)
        self.seg.add(terms.master, self.params.gamma)
        run.add(states, actions, self.codes, terms)
        done = terminated | truncated
        if done.any():
            if learn_master:
                self._close_segments(done & live, nxt, terminal=terminated)
            idx = np.flatnonzero(done)
            self.episodes += run.finish(idx, goals, terminated, keep=live)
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
        boundary = first | (
            (self.running.t % p.reselect_every == 0) if p.code_mode == "reselect" else first
        )
        if learn_master and (boundary & ~first & live).any():
            self._close_segments(boundary & ~first & live, states, np.zeros_like(first))
        if boundary.any():
            idx = np.flatnonzero(boundary)
            q = self.agent.master_q[self.copy[idx], states[idx], self.env.goals[idx]]
            self.codes[idx] = epsilon_greedy(q, eps_master, self.rng)
            self.seg.start[idx], self.seg.code[idx] = states[idx], self.codes[idx]
            self.seg.ret[idx], self.seg.steps[idx] = 0.0, 0

    def _reward_terms(self, r_env, previous, codes, first) -> RewardTerms:
        p = self.params
        if self.posterior is not None and p.beta != 0.0:
            tokens = self.posterior.tokens(self.running.hist_s, self.running.hist_a)
            log_q = self.posterior.log_probs(tokens)[np.arange(len(codes)), codes]
            r_post = posterior_reward(log_q, p.codes)
            if self.posterior_trainer is not None:
                self.posterior_trainer.add(tokens, codes)
        else:
            r_post = np.zeros_like(r_env)
        r_plan = planner_reward(previous, codes, first)
        return RewardTerms(r_env, r_post, r_plan, p.beta, p.lam)

    def _close_segments(self, mask, end_states, terminal) -> None:
        """Queue the segments of envs in ``mask`` for the master's next update."""
        idx, seg = np.flatnonzero(mask), self.seg
        fields = (self.copy, seg.start, self.env.goals, seg.code, seg.ret, seg.steps, end_states)
        self._segments.append((*(f[idx] for f in fields), terminal[idx].astype(np.float64)))

    def update_master(self) -> None:
        """SMDP Q-learning on the segments collected since the last update, in order."""
        for segments in self._segments:
            self.agent.master_update(*segments, self.params.master_lr, self.params.gamma)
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
) -> list[Episode]:
    """One greedy episode per goal (no exploration, no learning), with full traces, in order.

    Episodes start at ``starts`` (state ids, one per goal) or at the maze's start cells.
    """
    env = BatchedGridMaze(spec, len(goals), max_episode_steps=max_steps)
    runner = HierarchyRunner(
        agent,
        env,
        params,
        posterior,
        np.random.default_rng(0),
        goal_pool=np.asarray(goals),
        copy_of_env=copy_of_env,
        record=True,
        starts=starts,
    )
    finished: dict[int, Episode] = {}
    for _ in range(max_steps):
        runner.step(0.0, 0.0, learn_worker=False, learn_master=False, resample_goals=False)
        for rec in runner.take_episodes():
            finished.setdefault(rec.env, rec)
        if len(finished) == len(goals):
            break
    return [finished[i] for i in range(len(goals))]
