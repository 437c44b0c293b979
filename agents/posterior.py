"""q(c | xi): which latent code produced this snippet? Its log-likelihood is the MI reward.

A snippet is the window of the last L (state, action) pairs, positions before the start of an
episode holding a padding token; or, ``ahead``, of the next L pairs, padded after its end.
Everything is batched: one forward pass scores a whole rollout.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from agents.rewards import updated_marginal


class CodePosterior(nn.Module):
    """q(c | xi) over K codes, with the running code marginal p(c) its reward is relative to."""

    def __init__(self, n_codes: int) -> None:
        super().__init__()
        self.n_codes = n_codes
        self.register_buffer("marginal", torch.full((n_codes,), 1.0 / n_codes, dtype=torch.float64))

    def log_marginal(self, codes: np.ndarray) -> np.ndarray:
        """log p(c) of each code under the running marginal."""
        return np.log(self.marginal.numpy()[codes])

    def observe_codes(self, codes: np.ndarray) -> None:
        """Move the running marginal towards this training batch's code shares."""
        self.marginal.copy_(torch.as_tensor(updated_marginal(self.marginal.numpy(), codes)))


class SnippetPosterior(CodePosterior):
    """Embed each (state, action) token, concatenate the window, MLP -> K logits. ``ahead``:
    the snippet of a step starts there (:func:`agents.metrics.snippets_of`)."""

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        window: int,
        n_codes: int,
        hidden: int = 64,
        ahead: bool = False,
    ) -> None:
        super().__init__(n_codes)
        self.n_states, self.n_actions, self.window = n_states, n_actions, window
        self.ahead = ahead
        self.pad = n_states * n_actions  # token id of "outside the episode"
        self.embed = nn.Embedding(self.pad + 1, hidden)
        self.head = nn.Sequential(nn.ReLU(), nn.Linear(hidden * window, hidden), nn.ReLU())
        self.out = nn.Linear(hidden, n_codes)

    def tokens(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """(..., L) states and actions (-1 = padding) -> (..., L) token ids."""
        tok = states * self.n_actions + actions
        return np.where(states < 0, self.pad, tok)

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        h = self.embed(tokens).flatten(-2)
        return self.out(self.head(h))

    @torch.no_grad()
    def log_probs(self, tokens: np.ndarray) -> np.ndarray:
        """(B, L) token ids -> (B, K) log q(c | xi)."""
        logits = self(torch.as_tensor(tokens, dtype=torch.long))
        return torch.log_softmax(logits, dim=-1).numpy().astype(np.float64)


class PosteriorTrainer:
    """Cross-entropy on (snippet, code) pairs from a FIFO buffer of recent rollouts."""

    def __init__(
        self,
        posterior: SnippetPosterior,
        lr: float,
        capacity: int,
        batch_size: int,
        rng: np.random.Generator,
    ) -> None:
        self.posterior = posterior
        self.optimizer = torch.optim.Adam(posterior.parameters(), lr=lr, foreach=True)
        self.tokens = np.zeros((capacity, posterior.window), dtype=np.int64)
        self.codes = np.zeros(capacity, dtype=np.int64)
        self.capacity, self.batch_size, self.rng = capacity, batch_size, rng
        self.size = self.head = 0

    def add(self, tokens: np.ndarray, codes: np.ndarray) -> None:
        idx = (self.head + np.arange(len(codes))) % self.capacity
        self.tokens[idx], self.codes[idx] = tokens, codes
        self.head = (self.head + len(codes)) % self.capacity
        self.size = min(self.size + len(codes), self.capacity)

    def state(self) -> dict:
        return {
            "tokens": self.tokens,
            "codes": self.codes,
            "size": self.size,
            "head": self.head,
            "optimizer": self.optimizer.state_dict(),
            "posterior": self.posterior.state_dict(),
        }

    def load_state(self, state: dict) -> None:
        self.tokens, self.codes = state["tokens"], state["codes"]
        self.size, self.head = state["size"], state["head"]
        self.posterior.load_state_dict(state["posterior"])
        self.optimizer.load_state_dict(state["optimizer"])

    def train_step(self) -> float:
        """One Adam step on a random minibatch; returns the cross-entropy (nats)."""
        idx = self.rng.integers(self.size, size=min(self.batch_size, self.size))
        logits = self.posterior(torch.as_tensor(self.tokens[idx]))
        loss = nn.functional.cross_entropy(logits, torch.as_tensor(self.codes[idx]))
        self.optimizer.zero_grad()
        loss.backward()
        self.optimizer.step()
        self.posterior.observe_codes(self.codes[idx])
        return loss.item()
