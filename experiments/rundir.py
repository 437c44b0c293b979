"""Run directories: resolved config, metrics (JSON / JSONL), atomic checkpoints, figures."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
from pathlib import Path
from typing import Any

from experiments import checkpoint
from experiments.checkpoint import FORMAT_VERSION, fsync_dir
from experiments.config import ConfigError, from_dict

MANIFEST = "manifest.json"
KINDS = ("grid", "neural")
MAZE_COPY = "maze"  # the folder holding a copy of the maze file a run was trained on


def package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("ihrl")
    except PackageNotFoundError:
        return "unknown"


class NonFiniteError(RuntimeError):
    """Training produced NaN or infinity; the run stops with the last good checkpoint kept."""


class Interrupted(RuntimeError):
    """Stopped by the user (Ctrl+C) with the last checkpoint kept; the message says how to
    continue."""


def user_mode() -> int:
    """The permission bits a new file gets under the user's umask."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write a temporary sibling (one fixed name, so a killed write leaves nothing that piles
    up), flush and fsync it, rename it over ``path``, fsync the directory: a crash leaves the
    old file or the new one, never half of one. Created with the user's umask."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


def write_json(path: Path, data: Any) -> None:
    atomic_write_bytes(path, (json.dumps(data, indent=2, default=_jsonable) + "\n").encode())


def read_json(path: Path) -> Any:
    try:
        return json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"cannot read {str(path)!r}: {exc}") from None


def read_history(run_dir: Path) -> list[dict]:
    """A run's metrics rows (``metrics.jsonl``), one per evaluation, in order."""
    lines = (Path(run_dir) / "metrics.jsonl").read_text().splitlines()
    return [json.loads(line) for line in lines]


def sweep_histories(results: Path) -> list[tuple[dict, list[dict]]]:
    """Each row of a study's results file with its run's metrics rows, for the scripts that
    read more of a run than its summary kept; a run directory not on this machine stops them
    with a one-line message naming it."""
    rows = read_json(results)["rows"]
    for row in rows:
        if not (Path(row["run_dir"]) / "metrics.jsonl").is_file():
            raise SystemExit(f"{results}: run directory {row['run_dir']} is not on this machine")
    return [(row, read_history(row["run_dir"])) for row in rows]


def append_jsonl(path: Path, row: dict) -> None:
    with path.open("a") as f:
        f.write(json.dumps(row, default=_jsonable) + "\n")
        f.flush()
        os.fsync(f.fileno())


def _jsonable(value: Any) -> Any:
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


LOCK = "run.lock"
_held_locks: dict[Path, Any] = {}  # run directory -> open lock file, for the process' lifetime


def lock_run(run_dir: Path) -> None:
    """Hold ``run.lock`` (an flock, released when the process ends, however it ends) for as
    long as this process writes the run; a second writer gets a one-line error naming the
    holder's pid."""
    import fcntl

    run_dir = Path(run_dir).resolve()
    if run_dir in _held_locks:
        return
    f = open(run_dir / LOCK, "a+")  # noqa: SIM115 (kept open: the lock lives with the file)
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.seek(0)
        holder = f.read().strip() or "another process"
        f.close()
        raise ConfigError(f"run directory {str(run_dir)!r} is in use by pid {holder}") from None
    f.seek(0)
    f.truncate()
    f.write(f"{os.getpid()}\n")
    f.flush()
    _held_locks[run_dir] = f


def check_fresh_out(out: Path, overwrite: bool = False) -> None:
    """A new run needs an empty or absent ``out``: a non-empty one is refused unless
    ``overwrite`` and it is an ihrl run directory (a user's own folder is never cleared)."""
    out = Path(out)
    if not out.exists():
        return
    if not out.is_dir():
        raise ConfigError(f"--out {str(out)!r} is a file; give a directory")
    if not any(out.iterdir()):
        return
    if not overwrite:
        raise ConfigError(
            f"--out {str(out)!r} is not empty; continue that run with --resume {out}, "
            "replace it with --overwrite, or choose another --out"
        )
    if not (out / MANIFEST).is_file():
        raise ConfigError(
            f"--out {str(out)!r} holds files but no ihrl run ({MANIFEST}); --overwrite only "
            "clears run directories: choose another --out"
        )


def refuse_replacing(path: Path, what: str) -> None:
    """An output file a command would replace (a finished result, an interrupted one) is an
    error that says how to keep it: the rule of :func:`check_fresh_out` for single files."""
    raise ConfigError(
        f"{str(path)!r} holds {what}, replace it with --overwrite, or choose another --out"
    )


def begin_run(out: Path, config, kind: str, overwrite: bool = False) -> None:
    """A fresh run directory holding the manifest and the resolved config (called after
    validation): locked, then cleared if ``overwrite`` allows it, then written."""
    check_fresh_out(out, overwrite)
    prepare_out_dir(out)
    lock_run(out)
    for entry in out.iterdir():
        if entry.name != LOCK:
            shutil.rmtree(entry) if entry.is_dir() else entry.unlink()
    manifest = {"kind": kind, "format_version": FORMAT_VERSION, "ihrl": package_version()}
    write_json(out / MANIFEST, manifest)
    write_json(out / "config.json", dataclasses.asdict(config))
    keep_maze_file(out, getattr(config, "maze", ""))


def keep_maze_file(out: Path, maze: str) -> None:
    """A run trained on a maze file keeps a copy of it, which resuming, recording and
    adapting read: a relative path would otherwise name another file (or none) from
    another working directory, and the file may be edited or moved after the run."""
    from envs.maze import user_maze_file

    if maze and (path := user_maze_file(maze)) is not None:
        atomic_write_bytes(out / MAZE_COPY / path.name, path.read_bytes())


def kept_maze_file(run_dir: Path) -> Path | None:
    """The run's copy of its maze file (:func:`keep_maze_file`), if it has one."""
    folder = Path(run_dir) / MAZE_COPY
    files = sorted(p for p in folder.iterdir() if p.is_file()) if folder.is_dir() else []
    return files[0].resolve() if files else None


def start_run(make, config, out: Path, kind: str, overwrite: bool = False):
    """``make(config)`` first (every check, nothing written yet), then the run directory."""
    training = make(config)
    begin_run(out, training.config, kind, overwrite)
    return training


def load_run_of(make, cls: type, run_dir: Path, kind: str, overrides: dict | None = None):
    """Rebuild a ``kind`` run from its ``config.json`` (with ``overrides``) and give it its
    newest checkpoint, read as data; a bad checkpoint fails before the build."""
    values = read_config(run_dir, kind)
    if (kept := kept_maze_file(run_dir)) is not None:
        values["maze"] = str(kept)
    config = from_dict(cls, {**values, **(overrides or {})})
    state, ckpt = checkpoint.load(Path(run_dir), kind)
    training = make(config)
    try:
        training.load_state(state, ckpt)
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise ConfigError(
            f"checkpoint {str(ckpt)!r} does not fit this run's layout ({type(exc).__name__}: "
            f"{exc}); it was written by another ihrl version or damaged"
        ) from None
    return training


def resume_run(run_dir: Path, load_run, steps: int | None = None):
    """A run loaded (and checked) by ``load_run(run_dir, overrides)``, then locked; ``steps``
    a new total. Metrics rows logged after the checkpoint are dropped (they are redone)."""
    training = load_run(run_dir, {"steps": steps} if steps else None)
    lock_run(run_dir)
    if steps:  # the new total, all else as the user gave it (the maze path too)
        path = Path(run_dir) / "config.json"
        write_json(path, {**read_json(path), "steps": training.config.steps})
    rewrite_metrics(run_dir, training.history)
    return training


def run_kind(run_dir: Path) -> str:
    """``"grid"`` or ``"neural"``, from the run's manifest; anything else is a one-line error."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ConfigError(f"{str(run_dir)!r} is not a run directory; pass the --out of a run")
    path = run_dir / MANIFEST
    if not path.is_file():
        raise ConfigError(f"{str(run_dir)!r} is not an ihrl run directory (no {MANIFEST})")
    manifest = read_json(path)
    kind = manifest.get("kind") if isinstance(manifest, dict) else None
    if kind not in KINDS or manifest.get("format_version") != FORMAT_VERSION:
        raise ConfigError(
            f"{str(path)!r} describes a run this ihrl cannot read (kind {kind!r}, format "
            f"{manifest.get('format_version') if kind else None!r}; expected format "
            f"{FORMAT_VERSION})"
        )
    return kind


def read_config(run_dir: Path, kind: str) -> dict:
    """The run's resolved config, after checking that the run is of ``kind``."""
    found = run_kind(run_dir)
    if found != kind:
        raise ConfigError(f"{str(run_dir)!r} is a {found} run, not a {kind} run")
    config = read_json(Path(run_dir) / "config.json")
    if not isinstance(config, dict):
        raise ConfigError(f"{str(Path(run_dir) / 'config.json')!r} is not a config object")
    return config


def write_summary(training, run_dir: Path) -> dict:
    """The end of every run: the final summary, written to ``metrics.json``."""
    summary = training.summary()
    write_json(run_dir / "metrics.json", summary)
    return summary


def rewrite_metrics(run_dir: Path, history: list[dict]) -> None:
    """On resume: keep the metrics rows up to the checkpoint, drop the ones logged after it."""
    (run_dir / "metrics.jsonl").unlink(missing_ok=True)
    for row in history:
        append_jsonl(run_dir / "metrics.jsonl", row)


SUMMARY_KEYS = (  # what a finished run prints, where its summary has it
    "train_win_rate",
    "median_path_ratio",
    "median_steps_to_goal",
    "single_code_share",
    "posterior_accuracy",
    "mutual_information_nats",
    "mutual_information_max_nats",
    "env_steps",
    "wall_clock_s",
)


def write_results(out: Path, results: Path | None, summary: dict, table: str) -> None:
    """A study's ``summary.json`` / ``summary.md`` in ``out``, and, with ``results``, a copy
    at ``results`` (``.json``, and the table next to it as ``.md``) to commit."""
    for path in [out / "summary.json", *([Path(results)] if results else [])]:
        write_json(path, summary)
        atomic_write_bytes(path.with_suffix(".md"), table.encode())


def format_summary(summary: dict, run_dir: Path) -> str:
    lines = [f"{k:<30}{summary[k]}" for k in SUMMARY_KEYS if k in summary]
    return "\n".join([*lines, f"run directory: {run_dir}"])


def prepare_out_dir(out: Path) -> Path:
    """Create ``out`` (and fail with a one-line error if it cannot be written)."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise ConfigError(f"cannot write to {str(out)!r}: {exc.strerror}") from None
    return out
