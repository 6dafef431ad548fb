"""Node parameters from frozen config dataclasses: one ROS parameter per field, with its
descriptor (description, range, allowed values, read-only unless live)."""

from __future__ import annotations

import dataclasses
import enum
import math
import typing
from typing import Any, TypeVar

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from craft_ros.errors import ConfigError

C = TypeVar("C")
_ARRAY_TYPES = {
    str: Parameter.Type.STRING_ARRAY,
    int: Parameter.Type.INTEGER_ARRAY,
    float: Parameter.Type.DOUBLE_ARRAY,
}
_INT_MAX = 2**63 - 1


def param(default: Any = dataclasses.MISSING, description: str = "", *,
          lo: float | None = None, hi: float | None = None, live: bool = False,
          default_factory: Any = dataclasses.MISSING) -> Any:
    """A config dataclass field carrying its ROS parameter descriptor.

    lo/hi give the descriptor's range (ints and floats); live=True marks a parameter the node
    applies while running (`ros2 param set`), every other one is read-only. Plain fields work
    too: their description is their name and type, and they are read-only.
    """
    meta = {"description": description, "lo": lo, "hi": hi, "live": live}
    if default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def parameter_descriptor(f: dataclasses.Field[Any], hint: Any) -> ParameterDescriptor:
    """The descriptor of one config field: description, range, allowed values, read-only."""
    meta = f.metadata
    name = getattr(hint, "__name__", str(hint)).replace("typing.", "")
    d = ParameterDescriptor(description=meta.get("description") or f"{f.name} ({name})",
                            read_only=not meta.get("live", False))
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        d.additional_constraints = "one of: " + ", ".join(str(m.value) for m in hint)
    lo, hi = meta.get("lo"), meta.get("hi")
    if (lo is not None or hi is not None) and hint is int:
        d.integer_range = [IntegerRange(from_value=int(-_INT_MAX if lo is None else lo),
                                        to_value=int(_INT_MAX if hi is None else hi), step=0)]
    elif lo is not None or hi is not None:
        d.floating_point_range = [FloatingPointRange(
            from_value=float(-math.inf if lo is None else lo),
            to_value=float(math.inf if hi is None else hi), step=0.0)]
    return d


def _typed(name: str, hint: Any, value: Any, default: Any) -> Any:
    """A parameter's value as the dataclass field's type; ConfigError if it is not one."""
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        try:
            return hint(value)
        except ValueError:
            allowed = ", ".join(str(m.value) for m in hint)
            raise ConfigError(f"parameter {name}={value!r} is not one of: {allowed}") from None
    if typing.get_origin(hint) is tuple:
        item = typing.get_args(hint)[0]
        value = default if value is None else value
        return tuple(item(v) for v in (value or ()))
    if hint is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, hint):
        raise ConfigError(f"parameter {name}={value!r} has type {type(value).__name__}, "
                          f"expected {hint.__name__}")
    return value


def declare_config(node: Node, cls: type[C], attr: str = "config") -> C:
    """Declare one parameter per field of a frozen dataclass and build it from their values.

    Enum fields are declared as their string value, tuple fields as arrays; each parameter
    gets its descriptor from the field (see param()). The dataclass validates itself (its
    __post_init__ raises ConfigError). Afterwards, changes to read-only parameters are refused;
    a change to a live one is validated the same way and then replaces node.<attr>.
    """
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    defaults: dict[str, Any] = {}
    values: dict[str, Any] = {}
    for f in fields.values():
        hint = hints[f.name]
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            raise TypeError(f"{cls.__name__}.{f.name} needs a default to be a parameter")
        defaults[f.name] = default
        descriptor = parameter_descriptor(f, hint)
        if isinstance(hint, type) and issubclass(hint, enum.Enum):
            initial: Any = default.value
        elif typing.get_origin(hint) is tuple:
            # An empty list cannot carry its type, so declare by type and default afterwards.
            initial = list(default) or _ARRAY_TYPES[typing.get_args(hint)[0]]
        else:
            initial = default
        try:
            value = node.declare_parameter(f.name, initial, descriptor).value
        except InvalidParameterValueException:
            # Out of the descriptor's range; declared without it, the value can be named.
            bad = node.declare_parameter(f.name, initial, ParameterDescriptor()).value
            lo, hi = f.metadata.get("lo"), f.metadata.get("hi")
            raise ConfigError(f"parameter {f.name}={bad!r} is out of range "
                              f"[{'-inf' if lo is None else lo}, "
                              f"{'inf' if hi is None else hi}]") from None
        except InvalidParameterTypeException:
            raise ConfigError(f"parameter {f.name} has the wrong type, expected "
                              f"{getattr(hint, '__name__', hint)}") from None
        values[f.name] = _typed(f.name, hint, value, default)
    config = cls(**values)

    def changes(params: list[Parameter]) -> dict[str, Any]:
        return {p.name: _typed(p.name, hints[p.name], p.value, defaults[p.name])
                for p in params if p.name in fields}

    def check(params: list[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name in fields and not fields[p.name].metadata.get("live", False):
                return SetParametersResult(
                    successful=False, reason=f"{p.name} is read-only: it is applied at start-up "
                    "(restart the node with the new value)")
        try:
            dataclasses.replace(getattr(node, attr, config), **changes(params))  # type: ignore[type-var]
        except ConfigError as e:
            return SetParametersResult(successful=False, reason=str(e))
        return SetParametersResult(successful=True)

    def apply(params: list[Parameter]) -> None:
        new = changes(params)
        if new:
            setattr(node, attr, dataclasses.replace(getattr(node, attr, config), **new))  # type: ignore[type-var]

    node.add_on_set_parameters_callback(check)
    node.add_post_set_parameters_callback(apply)
    return config
