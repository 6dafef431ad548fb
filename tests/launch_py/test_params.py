"""Parameter files: the ROS 2 format, wildcards, overrides, and clear errors."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from launch_py.description import LaunchDescription, NodeSpec
from launch_py.errors import LaunchError
from launch_py.graphs import get_graph
from launch_py.launcher import node_command
from launch_py.params import load_parameter_file, resolve_parameters, write_parameter_file


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "p.yaml"
    path.write_text(text)
    return path


def test_files_merge_in_order_wildcard_first_then_overrides(tmp_path):
    a = write(tmp_path, "/**:\n  ros__parameters:\n    seed: 1\n    x: 9\n"
                        "sim:\n  ros__parameters:\n    seed: 2\n    nested: {a: 1}\n")
    spec = NodeSpec("nodes.sim_node", "sim", parameter_files=(a,), parameters={"x": 3},
                    use_sim_time=False)
    assert resolve_parameters(spec) == {"use_sim_time": False, "seed": 2, "x": 3, "nested.a": 1}


def test_namespaced_node_matches_its_fqn_only(tmp_path):
    a = write(tmp_path, "/r1/sim:\n  ros__parameters:\n    seed: 4\n"
                        "/r2/sim:\n  ros__parameters:\n    seed: 5\n")
    spec = NodeSpec("nodes.sim_node", "sim", namespace="r1", parameter_files=(a,))
    assert resolve_parameters(spec)["seed"] == 4
    assert spec.fqn == "/r1/sim"


def test_users_file_wins_over_what_the_graph_sets_in_code(tmp_path):
    path = write(tmp_path, "recorder:\n  ros__parameters:\n    out_dir: /some/dir\n"
                           "sim:\n  ros__parameters:\n    seed: 7\n")
    desc = get_graph("record").with_overrides("sim", seed=3).with_parameter_file(path)
    assert resolve_parameters(desc.node("recorder"))["out_dir"] == "/some/dir"
    assert resolve_parameters(desc.node("sim"))["seed"] == 7
    # Without the user's file, the graph's code wins over the graph's own file (seed: 0).
    assert resolve_parameters(get_graph("sim").with_overrides("sim", seed=3).node("sim"))[
        "seed"] == 3


@pytest.mark.parametrize(("text", "message"), [
    ("sim: [unclosed\n", r"line \d+: invalid YAML"),
    ("- 1\n- 2\n", "top level must map"),
    ("sim:\n  seed: 1\n", "must hold only ros__parameters"),
    ("sim:\n  ros__parameters: 3\n", "must be a mapping"),
])
def test_bad_files_raise_one_line_errors(tmp_path, text, message):
    path = write(tmp_path, text)
    with pytest.raises(LaunchError, match=message) as info:
        load_parameter_file(path)
    assert "\n" not in str(info.value)


def test_missing_file_is_named(tmp_path):
    with pytest.raises(LaunchError, match=r"cannot read parameter file .*nope\.yaml"):
        load_parameter_file(tmp_path / "nope.yaml")


def test_written_file_is_ros_format_and_drops_empty_lists(tmp_path):
    spec = NodeSpec("nodes.sim_node", "sim", namespace="r1")
    path = write_parameter_file(spec, {"seed": 3, "objects": []}, tmp_path / "out.yaml")
    assert yaml.safe_load(path.read_text()) == {"/r1/sim": {"ros__parameters": {"seed": 3}}}


def test_node_command_line(tmp_path):
    spec = NodeSpec("nodes.sim_node", "sim", namespace="r1", remappings=(("/a", "/b"),))
    cmd = node_command(spec, tmp_path / "p.yaml")
    assert cmd[1:3] == ["-m", "nodes.sim_node"]
    assert cmd[3:] == ["--ros-args", "-r", "__node:=sim", "-r", "__ns:=/r1",
                       "--params-file", str(tmp_path / "p.yaml"), "-r", "/a:=/b"]


def test_description_validation():
    with pytest.raises(LaunchError, match="invalid node name"):
        NodeSpec("m", "bad name")
    spec = NodeSpec("m", "a")
    with pytest.raises(LaunchError, match="duplicate nodes"):
        LaunchDescription("g", (spec, spec))
    with pytest.raises(LaunchError, match="unknown graph 'nope'"):
        get_graph("nope")


def test_shipped_sim_params_resolve():
    spec = get_graph("sim").node("sim")
    params = resolve_parameters(spec)
    assert params["physics_hz"] == 240
    assert params["camera_hz"] == 30
