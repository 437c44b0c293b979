"""Start-up cost of the command line: whole-process wall time and peak memory.

Each command runs as a fresh process, ``repeats`` times; the median wall time and the median
peak resident set size (``ru_maxrss`` of that one child, from ``os.wait4``) are reported next
to ``python -c pass``, measured in the same run, as the yardstick.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

TARGET_WALL_S = 0.5
TARGET_PEAK_MIB = 80.0


def commands(scratch: Path) -> dict[str, list[str]]:
    """The measured commands: help, listings and an input error that needs no world."""
    ihrl = [sys.executable, "-m", "experiments.cli"]
    return {
        "python -c pass": [sys.executable, "-c", "pass"],
        "ihrl --help": [*ihrl, "--help"],
        "ihrl train point-maze --help": [*ihrl, "train", "point-maze", "--help"],
        "ihrl mazes": [*ihrl, "mazes"],
        "goal in a wall": [
            *ihrl,
            "train",
            "point-maze",
            "--train-goals",
            "0,0",
            "--out",
            str(scratch / "run"),
        ],
    }


# Runs in a small launcher process: a child forked from this (large) process would report
# this process's memory as its own peak, since ru_maxrss counts the pages held before exec.
LAUNCHER = """
import os, sys, time
start = time.perf_counter()
pid = os.posix_spawn(sys.argv[1], sys.argv[1:], os.environ, file_actions=[
    (os.POSIX_SPAWN_OPEN, 1, os.devnull, os.O_WRONLY, 0),
    (os.POSIX_SPAWN_OPEN, 2, os.devnull, os.O_WRONLY, 0)])
_, status, usage = os.wait4(pid, 0)
print(time.perf_counter() - start, usage.ru_maxrss / 1024.0, os.waitstatus_to_exitcode(status))
"""


def measure(argv: list[str]) -> tuple[float, float, int]:
    """(wall seconds, peak RSS MiB, exit code) of one whole process (ru_maxrss is KiB)."""
    line = subprocess.run(
        [sys.executable, "-S", "-c", LAUNCHER, *argv], capture_output=True, text=True, check=True
    ).stdout.split()
    return float(line[0]), float(line[1]), int(line[2])


def run(out: Path, repeats: int = 5) -> dict:
    results = {}
    with tempfile.TemporaryDirectory() as scratch:
        for name, argv in commands(Path(scratch)).items():
            runs = [measure(argv) for _ in range(repeats)]
            results[name] = {
                "median_wall_s": statistics.median(r[0] for r in runs),
                "median_peak_mib": statistics.median(r[1] for r in runs),
                "exit_code": runs[0][2],
            }
    base = results["python -c pass"]
    for r in results.values():
        r["wall_over_python"] = r["median_wall_s"] / base["median_wall_s"]
        r["within_target"] = (
            r["median_wall_s"] <= TARGET_WALL_S and r["median_peak_mib"] <= TARGET_PEAK_MIB
        )
    report = {
        "repeats": repeats,
        "targets": {"wall_s": TARGET_WALL_S, "peak_mib": TARGET_PEAK_MIB},
        "commands": results,
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count()},
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench_cli.json").write_text(json.dumps(report, indent=2) + "\n")
    print(f"{'command':<32}{'wall s':>8}{'x python':>10}{'peak MiB':>10}{'exit':>6}")
    for name, r in results.items():
        print(
            f"{name:<32}{r['median_wall_s']:>8.3f}{r['wall_over_python']:>10.1f}"
            f"{r['median_peak_mib']:>10.1f}{r['exit_code']:>6}"
        )
    print(f"written {out / 'bench_cli.json'}")
    return report
