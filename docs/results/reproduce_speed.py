"""The reproduction's wall clock at an earlier commit and at this working tree, back to back.

    python docs/results/reproduce_speed.py BASE_COMMIT OUT.json [--rounds N] [--keep FILE.json]
        [--results-differ]

Runs ``ihrl reproduce`` (both study mazes, 5 seeds, Ray on every core) at BASE_COMMIT (a
temporary git worktree, imported first through PYTHONPATH, Ray's workers too) and at the
working tree, alternating for N rounds, nothing else should run beside it. Machines differ
2-3x between sessions, so only the ratio within one run says what a change bought. Every
number but the wall clocks must be identical (a speed change that alters a result is a
defect): the script checks the summaries and stops with exit 1 where they differ, unless
``--results-differ`` says the working tree changes the algorithm (its cost is measured). With
``--keep``, the working tree's first summary is kept there (``.json`` and ``.md``), as
``ihrl reproduce --results FILE.json`` writes it.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def without_clocks(value):
    """The summary without its wall clocks and run paths (what may differ between trees)."""
    if isinstance(value, dict):
        return {
            k: without_clocks(v) for k, v in value.items() if k not in ("wall_clock_s", "run_dir")
        }
    if isinstance(value, list):
        return [without_clocks(v) for v in value]
    return value


def reproduce(tree: Path, out: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    command = [sys.executable, "-m", "experiments.cli", "reproduce", "--out", str(out)]
    command += ["--results", str(out.with_suffix(".json"))]
    subprocess.run(command, cwd=tree, env=env, check=True, stdout=subprocess.DEVNULL)
    return json.loads(out.with_suffix(".json").read_text())


def back_to_back(
    base: str, rounds: int, run, out: Path, same_results: bool = True, **extra
) -> None:
    """``run(tree, tmp_dir, name, round) -> (wall_s, result)`` at ``base`` (a temporary git
    worktree) and at the working tree, alternating for ``rounds``; the timings go to ``out``
    (JSON, with ``extra``), and the two trees' first results must be equal (else exit 1)
    unless ``same_results`` is off (what a change of the algorithm costs)."""
    head = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True, check=True
    ).stdout.strip()
    with tempfile.TemporaryDirectory() as tmp:
        base_tree = Path(tmp) / "base"
        add = ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(base_tree), base]
        subprocess.run(add, check=True, capture_output=True)
        try:
            walls: dict[str, list[float]] = {"base": [], "head": []}
            results = {}
            for r in range(rounds):
                for name, tree in (("base", base_tree), ("head", ROOT)):
                    wall, result = run(tree, Path(tmp), name, r)
                    walls[name].append(wall)
                    results.setdefault(name, result)
                    print(f"round {r} {name}: {wall:.1f} s", flush=True)
        finally:
            remove = ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base_tree)]
            subprocess.run(remove, check=True)
    identical = results["base"] == results["head"]
    timings = {
        "base_commit": base,
        "head_commit": head,
        **extra,
        "cpus": os.cpu_count(),
        "wall_clock_s": walls,
        "base_over_head": min(walls["base"]) / min(walls["head"]),
        "identical_results": identical,
    }
    out.write_text(json.dumps(timings, indent=2) + "\n")
    print(json.dumps(timings, indent=2))
    if same_results and not identical:
        sys.exit("the two trees gave different results: a speed change must not change one")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("base", help="the commit to compare with")
    parser.add_argument("out", type=Path, help="where the timings go (JSON)")
    parser.add_argument("--rounds", type=int, default=1, help="alternating pairs of runs")
    parser.add_argument("--keep", type=Path, help="keep the working tree's summary here")
    parser.add_argument(
        "--results-differ",
        action="store_true",
        help="the working tree changes the algorithm: time both, do not require equal results",
    )
    args = parser.parse_args()

    def run(tree: Path, tmp: Path, name: str, r: int) -> tuple[float, dict]:
        out = tmp / f"{name}{r}"
        summary = reproduce(tree, out)
        if name == "head" and r == 0 and args.keep:
            for suffix in (".json", ".md"):
                shutil.copyfile(out.with_suffix(suffix), args.keep.with_suffix(suffix))
        return summary["wall_clock_s"], without_clocks(summary)

    back_to_back(args.base, args.rounds, run, args.out, same_results=not args.results_differ)


if __name__ == "__main__":
    main()
