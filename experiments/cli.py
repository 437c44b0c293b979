"""The ``ihrl`` command: every experiment, benchmark and tool of the library."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from envs.maze import MazeError, builtin_names, load_maze
from experiments.commands import add_commands, command_parser
from experiments.config import ConfigError
from experiments.engine import TrialsFailed
from experiments.rundir import Interrupted, NonFiniteError

USAGE_ERRORS = (MazeError, ConfigError)


def cmd_mazes(args: argparse.Namespace) -> None:
    names = args.names or builtin_names()
    for name in names:
        spec = load_maze(name)
        h, w = spec.shape
        print(
            f"{name}: {h}x{w}, {spec.n_states} free cells, starts {list(spec.starts)}, "
            f"goals {list(spec.goals)}"
        )
        print(spec.to_text(), end="\n\n")


def cmd_bench(args: argparse.Namespace) -> None:
    if args.world == "cli":
        from experiments import bench_cli

        bench_cli.run(Path(args.out))
    elif args.world == "engine":
        from experiments import bench_engine

        bench_engine.run(Path(args.out))
    elif args.world == "grid":
        from experiments import bench_grid

        bench_grid.run(Path(args.out), maze=args.maze or "four_rooms")
    else:
        from experiments import bench_point

        bench_point.run(Path(args.out), maze=args.maze or "u_maze")


def cmd_record(args: argparse.Namespace) -> None:
    from experiments import record

    path = record.record(Path(args.run_dir), args.out, args.episodes, args.spawn)
    print(f"written {path} ({args.episodes} episodes); open it with: rerun {path}")


class OneLineErrors(argparse.ArgumentParser):
    """A usage error is one line on stderr naming the problem and where to look, exit 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineErrors(
        prog="ihrl", description="Interpretable hierarchical reinforcement learning."
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks of failures")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    mazes = command_parser(sub, "mazes", "list and print the built-in maze layouts")
    mazes.add_argument("names", nargs="*", help="layouts to print (default: all)")
    mazes.set_defaults(func=cmd_mazes)

    bench = command_parser(sub, "bench", "speed benchmarks against a baseline, written to JSON")
    bench.add_argument(
        "world",
        choices=["grid", "point-maze", "cli", "engine"],
        help="grid / point-maze: env and learner speed; cli: start-up time and memory; "
        "engine: the grid reproduction through Ray Tune against serial",
    )
    bench.add_argument("--maze", help="maze to step (default: four_rooms / u_maze)")
    bench.add_argument("--out", default="runs/bench", help="directory of the JSON result")
    bench.set_defaults(func=cmd_bench)

    rec = command_parser(sub, "record", "roll out a trained run and write a rerun recording (.rrd)")
    rec.add_argument("run_dir", help="a run directory (any world, tabular or neural)")
    rec.add_argument("--out", help="the .rrd file (default: RUN_DIR/trajectories.rrd)")
    rec.add_argument("--episodes", type=int, default=20, help="greedy episodes to record")
    rec.add_argument("--spawn", action="store_true", help="open the rerun viewer afterwards")
    rec.set_defaults(func=cmd_record)

    add_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Exit codes: 0 done, 2 bad input (nothing written), 3 training diverged (NaN / inf; the
    last good checkpoint kept), 130 interrupted (Ctrl+C; the last checkpoint kept, the line
    says how to resume), 1 the environment failed (a full disk, a killed worker) or an
    internal error; each is one line on stderr (``--debug`` shows the traceback instead)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (2), already printed
        return int(exc.code or 0)
    try:
        args.func(args)
        sys.stdout.flush()  # a closed pipe is met here, not at the interpreter's exit
    except USAGE_ERRORS as exc:
        return fail(f"{exc}", 2)
    except NonFiniteError as exc:
        return fail(f"{exc}", 3)
    except TrialsFailed as exc:
        return fail(f"{exc}", 1)
    except Interrupted as exc:
        return fail(f"{exc}", 130)
    except KeyboardInterrupt:  # a command without a run to resume (generalize, record, bench)
        return fail("interrupted", 130)
    except BrokenPipeError:  # the reader left (``ihrl mazes | head``): what it read stands
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no flush error
        return 1
    except OSError as exc:
        if args.debug:
            raise
        where = f" ({exc.filename})" if exc.filename else ""
        return fail(f"{exc.strerror or exc}{where}", 1)
    except Exception as exc:  # a bug: one line, the traceback with --debug
        if args.debug:
            raise
        return fail(f"internal error {type(exc).__name__}: {exc}; rerun with --debug", 1)
    return 0


def fail(message: str, code: int) -> int:
    print(f"ihrl: error: {message.splitlines()[0] if message else ''}", file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
