"""Every experiment's configuration: one typed dataclass per command, read from TOML, overridden
by flags, described and range-checked field by field (see :func:`agents.params.param`).

Only light imports here (the maze parser, numpy): the command line builds ``--help`` and
validates every value from these classes before torch, SB3, MuJoCo or rerun are imported.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

from agents.params import CoreParams, NeuralParams, TabularParams, param, redefault
from envs.maze import DEFAULT_MAZE, MazeSpec, load_maze
from experiments.config import ConfigError, check_memory
from experiments.worlds import WorldSettings

World = Literal["grid", "point-maze", "point-arena", "hand"]
Method = Literal["ihrl", "flat_her"]
Algo = Literal["auto", "dqn", "sac", "ddpg", "tqc"]
Reward = Literal["sparse", "dense"]
Device = Literal["auto", "cpu", "cuda"]
GridMethod = Literal["ihrl", "ihrl_uvfa", "mlsh_warmup", "scratch", "scratch_zero"]
GRID_METHODS: tuple[str, ...] = GridMethod.__args__


def check_snippet_alignment(params: CoreParams) -> None:
    """Reading ahead needs the code to hold to the episode's end."""
    if params.snippet_ahead and params.code_mode != "fixed":
        raise ConfigError(
            "snippet_ahead reads where a code goes next, which a re-selection may change: "
            "use code_mode fixed, or turn snippet_ahead off (--no-snippet-ahead)"
        )


@dataclass
class GridConfig(TabularParams):
    """Everything one grid run depends on (the agent's parameters are inherited)."""

    maze: str = param(DEFAULT_MAZE, "built-in maze name (see `ihrl mazes`) or a maze text file")
    gamma: float = param(
        0.0,
        "discount of worker and master; 0: from the maze, max(0.95, 1 - 1/D) for its longest "
        "shortest path D (far goals keep their value)",
        low=0.0,
        high=1.0,
    )
    codes: int = redefault(
        TabularParams,
        "codes",
        TabularParams.codes,
        help="latent codes K the master chooses from; the grid's worker sees its code, not the "
        "goal, so with fewer codes than training goals the goals share codes and a shared "
        "code reaches only the goals on its path",
    )
    beta: float = redefault(
        TabularParams,
        "beta",
        TabularParams.beta,
        help="weight of the posterior (MI) reward, as given on mazes whose longest shortest path "
        "is at most beta_horizon moves, scaled by beta_horizon / D on longer ones",
    )
    beta_horizon: int = param(
        20,
        "beta applies as given on mazes whose longest shortest path D is at most this many "
        "moves and is scaled by it / D beyond, so a whole path's posterior charge (at most "
        "beta log K a step) stays what it is on such a maze (0: never scaled)",
        low=0,
    )
    train_goals: list[list[int]] = param([], "training goal cells R,C (empty: the maze's G cells)")
    seed: int = param(0, "seed of every random choice of the run", low=0, high=2**31 - 1)
    n_envs: int = param(32, "grid envs stepped together", low=1, high=65536)
    steps: int = param(
        0,
        "vector steps at most (env steps = steps x n_envs); 0: from the maze, 100 per free "
        "cell, at least 25 per move of its longest shortest path per training goal, and at "
        "least 3000",
        low=0,
    )
    solved_patience: int = param(
        8,
        "stop once this many evaluations in a row reach every training goal (0: all steps)",
        low=0,
    )
    max_episode_steps: int = param(
        0, "episode time limit (0: four times the longest shortest path)", low=0
    )
    eps_start: float = param(1.0, "worker exploration at the start", low=0.0, high=1.0)
    eps_end: float = param(0.02, "worker exploration after the decay", low=0.0, high=1.0)
    worker_lr_decay: float = param(
        1.0,
        "worker step size after the decay, as a share of worker_lr (1: constant; adapting to "
        "a new goal starts again at worker_lr)",
        low=0.0,
        high=1.0,
        low_open=True,
    )
    eps_decay_fraction: float = param(
        0.6,
        "share of training over which worker exploration and step size decay",
        low=0.0,
        high=1.0,
        low_open=True,
    )
    master_eps: float = param(
        0.0,
        "master exploration; 0: the optimistic master explores codes (random codes sent to the "
        "wrong goal pollute that code's worker: win rate 0.5 at 0.05)",
        low=0.0,
        high=1.0,
    )
    posterior_lr: float = param(3e-3, "posterior Adam step size", low=0.0, high=1.0, low_open=True)
    posterior_hidden: int = param(64, "posterior hidden width", low=1, high=4096)
    posterior_batch: int = param(256, "posterior minibatch", low=1, high=65536)
    posterior_capacity: int = param(
        4096, "posterior trains on recent rollouts only (early random-code data misleads)", low=1
    )
    posterior_every: int = param(2, "vector steps between posterior updates", low=1)
    eval_every: int = param(250, "vector steps between greedy evaluations and checkpoints", low=1)
    record_training: bool = param(
        False, "write training.rrd: each evaluation's greedy paths over env steps"
    )

    def validate(self) -> None:
        check_snippet_alignment(self)

    def resolve_maze(self) -> MazeSpec:
        spec = load_maze(self.maze)
        if self.train_goals:
            spec = spec.with_goals([tuple(g) for g in self.train_goals])
        if not spec.goals:
            raise ConfigError(f"maze {spec.name!r} has no G cell; give --train-goals R,C ...")
        self.check_memory(spec)
        return spec

    def for_maze(self, spec: MazeSpec) -> GridConfig:
        """This config with the maze's defaults resolved: ``gamma`` 0 becomes the maze's
        discount, ``beta`` is scaled by ``beta_horizon / D`` where the longest shortest path D
        is longer (and ``beta_horizon`` set to 0), so resolving again changes nothing and the
        run directory records the values used."""
        scale = min(1.0, self.beta_horizon / spec.longest_path) if self.beta_horizon else 1.0
        return dataclasses.replace(
            self,
            gamma=self.gamma or spec.default_discount(),
            beta=self.beta * scale,
            beta_horizon=0,
        )

    def time_limit(self, spec: MazeSpec) -> int:
        return self.max_episode_steps or spec.default_time_limit()

    def check_memory(self, spec: MazeSpec) -> None:
        """Refuse, with the estimate, a maze and code count whose tables will not fit: the
        master's Q[s, g, followed code, code] and the BFS table grow with states squared."""
        s, k = spec.n_states, self.codes
        check_memory(
            8 * (s * s * (k + 1) * k + s * s + 2 * s * k * 4),
            f"maze {spec.name!r} ({s} free cells) with {k} codes",
            "use fewer codes or a smaller maze",
        )

    def step_cap(self, spec: MazeSpec) -> int:
        """The training budget: ``steps``, or one that grows with the maze: with its cells,
        and, where a few cells make long paths (a coiled corridor), with the moves every
        goal's episodes take, D per goal, which the cells understate."""
        return self.steps or max(
            3000, 100 * spec.n_states, 25 * spec.longest_path * len(spec.goals)
        )


@dataclass
class NeuralConfig(NeuralParams):
    """Everything one neural run depends on (the hierarchy's parameters are inherited)."""

    world: World = param("point-maze", "the world to train on")
    maze: str = param("", "grid / point-maze: built-in name or maze file ('': the world's default)")
    train_goals: list[list[float]] = param([], "training goals: cells R,C, or arena points X,Y")
    method: Method = param(
        "ihrl", "ihrl: the hierarchy; flat_her: goal-conditioned SB3 + HER, no hierarchy"
    )
    algo: Algo = param(
        "auto",
        "SB3 worker (tqc: sb3-contrib's TQC); auto: dqn for discrete actions, sac otherwise",
    )
    reward: Reward = param(
        "sparse",
        "training reward of both methods: sparse success, or dense (minus the distance to the "
        "goal); success is the world's threshold either way",
    )
    device: Device = param(
        "cpu",
        "torch device of the SB3 worker and the hierarchy's networks; auto: cuda where torch "
        "sees a GPU (bit-exact resume is guaranteed on cpu)",
    )
    seed: int = param(0, "seed of every random choice of the run", low=0, high=2**31 - 1)
    steps: int = param(100_000, "env steps of training", low=1)
    eval_every: int = param(5000, "env steps between greedy evaluations and checkpoints", low=1)
    max_episode_steps: int = param(0, "episode time limit (0: the world's default)", low=0)
    start_noise: float = param(
        0.25,
        "point-maze: start and goal offset uniformly by up to this many cells per axis, in "
        "training and evaluation (gymnasium-robotics' reset noise; 0: exact cell centres)",
        low=0.0,
        high=0.5,
    )
    eval_episodes: int = param(
        10,
        "greedy episodes per goal at each evaluation, each from its own seeded start draw "
        "(the same draws for every method and evaluation; one where the world has no noise)",
        low=1,
        high=1000,
    )
    learning_rate: float = param(3e-4, "SB3 step size", low=0.0, high=1.0, low_open=True)
    buffer_size: int = param(200_000, "replay buffer capacity (transitions)", low=1, high=2**24 - 1)
    learning_starts: int = param(1000, "env steps of random actions before learning", low=0)
    batch_size: int = param(256, "SB3 minibatch", low=1, high=65536)
    gamma: float = param(0.99, "worker discount", low=0.0, high=1.0, low_open=True)
    train_freq: int = param(1, "env steps between SB3 updates", low=1)
    gradient_steps: int = param(1, "gradient steps per SB3 update", low=1)
    net_arch: list[int] = param([256, 256], "hidden widths of the SB3 networks", low=1, high=4096)
    exploration_fraction: float = param(
        0.3, "dqn only: share of training over which epsilon decays", low=0.0, high=1.0
    )
    target_update_interval: int = param(500, "dqn only: steps between target syncs", low=1)
    her_goals: int = param(
        4,
        "HER's k, relabelled goals per real transition (flat_her; ihrl with worker_hindsight)",
        low=1,
        high=64,
    )
    step_cost: float = param(
        0.0, "subtracted from every training reward, both methods", low=0.0, high=100.0
    )
    action_penalty: float = param(
        0.0,
        "subtracted from every training reward times the mean squared action in [-1, 1], "
        "relabelled rewards included, both methods (HER's hand: 1.0, on the actor)",
        low=0.0,
        high=100.0,
    )
    dense_scale: float = param(
        1.0,
        "dense reward: minus the goal distance over this (the hand: its 1 cm success distance)",
        low=0.0,
        low_open=True,
    )
    standardize_inputs: bool = param(
        False,
        "standardise every network's inputs (worker, master, posterior), both methods, with "
        "statistics of 2000 random-action steps measured before training (the hand)",
    )
    goal_curriculum: bool = param(
        False,
        "draw the training goals by their recent failures, both methods: a goal weighs 2 "
        "minus its success share over its last 20 exploring episodes, so one that keeps "
        "failing (the hand's ring pinch) is drawn up to twice as often; off: uniform",
    )
    record_training: bool = param(
        False, "write training.rrd: each evaluation's greedy paths over env steps"
    )
    mass_scale: float = param(
        1.0, "physics: the point mass's mass scale", low=0.0, high=100.0, low_open=True
    )
    damping_scale: float = param(
        1.0, "physics: joint damping scale", low=0.0, high=100.0, low_open=True
    )
    gear_scale: float = param(
        1.0, "physics: actuator gear scale", low=0.0, high=100.0, low_open=True
    )
    torch_threads: int = param(
        1,
        "torch threads (small networks: one is fastest, and two runs share 2 cores)",
        low=1,
        high=256,
    )

    def validate(self) -> None:
        check_snippet_alignment(self)
        if self.steps % self.eval_every:
            next_multiple = -(-self.steps // self.eval_every) * self.eval_every
            raise ConfigError(
                f"steps ({self.steps}) must be a multiple of eval_every ({self.eval_every}): "
                f"use --steps {next_multiple}, or an --eval-every that divides {self.steps}"
            )
        if self.goal_dropout and not (self.worker_goal and self.standardize_inputs):
            raise ConfigError(
                "goal_dropout hides the goal of a goal-seeing worker in its standardised "
                "inputs: set worker_goal and standardize_inputs too, or goal_dropout 0"
            )
        if self.hindsight_keeps_code and not (self.worker_goal and self.worker_hindsight):
            raise ConfigError(
                "hindsight_keeps_code relabels the goal of a goal-seeing worker's hindsight: "
                "set worker_goal and worker_hindsight too, or hindsight_keeps_code 0 "
                "(--hindsight-keeps-code 0)"
            )

    def world_settings(self) -> WorldSettings:
        physics = {"mass": self.mass_scale, "damping": self.damping_scale, "gear": self.gear_scale}
        return WorldSettings(
            self.world,
            self.maze,
            self.train_goals,
            self.max_episode_steps,
            physics,
            start_noise=self.start_noise,
        )


@dataclass
class GeneralizeConfig:
    """The grid's generalisation protocol (``ihrl generalize grid``)."""

    budget: int = param(100, "adaptation episodes per unseen goal", low=1, high=100_000)
    adapt_eps: float = param(
        0.05, "worker exploration while adapting, every method alike", low=0.0, high=1.0
    )
    adapt_lr: float = param(
        1.0,
        "worker Q-learning step size while adapting, every method alike: the adaptation's "
        "moves and rewards are deterministic (the grid is, and the posterior term is off), so "
        "1 takes each backup in full, where a smaller step returns to an optimistic move until "
        "its value has shrunk; 0: the training's worker_lr (0.5, the default before)",
        low=0.0,
        high=1.0,
    )
    adapt_master_init: float = param(
        0.0,
        "the hierarchy's initial master value of every code for an unseen goal (ihrl, "
        "mlsh_warmup): 0, a goal not reached yet, keeps the first code that reaches it; the "
        "training's optimistic 1.0 tries every code, even after one has reached the goal",
        low=-100.0,
        high=100.0,
    )
    adapt_backward_sweep: bool = param(
        True,
        "after each adaptation episode, apply its worker transitions once more in reverse "
        "order, every method alike: one-step Q-learning moves a goal's reward one step back "
        "per episode, the sweep carries it to the start in one",
    )
    adapt_count_bonus: float = param(
        0.3,
        "count-based exploration while adapting, every method alike: the worker acts on its "
        "values plus k / sqrt(1 + n), n the times this adaptation took the action there with "
        "the code it follows (not learned, not in evaluations); 0: off. Without it and the "
        "sweep a trained worker rarely turns into a corridor that led away from its old goals",
        low=0.0,
        high=100.0,
    )
    adapt_goal_reward: float = param(
        1000.0,
        "the reward for reaching an unseen goal while adapting, every method alike (training's "
        "is 1): above the workers' optimistic initial value (1) and every old value, a path "
        "found once outweighs the untried moves beside it, so the greedy policy keeps it from "
        "the next episode on instead of trying them first; 1: the default before, measured "
        "against it in the README",
        low=0.0,
        low_open=True,
    )
    adapt_shared_counts: bool = param(
        False,
        "count the bonus's n over every code of an unseen goal's copy instead of per code, so "
        "a code does not try again what another code's episode has tried (the hierarchy; a "
        "flat learner has one code); measured in the README on mazes of 25 and 36 rooms",
    )
    adapt_explore_beyond_experience: bool = param(
        True,
        "the count bonus starts in an episode once it reaches a state where its code's "
        "worker never acted before adapting (its old goal, a cell off its paths) and stays on "
        "to the episode's end: a trained code first carries the episode as far as it knows "
        "the way, then explores from there (a flat learner knows no state: the bonus as "
        "without it; nothing without the bonus): with it every goal of the 9 mazes measured is "
        "solved within the budget, where without it 0.15-0.17 of the goals of the 36 rooms and "
        "of two corridor mazes stay unsolved; it costs up to one episode on mazes of rooms "
        "(README); off: the default before",
    )
    adapt_master_least_tried: bool = param(
        True,
        "among the codes of equal value for an unseen goal (none has reached it yet), the "
        "hierarchy's master takes the one this adaptation has tried least, ties at random: "
        "every code is tried once before any twice, where random draws repeat some and leave "
        "others untried (a flat learner has one code); off: the default before, measured "
        "against it in the README on nine mazes",
    )
    adapt_fresh_code: bool = param(
        False,
        "the adapting hierarchy (ihrl, ihrl_uvfa) gets one more code, untrained: its worker "
        "starts as scratch's (optimistic, exploring from the first step) and the master "
        "values it as the trained codes, so it is tried among them: a primitive option for "
        "goals off every trained code's path (near the start); off: the default, measured "
        "against it in docs/grid.md",
    )
    methods: list[GridMethod] = param(list(GRID_METHODS), "methods to compare")
    zero_shot_draws: int = param(
        20, "greedy evaluations before adapting, over which zero-shot success is averaged", low=1
    )

    def validate(self) -> None:
        if self.adapt_shared_counts and self.adapt_count_bonus == 0:
            raise ConfigError(
                "--adapt-shared-counts shapes the count bonus, which --adapt-count-bonus 0 turns "
                "off: give a bonus above 0 or drop the flag"
            )


@dataclass
class AdaptConfig:
    """Held-out goals (or changed physics) for a trained neural run (``ihrl generalize WORLD``)."""

    adapt_steps: int = param(10_000, "env steps of adaptation per held-out goal", low=1)
    adapt_eval_every: int = param(1000, "env steps between greedy evaluations", low=1)
    adapt_master_eps: float = param(
        0.3,
        "master exploration while adapting (it must try codes on a new goal)",
        low=0.0,
        high=1.0,
    )
    adapt_keep_assignment: bool = param(
        True,
        "the master's equipartition keeps the training's recent decisions while adapting, so "
        "every code keeps its training goal (off: a lone new goal's decisions replace them and "
        "are split over every code; the held-out results measured before this option)",
    )
    mass_scale: float = param(
        1.0,
        "physics transfer (any scale != 1 adapts on the training goals): mass",
        low=0.0,
        high=100.0,
        low_open=True,
    )
    damping_scale: float = param(
        1.0, "physics transfer: joint damping", low=0.0, high=100.0, low_open=True
    )
    gear_scale: float = param(
        1.0, "physics transfer: actuator gear", low=0.0, high=100.0, low_open=True
    )

    @property
    def physics_changed(self) -> bool:
        return (self.mass_scale, self.damping_scale, self.gear_scale) != (1.0, 1.0, 1.0)
