"""``ihrl bench engine``: the grid reproduction (5 seeds) through Ray Tune and serially, same
seeds: are the rows identical, and what does Ray cost or save on this machine's cores?"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

from experiments import reproduce
from experiments.engine import Engine
from experiments.rundir import prepare_out_dir, write_json


def _strip(value):
    if isinstance(value, dict):
        return {k: _strip(v) for k, v in value.items() if k not in ("wall_clock_s", "run_dir")}
    if isinstance(value, list):
        return [_strip(v) for v in value]
    return value


def run(out: Path, mazes: tuple[str, ...] = ("open",), seeds: int = 5) -> dict:
    prepare_out_dir(out)
    walls, rows = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("serial", "ray"):
            started = time.perf_counter()
            rows[name] = reproduce.run(Path(tmp) / name, mazes, seeds, engine=Engine(name))
            walls[name] = time.perf_counter() - started
    result = {
        "mazes": list(mazes),
        "seeds": seeds,
        "rows_identical": _strip(rows["ray"]) == _strip(rows["serial"]),
        "serial_wall_clock_s": walls["serial"],
        "ray_wall_clock_s": walls["ray"],
        "ray_over_serial": walls["ray"] / walls["serial"],
        "ray_overhead_of_serial": (walls["ray"] - walls["serial"]) / walls["serial"],
    }
    write_json(out / "bench_engine.json", result)
    print(json.dumps(result, indent=2))
    return result
