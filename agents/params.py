"""The hierarchy's hyper-parameters: one typed dataclass per learner, every field documented.

Each field is declared with :func:`param`: its default, a one-line description (shown by
``--help``) and its valid range, in one place. ``experiments.config`` checks every value
against that declaration before anything is built or written. This module imports nothing
heavy, so the command line can parse and validate without torch.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Literal

CodeMode = Literal["fixed", "reselect"]
MasterAssign = Literal["equipartition", "greedy"]
PosteriorArch = Literal["mlp", "conv", "gru"]
CodeHindsight = Literal["reached", "any"]


def param(
    default: Any,
    help: str,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
) -> Any:
    """A dataclass field with its description and range: ``low <= value <= high``
    (``low < value`` with ``low_open``); lists get a copy of ``default`` per instance and the
    range applies to each item."""
    meta = {"help": help, "low": low, "high": high, "low_open": low_open}
    if isinstance(default, list):
        return dataclasses.field(default_factory=lambda: list(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


@dataclass
class CoreParams:
    """What every hierarchy shares: codes, snippet window, when codes change, reward weights."""

    codes: int = param(4, "latent codes K the master chooses from", low=1, high=256)
    window: int = param(1, "snippet length L the posterior reads", low=1, high=64)
    code_mode: CodeMode = param(
        "fixed", "fixed: one code per episode; reselect: the master re-chooses every m steps"
    )
    reselect_every: int = param(4, "m, steps between re-selections (reselect mode)", low=1)
    beta: float = param(0.01, "weight of the posterior (MI) reward", low=0.0, high=100.0)
    lam: float = param(0.05, "weight of the planner's switch penalty", low=0.0, high=100.0)
    snippet_ahead: bool = param(
        False,
        "each step's snippet is the window of the next L (position, action) pairs, padded "
        "after the episode's end, not the last L padded before its start: codes that leave "
        "the start together are told apart by where they go next (fixed code mode only)",
    )


def redefault(cls: type, name: str, default: Any, help: str | None = None) -> Any:
    """``cls``'s field ``name`` with another default; the range stays declared once, and so
    does the description unless ``help`` says what a subclass does with the value."""
    (base,) = (f for f in dataclasses.fields(cls) if f.name == name)
    meta = base.metadata if help is None else {**base.metadata, "help": help}
    return dataclasses.field(default=default, metadata=meta)


@dataclass
class TabularParams(CoreParams):
    """The tabular hierarchy (the grid): Q tables for master and worker.

    A window of 4 by default: one (cell, move) cannot tell two codes' paths apart in a
    corridor they share, the moves that led there can (nine rooms MI 0.72 -> 0.78 log K,
    measured). The study configs raise beta to 0.1, where a detour that separates two codes'
    paths pays; on 19 x 19 mazes and larger that stops workers short of goals behind shared
    doors, so the default stays 0.01."""

    window: int = redefault(CoreParams, "window", 4)
    gamma: float = param(0.95, "discount of worker and master", low=0.0, high=1.0, low_open=True)
    worker_lr: float = param(0.5, "worker Q-learning step size", low=0.0, high=1.0, low_open=True)
    master_lr: float = param(0.3, "master SMDP step size", low=0.0, high=1.0, low_open=True)
    master_update_every: int = param(
        4, "vector steps between master updates (the slower timescale)", low=1
    )
    master_init: float = param(
        1.0,
        "initial master values of an episode's first choice; optimistic (the best env return) "
        "so every code is tried (a re-selection's start at 0 to keep, -lam to switch)",
    )
    worker_init: float = param(
        1.0, "initial worker values; optimistic so a fresh code explores systematically"
    )
    master_assign: MasterAssign = param(
        "equipartition",
        "equipartition: the master's codes for the training goals at a decision are the best "
        "assignment giving no code more than its share (its values decide which); greedy: "
        "each goal's own best code (goals can collapse onto one code)",
    )


@dataclass
class NeuralParams(CoreParams):
    """The neural hierarchy (every world): Q-network master, network posterior, SB3 worker.

    ``reselect_every`` and ``lam`` default higher than on the grid: continuous episodes are
    longer and SAC's rewards are on another scale."""

    reselect_every: int = redefault(CoreParams, "reselect_every", 10)
    beta: float = redefault(CoreParams, "beta", 0.05)
    lam: float = redefault(CoreParams, "lam", 0.1)
    posterior_arch: PosteriorArch = param(
        "mlp", "posterior network: mlp, conv (1-D convolution over the window) or gru"
    )
    posterior_hidden: int = param(64, "posterior hidden width", low=1, high=4096)
    posterior_lr: float = param(1e-3, "posterior Adam step size", low=0.0, high=1.0, low_open=True)
    posterior_batch: int = param(256, "posterior minibatch", low=1, high=65536)
    posterior_recent: int = param(
        20_000,
        "posterior trains on the newest transitions only (old codes meant other things)",
        low=1,
    )
    posterior_every: int = param(4, "env steps between posterior updates", low=1)
    master_hidden: int = param(64, "master hidden width", low=1, high=4096)
    master_lr: float = param(1e-3, "master Adam step size", low=0.0, high=1.0, low_open=True)
    master_gamma: float = param(
        0.99, "master discount per env step", low=0.0, high=1.0, low_open=True
    )
    master_update_every: int = param(
        1000, "env steps between master updates (the slower timescale)", low=1
    )
    master_grad_steps: int = param(50, "gradient steps per master update", low=1)
    master_batch: int = param(128, "master minibatch", low=1, high=65536)
    master_capacity: int = param(2000, "segments kept for the master's regression", low=1)
    master_eps_start: float = param(1.0, "master exploration at the start", low=0.0, high=1.0)
    master_eps_end: float = param(0.05, "master exploration after the decay", low=0.0, high=1.0)
    master_eps_fraction: float = param(
        0.5,
        "share of training over which master exploration decays",
        low=0.0,
        high=1.0,
        low_open=True,
    )
    master_assign: MasterAssign = param(
        "equipartition",
        "the master's code beyond its epsilon, acting, evaluating and in hindsight: "
        "equipartition takes the code its nearest recent decisions get in the best assignment "
        "of those decisions giving no code more than its share (no two goals collapse on one "
        "code); greedy: its best code",
    )
    assign_window: int = param(
        64, "recent master decisions the equipartition spreads over the codes", low=1
    )
    assign_balanced_window: bool = param(
        False,
        "equipartition: the window holds each training goal's newest decisions in equal "
        "numbers (taken from 4 times as many recent ones; a decision's goal is the training "
        "goal nearest to it), so a goal drawn less often than a code's share lately is not "
        "outvoted by a neighbour's decisions (hand: two pinches on one code); off: the newest "
        "decisions, whatever their goals",
    )
    assign_memory: float = param(
        0.0,
        "equipartition: a recent decision keeps the code it was given unless another code's "
        "value beats it by this many standard deviations of the recent decisions' values "
        "(0: assigned from the values alone, where a goal-seeing worker's near-equal values "
        "reshuffle the code of every goal while the master relearns)",
        low=0.0,
    )
    worker_hindsight: bool = param(
        True,
        "relabel sampled worker transitions with the code the master assigns to a goal "
        "reached later in the episode, env reward recomputed (HER's future strategy)",
    )
    hindsight_keeps_code: float = param(
        0.0,
        "a goal-seeing worker: the share of relabelled transitions that keep the code the "
        "episode acted with and relabel the goal alone (HER inside each code: a code that "
        "rarely reaches its own goal still learns to reach where it went), the others take the "
        "master's code for the new goal; 0: every relabel takes the master's code",
        low=0.0,
        high=1.0,
    )
    code_hindsight: CodeHindsight = param(
        "reached",
        "a code-only worker's hindsight goal: reached, a training goal the episode reached "
        "later; any, a training goal drawn at random, reached or not (HER's random strategy "
        "over the training goals): each code's value is the world's return for its own goal, "
        "so once its reward is recomputed any transition teaches every code, which a dense "
        "reward makes informative",
    )
    worker_goal: bool = param(False, "also show the goal to the worker (off, as in the paper)")
    goal_dropout: float = param(
        0.0,
        "a goal-seeing worker: the share of its exploring episodes and of its sampled "
        "transitions in which the goal is hidden from it, so the code alone must name the "
        "goal (a sampled one takes a training goal at random, its code and its reward "
        "recomputed, as code_hindsight any): the codes then mean a motion on their own while "
        "the goal still refines it (needs worker_goal and standardize_inputs); 0: off",
        low=0.0,
        high=1.0,
    )
