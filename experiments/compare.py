"""``ihrl compare A.json B.json``: is one method faster to a level of success than another?

Reads two sweep summaries (``ihrl sweep --results``; the same file twice for two methods of one
study; each side may add files of further seeds) and reports, for the env steps to 0.9 success
while exploring and in greedy evaluation, median(A) / median(B) with a 95 % bootstrap CI over
each side's seeds: a ratio whose interval holds 1 is a difference the seeds do not resolve.
"""

from __future__ import annotations

from pathlib import Path

from experiments.config import ConfigError
from experiments.rundir import atomic_write_bytes, read_json, write_json
from experiments.stats import ratio_cell, steps_ratio

COMPARED = {
    "steps_to_train_success_0_9": "to 0.9 exploring",
    "steps_to_eval_success_0_9": "to 0.9 greedy",
}


def method_rows(path: Path, method: str | None) -> tuple[str, list[dict]]:
    """The rows of ``method`` in a sweep summary file (its only method if None)."""
    data = read_json(path)
    rows = data.get("rows") if isinstance(data, dict) else None
    if not isinstance(rows, list) or not all(
        isinstance(r, dict) and "method" in r and isinstance(r.get("summary"), dict) for r in rows
    ):
        raise ConfigError(
            f"{str(path)!r} is not a sweep summary (rows of method and summary): give a file "
            "written by ihrl sweep --results"
        )
    methods = list(dict.fromkeys(r["method"] for r in rows))
    if method is None:
        if len(methods) != 1:
            raise ConfigError(
                f"{str(path)!r} holds methods {', '.join(methods)}: name one with --method-a / "
                "--method-b"
            )
        method = methods[0]
    if method not in methods:
        raise ConfigError(f"{str(path)!r} has no method {method!r} (it holds {', '.join(methods)})")
    return method, [r for r in rows if r["method"] == method]


def method_summaries(paths: list[Path], method: str | None) -> tuple[str, list[dict]]:
    """The per-seed summaries of ``method`` over sweep files of one config's seeds (a study
    and its ``--first-seed`` additions), in seed order; a seed given twice is an error, since
    it would count one run as two."""
    name, rows, where = method, [], {}
    for path in paths:
        name, picked = method_rows(path, name)
        for row in picked:
            seed = row.get("seed", 0)
            if seed in where:
                raise ConfigError(
                    f"seed {seed} of {name} is in both {where[seed]!r} and {str(path)!r}: give "
                    "each seed once (ihrl sweep --first-seed adds new ones)"
                )
            where[seed] = str(path)
        rows += picked
    return name, [r["summary"] for r in sorted(rows, key=lambda r: r.get("seed", 0))]


def side(paths: list[Path], name: str, rows: list[dict]) -> dict:
    return {
        "file": str(paths[0]),
        "more_files": [str(p) for p in paths[1:]],
        "method": name,
        "seeds": len(rows),
    }


def compare(
    a: list[Path], b: list[Path], method_a: str | None = None, method_b: str | None = None
) -> dict:
    """``a`` and ``b``: each side's sweep files (one, or a study and its added seeds)."""
    name_a, rows_a = method_summaries(a, method_a)
    name_b, rows_b = method_summaries(b, method_b)
    return {
        "a": side(a, name_a, rows_a),
        "b": side(b, name_b, rows_b),
        "ratios": {m: metric_ratio(rows_a, rows_b, m) for m in COMPARED},
    }


def metric_ratio(rows_a: list[dict], rows_b: list[dict], metric: str) -> dict | None:
    """:func:`steps_ratio` of one metric; None where a summary lacks it (a study older than
    the metric: absent is not measured, unlike None, never reached)."""
    if any(metric not in r for r in (*rows_a, *rows_b)):
        return None
    return steps_ratio([r[metric] for r in rows_a], [r[metric] for r in rows_b])


def cell_of(ratio: dict | None) -> str:
    return "not measured" if ratio is None else ratio_cell(ratio)


def ratio_line(top: str, rows_a: list[dict], base: str, rows_b: list[dict]) -> str:
    """One line under a sweep's table: ``top``'s env steps over ``base``'s, each metric."""
    cells = [f"{label} {cell_of(metric_ratio(rows_a, rows_b, m))}" for m, label in COMPARED.items()]
    return f"{top} / {base} median env steps [95 % bootstrap CI]: " + "; ".join(cells)


def markdown(result: dict) -> str:
    a, b = result["a"], result["b"]
    files_a, files_b = (" + ".join([s["file"], *s["more_files"]]) for s in (a, b))
    lines = [
        f"### {a['method']} ({files_a}, {a['seeds']} seeds) over {b['method']} "
        f"({files_b}, {b['seeds']} seeds)",
        "",
        "median env steps of A over B's, [95 % bootstrap CI over each side's seeds]; a run that "
        "never gets there counts as infinitely many steps",
        "",
        "| metric | median A | median B | A / B |",
        "|---|---|---|---|",
    ]
    for metric, label in COMPARED.items():
        r = result["ratios"][metric]
        meds = (r["medians"] or [None, None]) if r else ["not measured"] * 2
        cells = [m if isinstance(m, str) else "inf" if m is None else f"{m:.0f}" for m in meds]
        lines.append(f"| {label} (`{metric}`) | {cells[0]} | {cells[1]} | {cell_of(r)} |")
    return "\n".join(lines) + "\n"


def run(
    a: Path,
    b: Path,
    method_a: str | None = None,
    method_b: str | None = None,
    results: Path | None = None,
    more_a: tuple[Path, ...] = (),
    more_b: tuple[Path, ...] = (),
) -> dict:
    """``more_a`` / ``more_b``: further seeds of each side's config, merged with its file."""
    files_a, files_b = [Path(a), *map(Path, more_a)], [Path(b), *map(Path, more_b)]
    inputs = {p.resolve() for p in (*files_a, *files_b)}
    if results and Path(results).with_suffix(".json").resolve() in inputs:
        raise ConfigError(f"--results {str(results)!r} would overwrite an input: name another file")
    result = compare(files_a, files_b, method_a, method_b)
    table = markdown(result)
    if results:
        write_json(Path(results), result)
        atomic_write_bytes(Path(results).with_suffix(".md"), table.encode())
    print(table, end="")
    return result
