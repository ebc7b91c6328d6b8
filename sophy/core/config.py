"""Config mappings to dataclasses, with every unknown key an input error (so a typo fails)."""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import Any, TypeVar

from sophy.core.errors import SophyInputError

T = TypeVar("T")


def _dataclass_type(tp: Any) -> type | None:
    if dataclasses.is_dataclass(tp):
        return tp
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        for arg in typing.get_args(tp):
            if dataclasses.is_dataclass(arg):
                return arg
    return None


def from_mapping(cls: type[T], values: Any, where: str) -> T:
    """Build dataclass ``cls`` from a mapping; nested dataclass fields are built recursively.

    Raises :class:`SophyInputError` naming ``where.key`` for an unknown key or a bad value.
    """
    if isinstance(values, cls):
        return values
    if values is None:
        values = {}
    if not isinstance(values, dict):
        raise SophyInputError(f"{where}: expected a mapping, got {type(values).__name__}")
    hints = typing.get_type_hints(cls)
    known = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise SophyInputError(f"{where}: unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
    kwargs = {}
    for key, value in values.items():
        sub = _dataclass_type(hints.get(key))
        kwargs[key] = from_mapping(sub, value, f"{where}.{key}") if sub is not None and isinstance(value, dict) else value
    try:
        return cls(**kwargs)
    except SophyInputError:
        raise
    except (TypeError, ValueError) as exc:
        raise SophyInputError(f"{where}: {exc}") from None
