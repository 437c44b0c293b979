"""The neural hierarchy for every world: Q-network master, snippet posterior, SB3 worker.

The master and the posterior are small torch networks, trained here; the worker is an
unmodified Stable-Baselines3 algorithm reached only through the seams in :mod:`agents.sb3`.
"""

from __future__ import annotations

from collections import deque

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from torch import nn

from agents.assignment import equipartition_codes
from agents.inputs import InputStats, standardizer
from agents.params import NeuralParams, PosteriorArch
from agents.posterior import CodePosterior
from agents.rewards import posterior_reward, smdp_target

BALANCED_HISTORY = 4  # a balanced window's equal shares come from 4 windows' worth of decisions


def snippet_token_size(env: gym.Env) -> int:
    """Width of one snippet step: achieved goal (where the agent is), action, a 'valid' flag."""
    goal_dim = int(np.prod(env.observation_space["achieved_goal"].shape))
    return goal_dim + action_width(env.action_space) + 1


def action_width(space: gym.Space) -> int:
    return int(space.n) if isinstance(space, spaces.Discrete) else int(np.prod(space.shape))


class FeaturePosterior(CodePosterior):
    """q(c | xi) over a (B, L, D) window of snippet tokens: an MLP, a 1-D convolution or a GRU."""

    def __init__(
        self,
        token_size: int,
        window: int,
        n_codes: int,
        arch: str,
        hidden: int,
        inputs: nn.Module | None = None,
    ):
        super().__init__(n_codes)
        self.inputs = inputs or nn.Identity()  # per token: achieved goal, action, valid flag
        if arch not in PosteriorArch.__args__:
            raise ValueError(f"posterior_arch {arch!r} unknown; choose one of {PosteriorArch}")
        self.arch, self.window = arch, window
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
        snippets = self.inputs(snippets)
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
        device = self.head[0].weight.device
        logits = self(torch.as_tensor(snippets, dtype=torch.float32, device=device))
        return torch.log_softmax(logits, dim=-1).cpu().numpy().astype(np.float64)


class MasterNetwork(nn.Module):
    """Q(s, g, .) over the K codes, from the world's observation and desired goal."""

    def __init__(self, in_size: int, n_codes: int, hidden: int, inputs: nn.Module | None = None):
        super().__init__()
        self.inputs = inputs or nn.Identity()  # observation, desired goal, followed code
        self.net = nn.Sequential(
            nn.Linear(in_size, hidden),
            nn.ReLU(),
            nn.Linear(hidden, hidden),
            nn.ReLU(),
            nn.Linear(hidden, n_codes),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(self.inputs(x))


def master_input(obs: dict, held: int, n_codes: int) -> np.ndarray:
    """The master sees the world's state, the goal and the code being followed (one-hot of
    K + 1: the last means none, at an episode's start), so the planner's switch penalty is a
    function of its input."""
    parts = [obs["observation"], obs["desired_goal"], np.eye(n_codes + 1)[held]]
    return np.concatenate([np.asarray(p, dtype=np.float32).reshape(-1) for p in parts])


class Hierarchy:
    """Master, posterior and their optimisers; shared by every env wrapper of one run."""

    def __init__(
        self,
        env: gym.Env,
        params: NeuralParams,
        seed: int,
        device: str = "cpu",
        stats: InputStats | None = None,
        goal_anchors: np.ndarray | None = None,
    ) -> None:
        """``stats``: standardise the master's and the posterior's inputs with them.
        ``goal_anchors`` (G, goal dim): the training goals, by which a balanced window groups
        its decisions (the nearest; where goals are drawn with noise, PointMaze's, no two are
        equal); None: decisions group by equal goals."""
        self.params, self.device = params, torch.device(device)
        self.rng = np.random.default_rng(seed)
        width = {key: int(np.prod(space.shape)) for key, space in env.observation_space.items()}
        master_keys = [(k, width[k]) for k in ("observation", "desired_goal")]
        master_keys.append(("code", params.codes + 1))
        self.token_size = snippet_token_size(env)
        self.action_space = env.action_space
        token_keys = [("achieved_goal", width["achieved_goal"])]
        token_keys.append(("action", self.token_size - width["achieved_goal"]))
        self.master = MasterNetwork(
            sum(w for _, w in master_keys),
            params.codes,
            params.master_hidden,
            standardizer(stats, master_keys),
        ).to(device)
        self.posterior = FeaturePosterior(
            self.token_size,
            params.window,
            params.codes,
            params.posterior_arch,
            params.posterior_hidden,
            standardizer(stats, token_keys),
        ).to(device)
        self.master_opt = torch.optim.Adam(self.master.parameters(), lr=params.master_lr)
        self.posterior_opt = torch.optim.Adam(self.posterior.parameters(), lr=params.posterior_lr)
        self.master_eps = params.master_eps_start
        self.segments: deque[tuple] = deque(maxlen=params.master_capacity)
        # the recent decisions (a balanced window picks its equal shares from more of them)
        kept = params.assign_window * (BALANCED_HISTORY if params.assign_balanced_window else 1)
        self.decisions: deque[np.ndarray] = deque(maxlen=kept)
        self.decision_codes: deque[int] = deque(maxlen=kept)  # -1: none yet
        start = width["observation"]
        self._goal_part = slice(start, start + width["desired_goal"])  # of a master input
        self.goal_anchors = goal_anchors
        # adapting to new goals: the decisions stay the training's (see :meth:`choose_code`)
        self.keep_assignment = False

    # ----------------------------------------------------------------- acting
    @torch.no_grad()
    def values(self, x: np.ndarray) -> np.ndarray:
        """(B, K) master values of the inputs ``x``."""
        values = self.master(self._tensor(x))
        return values.cpu().numpy().astype(np.float64)

    def _tensor(self, x: np.ndarray, dtype: torch.dtype = torch.float32) -> torch.Tensor:
        return torch.as_tensor(x, dtype=dtype, device=self.device)

    def choose_code(self, x: np.ndarray, explore: bool, rng: np.random.Generator) -> int:
        """The code for master input ``x``: exploring, a uniform code with prob.
        ``master_eps``, else (and always when greedy) :meth:`codes_for`. Training episodes
        thus follow exactly the codes evaluation will, and the posterior learns the mapping
        that is evaluated. ``rng`` is the env's own seeded RNG, so an episode replays exactly
        from its reset seed. With ``keep_assignment`` (adapting to a new goal) the decision
        is not added to the equipartition's recent decisions: a lone goal's decisions would
        fill them and be split over every code, and every code's meaning with them."""
        if not explore:
            return int(self.codes_for(x[None])[0])
        if self.keep_assignment:
            code = int(self.codes_for(x[None])[0])
        else:
            self.decisions.append(x)
            self.decision_codes.append(-1)
            self.decision_codes[-1] = code = int(self.codes_for(x[None])[0])
        if rng.random() < self.master_eps:
            return int(rng.integers(self.params.codes))
        return code

    def codes_for(self, x: np.ndarray) -> np.ndarray:
        """(B, D) master inputs -> (B,) codes, the one rule for acting, evaluating and
        hindsight. Equipartition: the code most of a row's nearest recent training decisions
        (one code's share of them, the older first among equally near) get in the best
        assignment of those decisions that gives no code more than its share, so the master
        cannot send two goals to one code even where its values do not tell codes apart (a
        goal-seeing worker), and an unseen goal inherits the code of the decisions nearest to
        it. A goal drawn more often than its share has rows the exact shares move to another
        code; voting over a whole share outvotes them (half a share let start noise pick
        them: plus maze MI 0.55 instead of 0.94 log K in one seed, the same checkpoint).
        With ``assign_memory`` a decision's own code (the rule's, when it was taken) is worth
        that many standard deviations of the decisions' values more, so the mapping changes
        only where the values clearly prefer another. Greedy: each row's best code."""
        if self.params.master_assign == "greedy" or not self.decisions:
            return self.values(x).argmax(axis=1)
        context, own = self.assignment_window()
        values = self.values(context)
        if self.params.assign_memory > 0.0:
            rows = np.flatnonzero(own >= 0)
            values[rows, own[rows]] += self.params.assign_memory * values.std()
        assigned = equipartition_codes(values)
        distance = ((x[:, None, :] - context[None, :, :]) ** 2).sum(axis=2)
        share = -(-len(context) // self.params.codes)
        nearest = np.argsort(distance, axis=1, kind="stable")[:, :share]  # ties: the older
        votes = np.eye(self.params.codes)[assigned[nearest]].sum(axis=1)
        return votes.argmax(axis=1)  # a tied vote takes the lower code

    def assignment_window(self) -> tuple[np.ndarray, np.ndarray]:
        """The recent decisions the equipartition assigns, oldest first, and the codes they
        were given: the newest ``assign_window``; with ``assign_balanced_window`` each goal's
        newest ``ceil(assign_window / goals)`` of the kept history (then at most the newest
        ``assign_window`` of those), a decision's goal being its nearest ``goal_anchors``
        (or its goal itself). A plain window follows the draws of goals: with 64
        decisions over 4 goals one often holds 11 where a code's share is 16, the exact shares
        split its rows, and its vote over a share of neighbours takes the code of another
        goal's rows (hand, goal dropout: the middle and little pinches on one code)."""
        context, own = np.stack(self.decisions), np.array(self.decision_codes)
        if not self.params.assign_balanced_window:
            return context, own
        goals = context[:, self._goal_part]
        if self.goal_anchors is None:
            goal = np.unique(goals, axis=0, return_inverse=True)[1].reshape(-1)
        else:
            goal = ((goals[:, None, :] - self.goal_anchors[None]) ** 2).sum(axis=2).argmin(axis=1)
        n, window = len(goal), self.params.assign_window
        per_goal = -(-window // np.unique(goal).size)
        order = np.lexsort((-np.arange(n), goal))  # by goal, newest first within one
        first = np.searchsorted(goal[order], goal[order])  # where each row's goal begins
        newest_rank = np.empty(n, dtype=np.int64)
        newest_rank[order] = np.arange(n) - first
        keep = np.flatnonzero(newest_rank < per_goal)[-window:]
        return context[keep], own[keep]

    def start_inputs(self, observations: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """Batched :func:`master_input` at an episode's start (no code followed yet)."""
        held = np.zeros((len(observations), self.params.codes + 1), dtype=np.float32)
        held[:, -1] = 1.0
        return np.concatenate([observations, goals, held], axis=1)

    def intrinsic_reward(self, snippets: np.ndarray, codes: np.ndarray) -> np.ndarray:
        """Posterior term log q(c|xi) - log p(c), batched, bounded as on the grid."""
        log_q = self.posterior.log_probs(snippets)[np.arange(len(codes)), codes]
        return posterior_reward(log_q, self.posterior.log_marginal(codes), self.params.codes)

    # ----------------------------------------------------------------- learning
    def posterior_step(self, snippets: np.ndarray, codes: np.ndarray) -> float:
        logits = self.posterior(self._tensor(snippets))
        loss = nn.functional.cross_entropy(logits, self._tensor(codes, torch.long))
        self.posterior_opt.zero_grad()
        loss.backward()
        self.posterior_opt.step()
        self.posterior.observe_codes(codes)
        return loss.item()

    def master_update(self) -> float | None:
        """SMDP Q-learning: target = segment return + gamma^k max_c Q(s', g, c) unless terminal."""
        if not self.segments:
            return None
        x0, code, ret, k, x1, terminal = (np.array(v) for v in zip(*self.segments, strict=True))
        p, loss = self.params, 0.0
        for _ in range(p.master_grad_steps):
            i = self.rng.integers(len(code), size=min(p.master_batch, len(code)))
            boot = self.values(x1[i]).max(axis=1)
            target = smdp_target(ret[i], k[i], boot, terminal[i], p.master_gamma)
            q = self.master(self._tensor(x0[i])).gather(
                1, self._tensor(code[i], torch.long)[:, None]
            )
            err = nn.functional.smooth_l1_loss(q[:, 0], self._tensor(target))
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
            "decisions": list(self.decisions),
            "decision_codes": list(self.decision_codes),
            "rng": self.rng.bit_generator.state,
            "master_eps": self.master_eps,
        }

    def load_state(self, state: dict) -> None:
        self.master.load_state_dict(state["master"])
        self.posterior.load_state_dict(state["posterior"])
        self.master_opt.load_state_dict(state["master_opt"])
        self.posterior_opt.load_state_dict(state["posterior_opt"])
        self.segments.extend(state["segments"])
        self.decisions.extend(state["decisions"])
        self.decision_codes.extend(state["decision_codes"])
        self.rng.bit_generator.state = state["rng"]
        self.master_eps = state["master_eps"]
