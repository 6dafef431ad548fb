"""The one codec of the JSON messages on the contract's std_msgs/String topics.

Every request, status and report is a frozen dataclass deriving from `Message`; its fields
are its schema. `from_json` checks every value against the field's type (str, bool, int,
finite float, Enum, fixed or variable tuples, optional values, nested dataclasses such as
Pose, JSON objects) and refuses missing required fields and unknown ones, so a malformed or
stale message raises CodecError naming the field instead of failing later inside a node.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import json
import math
import types
import typing
from typing import Any, TypeVar, get_args, get_origin

import numpy as np

from craft_ros.errors import CraftError
from craft_ros.geometry import Pose

M = TypeVar("M", bound="Message")


class CodecError(CraftError, ValueError):
    """A message does not match its schema."""


class Message:
    """Base of every JSON message: `to_json()` and the checked `from_json(text)`."""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (enums as values, tuples as lists, dataclasses as objects)."""
        out = _plain(self)
        assert isinstance(out, dict)
        return out

    def to_json(self) -> str:
        """Compact, key-sorted JSON."""
        return json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"),
                          allow_nan=False)

    @classmethod
    def from_dict(cls: type[M], data: Any) -> M:
        """Checked inverse of to_dict; CodecError naming the bad field."""
        return typing.cast(M, _check(cls, data, cls.__name__))

    @classmethod
    def from_json(cls: type[M], text: str | bytes) -> M:
        """Parse and check; CodecError naming the problem."""
        try:
            data = json.loads(text)
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise CodecError(f"{cls.__name__}: not JSON ({e})") from None
        except RecursionError:
            raise CodecError(f"{cls.__name__}: JSON nested too deeply") from None
        return cls.from_dict(data)


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, np.generic):
        return value.item()
    return value


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _check(hint: Any, value: Any, where: str) -> Any:
    """value (parsed JSON) as the type hint describes, or CodecError."""
    origin = get_origin(hint)
    if origin is typing.Union or origin is types.UnionType:
        args = get_args(hint)
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        if len(inner) == 1:
            return _check(inner[0], value, where)
        raise TypeError(f"{where}: unions other than X | None are not supported")
    if hint is Any:
        return value
    if origin is tuple:
        args = get_args(hint)
        if not isinstance(value, list):
            raise CodecError(f"{where}: expected a list, got {_kind(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_check(args[0], v, f"{where}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise CodecError(f"{where}: expected {len(args)} values, got {len(value)}")
        pairs = enumerate(zip(args, value, strict=True))
        return tuple(_check(a, v, f"{where}[{i}]") for i, (a, v) in pairs)
    if origin is dict:
        if not isinstance(value, dict):
            raise CodecError(f"{where}: expected an object, got {_kind(value)}")
        return dict(value)
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        return _dataclass(hint, value, where)
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        try:
            return hint(value)
        except ValueError:
            allowed = ", ".join(repr(m.value) for m in hint)
            raise CodecError(f"{where}: {value!r} is not one of {allowed}") from None
    if hint is bool:
        if not isinstance(value, bool):
            raise CodecError(f"{where}: expected true/false, got {_kind(value)}")
        return value
    if hint is int:
        if not isinstance(value, int) or isinstance(value, bool):
            raise CodecError(f"{where}: expected an integer, got {_kind(value)}")
        return value
    if hint is float:
        if not isinstance(value, int | float) or isinstance(value, bool):
            raise CodecError(f"{where}: expected a number, got {_kind(value)}")
        if not math.isfinite(value):
            raise CodecError(f"{where}: {value} is not finite")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise CodecError(f"{where}: expected a string, got {_kind(value)}")
        return value
    raise TypeError(f"{where}: the codec cannot check type {hint!r}")


def _dataclass(cls: type, value: Any, where: str) -> Any:
    if not isinstance(value, dict):
        raise CodecError(f"{where}: expected a JSON object, got {_kind(value)}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(value) - set(fields))
    if unknown:
        raise CodecError(f"{where}: unknown field(s) {', '.join(map(repr, unknown))}")
    hints = _hints(cls)
    kwargs: dict[str, Any] = {}
    for name, f in fields.items():
        if name in value:
            kwargs[name] = _check(hints[name], value[name], f"{where}.{name}")
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise CodecError(f"{where}: lacks required field {name!r}")
    if cls is Pose and sum(v * v for v in kwargs.get("orientation", (0, 0, 0, 1))) < 1e-6:
        raise CodecError(f"{where}.orientation: not a rotation (zero quaternion)")
    try:
        return cls(**kwargs)
    except (ValueError, TypeError) as e:  # the class's own __post_init__ checks
        raise CodecError(f"{where}: {e}") from None


def _kind(value: Any) -> str:
    return {dict: "an object", list: "a list", str: "a string", bool: "true/false",
            int: "an integer", float: "a number", type(None): "null"}.get(type(value),
                                                                         type(value).__name__)
