"""Run directories: resolved config, metrics (JSON / JSONL), atomic checkpoints, figures."""

from __future__ import annotations

import dataclasses
import json
import os
import tempfile
from pathlib import Path
from typing import Any

from experiments.config import ConfigError

MANIFEST = "manifest.json"
KINDS = ("grid", "neural")


def package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("ihrl")
    except PackageNotFoundError:
        return "unknown"


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write to a temporary sibling, then rename: an interrupted write leaves the old file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json(path: Path, data: Any) -> None:
    atomic_write_bytes(path, (json.dumps(data, indent=2, default=_jsonable) + "\n").encode())


def read_json(path: Path) -> Any:
    try:
        return json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"cannot read {str(path)!r}: {exc}") from None


def append_jsonl(path: Path, row: dict) -> None:
    with path.open("a") as f:
        f.write(json.dumps(row, default=_jsonable) + "\n")


def _jsonable(value: Any) -> Any:
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def begin_run(out: Path, config, kind: str) -> None:
    """A fresh run directory holding the manifest and the resolved config (called after
    validation)."""
    from experiments.checkpoint import FORMAT_VERSION

    prepare_out_dir(out)
    (out / "metrics.jsonl").unlink(missing_ok=True)
    manifest = {"kind": kind, "format_version": FORMAT_VERSION, "ihrl": package_version()}
    write_json(out / MANIFEST, manifest)
    write_json(out / "config.json", dataclasses.asdict(config))


def run_kind(run_dir: Path) -> str:
    """``"grid"`` or ``"neural"``, from the run's manifest; anything else is a one-line error."""
    from experiments.checkpoint import FORMAT_VERSION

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
