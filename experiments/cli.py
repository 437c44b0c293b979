"""The ``ihrl`` command: every experiment, benchmark and tool of the library."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from envs.maze import MazeError, builtin_names, load_maze
from experiments.config import ConfigError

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
    from experiments import bench_grid

    bench_grid.run(Path(args.out), maze=args.maze)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ihrl", description="Interpretable hierarchical reinforcement learning."
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    mazes = sub.add_parser("mazes", help="list and print the built-in maze layouts")
    mazes.add_argument("names", nargs="*", help="layouts to print (default: all)")
    mazes.set_defaults(func=cmd_mazes)

    bench = sub.add_parser("bench", help="speed benchmarks, written to JSON")
    bench.add_argument("world", choices=["grid"])
    bench.add_argument("--maze", default="four_rooms")
    bench.add_argument("--out", default="runs/bench")
    bench.set_defaults(func=cmd_bench)

    from experiments import commands

    commands.add_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        args.func(args)
    except USAGE_ERRORS as exc:
        print(f"ihrl: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
