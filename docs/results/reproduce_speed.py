"""The reproduction's wall clock at an earlier commit and at this working tree, back to back.

    python docs/results/reproduce_speed.py BASE_COMMIT OUT.json [--rounds N] [--keep FILE.json]

Runs ``ihrl reproduce`` (both study mazes, 5 seeds, Ray on every core) at BASE_COMMIT (a
temporary git worktree, imported first through PYTHONPATH, Ray's workers too) and at the
working tree, alternating for N rounds, nothing else should run beside it. Machines differ
2-3x between sessions, so only the ratio within one run says what a change bought. Every
number but the wall clocks must be identical (a speed change that alters a result is a
defect): the script checks the summaries and stops with exit 1 where they differ. With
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("base", help="the commit to compare with")
    parser.add_argument("out", type=Path, help="where the timings go (JSON)")
    parser.add_argument("--rounds", type=int, default=1, help="alternating pairs of runs")
    parser.add_argument("--keep", type=Path, help="keep the working tree's summary here")
    args = parser.parse_args()
    head = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True, check=True
    ).stdout.strip()
    with tempfile.TemporaryDirectory() as tmp:
        base_tree = Path(tmp) / "base"
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(base_tree), args.base],
            check=True,
            capture_output=True,
        )
        try:
            walls: dict[str, list[float]] = {"base": [], "head": []}
            summaries = {}
            for r in range(args.rounds):
                for name, tree in (("base", base_tree), ("head", ROOT)):
                    out = Path(tmp) / f"{name}{r}"
                    summary = reproduce(tree, out)
                    if name == "head" and r == 0 and args.keep:
                        for suffix in (".json", ".md"):
                            shutil.copyfile(out.with_suffix(suffix), args.keep.with_suffix(suffix))
                    walls[name].append(summary["wall_clock_s"])
                    summaries.setdefault(name, without_clocks(summary))
                    print(f"round {r} {name}: {summary['wall_clock_s']:.0f} s", flush=True)
        finally:
            subprocess.run(
                ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base_tree)],
                check=True,
            )
    identical = summaries["base"] == summaries["head"]
    result = {
        "base_commit": args.base,
        "head_commit": head,
        "cpus": os.cpu_count(),
        "wall_clock_s": walls,
        "base_over_head": min(walls["base"]) / min(walls["head"]),
        "identical_results": identical,
    }
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
    if not identical:
        sys.exit("the two trees gave different results: a speed change must not change one")


if __name__ == "__main__":
    main()
