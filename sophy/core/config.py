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


_KINDS = {float: "a number", int: "an integer", bool: "true or false", str: "a string", list: "a list", dict: "a mapping"}


def _checked(hint: Any, value: Any, name: str) -> Any:
    """``value`` if it fits the field's type hint (ints pass for floats); else a one-line
    SophyInputError naming the key. Hints other than plain scalars, lists and mappings pass."""
    args = typing.get_args(hint) if typing.get_origin(hint) in (typing.Union, types.UnionType) else (hint,)
    if value is None:
        if type(None) in args:
            return value
        raise SophyInputError(f"{name}: may not be null")
    kinds = [typing.get_origin(a) or a for a in args if a is not type(None)]
    if not all(k in _KINDS for k in kinds):
        return value
    for k in kinds:
        if k is float and isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        if k is int and isinstance(value, int) and not isinstance(value, bool):
            return value
        if k in (bool, str, dict) and isinstance(value, k):
            return value
        if k is list and isinstance(value, (list, tuple)):
            return list(value)
    want = " or ".join(_KINDS[k] for k in kinds)
    raise SophyInputError(f"{name}: expected {want}, got {value!r}")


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
        if sub is not None and isinstance(value, dict):
            kwargs[key] = from_mapping(sub, value, f"{where}.{key}")
        else:
            kwargs[key] = _checked(hints.get(key), value, f"{where}.{key}")
    try:
        return cls(**kwargs)
    except SophyInputError:
        raise
    except (TypeError, ValueError) as exc:
        raise SophyInputError(f"{where}: {exc}") from None
