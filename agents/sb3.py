"""The hierarchy's seams into Stable-Baselines3, all in one place; SB3 itself stays unmodified.

* :class:`CodeConditionedEnv`, a wrapper that lets the master pick the code (at reset, and every
  m steps in re-select mode), keeps the snippet window and hands both to the buffer in ``info``;
* :class:`IntrinsicReplayBuffer`, which stores the env + planner reward apart from the snippet
  and adds the posterior reward **at sample time**, so it stays fresh as the posterior learns;
* :class:`StandardizedInputs`, the worker's input standardisation (a features extractor);
* :class:`HierarchyCallback`, the update schedule: the posterior every few steps, the master at
  a slower timescale, an evaluation hook;
* checkpoint helpers that read and write the buffer and the worker as data.
"""

from __future__ import annotations

import zipfile
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import DictReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.save_util import load_from_zip_file, recursive_setattr
from stable_baselines3.common.torch_layers import CombinedExtractor
from torch import nn

from agents.episode import Episode, Segment
from agents.inputs import InputStats, Standardize
from agents.neural import Hierarchy, master_input
from envs.goal_env import action_charge


class StepInfo(dict):
    """A step's ``info`` whose deep copy is a shallow one. SB3's DummyVecEnv deep-copies every
    info; the arrays this wrapper puts there (the snippet, the achieved goal) are fresh each
    step and never written afterwards, so copying them costs time and changes nothing."""

    def __deepcopy__(self, memo: dict) -> StepInfo:
        return StepInfo(self)


class StandardizedInputs(CombinedExtractor):
    """SB3's own dict-observation extractor, each key with statistics standardised first
    (:mod:`agents.inputs`); passed as the policy's ``features_extractor_class``. A
    ``goal_seen`` of 0 (``goal_dropout``) zeroes the standardised goal: the worker then acts
    on its observation and code alone."""

    def __init__(self, observation_space: spaces.Dict, stats: InputStats) -> None:
        super().__init__(observation_space)
        self.inputs = nn.ModuleDict(
            {
                key: Standardize(stats.centre[key], stats.scale[key])
                for key in observation_space.spaces
                if key in stats.centre
            }
        )

    def forward(self, observations: dict) -> torch.Tensor:
        inputs = {k: self.inputs[k](v) if k in self.inputs else v for k, v in observations.items()}
        if "goal_seen" in inputs:
            inputs["desired_goal"] = inputs["desired_goal"] * inputs["goal_seen"]
        return super().forward(inputs)


class TerminalHerReplayBuffer(HerReplayBuffer):
    """SB3's HER for worlds that end an episode on success (every :class:`MultiGoalEnv`): a
    relabelled transition that reaches its new goal is terminal, as it would have been had
    that goal been the episode's. SB3 keeps the stored done, which suits fixed-length tasks
    but here bootstraps past the goal: a world where the agent can stay on the goal (a grid
    corner, a mass hovering in the goal disc) then inflates Q towards r / (1 - gamma)."""

    def _get_virtual_samples(self, batch_indices, env_indices, env=None):
        samples = super()._get_virtual_samples(batch_indices, env_indices, env)
        nxt = samples.next_observations
        (reached,) = self.env.env_method(
            "compute_terminated",
            nxt["achieved_goal"].cpu().numpy(),
            nxt["desired_goal"].cpu().numpy(),
            None,
            indices=[0],
        )
        reached = torch.as_tensor(np.asarray(reached), dtype=samples.dones.dtype)
        dones = torch.maximum(samples.dones, reached.to(samples.dones.device).view(-1, 1))
        return samples._replace(dones=dones)


class CodeConditionedEnv(gym.Wrapper):
    """The worker's view of a multi-goal world: its observation plus the master's code.

    ``info`` carries what the buffer needs to recompute the intrinsic reward later: the snippet
    ending at this step and the code that acted. The returned reward is env + lambda * planner;
    the posterior term is added by :class:`IntrinsicReplayBuffer` when the step is sampled.
    """

    def __init__(self, env: gym.Env, hierarchy: Hierarchy, explore: bool = True) -> None:
        super().__init__(env)
        self.hierarchy, self.explore = hierarchy, explore
        p = hierarchy.params
        inner = env.observation_space
        keys = {"observation": inner["observation"], "code": spaces.Discrete(p.codes)}
        if p.worker_goal:
            keys["desired_goal"] = inner["desired_goal"]
        if p.goal_dropout:  # 1: the worker sees the goal; 0: hidden, the code alone names it
            keys["goal_seen"] = spaces.Box(0.0, 1.0, (1,), np.float32)
        self.observation_space = spaces.Dict(keys)
        self.finished: list[Episode] = []
        self._obs: dict = {}
        self._goal_dim = int(np.prod(inner["achieved_goal"].shape))
        self._discrete = isinstance(env.action_space, spaces.Discrete)

    def _worker_obs(self, obs: dict) -> dict:
        out = {"observation": obs["observation"], "code": self._code}
        if self.hierarchy.params.worker_goal:
            out["desired_goal"] = obs["desired_goal"]
        if self.hierarchy.params.goal_dropout:
            out["goal_seen"] = np.array([self._goal_seen], dtype=np.float32)
        return out

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        h = self.hierarchy
        self._tokens = self._token_rows(64)
        self._obs, self._t = obs, 0
        forced = (options or {}).get("code")
        x = master_input(obs, h.params.codes, h.params.codes)  # following no code yet
        if forced is None:
            self._code = h.choose_code(x, self.explore, self.np_random)
        else:
            self._code = int(forced)
        self._prev_code = self._code
        if not h.params.goal_dropout:
            self._goal_seen = 1.0
        elif self.explore:
            self._goal_seen = float(self.np_random.uniform() >= h.params.goal_dropout)
        else:  # evaluation shows the goal unless asked to drive the code alone
            self._goal_seen = 0.0 if (options or {}).get("hide_goal") else 1.0
        self._seg = Segment(x, self._code)
        goal = np.asarray(obs["desired_goal"]).copy()
        self._episode = Episode(goal, False, 0, returns={"env": 0.0, "planner": 0.0})
        if not self.explore:  # evaluation episodes keep the path, for figures and recordings
            self._episode.positions.append(np.asarray(obs["achieved_goal"]).copy())
        return self._worker_obs(obs), info

    def _token_rows(self, steps: int) -> np.ndarray:
        """The episode's snippet tokens: L - 1 zero rows (before the start), then one row per
        step, its valid flag set ahead. Step t's snippet is the view of rows t .. t + L - 1;
        rows are written once, so every view handed out stays what it was."""
        p = self.hierarchy.params
        rows = np.zeros((p.window - 1 + steps, self.hierarchy.token_size), dtype=np.float32)
        rows[p.window - 1 :, -1] = 1.0
        return rows

    def snippets(self, start: int, stop: int) -> np.ndarray:
        """(stop - start, L, D) snippets of steps start .. stop - 1 of the running episode:
        step t's is rows t .. t + L - 1, read through strides (a third of the time
        ``sliding_window_view`` takes, which checks its arguments at every call). With
        ``snippet_ahead`` step t's is its own and the next L - 1 steps' tokens, padded after
        the end: known only once the episode has ended, when it is asked for."""
        window = self.hierarchy.params.window
        if not 0 <= start <= stop <= self._t:  # strides do not check
            raise IndexError(f"snippets {start}..{stop} outside the episode's {self._t} steps")
        if self.hierarchy.params.snippet_ahead:
            steps = self._tokens[window - 1 + start : window - 1 + self._t]
            rows = np.concatenate([steps, np.zeros((window - 1, steps.shape[1]), steps.dtype)])
        else:
            rows = self._tokens[start:]
        shape = (stop - start, window, rows.shape[1])
        strides = (rows.strides[0], *rows.strides)
        return np.lib.stride_tricks.as_strided(rows, shape, strides, writeable=False).copy()

    def _close_segment(
        self, obs: dict, terminal: bool, episode_snippets: np.ndarray | None = None
    ) -> np.ndarray:
        """Queue the running segment for the master; returns its input at ``obs``.
        ``episode_snippets``: the whole episode's, where already built (at its end)."""
        seg, h = self._seg, self.hierarchy
        x = master_input(obs, seg.code, h.params.codes)
        if self.explore:
            ret = seg.ret + h.params.beta * self._segment_bonus(seg, episode_snippets)
            h.segments.append((seg.start, seg.code, ret, seg.steps, x, float(terminal)))
        return x

    def _segment_bonus(self, seg: Segment, episode_snippets: np.ndarray | None) -> float:
        """The segment's discounted posterior reward under the posterior of now: the master
        maximises the worker's whole objective, so it prefers codes whose behaviour the
        posterior recognises where they are used (which binds one code to one goal)."""
        if self.hierarchy.params.beta == 0.0:
            return 0.0
        start = self._t - seg.steps
        if episode_snippets is None:
            snippets = self.snippets(start, self._t)
        else:
            snippets = episode_snippets[start:]
        bonus = self.hierarchy.intrinsic_reward(snippets, np.full(seg.steps, seg.code))
        return float(np.sum(self.hierarchy.params.master_gamma ** np.arange(seg.steps) * bonus))

    def _next_snippet(self, action) -> np.ndarray:
        """Write this step's token (achieved goal, action; the flag is set) and return the
        (L, D) snippet ending with it."""
        t, window = self._t, self.hierarchy.params.window
        if t + window > len(self._tokens):  # grow: old views keep the old rows
            grown = self._token_rows(2 * (len(self._tokens) - window + 1))
            grown[: len(self._tokens)] = self._tokens
            self._tokens = grown
        token, g = self._tokens[t + window - 1], self._goal_dim
        token[:g] = self._obs["achieved_goal"]
        if self._discrete:
            token[g + int(action)] = 1.0
        else:
            token[g:-1] = action
        return self._tokens[t : t + window]

    def step(self, action):
        h, p = self.hierarchy, self.hierarchy.params
        snippet = self._next_snippet(action)
        obs, env_reward, terminated, truncated, info = self.env.step(action)
        env_reward, code = float(env_reward), self._code
        planner = -1.0 if code != self._prev_code else 0.0
        reward = env_reward + p.lam * planner
        info = StepInfo(
            info,
            snippet=snippet,
            code=code,
            env_reward=env_reward,
            achieved_goal=obs["achieved_goal"],
        )
        self._seg.add(reward, p.master_gamma)
        ep = self._episode
        returns = ep.returns
        returns["env"] += env_reward
        returns["planner"] += planner
        ep.codes.append(code)
        if not self.explore:  # per-step records for figures and recordings only
            ep.positions.append(np.asarray(obs["achieved_goal"]).copy())
            ep.rewards.append([env_reward, 0.0, p.lam * planner])  # posterior: at sampling
        self._obs, self._t, self._prev_code = obs, self._t + 1, code
        if terminated or truncated:
            ep.snippets = self.snippets(0, self._t)
            # fixed mode: a truncated episode is over for the master too (see agents.tabular)
            ending = terminated or (truncated and p.code_mode == "fixed")
            self._close_segment(obs, ending, ep.snippets)
            ep.success, ep.length = bool(info.get("is_success", terminated)), self._t
            self.finished.append(ep)
        elif p.code_mode == "reselect" and self._t % p.reselect_every == 0:
            x = self._close_segment(obs, False)
            self._code = h.choose_code(x, self.explore, self.np_random)
            self._seg = Segment(x, self._code)
        return self._worker_obs(obs), reward, terminated, truncated, info

    def take_episodes(self) -> list[Episode]:
        done, self.finished = self.finished, []
        return done


def find_wrapper(env: gym.Env, cls: type):
    """The ``cls`` wrapper inside ``env``'s wrappers (a Monitor, say), or None."""
    while not isinstance(env, cls):
        if not isinstance(env, gym.Wrapper):
            return None
        env = env.env
    return env


def code_wrapper(env: gym.Env) -> CodeConditionedEnv:
    """The :class:`CodeConditionedEnv` inside ``env``'s wrappers."""
    return find_wrapper(env, CodeConditionedEnv)


class IntrinsicReplayBuffer(DictReplayBuffer):
    """A DictReplayBuffer whose sampled rewards add beta * posterior reward, computed then,
    and which relabels the worker's code in hindsight.

    The stored reward slot holds each transition's flat id (exact in float32 below 2**24), so
    after SB3's own ``_get_samples`` picks rows and envs, the id finds the snippet, code and
    reward terms of exactly those transitions. Hindsight (``relabel_ratio`` > 0, like HER's
    ``future`` strategy with k = ratio / (1 - ratio)): a sampled transition of a finished
    episode takes a goal the episode reached at or after it (a code-only worker: a training
    goal reached later, or with ``code_hindsight = "any"`` any training goal), the code the
    master assigns to that goal from the episode's start (or, at the share
    ``hindsight_keeps_code``, the code it acted with), and the env reward recomputed for
    that goal; the posterior term is then computed for the new code. A relabelled transition
    that reaches its goal is terminal (see :class:`TerminalHerReplayBuffer`); others keep the
    stored done.
    """

    def __init__(
        self,
        *args,
        snippet_shape: tuple[int, int],
        goal_dim: int,
        relabel_ratio: float = 0.0,
        ahead: bool = False,
        **kwargs,
    ) -> None:
        super().__init__(*args, **kwargs)
        if self.buffer_size * self.n_envs >= 2**24:
            raise ValueError("IntrinsicReplayBuffer holds at most 2**24 transitions")
        shape = (self.buffer_size, self.n_envs)
        self.window, self.ahead = snippet_shape[0], ahead
        if ahead:  # each step's own token; its snippet is built from the next rows when read
            self.tokens = np.zeros((*shape, snippet_shape[1]), dtype=np.float32)
            self.steps_left = np.zeros(shape, dtype=np.int64)  # to its episode's end; 0: running
        else:  # each step's window of the last L tokens, as the wrapper handed it over
            self.snippets = np.zeros((*shape, *snippet_shape), dtype=np.float32)
        self.env_rewards = np.zeros(shape, dtype=np.float32)
        self.worker_rewards = np.zeros(shape, dtype=np.float32)  # env + lambda * planner
        self.next_achieved = np.zeros((*shape, goal_dim), dtype=np.float32)
        self.ep_start = np.zeros(shape, dtype=np.int64)
        self.ep_length = np.zeros(shape, dtype=np.int64)  # 0 while running or overwritten
        self._current_ep_start = np.zeros(self.n_envs, dtype=np.int64)
        self.reached = np.full(shape, -1, dtype=np.int64)  # training goal reached from here
        self.targets = np.zeros((0, goal_dim))
        self.target_success: Callable | None = None
        self.relabel_ratio = relabel_ratio
        self._env_ids = np.arange(self.n_envs, dtype=np.float32)
        self.hierarchy: Hierarchy | None = None
        self.compute_reward: Callable | None = None  # see use_world
        self.compute_terminated: Callable | None = None
        self.action_penalty = 0.0

    def use_world(self, world: gym.Env, action_penalty: float = 0.0) -> None:
        """Relabelled rewards and terminations from ``world`` (its training reward: step cost
        and dense shaping included; the action penalty, which no goal changes, from the
        stored actions)."""
        self.compute_reward = world.get_wrapper_attr("compute_reward")
        self.compute_terminated = world.get_wrapper_attr("compute_terminated")
        self.action_penalty = action_penalty

    def set_targets(self, goals: np.ndarray, is_success: Callable) -> None:
        """The training goals (as ``desired_goal`` vectors) a code-only worker relabels with;
        episodes stored before a change no longer relabel."""
        self.targets, self.target_success = np.asarray(goals, dtype=np.float64), is_success
        self.reached[:] = -1

    def _mark_reached(self, start: int, length: int, e: int) -> None:
        """For each step of a finished episode, the first training goal reached at or after it."""
        if self.target_success is None or not len(self.targets):
            return
        rows = np.arange(start, start + length) % self.buffer_size
        hits = self.target_success(self.next_achieved[rows, e][:, None, :], self.targets[None])
        hit_steps = np.where(hits.any(axis=1), np.arange(length), length)
        next_hit = np.minimum.accumulate(hit_steps[::-1])[::-1]  # first hit at or after t
        goal = np.argmax(hits[np.minimum(next_hit, length - 1)], axis=1)
        self.reached[rows, e] = np.where(next_hit < length, goal, -1)

    def planner_terms(self, pos: np.ndarray, e: np.ndarray) -> np.ndarray:
        """lambda * planner of transitions (pos, e): the stored reward less the env's, in
        float32 as both are stored."""
        return self.worker_rewards[pos, e] - self.env_rewards[pos, e]

    @property
    def codes(self) -> np.ndarray:
        """(buffer, envs) codes that acted: the observations' own, stored once."""
        return self.observations["code"][..., 0]

    def add(self, obs, next_obs, action, reward, done, infos) -> None:
        """Also: the worker bootstraps under the code that acted (each code's worker is its
        own option; a re-selection is the master's business), as on the grid. Runs at every
        env step: one write per array, the planner term derived only when sampled."""
        pos = self.pos
        for e, info in enumerate(infos):
            if self.full and self.ep_length[pos, e]:  # overwriting an old episode: retire it
                end = self.ep_start[pos, e] + self.ep_length[pos, e]
                self.ep_length[np.arange(pos, end) % self.buffer_size, e] = 0
            if self.ahead:
                self.tokens[pos, e] = info["snippet"][-1]
            else:
                self.snippets[pos, e] = info["snippet"]
            self.env_rewards[pos, e] = info["env_reward"]
            self.next_achieved[pos, e] = info["achieved_goal"].reshape(-1)
        self.worker_rewards[pos] = reward
        self.ep_start[pos] = self._current_ep_start
        if self.ahead:
            self.steps_left[pos] = 0
        super().add(obs, next_obs, action, pos * self.n_envs + self._env_ids, done, infos)
        if self.hierarchy is None or self.hierarchy.params.code_mode == "reselect":
            # a re-selection put the next code in next_obs (fixed mode: it is the acting one)
            self.next_observations["code"][pos] = self.observations["code"][pos]
        for e in range(self.n_envs):
            if done[e]:
                self._end_episode(e)

    def _end_episode(self, e: int) -> None:
        """Env ``e``'s episode is complete: record its length on every step, for hindsight."""
        start = self._current_ep_start[e]
        length = (self.pos - start) % self.buffer_size or self.buffer_size
        rows = np.arange(start, start + length) % self.buffer_size
        self.ep_length[rows, e] = length
        if self.ahead:
            self.steps_left[rows, e] = np.arange(length, 0, -1)
        self._mark_reached(start, length, e)
        self._current_ep_start[e] = self.pos

    def _get_samples(self, batch_inds, env=None):
        samples = super()._get_samples(batch_inds, env)
        ids = samples.rewards.view(-1).cpu().numpy().astype(np.int64)
        pos, e = np.divmod(ids, self.n_envs)
        codes = self.codes[pos, e].copy()
        env_reward = self.env_rewards[pos, e].astype(np.float64)
        h = self.hierarchy
        finished = self.ep_length[pos, e] > 0
        relabel = (np.random.uniform(size=len(pos)) < self.relabel_ratio) & finished
        hidden = np.zeros(len(pos), dtype=bool)
        if h is not None and h.params.goal_dropout:
            hidden = (np.random.uniform(size=len(pos)) < h.params.goal_dropout) & finished
            relabel |= hidden
        if h is not None and relabel.any():
            rows = np.flatnonzero(relabel)
            rows, codes[rows], env_reward[rows], goals, reached = self._hindsight(
                rows, pos[rows], e[rows], hidden[rows]
            )
            relabel[:] = False
            relabel[rows] = True
            samples = self._with_codes(samples, codes, relabel, goals, rows, reached)
        if h is not None and h.params.goal_dropout:
            samples = self._with_goal_seen(samples, hidden)
        reward = env_reward + self.planner_terms(pos, e)
        if h is not None and h.params.beta != 0.0:
            reward = reward + h.params.beta * h.intrinsic_reward(self.snippets_at(pos, e), codes)
        rewards = torch.as_tensor(reward, dtype=torch.float32, device=self.device).view(-1, 1)
        return samples._replace(rewards=rewards)

    def snippets_at(self, pos: np.ndarray, e: np.ndarray) -> np.ndarray:
        """(B, L, D) snippets of transitions (pos, e). Ahead: a transition's own token and
        the next L - 1 of its episode, padded after the end; an episode still running pads
        after its newest stored step. A stored row outlives the rows after it (the buffer
        overwrites in order), so a finished episode's windows stay whole."""
        if not self.ahead:
            return self.snippets[pos, e]
        left = self.steps_left[pos, e]
        known = np.where(left > 0, left, (self.pos - pos) % self.buffer_size)
        ahead = np.arange(self.window)
        snippets = self.tokens[(pos[:, None] + ahead) % self.buffer_size, e[:, None]]
        snippets[ahead >= known[:, None]] = 0.0
        return snippets

    def _hindsight(self, rows: np.ndarray, pos: np.ndarray, e: np.ndarray, hidden: np.ndarray):
        """For transitions (pos, e) (``rows`` of the batch): the rows that relabel, with their
        code, env reward and goal. ``hidden`` rows (``goal_dropout``) take a training goal at
        random: with the goal hidden, only a training goal's code names what to reach."""
        h = self.hierarchy
        start, length = self.ep_start[pos, e], self.ep_length[pos, e]
        first_obs = self.observations["observation"][start, e].reshape(len(pos), -1)
        if h.params.worker_goal:  # any point reached later: HER's future strategy
            offset = np.random.randint((pos - start) % self.buffer_size, length)
            goals = self.next_achieved[(start + offset) % self.buffer_size, e].astype(np.float64)
            if hidden.any():
                drawn = np.random.randint(len(self.targets), size=hidden.sum())
                goals[hidden] = self.targets[drawn]
        else:  # a training goal: one reached later, or any (``code_hindsight``)
            if h.params.code_hindsight == "any" and len(self.targets):
                target = np.random.randint(len(self.targets), size=len(pos))
            else:
                target = self.reached[pos, e]
            keep = target >= 0
            rows, pos, e, target, first_obs = (v[keep] for v in (rows, pos, e, target, first_obs))
            goals = self.targets[target]
        codes = h.codes_for(h.start_inputs(first_obs, goals))  # the master's, from the start
        if h.params.worker_goal and h.params.hindsight_keeps_code:
            own = np.random.uniform(size=len(pos)) < h.params.hindsight_keeps_code
            own &= ~hidden  # with the goal hidden the code alone must name it
            codes = np.where(own, self.codes[pos, e], codes)
        achieved = self.next_achieved[pos, e]
        reward = np.asarray(self.compute_reward(achieved, goals, None), dtype=np.float64)
        if self.action_penalty:
            reward = reward.reshape(-1) - action_charge(self.actions[pos, e], self.action_penalty)
        reached = np.asarray(self.compute_terminated(achieved, goals, None), dtype=np.float32)
        return rows, codes, reward.reshape(-1), goals, reached.reshape(-1)

    def _with_codes(self, samples, codes, relabel, goals, rows, reached):
        """The samples with the (relabelled) codes in both observations, the relabelled goal
        where the worker sees one, and terminal where a relabelled transition reaches its
        goal (as :class:`TerminalHerReplayBuffer`)."""

        def relabelled(obs: dict) -> dict:
            out = dict(obs)
            code = obs["code"]
            out["code"] = torch.as_tensor(codes, device=code.device).view(code.shape).to(code.dtype)
            if "desired_goal" in obs:
                goal = obs["desired_goal"].clone()
                mask = torch.as_tensor(relabel, device=goal.device)
                goal[mask] = torch.as_tensor(goals, dtype=goal.dtype, device=goal.device)
                out["desired_goal"] = goal
            return out

        dones, idx = samples.dones.clone(), torch.as_tensor(rows, device=samples.dones.device)
        hit = torch.as_tensor(reached, dtype=dones.dtype, device=dones.device)
        dones[idx, 0] = torch.maximum(dones[idx, 0], hit)
        return samples._replace(
            observations=relabelled(samples.observations),
            next_observations=relabelled(samples.next_observations),
            dones=dones,
        )

    @staticmethod
    def _with_goal_seen(samples, hidden: np.ndarray):
        """The samples with ``goal_seen`` 0 in the ``hidden`` rows and 1 in the others, in both
        observations, whatever the episode that stored them showed its worker."""
        seen = samples.observations["goal_seen"]
        flag = torch.as_tensor(~hidden, dtype=seen.dtype, device=seen.device).view(seen.shape)
        return samples._replace(
            observations={**samples.observations, "goal_seen": flag},
            next_observations={**samples.next_observations, "goal_seen": flag},
        )

    def recent(self, n: int, batch: int, rng: np.random.Generator):
        """A random batch of (snippet, code) among the newest ``n`` transitions."""
        filled = self.buffer_size if self.full else self.pos
        back = rng.integers(min(n, filled), size=batch)
        pos = (self.pos - 1 - back) % self.buffer_size
        e = rng.integers(self.n_envs, size=batch)
        return self.snippets_at(pos, e), self.codes[pos, e]


class HierarchyCallback(BaseCallback):
    """The hierarchy's update schedule inside SB3's ``learn``: the posterior every
    ``posterior_every`` steps, the master every ``master_update_every`` steps, ``on_collect()``
    every 1000 steps and ``on_eval(steps)`` every ``eval_every``. ``on_checkpoint()`` runs at
    the start of the rollout after an evaluation, where SB3 has stored that step and trained
    on it (a state a resume can start from); it returns False to stop training there.
    ``decay_master`` decays the master's exploration over ``total_steps``; without a
    hierarchy (the flat baseline) only the hooks run."""

    def __init__(
        self,
        hierarchy: Hierarchy | None,
        total_steps: int,
        eval_every: int,
        on_eval: Callable[[int], None],
        on_collect: Callable[[], None],
        decay_master: bool = True,
        on_checkpoint: Callable[[], bool] | None = None,
    ) -> None:
        super().__init__()
        self.hierarchy, self.total_steps, self.eval_every = hierarchy, total_steps, eval_every
        self.on_eval, self.on_collect, self.decay_master = on_eval, on_collect, decay_master
        self.on_checkpoint = on_checkpoint
        self._evaluated, self._go_on = False, True

    def _on_rollout_start(self) -> None:
        if self._evaluated and self.on_checkpoint is not None:
            self._go_on = self.on_checkpoint()
        self._evaluated = False

    def _on_step(self) -> bool:
        if not self._go_on:
            return False
        t, h = self.num_timesteps, self.hierarchy
        if h is not None:
            p = h.params
            if self.decay_master:
                h.set_progress(t / self.total_steps)
            buffer = self.model.replay_buffer
            if t % p.posterior_every == 0 and buffer.size() >= p.posterior_batch:
                batch = buffer.recent(p.posterior_recent, p.posterior_batch, h.rng)
                self.logger.record_mean("hierarchy/posterior_loss", h.posterior_step(*batch))
            if t % p.master_update_every == 0:
                loss = h.master_update()
                if loss is not None:
                    self.logger.record("hierarchy/master_loss", loss)
            self.logger.record("hierarchy/master_eps", h.master_eps)
        if t % 1000 == 0:
            self.on_collect()
        if t % self.eval_every == 0:
            self.on_eval(t)
            self._evaluated = True
        return True


def buffer_state(buffer) -> dict:
    """A replay buffer's arrays (only the filled rows) and counters, as data."""
    filled = buffer.buffer_size if buffer.full else buffer.pos

    def rows(value):
        if isinstance(value, dict):
            return {k: rows(v) for k, v in value.items()}
        return value[:filled] if value.shape[:1] == (buffer.buffer_size,) else value

    arrays = {
        k: rows(v)
        for k, v in vars(buffer).items()
        if (isinstance(v, np.ndarray) and v.dtype != object)
        or (isinstance(v, dict) and all(isinstance(x, np.ndarray) for x in v.values()))
    }
    counters = {k: v for k, v in vars(buffer).items() if type(v) in (int, bool)}
    return {"arrays": arrays, "counters": counters}


def load_buffer_state(buffer, state: dict) -> None:
    def fill(target, value):
        if isinstance(target, dict):
            for k in target:
                fill(target[k], value[k])
        else:
            target[: len(value)] = value

    for k, value in state["arrays"].items():
        fill(getattr(buffer, k), value)
    vars(buffer).update(state["counters"])


def model_scalars(model: BaseAlgorithm) -> dict:
    """The SB3 model's plain counters and settings (step counts, schedules' progress); not
    whether it had a custom logger, which belongs to the process that set it."""
    return {
        k: v
        for k, v in vars(model).items()
        if type(v) in (int, float, bool) and k != "_custom_logger"
    }


def load_worker(model: BaseAlgorithm, path: Path, scalars: dict) -> None:
    """Weights from SB3's own zip without running code from it: tensors only
    (``load_data=False``, ``weights_only``) into a model built from the config.
    Raises ValueError naming the file when it is damaged."""
    try:
        _, params, variables = load_from_zip_file(path, device=model.device, load_data=False)
        model.set_parameters(params, exact_match=True, device=model.device)
    except (OSError, ValueError, RuntimeError, KeyError, zipfile.BadZipFile) as exc:
        raise ValueError(f"worker {str(path)!r} is damaged: {exc}") from None
    for name, value in (variables or {}).items():
        recursive_setattr(model, f"{name}.data", value.data)
    vars(model).update(scalars)
