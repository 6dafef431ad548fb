"""ROS 2 parameter files (`node_name: ros__parameters: {...}`), read and merged per node."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from launch_py.description import NodeSpec
from launch_py.errors import LaunchError


def load_parameter_file(path: Path) -> dict[str, dict[str, Any]]:
    """Node key -> parameters of a ROS 2 YAML parameter file; LaunchError naming the problem."""
    try:
        text = Path(path).read_text()
    except OSError as e:
        raise LaunchError(f"cannot read parameter file {path}: {e.strerror}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark is not None else ""
        raise LaunchError(f"parameter file {path}{where}: invalid YAML") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise LaunchError(f"parameter file {path}: top level must map node names to parameters")
    out: dict[str, dict[str, Any]] = {}
    for key, body in data.items():
        if not isinstance(body, dict) or set(body) != {"ros__parameters"}:
            raise LaunchError(
                f"parameter file {path}: entry {key!r} must hold only ros__parameters")
        params = body["ros__parameters"]
        if not isinstance(params, dict):
            raise LaunchError(f"parameter file {path}: {key}.ros__parameters must be a mapping")
        out[str(key)] = params
    return out


def _matches(key: str, spec: NodeSpec) -> bool:
    key = key if key.startswith("/") else "/" + key
    return key in ("/**", spec.fqn, f"/{spec.name}") or (
        key.startswith("/**/") and key[4:] == spec.name)


def _flatten(prefix: str, params: Mapping[str, Any], out: dict[str, Any]) -> None:
    for k, v in params.items():
        name = f"{prefix}{k}"
        if isinstance(v, Mapping):
            _flatten(name + ".", v, out)
        else:
            out[name] = v


def _apply_files(spec: NodeSpec, paths: tuple[Path, ...], merged: dict[str, Any]) -> None:
    for path in paths:
        entries = load_parameter_file(path)
        for key in sorted(entries, key=lambda k: 0 if "*" in k else 1):
            if _matches(key, spec):
                _flatten("", entries[key], merged)


def resolve_parameters(spec: NodeSpec) -> dict[str, Any]:
    """Flat parameters of one node, later sources winning: the graph's files (each wildcards
    first), the graph's code parameters, then the user's files (as in ROS 2 launch)."""
    merged: dict[str, Any] = {"use_sim_time": spec.use_sim_time}
    _apply_files(spec, spec.parameter_files, merged)
    _flatten("", spec.parameters, merged)
    _apply_files(spec, spec.user_files, merged)
    return merged


def write_parameter_file(spec: NodeSpec, params: Mapping[str, Any], path: Path) -> Path:
    """Write the resolved parameters of one node as a ROS 2 parameter file.

    Empty lists are left out: rcl's parser cannot type them, and the node's declared default
    (an empty tuple) applies instead.
    """
    body = {k: v for k, v in params.items() if v != []}
    path.write_text(yaml.safe_dump({spec.fqn: {"ros__parameters": body}}, sort_keys=True))
    return path
