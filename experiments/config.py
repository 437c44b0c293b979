"""One typed dataclass per experiment: read from a TOML file, overridden from the command line."""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import tomllib
import types
import typing
from argparse import SUPPRESS
from pathlib import Path
from typing import Any, TypeVar

C = TypeVar("C")


class ConfigError(ValueError):
    """A bad config file or value; one line naming the key and the fix."""


def parse_cell(text: str) -> list[int]:
    """``"R,C"`` -> ``[R, C]``."""
    try:
        r, c = (int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a cell; write it as ROW,COL") from None
    return [r, c]


def parse_point(text: str) -> list[float]:
    """``"X,Y"`` (or ``"R,C"``) -> ``[X, Y]`` as floats."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 2:
        raise argparse.ArgumentTypeError(f"{text!r} is not a point; write it as X,Y (or ROW,COL)")
    return values


def field_help(f: dataclasses.Field, default: Any) -> str:
    """The field's description, its range and its default, for ``--help``."""
    rule = range_rule(f.metadata)
    return f"{f.metadata.get('help', '')}{f'; {rule}' if rule else ''} (default: {default})"


def literal_choices(kind) -> tuple | None:
    """The allowed values of a ``Literal[...]`` type (or a list of one), else None."""
    if typing.get_origin(kind) is list:
        (kind,) = typing.get_args(kind)
    return typing.get_args(kind) if typing.get_origin(kind) is typing.Literal else None


def add_config_args(
    parser: argparse.ArgumentParser, cls, skip: tuple[str, ...] = (), from_file: bool = True
) -> None:
    """One ``--flag`` per dataclass field, described, with its choices and default; absent
    flags leave no attribute, so only given flags override a config file (``from_file``:
    the command reads ``cls`` from its ``--config``; else the flags are all there is)."""
    title = f"{cls.__name__} (override a --config file)" if from_file else cls.__name__
    group = parser.add_argument_group(title)
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if f.name in skip:
            continue
        flag = "--" + f.name.replace("_", "-")
        kind = hints[f.name]
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        common = {"default": SUPPRESS, "help": field_help(f, default)}
        choices = literal_choices(kind)
        if kind is bool:
            group.add_argument(flag, action=argparse.BooleanOptionalAction, **common)
        elif typing.get_origin(kind) is list:
            (item,) = typing.get_args(kind)
            if typing.get_origin(item) is list:  # list of cells / points
                (number,) = typing.get_args(item)
                parse, meta = (parse_cell, "R,C") if number is int else (parse_point, "X,Y")
                group.add_argument(flag, nargs="+", type=parse, metavar=meta, **common)
            elif choices:
                group.add_argument(flag, nargs="+", choices=choices, **common)
            else:
                meta = item.__name__.upper()
                group.add_argument(flag, nargs="+", type=item, metavar=meta, **common)
        elif choices:
            group.add_argument(flag, choices=choices, **common)
        else:
            base = _optional_base(kind)
            group.add_argument(flag, type=base, metavar=base.__name__.upper(), **common)


def _optional_base(kind):
    if typing.get_origin(kind) in (typing.Union, types.UnionType):
        return next(a for a in typing.get_args(kind) if a is not type(None))
    return kind


def check_memory(need_bytes: float, what: str, fix: str) -> None:
    """Refuse, before anything is allocated, ``what`` needing more than the memory limit
    (``IHRL_MEMORY_LIMIT_GB``, default 8), naming the estimate, the limit and the fix."""
    limit = float(os.environ.get("IHRL_MEMORY_LIMIT_GB", "8")) * 2**30
    if need_bytes > limit:
        raise ConfigError(
            f"{what} needs about {need_bytes / 2**30:.3g} GiB, over the {limit / 2**30:.3g} GiB "
            f"limit; {fix} (or raise IHRL_MEMORY_LIMIT_GB)"
        )


def build_config(
    cls: type[C],
    path: str | Path | None,
    args: argparse.Namespace | None,
    fixed: dict[str, Any] | None = None,
) -> C:
    """File values, then command-line values, checked against the dataclass's fields.

    ``fixed`` values come from the command itself (``ihrl train point-maze`` fixes the world);
    a file that says otherwise is an error.
    """
    values: dict[str, Any] = {}
    names = {f.name for f in dataclasses.fields(cls)}
    if path is not None:
        values.update(read_toml(path, names))
    for key, value in (fixed or {}).items():
        if values.get(key, value) != value:
            raise ConfigError(f"config {str(path)!r} sets {key} = {values[key]!r}, not {value!r}")
        values[key] = value
    if args is not None:
        given = {k: v for k, v in vars(args).items() if k in names and v is not None}
        values = {**values_of_base(values, given), **given}
    return from_dict(cls, values)


def values_of_base(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``base``'s values that ``over`` (a file based on it, or the command line) inherits: a
    base's training goals are cells of its own maze, so another ``maze`` without goals of its
    own takes its G cells, not the base's goals (``--maze FILE`` on the U-maze default config
    used to train on the U maze's cells, or stop on one that is FILE's start)."""
    if "maze" in over and over["maze"] != base.get("maze") and "train_goals" not in over:
        return {k: v for k, v in base.items() if k != "train_goals"}
    return base


CONFIG_DIR = Path(__file__).with_name("configs")


def load_toml(path: str | Path) -> dict[str, Any]:
    """A config file's values over those of its ``base``: a shipped config name or a TOML
    file (relative to this one), itself possibly based on another. A variant then says only
    what it changes (``base = "point_maze_plus_4goals"`` and ``worker_goal = false``)."""
    chain: list[Path] = []
    files: list[dict[str, Any]] = []  # this file first, then its base, ...
    path = Path(path)
    while True:
        if path.resolve() in chain:
            names = " -> ".join(str(p) for p in [*chain, path.resolve()])
            raise ConfigError(f"config bases form a cycle ({names}); remove one base")
        chain.append(path.resolve())
        try:
            data = tomllib.loads(path.read_text())
        except OSError as exc:
            raise ConfigError(f"cannot read config {str(path)!r}: {exc.strerror}") from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"config {str(path)!r} is not valid TOML: {exc}") from None
        files.append(data)
        base = data.get("base")
        if base is None:
            break
        if not isinstance(base, str):
            raise ConfigError(f"config {str(path)!r}: base must be a config name or file")
        path = base_path(base, path)
    values: dict[str, Any] = {}
    for data in reversed(files):  # each file over what its base resolved to
        values = {**values_of_base(values, data), **data}
    values.pop("base", None)
    return values


def shipped_names() -> str:
    return ", ".join(sorted(p.stem for p in CONFIG_DIR.glob("*.toml")))


def config_path(name: str | None) -> Path | None:
    """A shipped config name (``open_4goals``) or a TOML file path."""
    if name is None:
        return None
    shipped = CONFIG_DIR / f"{name}.toml"
    if shipped.is_file():
        return shipped
    if Path(name).is_file():
        return Path(name)
    raise ConfigError(
        f"unknown config {name!r}: not a shipped config ({shipped_names()}) nor a file"
    )


def base_path(base: str, including: Path) -> Path:
    """``base`` of the config file ``including``: a ``.toml`` file relative to it, else a
    shipped config name."""
    if base.endswith(".toml"):
        return including.parent / base
    shipped = CONFIG_DIR / f"{base}.toml"
    if not shipped.is_file():
        raise ConfigError(
            f"config {str(including)!r}: base {base!r} is not a shipped config "
            f"({shipped_names()}) nor a .toml file"
        )
    return shipped


def read_toml(path: str | Path, names: set[str]) -> dict[str, Any]:
    data = load_toml(path)
    unknown = sorted(set(data) - names)
    if unknown:
        known = ", ".join(sorted(names))
        raise ConfigError(
            f"unknown config key {unknown[0]!r} in {str(path)!r}; known keys: {known}"
        )
    return data


def from_dict(cls: type[C], values: dict[str, Any]) -> C:
    """The dataclass from ``values``, every value checked against its field first: the type
    strictly (no float for an int, no string for a bool), finiteness, the declared range, the
    choices of a ``Literal``; then the class's own cross-field ``validate()``."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise ConfigError(
            f"unknown config key {unknown[0]!r}; known keys: {', '.join(sorted(fields))}"
        )
    hints = typing.get_type_hints(cls)
    checked = {
        key: check_value(key, value, hints[key], fields[key]) for key, value in values.items()
    }
    config = cls(**checked)
    validate = getattr(config, "validate", None)
    if validate is not None:
        validate()
    return config


def check_value(key: str, value: Any, kind, f: dataclasses.Field) -> Any:
    """``value`` as the field's type, or a one-line ConfigError naming the key and the rule."""
    choices = literal_choices(kind)
    if typing.get_origin(kind) is list:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"config key {key!r} must be a list, got {value!r}")
        (item,) = typing.get_args(kind)
        return [check_value(key, v, item, f) for v in value]
    if choices is not None:
        if value not in choices:
            allowed = ", ".join(map(str, choices))
            raise ConfigError(f"config key {key!r}: {value!r} unknown; choose one of {allowed}")
        return value
    base = _optional_base(kind)
    if base is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"config key {key!r} must be true or false, got {value!r}")
        return value
    if base in (int, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"config key {key!r} must be {base.__name__}, got {value!r}")
        if base is int and not isinstance(value, int):
            raise ConfigError(f"config key {key!r} must be an integer, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"config key {key!r} must be a finite number, got {value!r}")
        check_range(key, value, f.metadata)
        return float(value) if base is float else value
    if base is str and not isinstance(value, str):
        raise ConfigError(f"config key {key!r} must be a string, got {value!r}")
    return value


def check_range(key: str, value: float, meta) -> None:
    low, high = meta.get("low"), meta.get("high")
    too_low = low is not None and (value <= low if meta.get("low_open") else value < low)
    if too_low or (high is not None and value > high):
        rule = range_rule(meta)
        raise ConfigError(f"{key} must be {rule}, got {value!r} (config key {key!r})")


def range_rule(meta) -> str:
    """The declared range in words: '>= 1 and <= 256'."""
    low, high = meta.get("low"), meta.get("high")
    parts = []
    if low is not None:
        parts.append(f"{'>' if meta.get('low_open') else '>='} {low}")
    if high is not None:
        parts.append(f"<= {high}")
    return " and ".join(parts)
