"""Sub-commands that train and evaluate: ``ihrl train``, ``ihrl generalize``, ``ihrl reproduce``."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from experiments.artifacts import write_artifacts
from experiments.config import ConfigError, add_config_args, build_config, config_path
from experiments.rundir import (
    Interrupted,
    check_fresh_out,
    format_summary,
    prepare_out_dir,
    read_config,
    refuse_replacing,
)
from experiments.settings import (
    AdaptConfig,
    GeneralizeConfig,
    GridConfig,
    Method,
    NeuralConfig,
)
from experiments.worlds import check_maze_goals

NEURAL_WORLDS = {  # sub-command -> (world, default shipped config)
    "grid-neural": ("grid", "grid_neural_open_4goals"),
    "point-maze": ("point-maze", "point_maze_4goals"),
    "point-arena": ("point-arena", "point_arena_4goals"),
    "hand": ("hand", "hand_4goals"),
}


def cmd_train(args: argparse.Namespace) -> None:
    """``ihrl train WORLD``: a fresh run (config validated before any heavy import) or
    ``--resume``; the trainer module is imported only then."""
    grid = args.target == "grid"
    if args.resume:
        run_dir = Path(args.resume)
        steps = check_resume(args, run_dir, GridConfig if grid else NeuralConfig)
        trainer = import_trainer(grid)
        training = trainer.resume(run_dir, steps)
    else:
        if grid:
            config = build_config(GridConfig, config_path(args.config), args)
            config.resolve_maze()  # maze and goal errors before the trainer's imports
            default_out = f"runs/grid-{Path(config.maze).stem}-s{config.seed}"
        else:
            world, default = NEURAL_WORLDS[args.target]
            path = config_path(args.config or default)
            config = build_config(NeuralConfig, path, args, fixed={"world": world})
            check_maze_goals(config.world_settings())  # before torch, SB3 and MuJoCo load
            default_out = f"runs/{args.target}-{config.method}-s{config.seed}"
        run_dir = Path(args.out or default_out)
        check_fresh_out(run_dir, args.overwrite)  # before the heavy imports, nothing written
        trainer = import_trainer(grid)
        training = trainer.start(config, run_dir, args.overwrite)
    try:
        summary = trainer.run(training, run_dir, progress=not args.no_progress)
        write_artifacts(training, summary, run_dir)
    except KeyboardInterrupt:
        raise Interrupted(
            f"interrupted; resume with: ihrl train {args.target} --resume {run_dir}"
        ) from None
    print(format_summary(summary, run_dir))


def check_resume(args: argparse.Namespace, run_dir: Path, cls: type) -> int | None:
    """``--resume`` continues a run as it was configured: a flag that would change it is an
    error, except ``--steps N`` (a new total). The run must be of this command's world."""
    changed = [f.name for f in dataclasses.fields(cls) if getattr(args, f.name, None) is not None]
    changed += [name for name in ("config", "out") if getattr(args, name)]
    changed += ["overwrite"] if args.overwrite else []
    changed = [name for name in changed if name != "steps"]
    if changed:
        flag = "--" + changed[0].replace("_", "-")
        raise ConfigError(
            f"--resume continues {str(run_dir)!r} as it was configured; {flag} would change "
            "it: drop the flag, or start a new run with --out"
        )
    kind = "grid" if cls is GridConfig else "neural"
    saved = read_config(run_dir, kind)
    world = "grid" if kind == "grid" else NEURAL_WORLDS[args.target][0]
    if kind == "neural" and saved.get("world") != world:
        command = next((k for k, (w, _) in NEURAL_WORLDS.items() if w == saved.get("world")), "?")
        raise ConfigError(
            f"{str(run_dir)!r} is a {saved.get('world')} run; resume it with: "
            f"ihrl train {command} --resume {run_dir}"
        )
    steps = getattr(args, "steps", None)
    if steps is not None and steps < int(saved.get("steps") or 0):
        raise ConfigError(f"--steps {steps} is below the run's {saved['steps']}; give a new total")
    return steps


def import_trainer(grid: bool):
    """The trainer module, imported on demand (torch and SB3 load with it)."""
    if grid:
        from experiments import train_grid

        return train_grid
    from experiments import train_neural

    return train_neural


def cmd_generalize_neural(args: argparse.Namespace) -> None:
    from experiments import generalize_neural as gn

    config = build_config(AdaptConfig, None, args)
    run, where = Path(args.run), {"resume": args.resume, "overwrite": args.overwrite}
    if config.physics_changed:
        print(gn.format_transfer(gn.transfer(run, config, args.out, **where)))
    else:
        try:
            result = gn.run(run, config, args.out, progress=not args.no_progress, **where)
        except KeyboardInterrupt:
            raise Interrupted(
                "interrupted; the held-out goals finished are kept: run the same command with "
                "--resume to adapt the others"
            ) from None
        print(gn.format_table(result))


def engine_of(args: argparse.Namespace):
    from experiments.engine import Engine

    return Engine(
        args.engine,
        args.address,
        args.cpus_per_trial,
        args.gpus_per_trial,
        args.max_failures,
        args.resume,
        args.overwrite,
    )


def cmd_sweep(args: argparse.Namespace) -> None:
    from experiments import sweep

    config_path(args.config)
    out = Path(args.out or f"runs/sweep-{args.config}")
    if args.search:
        if not args.space:
            raise ConfigError("--search needs --space FILE.toml (the config keys to search)")
        if args.first_seed:
            raise ConfigError("--search trains seed 0 only: drop --first-seed")
        sweep.run_search(
            args.config,
            out,
            Path(args.space),
            args.search,
            args.samples,
            args.methods[0],
            engine=engine_of(args),
            results=args.results,
        )
        return
    sweep.run(
        args.config,
        out,
        seeds=args.seeds,
        first_seed=args.first_seed,
        methods=tuple(args.methods),
        adapt_steps=args.adapt_steps,
        engine=engine_of(args),
        results=args.results,
        keep_assignment=args.adapt_keep_assignment,
    )


def refuse_training_options(args: argparse.Namespace) -> None:
    """``--run`` adapts a run as it was trained: a training option beside it would be
    silently ignored (``--seed 3`` adapting seed 0's run), so it is an error."""
    grid = {f.name for f in dataclasses.fields(GridConfig)}
    grid -= {f.name for f in dataclasses.fields(GeneralizeConfig)}
    given = [k for k in vars(args) if k in grid] + (["config"] if args.config else [])
    if given:
        flag = "--" + given[0].replace("_", "-")
        raise ConfigError(
            f"{flag} is a training option and --run adapts a finished run as it was trained: "
            f"drop {flag}, or leave out --run to train a new run with it"
        )


def cmd_generalize_grid(args: argparse.Namespace) -> None:
    """Adapt ``--run DIR``, or train a run into OUT/train first; a maze without an unseen
    goal is refused before anything is written."""
    from experiments import generalize_grid as gg
    from experiments import train_grid

    gen = build_config(GeneralizeConfig, None, args)
    out = Path(args.out or "runs/generalize-grid")
    if (out / "generalization.json").is_file() and not args.overwrite:
        refuse_replacing(out / "generalization.json", "a result")
    if args.run:
        refuse_training_options(args)
        training = train_grid.resume_finished(Path(args.run))
        gg.require_unseen_goals(training.spec)
        prepare_out_dir(out)
    else:
        config = build_config(GridConfig, config_path(args.config), args)
        gg.require_unseen_goals(config.resolve_maze())
        trained = out / "train"
        if trained.is_dir() and any(trained.iterdir()) and not args.overwrite:
            raise ConfigError(
                f"--out {str(out)!r} holds a trained run; adapt it with --run {trained}, "
                "replace it with --overwrite, or choose another --out"
            )
        prepare_out_dir(out)  # before any training
        training = train_grid.start(config, trained, overwrite=args.overwrite)
        summary = train_grid.run(training, trained, progress=not args.no_progress)
        write_artifacts(training, summary, trained)
    result = gg.run_protocol(training, gen, out)
    print(gg.format_table(result))
    print(f"written {out / 'generalization.json'}")


def cmd_reproduce(args: argparse.Namespace) -> None:
    from envs.maze import load_maze
    from experiments import reproduce

    for maze in args.mazes:
        load_maze(maze)  # an unknown name or a bad file: its own error first
    reproduce.run(
        Path(args.out),
        mazes=tuple(args.mazes),
        seeds=args.seeds,
        budget=args.budget,
        engine=engine_of(args),
        results=args.results,
    )


def cmd_compare(args: argparse.Namespace) -> None:
    from experiments import compare

    compare.run(
        Path(args.a),
        Path(args.b),
        args.method_a,
        args.method_b,
        args.results,
        more_a=tuple(map(Path, args.more_a)),
        more_b=tuple(map(Path, args.more_b)),
    )


class DefaultsFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows a default where there is one to show (not None, not a flag's False, not an empty
    list), once; a default of 0 is shown (``0 in (False,)`` would hide it)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        nothing = action.default is None or action.default is False or action.default == []
        if "(default:" in text or nothing or action.default == argparse.SUPPRESS:
            return text
        return super()._get_help_string(action)


def command_parser(subs: argparse._SubParsersAction, name: str, help_text: str):
    """A sub-command whose --help describes every option and shows its default."""
    return subs.add_parser(
        name, help=help_text, description=help_text, formatter_class=DefaultsFormatter
    )


def add_run_args(parser: argparse.ArgumentParser, config_help: str, out_help: str) -> None:
    """The options every training command shares: config file, run directory, resume, bar."""
    parser.add_argument("--config", help=config_help)
    parser.add_argument("--out", help=out_help)
    parser.add_argument(
        "--resume", metavar="DIR", help="continue the run in DIR from its checkpoint"
    )
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="clear an existing run directory at --out first (never a folder without a run)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def add_engine_args(parser: argparse.ArgumentParser) -> None:
    """Where a study's trials run (Ray Tune unless --engine serial)."""
    parser.add_argument(
        "--engine", choices=["ray", "serial"], default="ray", help="Ray Tune, or one by one here"
    )
    parser.add_argument(
        "--address",
        help="an existing Ray cluster (default: start one here, even beside another study's Ray)",
    )
    parser.add_argument("--cpus-per-trial", type=float, default=1.0, help="CPUs per trial")
    parser.add_argument("--gpus-per-trial", type=float, default=0.0, help="GPUs per trial")
    parser.add_argument(
        "--max-failures", type=at_least(0), default=2, help="retries of a failed trial"
    )
    again = parser.add_mutually_exclusive_group()
    again.add_argument(
        "--resume",
        action="store_true",
        help="continue the study in --out (an interrupted one: only its unfinished trials)",
    )
    again.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the study in --out (a folder that holds no study is never cleared)",
    )


def at_least(low: int):
    """An argparse type: an integer >= ``low`` (a usage error, exit 2, otherwise)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {value}")
        return value

    return parse


def add_commands(sub: argparse._SubParsersAction) -> None:
    train = sub.add_parser("train", help="train the hierarchy on a world")
    worlds = train.add_subparsers(dest="target", required=True, metavar="WORLD")
    grid = command_parser(worlds, "grid", "tabular hierarchy on a grid maze")
    add_run_args(
        grid, "shipped config name or TOML file", "run directory (default: runs/grid-MAZE-sSEED)"
    )
    add_config_args(grid, GridConfig)
    grid.set_defaults(func=cmd_train)

    for name, (world, default) in NEURAL_WORLDS.items():
        neural = command_parser(worlds, name, f"neural hierarchy (SB3 worker) on the {world} world")
        add_run_args(
            neural,
            f"shipped config name or TOML file ({default})",
            f"run directory (default: runs/{name}-METHOD-sSEED)",
        )
        add_config_args(neural, NeuralConfig, skip=("world",))
        neural.set_defaults(func=cmd_train)
    add_generalize_commands(sub)
    add_study_commands(sub)


def add_generalize_commands(sub: argparse._SubParsersAction) -> None:
    gen = sub.add_parser("generalize", help="adapt a trained run to unseen goals, all methods")
    gen_worlds = gen.add_subparsers(dest="world", required=True, metavar="WORLD")
    ggrid = command_parser(gen_worlds, "grid", "the generalisation protocol on a grid maze")
    ggrid.add_argument("--run", metavar="DIR", help="a finished `ihrl train grid` run directory")
    ggrid.add_argument("--config", help="shipped config name or TOML file (when training)")
    ggrid.add_argument("--out", help="output directory (default: runs/generalize-grid)")
    ggrid.add_argument("--no-progress", action="store_true", help="no progress bar")
    ggrid.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the result (and, when training, the trained run) already in --out",
    )
    add_config_args(ggrid, GeneralizeConfig, from_file=False)
    add_config_args(ggrid, GridConfig)
    ggrid.set_defaults(func=cmd_generalize_grid)

    for name, (world, _) in NEURAL_WORLDS.items():
        gneural = command_parser(
            gen_worlds, name, f"adapt a trained {world} run to its held-out goals"
        )
        gneural.add_argument("--run", metavar="DIR", required=True, help="a finished run")
        gneural.add_argument(
            "--out",
            help="output directory (default: RUN/generalize; RUN/transfer for a physics change)",
        )
        gneural.add_argument(
            "--resume",
            action="store_true",
            help="go on with an interrupted adaptation in --out (same options): the held-out "
            "goals it has not finished; a finished one is shown as it is",
        )
        gneural.add_argument(
            "--overwrite", action="store_true", help="replace a result already in --out"
        )
        gneural.add_argument("--no-progress", action="store_true", help="no progress bar")
        add_config_args(gneural, AdaptConfig, from_file=False)
        gneural.set_defaults(func=cmd_generalize_neural)


def add_study_commands(sub: argparse._SubParsersAction) -> None:
    sw = command_parser(sub, "sweep", "a config over seeds and methods (or a search), any world")
    sw.add_argument("config", help="shipped config name or TOML file")
    sw.add_argument("--seeds", type=at_least(1), default=3, help="seeds per method (0, 1, ...)")
    sw.add_argument(
        "--first-seed",
        type=at_least(0),
        default=0,
        help="seeds run from here (--first-seed 5 --seeds 5: seeds 5-9), to add seeds to a "
        "finished study (in another --out) or to split one over machines; ihrl compare "
        "merges the summaries",
    )
    sw.add_argument(
        "--methods",
        nargs="+",
        default=["ihrl", "flat_her"],
        choices=Method.__args__,
        help="methods to train on the same config, budget and seeds",
    )
    sw.add_argument("--adapt-steps", type=at_least(0), default=10_000, help="0: no adaptation")
    keep = {f.name: f for f in dataclasses.fields(AdaptConfig)}["adapt_keep_assignment"]
    sw.add_argument(
        "--adapt-keep-assignment",
        action=argparse.BooleanOptionalAction,
        default=keep.default,
        help=keep.metadata["help"],
    )
    sw.add_argument("--out", help="output directory (default: runs/sweep-CONFIG)")
    sw.add_argument("--results", metavar="FILE.json", help="also write the summary here (+ .md)")
    sw.add_argument(
        "--search",
        choices=["random", "optuna"],
        help="a hyper-parameter search instead of the seed sweep (ASHA stops weak trials)",
    )
    sw.add_argument("--samples", type=at_least(1), default=8, help="--search: configurations")
    sw.add_argument(
        "--space", metavar="FILE.toml", help="--search: key = {uniform = [lo, hi]} per config key"
    )
    add_engine_args(sw)
    sw.set_defaults(func=cmd_sweep)

    rep = command_parser(
        sub, "reproduce", "the paper's experiments and the generalisation study, 5 seeds (make run)"
    )
    rep.add_argument(
        "--mazes",
        nargs="+",
        default=["open", "four_rooms"],
        help="mazes with shipped MAZE_4goals / MAZE_8goals configs",
    )
    rep.add_argument("--seeds", type=at_least(1), default=5, help="seeds per config (0, 1, ...)")
    rep.add_argument(
        "--budget", type=at_least(1), default=100, help="adaptation episodes per unseen goal"
    )
    rep.add_argument("--out", default="runs/reproduce", help="output directory")
    rep.add_argument("--results", metavar="FILE.json", help="also write the summary here (+ .md)")
    add_engine_args(rep)
    rep.set_defaults(func=cmd_reproduce)

    cmp = command_parser(
        sub, "compare", "one method's env steps to 0.9 success over another's, with a bootstrap CI"
    )
    cmp.add_argument("a", metavar="A.json", help="sweep summary of the method on top (A)")
    cmp.add_argument("b", metavar="B.json", help="sweep summary of the baseline (B); may be A")
    cmp.add_argument("--method-a", help="A's method where its file holds several (e.g. ihrl)")
    cmp.add_argument("--method-b", help="B's method where its file holds several (e.g. flat_her)")
    for s in ("a", "b"):
        cmp.add_argument(
            f"--more-{s}",
            nargs="+",
            action="extend",  # given twice, both count: a repeated flag never drops a file
            default=[],
            metavar="FILE.json",
            help=f"further seeds of {s.upper()}'s config (ihrl sweep --first-seed), merged with "
            f"{s.upper()}.json; a seed given twice is an error",
        )
    cmp.add_argument(
        "--results", metavar="FILE.json", help="also write the comparison here (+ .md)"
    )
    cmp.set_defaults(func=cmd_compare)
