"""Algorithm 1 on the grid: tabular master over codes, code-conditioned tabular worker.

Tables carry a leading *copy* axis: training uses one shared copy, while the generalisation
protocol adapts an independent copy per unseen goal, all stepped together in one batch.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from agents.params import TabularParams
from agents.posterior import PosteriorTrainer, SnippetPosterior
from agents.rewards import RewardTerms, planner_reward, posterior_reward
from envs.grid import BatchedGridMaze

TERMS = ("env", "posterior", "planner")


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


@dataclass
class EpisodeRecord:
    """One finished episode of one env."""

    env: int
    goal: int
    success: bool
    length: int
    states: list[int] = field(default_factory=list)
    actions: list[int] = field(default_factory=list)
    codes: list[int] = field(default_factory=list)
    returns: dict[str, float] = field(default_factory=dict)


def visited_states(spec, ep: EpisodeRecord) -> list[int]:
    """Every state of the episode in order, including the one its last move led to."""
    return [*ep.states, int(spec.transitions[ep.states[-1], ep.actions[-1]])]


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
        self.episodes: list[EpisodeRecord] = []
        self.reset_all()

    # ----------------------------------------------------------------- episode state
    def reset_all(self) -> None:
        n = self.env.n
        goals = self._draw_goals(n) if len(self.goal_pool) != n else self.goal_pool
        self.env.reset(goals=goals, starts=self.starts)
        self.t = np.zeros(n, dtype=np.int64)
        self.codes = np.zeros(n, dtype=np.int64)
        self.hist_s = np.full((n, self.window), -1, dtype=np.int64)
        self.hist_a = np.full((n, self.window), -1, dtype=np.int64)
        self.seg_start = self.env.states.copy()
        self.seg_code = np.zeros(n, dtype=np.int64)
        self.seg_return = np.zeros(n)
        self.seg_len = np.zeros(n, dtype=np.int64)
        self.ep_terms = np.zeros((n, 3))
        self._traces: list[list[tuple[int, int, int]]] = [[] for _ in range(n)]

    EPISODE_STATE = (
        "t",
        "codes",
        "hist_s",
        "hist_a",
        "seg_start",
        "seg_code",
        "seg_return",
        "seg_len",
        "ep_terms",
    )

    def state(self) -> dict:
        """The episodes in progress and the segments not yet learned from (exact resume)."""
        return {
            **{name: getattr(self, name) for name in self.EPISODE_STATE},
            "segments": list(self._segments),
            "vector_steps": self._vector_steps,
            "traces": self._traces,
            "episodes": [dataclasses.asdict(ep) for ep in self.episodes],
            "env": self.env.state(),
        }

    def load_state(self, state: dict) -> None:
        for name in self.EPISODE_STATE:
            setattr(self, name, state[name])
        self._segments = list(state["segments"])
        self._vector_steps = state["vector_steps"]
        self._traces = [[tuple(step) for step in trace] for trace in state["traces"]]
        self.episodes = [EpisodeRecord(**ep) for ep in state["episodes"]]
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
        agent, p, env = self.agent, self.params, self.env
        states, goals, cp = env.states.copy(), env.goals.copy(), self.copy
        first = self.t == 0
        boundary = first | (
            (self.t % p.reselect_every == 0) if p.code_mode == "reselect" else first
        )
        live = np.ones(env.n, dtype=bool) if active is None else active
        if learn_master and (boundary & ~first & live).any():
            self._close_segments(boundary & ~first & live, states, np.zeros_like(first))
        previous = self.codes.copy()
        if boundary.any():
            idx = np.flatnonzero(boundary)
            q = agent.master_q[cp[idx], states[idx], goals[idx]]
            self.codes[idx] = epsilon_greedy(q, eps_master, self.rng)
            self.seg_start[idx], self.seg_code[idx] = states[idx], self.codes[idx]
            self.seg_return[idx], self.seg_len[idx] = 0.0, 0
        codes = self.codes
        actions = epsilon_greedy(agent.worker_q[cp, states, codes], eps_worker, self.rng)
        nxt, r_env, terminated, truncated = env.step(actions)
        agent.seen_next[states, actions] = nxt

        self.hist_s = np.roll(self.hist_s, -1, axis=1)
        self.hist_a = np.roll(self.hist_a, -1, axis=1)
        self.hist_s[:, -1], self.hist_a[:, -1] = states, actions
        terms = self._reward_terms(r_env, previous, codes, first)
        reward = terms.total

        if learn_worker:
            i = np.flatnonzero(live)
            ci, si, ki, ai, ni = cp[i], states[i], codes[i], actions[i], nxt[i]
            boot = agent.worker_q[ci, ni, ki].max(axis=1) * (1.0 - terminated[i])
            target = reward[i] + p.gamma * boot
            q_sa = agent.worker_q[ci, si, ki, ai]
            agent.worker_q[ci, si, ki, ai] = q_sa + p.worker_lr * (target - q_sa)
            agent.worker_visits[ci, si, ki, ai] += 1

        self.seg_return += p.gamma**self.seg_len * terms.master
        self.seg_len += 1
        self.t += 1
        self.ep_terms += np.stack([terms.env, terms.posterior, terms.planner], axis=1)
        if self.record:
            for i in range(env.n):
                self._traces[i].append((int(states[i]), int(actions[i]), int(codes[i])))

        done = terminated | truncated
        if done.any():
            if learn_master:
                self._close_segments(done & live, nxt, terminal=terminated)
            self._finish_episodes(np.flatnonzero(done), goals, terminated, resample_goals, live)
        self._vector_steps += 1
        if learn_master and self._vector_steps % p.master_update_every == 0:
            self.update_master()
        return done

    def _reward_terms(self, r_env, previous, codes, first) -> RewardTerms:
        p = self.params
        if self.posterior is not None and p.beta != 0.0:
            tokens = self.posterior.tokens(self.hist_s, self.hist_a)
            log_q = self.posterior.log_probs(tokens)[np.arange(len(codes)), codes]
            r_post = posterior_reward(log_q, p.codes)
            if self.posterior_trainer is not None:
                self.posterior_trainer.add(tokens, codes)
        else:
            r_post = np.zeros_like(r_env)
        r_plan = planner_reward(previous, codes, first)
        return RewardTerms(r_env, r_post, r_plan, p.beta, p.lam)

    def _close_segments(self, mask, end_states, terminal) -> None:
        idx = np.flatnonzero(mask)
        self._segments.append(
            (
                self.copy[idx],
                self.seg_start[idx],
                self.env.goals[idx].copy(),
                self.seg_code[idx],
                self.seg_return[idx],
                self.seg_len[idx],
                end_states[idx].copy(),
                terminal[idx].astype(np.float64),
            )
        )

    def update_master(self) -> None:
        """SMDP Q-learning on the segments collected since the last update, in order."""
        q, p = self.agent.master_q, self.params
        for cp, s0, g, c, ret, k, s1, term in self._segments:
            boot = q[cp, s1, g].max(axis=1) * (1.0 - term)
            target = ret + p.gamma**k * boot
            q[cp, s0, g, c] += p.master_lr * (target - q[cp, s0, g, c])
        self._segments.clear()

    def _finish_episodes(self, idx, goals, terminated, resample_goals, live) -> None:
        for i in idx[live[idx]]:
            rec = EpisodeRecord(
                env=int(i),
                goal=int(goals[i]),
                success=bool(terminated[i]),
                length=int(self.t[i]),
                returns=dict(zip(TERMS, self.ep_terms[i].tolist(), strict=True)),
            )
            if self.record:
                trace = self._traces[i]
                rec.states = [s for s, _, _ in trace]
                rec.actions = [a for _, a, _ in trace]
                rec.codes = [c for _, _, c in trace]
            self.episodes.append(rec)
        for i in idx:
            self._traces[i] = []
        if resample_goals and len(self.goal_pool) != self.env.n:
            self.env.goals[idx] = self._draw_goals(len(idx))
        self.t[idx] = 0
        self.hist_s[idx] = -1
        self.hist_a[idx] = -1
        self.ep_terms[idx] = 0.0

    def take_episodes(self) -> list[EpisodeRecord]:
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
) -> list[EpisodeRecord]:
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
    finished: dict[int, EpisodeRecord] = {}
    for _ in range(max_steps):
        runner.step(0.0, 0.0, learn_worker=False, learn_master=False, resample_goals=False)
        for rec in runner.take_episodes():
            finished.setdefault(rec.env, rec)
        if len(finished) == len(goals):
            break
    return [finished[i] for i in range(len(goals))]
