"""The neural hierarchy for every world: Q-network master, snippet posterior, SB3 worker.

The worker is an unmodified Stable-Baselines3 algorithm (DQN on the grid, SAC or DDPG on the
MuJoCo worlds). It is conditioned on the code through a Dict observation (`MultiInputPolicy`
one-hot encodes the ``code`` key), and extended only through SB3's own seams:

* :class:`CodeConditionedEnv`, a wrapper that lets the master pick the code (at reset, and every
  m steps in re-select mode), keeps the snippet window and hands both to the buffer in ``info``;
* :class:`IntrinsicReplayBuffer`, which stores the env + planner reward apart from the snippet
  and adds the posterior reward **at sample time**, so it stays fresh as the posterior learns;
* a callback (in the training script) that trains the posterior and, slower, the master.
"""

from __future__ import annotations

from collections import deque

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.buffers import DictReplayBuffer
from torch import nn

from agents.params import NeuralParams, PosteriorArch
from agents.rewards import posterior_reward


def snippet_token_size(env: gym.Env) -> int:
    """Width of one snippet step: achieved goal (where the agent is), action, a 'valid' flag."""
    goal_dim = int(np.prod(env.observation_space["achieved_goal"].shape))
    return goal_dim + action_width(env.action_space) + 1


def action_width(space: gym.Space) -> int:
    return int(space.n) if isinstance(space, spaces.Discrete) else int(np.prod(space.shape))


class FeaturePosterior(nn.Module):
    """q(c | xi) over a (B, L, D) window of snippet tokens: an MLP, a 1-D convolution or a GRU."""

    def __init__(self, token_size: int, window: int, n_codes: int, arch: str, hidden: int):
        super().__init__()
        if arch not in PosteriorArch.__args__:
            raise ValueError(f"posterior_arch {arch!r} unknown; choose one of {PosteriorArch}")
        self.arch, self.window, self.n_codes = arch, window, n_codes
        if arch == "mlp":
            self.body = nn.Sequential(
                nn.Flatten(), nn.Linear(token_size * window, hidden), nn.ReLU()
            )
        elif arch == "conv":
            self.body = nn.Sequential(
                nn.Conv1d(token_size, hidden, kernel_size=min(3, window), padding="same"),
                nn.ReLU(),
                nn.AdaptiveMaxPool1d(1),
                nn.Flatten(),
            )
        else:
            self.body = nn.GRU(token_size, hidden, batch_first=True)
        self.head = nn.Sequential(nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, n_codes))

    def forward(self, snippets: torch.Tensor) -> torch.Tensor:
        if self.arch == "conv":
            h = self.body(snippets.transpose(1, 2))
        elif self.arch == "gru":
            h = self.body(snippets)[1][-1]
        else:
            h = self.body(snippets)
        return self.head(h)

    @torch.no_grad()
    def log_probs(self, snippets: np.ndarray) -> np.ndarray:
        """(B, L, D) snippets -> (B, K) log q(c | xi)."""
        logits = self(torch.as_tensor(snippets, dtype=torch.float32))
        return torch.log_softmax(logits, dim=-1).numpy().astype(np.float64)


class MasterNetwork(nn.Module):
    """Q(s, g, .) over the K codes, from the world's observation and desired goal."""

    def __init__(self, in_size: int, n_codes: int, hidden: int):
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(in_size, hidden),
            nn.ReLU(),
            nn.Linear(hidden, hidden),
            nn.ReLU(),
            nn.Linear(hidden, n_codes),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


def master_input(obs: dict) -> np.ndarray:
    """The master sees the world's state and the goal."""
    parts = [obs["observation"], obs["desired_goal"]]
    return np.concatenate([np.asarray(p, dtype=np.float32).reshape(-1) for p in parts])


class Hierarchy:
    """Master, posterior and their optimisers; shared by every env wrapper of one run."""

    def __init__(self, env: gym.Env, params: NeuralParams, seed: int) -> None:
        self.params = params
        self.rng = np.random.default_rng(seed)
        obs_space = env.observation_space
        in_size = sum(int(np.prod(obs_space[k].shape)) for k in ("observation", "desired_goal"))
        self.token_size = snippet_token_size(env)
        self.action_space = env.action_space
        self.master = MasterNetwork(in_size, params.codes, params.master_hidden)
        self.posterior = FeaturePosterior(
            self.token_size,
            params.window,
            params.codes,
            params.posterior_arch,
            params.posterior_hidden,
        )
        self.master_opt = torch.optim.Adam(self.master.parameters(), lr=params.master_lr)
        self.posterior_opt = torch.optim.Adam(self.posterior.parameters(), lr=params.posterior_lr)
        self.master_eps = params.master_eps_start
        self.segments: deque[tuple] = deque(maxlen=params.master_capacity)

    # ----------------------------------------------------------------- acting
    @torch.no_grad()
    def choose_code(self, obs: dict, explore: bool, rng: np.random.Generator) -> int:
        """Greedy code, or with prob. ``master_eps`` (when exploring) a random one from ``rng``
        (the env's own seeded RNG, so an episode replays exactly from its reset seed)."""
        if explore and rng.random() < self.master_eps:
            return int(rng.integers(self.params.codes))
        q = self.master(torch.as_tensor(master_input(obs))[None])[0]
        return int(q.argmax())

    def intrinsic_reward(self, snippets: np.ndarray, codes: np.ndarray) -> np.ndarray:
        """Posterior term log q(c|xi) - log p(c), batched, clipped as on the grid."""
        log_q = self.posterior.log_probs(snippets)[np.arange(len(codes)), codes]
        return posterior_reward(log_q, self.params.codes)

    # ----------------------------------------------------------------- learning
    def posterior_step(self, snippets: np.ndarray, codes: np.ndarray) -> float:
        logits = self.posterior(torch.as_tensor(snippets, dtype=torch.float32))
        loss = nn.functional.cross_entropy(logits, torch.as_tensor(codes, dtype=torch.long))
        self.posterior_opt.zero_grad()
        loss.backward()
        self.posterior_opt.step()
        return loss.item()

    def master_update(self) -> float | None:
        """SMDP Q-learning: target = segment return + gamma^k max_c Q(s', g, c) unless terminal."""
        if not self.segments:
            return None
        x0, code, ret, k, x1, terminal = (np.array(v) for v in zip(*self.segments, strict=True))
        p, loss = self.params, 0.0
        for _ in range(p.master_grad_steps):
            i = self.rng.integers(len(code), size=min(p.master_batch, len(code)))
            with torch.no_grad():
                boot = self.master(torch.as_tensor(x1[i])).max(dim=1).values.numpy()
            target = ret[i] + p.master_gamma ** k[i] * boot * (1.0 - terminal[i])
            q = self.master(torch.as_tensor(x0[i]))[torch.arange(len(i)), torch.as_tensor(code[i])]
            err = nn.functional.smooth_l1_loss(q, torch.as_tensor(target, dtype=torch.float32))
            self.master_opt.zero_grad()
            err.backward()
            self.master_opt.step()
            loss = err.item()
        return loss

    def set_progress(self, fraction: float) -> None:
        """Decay the master's exploration with the share of training done."""
        p = self.params
        frac = min(1.0, fraction / max(p.master_eps_fraction, 1e-9))
        self.master_eps = p.master_eps_start + frac * (p.master_eps_end - p.master_eps_start)

    def state(self) -> dict:
        return {
            "master": self.master.state_dict(),
            "posterior": self.posterior.state_dict(),
            "master_opt": self.master_opt.state_dict(),
            "posterior_opt": self.posterior_opt.state_dict(),
            "segments": list(self.segments),
            "rng": self.rng.bit_generator.state,
            "master_eps": self.master_eps,
        }

    def load_state(self, state: dict) -> None:
        self.master.load_state_dict(state["master"])
        self.posterior.load_state_dict(state["posterior"])
        self.master_opt.load_state_dict(state["master_opt"])
        self.posterior_opt.load_state_dict(state["posterior_opt"])
        self.segments.extend(state["segments"])
        self.rng.bit_generator.state = state["rng"]
        self.master_eps = state["master_eps"]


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
        self.observation_space = spaces.Dict(keys)
        self.finished: list[dict] = []
        self._obs: dict = {}
        self._goal_dim = int(np.prod(inner["achieved_goal"].shape))
        self._discrete = isinstance(env.action_space, spaces.Discrete)

    def _worker_obs(self, obs: dict) -> dict:
        out = {"observation": obs["observation"], "code": self._code}
        if self.hierarchy.params.worker_goal:
            out["desired_goal"] = obs["desired_goal"]
        return out

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        h = self.hierarchy
        self._window = np.zeros((h.params.window, h.token_size), dtype=np.float32)
        self._obs, self._t = obs, 0
        forced = (options or {}).get("code")
        if forced is None:
            self._code = h.choose_code(obs, self.explore, self.np_random)
        else:
            self._code = int(forced)
        self._prev_code = self._code
        self._open_segment(obs)
        self._episode = {"env": 0.0, "planner": 0.0, "snippets": [], "codes": []}
        if not self.explore:  # evaluation episodes keep the path, for figures and recordings
            self._episode["positions"] = [np.asarray(obs["achieved_goal"]).copy()]
        return self._worker_obs(obs), info

    def _open_segment(self, obs: dict) -> None:
        self._seg = [master_input(obs), self._code, 0.0, 0]

    def _close_segment(self, obs: dict, terminal: bool) -> None:
        x0, code, ret, k = self._seg
        self.hierarchy.segments.append((x0, code, ret, k, master_input(obs), float(terminal)))

    def _next_window(self, action) -> np.ndarray:
        """A new (L, D) window: the old one shifted by a step, then (achieved goal, action, 1)."""
        window = np.empty_like(self._window)
        window[:-1] = self._window[1:]
        token, g = window[-1], self._goal_dim
        token[:g] = np.ravel(self._obs["achieved_goal"])
        if self._discrete:
            token[g:-1] = 0.0
            token[g + int(action)] = 1.0
        else:
            token[g:-1] = np.ravel(action)
        token[-1] = 1.0
        return window

    def step(self, action):
        h, p = self.hierarchy, self.hierarchy.params
        self._window = snippet = self._next_window(action)  # never mutated afterwards
        obs, env_reward, terminated, truncated, info = self.env.step(action)
        planner = -1.0 if self._code != self._prev_code else 0.0
        reward = float(env_reward) + p.lam * planner
        info.update(snippet=snippet, code=self._code, env_reward=env_reward)
        seg = self._seg
        seg[2] += p.master_gamma ** seg[3] * reward
        seg[3] += 1
        ep = self._episode
        ep["env"] += float(env_reward)
        ep["planner"] += planner
        ep["snippets"].append(snippet)
        ep["codes"].append(self._code)
        if not self.explore:
            ep["positions"].append(np.asarray(obs["achieved_goal"]).copy())
        self._obs, self._t, self._prev_code = obs, self._t + 1, self._code
        if terminated or truncated:
            if self.explore:
                self._close_segment(obs, terminated)
            ep.update(success=bool(info.get("is_success", terminated)), length=self._t)
            ep["goal"] = np.asarray(obs["desired_goal"]).copy()
            self.finished.append(ep)
        elif p.code_mode == "reselect" and self._t % p.reselect_every == 0:
            if self.explore:
                self._close_segment(obs, False)
            self._code = h.choose_code(obs, self.explore, self.np_random)
            self._open_segment(obs)
        return self._worker_obs(obs), reward, terminated, truncated, info

    def take_episodes(self) -> list[dict]:
        done, self.finished = self.finished, []
        return done


class IntrinsicReplayBuffer(DictReplayBuffer):
    """A DictReplayBuffer whose sampled rewards add beta * posterior reward, computed then.

    The stored reward slot holds each transition's flat id (exact in float32 below 2**24), so
    after SB3's own ``_get_samples`` picks rows and envs, the id finds the snippet, code and
    env + planner reward of exactly those transitions.
    """

    def __init__(self, *args, snippet_shape: tuple[int, int], **kwargs) -> None:
        super().__init__(*args, **kwargs)
        if self.buffer_size * self.n_envs >= 2**24:
            raise ValueError("IntrinsicReplayBuffer holds at most 2**24 transitions")
        shape = (self.buffer_size, self.n_envs)
        self.snippets = np.zeros((*shape, *snippet_shape), dtype=np.float32)
        self.codes = np.zeros(shape, dtype=np.int64)
        self.base_rewards = np.zeros(shape, dtype=np.float32)
        self.hierarchy: Hierarchy | None = None

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["hierarchy"] = None  # re-attached on load; pickling it would fork the networks
        return state

    def add(self, obs, next_obs, action, reward, done, infos) -> None:
        pos = self.pos
        for e, info in enumerate(infos):
            self.snippets[pos, e] = info["snippet"]
            self.codes[pos, e] = info["code"]
        self.base_rewards[pos] = reward
        ids = (pos * self.n_envs + np.arange(self.n_envs)).astype(np.float32)
        super().add(obs, next_obs, action, ids, done, infos)

    def _get_samples(self, batch_inds, env=None):
        samples = super()._get_samples(batch_inds, env)
        ids = samples.rewards.view(-1).cpu().numpy().astype(np.int64)
        pos, e = np.divmod(ids, self.n_envs)
        reward = self.base_rewards[pos, e].astype(np.float64)
        h = self.hierarchy
        if h is not None and h.params.beta != 0.0:
            reward = reward + h.params.beta * h.intrinsic_reward(
                self.snippets[pos, e], self.codes[pos, e]
            )
        rewards = torch.as_tensor(reward, dtype=torch.float32, device=self.device).view(-1, 1)
        return samples._replace(rewards=rewards)

    def recent(self, n: int, batch: int, rng: np.random.Generator):
        """A random batch of (snippet, code) among the newest ``n`` transitions."""
        filled = self.buffer_size if self.full else self.pos
        back = rng.integers(min(n, filled), size=batch)
        pos = (self.pos - 1 - back) % self.buffer_size
        e = rng.integers(self.n_envs, size=batch)
        return self.snippets[pos, e], self.codes[pos, e]
