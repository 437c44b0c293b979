"""Checkpoints as data: a JSON tree plus one ``.npz`` of arrays, never a pickle.

A run directory is shared between people, so loading one must not run code from it. State is
a tree of dicts, lists, tuples, numbers, strings, numpy arrays and torch tensors; the tree goes
to ``state.json`` with every array replaced by a reference into ``arrays.npz`` (read with
``allow_pickle=False``). A checkpoint is a directory written next to the old one and swapped in,
so an interruption leaves the previous checkpoint intact.
"""

from __future__ import annotations

import json
import os
import shutil
import time
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from experiments.config import ConfigError

# 6: a grid run's config.json holds its resolved discount and posterior weight (beta_horizon 0);
# an older one (beta never scaled), resumed, would change its beta mid-run
FORMAT_VERSION = 6
CHECKPOINT_DIR = "checkpoint"
TREE, ARRAYS = "state.json", "arrays.npz"


def encode(obj: Any, arrays: dict[str, np.ndarray]) -> Any:
    """The JSON form of ``obj``; arrays and tensors are moved into ``arrays``."""
    if isinstance(obj, np.ndarray):
        if obj.dtype == object:
            raise TypeError("object arrays cannot be stored as data")
        key = f"a{len(arrays)}"
        arrays[key] = obj
        return {"__array__": key}
    if type(obj).__module__.startswith("torch") and hasattr(obj, "detach"):
        key = f"a{len(arrays)}"
        arrays[key] = obj.detach().cpu().numpy()
        return {"__tensor__": key}
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, dict):
        if all(isinstance(k, str) for k in obj):
            return {"__dict__": {k: encode(v, arrays) for k, v in obj.items()}}
        return {"__items__": [[encode(k, arrays), encode(v, arrays)] for k, v in obj.items()]}
    if isinstance(obj, tuple):
        return {"__tuple__": [encode(v, arrays) for v in obj]}
    if isinstance(obj, list):
        return [encode(v, arrays) for v in obj]
    if obj is None or isinstance(obj, bool | int | float | str):
        return obj
    raise TypeError(f"cannot store {type(obj).__name__} in a checkpoint")


def decode(tree: Any, arrays: Any) -> Any:
    """The inverse of :func:`encode`."""
    if isinstance(tree, list):
        return [decode(v, arrays) for v in tree]
    if not isinstance(tree, dict):
        return tree
    if "__array__" in tree:
        return np.array(arrays[tree["__array__"]])
    if "__tensor__" in tree:
        import torch

        return torch.from_numpy(np.array(arrays[tree["__tensor__"]]))
    if "__dict__" in tree:
        return {k: decode(v, arrays) for k, v in tree["__dict__"].items()}
    if "__items__" in tree:
        return {decode(k, arrays): decode(v, arrays) for k, v in tree["__items__"]}
    if "__tuple__" in tree:
        return tuple(decode(v, arrays) for v in tree["__tuple__"])
    raise ValueError(f"unknown node {sorted(tree)[:1]}")


def save(run_dir: Path, kind: str, state: dict, extra_files=None) -> None:
    """Write ``state`` (and ``extra_files(tmp_dir)``, e.g. SB3's worker) as the checkpoint."""
    tmp, final, old = (run_dir / f"{CHECKPOINT_DIR}{s}" for s in (".tmp", "", ".old"))
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    arrays: dict[str, np.ndarray] = {}
    tree = {"kind": kind, "format_version": FORMAT_VERSION, "state": encode(state, arrays)}
    try:
        with (tmp / ARRAYS).open("wb") as f:
            np.savez(f, **arrays)
            f.flush()
            os.fsync(f.fileno())
        if extra_files is not None:
            extra_files(tmp)
        with (tmp / TREE).open("w") as f:  # written last: its presence marks it complete
            json.dump(tree, f)
            f.flush()
            os.fsync(f.fileno())
    except BaseException:  # a full disk, an interrupt: the previous checkpoint stays as it was
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if final.exists():
        shutil.rmtree(old, ignore_errors=True)
        os.replace(final, old)
    os.replace(tmp, final)
    shutil.rmtree(old, ignore_errors=True)
    fsync_dir(run_dir)


class Pacer:
    """When a training loop checkpoints: at its first evaluation, then at every one while
    saving is cheap, otherwise no sooner than keeps saving under ``share`` of the wall clock.
    A large maze's checkpoint is mostly the master's table (8 * cells^2 * (K + 1) * K bytes:
    700 MB on 41 x 41 rooms with 8 codes), whose save took longer than the training between
    two evaluations. Resume is exact from any checkpoint, so an interruption loses at most
    the training of the last save's time over ``share`` (ten saves' time by default)."""

    def __init__(self, share: float = 0.1, clock: Callable[[], float] = time.perf_counter):
        self.share, self.clock = share, clock
        self.last_end: float | None = None
        self.last_cost = 0.0

    def due(self) -> bool:
        return self.last_end is None or self.clock() - self.last_end >= self.last_cost / self.share

    def save(self, write: Callable[[], None]) -> None:
        """``write()`` the checkpoint, timing it for the next :meth:`due`."""
        started = self.clock()
        write()
        self.last_end = self.clock()
        self.last_cost = self.last_end - started


def fsync_dir(path: Path) -> None:
    """Make a rename in ``path`` durable."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def latest(run_dir: Path) -> Path:
    """The newest complete checkpoint directory (an interrupted swap leaves ``.old``)."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ConfigError(f"{str(run_dir)!r} is not a run directory; pass the --out of a run")
    for name in (CHECKPOINT_DIR, f"{CHECKPOINT_DIR}.old"):
        if (run_dir / name / TREE).is_file():
            return run_dir / name
    raise ConfigError(f"no checkpoint in {str(run_dir)!r}; the run saved none yet")


def load(run_dir: Path, kind: str) -> tuple[dict, Path]:
    """The state of the newest checkpoint of a ``kind`` run, and its directory; a foreign,
    damaged or other-version file is a one-line ConfigError naming it."""
    ckpt = latest(run_dir)
    path = ckpt / TREE
    try:
        tree = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        raise ConfigError(f"{str(path)!r} is not an ihrl checkpoint (unreadable JSON)") from None
    if not isinstance(tree, dict) or "format_version" not in tree:
        raise ConfigError(f"{str(path)!r} is not an ihrl checkpoint")
    if tree["format_version"] != FORMAT_VERSION or tree.get("kind") != kind:
        raise ConfigError(
            f"{str(path)!r} is a {tree.get('kind')!r} checkpoint of format "
            f"{tree['format_version']!r}; this ihrl reads {kind!r} format {FORMAT_VERSION}"
        )
    try:
        with np.load(ckpt / ARRAYS, allow_pickle=False) as arrays:
            return decode(tree["state"], arrays), ckpt
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
        raise ConfigError(f"checkpoint {str(ckpt)!r} is damaged: {exc}") from None
