"""One typed dataclass per experiment: read from a TOML file, overridden from the command line."""

from __future__ import annotations

import argparse
import dataclasses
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


def add_config_args(parser: argparse.ArgumentParser, cls, skip: tuple[str, ...] = ()) -> None:
    """One ``--flag`` per dataclass field; absent flags leave no attribute, so only given
    flags override (and --help shows the dataclass default, not None)."""
    group = parser.add_argument_group(f"{cls.__name__} (override a --config file)")
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if f.name in skip:
            continue
        flag = "--" + f.name.replace("_", "-")
        kind = hints[f.name]
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        help_text = (f.metadata.get("help", "") + f" (default: {default})").strip()
        if kind is bool:
            group.add_argument(
                flag, action=argparse.BooleanOptionalAction, default=SUPPRESS, help=help_text
            )
        elif typing.get_origin(kind) is list:
            (item,) = typing.get_args(kind)
            if typing.get_origin(item) is list:  # list of cells / points
                (number,) = typing.get_args(item)
                parse, meta = (parse_cell, "R,C") if number is int else (parse_point, "X,Y")
                group.add_argument(
                    flag, nargs="+", type=parse, metavar=meta, default=SUPPRESS, help=help_text
                )
            else:
                group.add_argument(flag, nargs="+", type=item, default=SUPPRESS, help=help_text)
        else:
            base = _optional_base(kind)
            group.add_argument(
                flag, type=base, metavar=base.__name__.upper(), default=SUPPRESS, help=help_text
            )


def _optional_base(kind):
    if typing.get_origin(kind) in (typing.Union, types.UnionType):
        return next(a for a in typing.get_args(kind) if a is not type(None))
    return kind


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
        values.update({k: v for k, v in vars(args).items() if k in names and v is not None})
    return from_dict(cls, values)


def read_toml(path: str | Path, names: set[str]) -> dict[str, Any]:
    try:
        data = tomllib.loads(Path(path).read_text())
    except OSError as exc:
        raise ConfigError(f"cannot read config {str(path)!r}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config {str(path)!r} is not valid TOML: {exc}") from None
    unknown = sorted(set(data) - names)
    if unknown:
        known = ", ".join(sorted(names))
        raise ConfigError(
            f"unknown config key {unknown[0]!r} in {str(path)!r}; known keys: {known}"
        )
    return data


def from_dict(cls: type[C], values: dict[str, Any]) -> C:
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - names)
    if unknown:
        raise ConfigError(
            f"unknown config key {unknown[0]!r}; known keys: {', '.join(sorted(names))}"
        )
    hints = typing.get_type_hints(cls)
    for key, value in values.items():
        base = _optional_base(hints[key])
        if base in (int, float) and (isinstance(value, bool) or not isinstance(value, int | float)):
            raise ConfigError(f"config key {key!r} must be {base.__name__}, got {value!r}")
        if base is float:
            values[key] = float(value)
    config = cls(**values)
    validate = getattr(config, "validate", None)
    if validate is not None:
        validate()
    return config
