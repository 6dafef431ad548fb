"""Config dataclasses as ROS parameters: descriptors, read-only refusals, live changes."""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Iterator

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from craft_ros.errors import ConfigError
from nodes.parameters import declare_config, param


class Colour(enum.StrEnum):
    RED = "red"
    BLUE = "blue"


@dataclasses.dataclass(frozen=True)
class DemoConfig:
    seed: int = param(0, "scene seed", lo=0)
    gain: float = param(0.5, "controller gain", lo=0.0, hi=1.0, live=True)
    colour: Colour = Colour.RED  # a plain field: default description, read-only
    names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.gain == 0.25:
            raise ConfigError("gain 0.25 is unlucky")


@pytest.fixture
def make_node() -> Iterator[object]:
    made: list[tuple[Node, Context]] = []

    def make(**overrides: object) -> Node:
        context = Context()
        rclpy.init(context=context, domain_id=0)
        node = rclpy.create_node(
            f"demo{len(made)}", context=context, start_parameter_services=False,
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
        made.append((node, context))
        return node

    yield make
    for node, context in made:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_descriptors_come_from_the_fields(make_node):
    node = make_node()
    node.config = declare_config(node, DemoConfig)
    seed, gain, colour, names = node.describe_parameters(["seed", "gain", "colour", "names"])
    assert (seed.description, seed.read_only) == ("scene seed", True)
    assert seed.integer_range[0].from_value == 0
    assert (gain.read_only, gain.floating_point_range[0].to_value) == (False, 1.0)
    assert (colour.description, colour.read_only) == ("colour (Colour)", True)
    assert colour.additional_constraints == "one of: red, blue"
    assert names.read_only


def test_read_only_changes_are_refused_and_live_ones_applied(make_node):
    node = make_node()
    node.config = declare_config(node, DemoConfig)
    (result,) = node.set_parameters([Parameter("seed", value=4)])
    assert not result.successful
    assert "read-only" in result.reason
    assert "seed" in result.reason
    assert node.config.seed == 0
    (result,) = node.set_parameters([Parameter("gain", value=0.75)])
    assert result.successful, result.reason
    assert node.config.gain == 0.75
    (result,) = node.set_parameters([Parameter("gain", value=0.25)])  # __post_init__ refuses
    assert (result.successful, result.reason) == (False, "gain 0.25 is unlucky")
    (result,) = node.set_parameters([Parameter("gain", value=2.0)])  # out of the range
    assert not result.successful
    assert node.config.gain == 0.75


def test_start_up_values_outside_the_range_are_config_errors(make_node):
    with pytest.raises(ConfigError, match=r"parameter seed=-3 is out of range \[0, inf\]") as info:
        declare_config(make_node(seed=-3), DemoConfig)
    assert "\n" not in str(info.value)
    with pytest.raises(ConfigError, match="parameter colour='green' is not one of: red, blue"):
        declare_config(make_node(colour="green"), DemoConfig)
    with pytest.raises(ConfigError, match="parameter gain has the wrong type, expected float"):
        declare_config(make_node(gain="high"), DemoConfig)


NODE_CONFIGS = [
    ("nodes.sim_config", "SimNodeConfig"), ("nodes.planner_node", "PlannerConfig"),
    ("nodes.grasp_executor_node", "GraspExecutorConfig"),
    ("nodes.detector_node", "DetectorConfig"), ("nodes.approach_sampler_node", "SamplerConfig"),
    ("nodes.replay_node", "ReplayConfig"),
]


@pytest.mark.parametrize(("module", "name"), NODE_CONFIGS)
def test_every_node_parameter_is_described_and_its_default_in_range(make_node, module, name):
    import importlib

    cls = getattr(importlib.import_module(module), name)
    overrides = {"bag": "/some/bag"} if name == "ReplayConfig" else {}
    node = make_node(**overrides)
    node.config = declare_config(node, cls)
    for f in dataclasses.fields(cls):
        (d,) = node.describe_parameters([f.name])
        assert f.metadata.get("description") == d.description != "", f.name
        assert d.read_only is not f.metadata["live"], f.name


def test_a_camera_rate_out_of_range_is_a_config_error(make_node):
    from nodes.sim_config import SimNodeConfig

    with pytest.raises(ConfigError, match=r"^parameter camera_hz=-30 is out of range \[1, 1000\]$"):
        declare_config(make_node(camera_hz=-30), SimNodeConfig)


def test_a_lead_shorter_than_the_paced_message_period_is_a_config_error():
    """A motion node paces on joint states: with a lead under their period the sim would hold
    back the very message it waits for."""
    from nodes.sim_config import SimNodeConfig

    with pytest.raises(ConfigError, match=r"^motion_lead_s=0.02 is shorter than one "
                                          r"/joint_states period \(1/30 s\)"):
        SimNodeConfig(joint_state_hz=30, motion_lead_s=0.02)
    with pytest.raises(ConfigError, match=r"^policy_lead_s=0.01 .* /joint_states period "
                                          r"\(1/60 s\)"):
        SimNodeConfig(joint_state_hz=60, policy_lead_s=0.01)
    with pytest.raises(ConfigError, match=r"^detector_lead_s=0.4 .* table camera period "
                                          r"\(1/2 s\)"):
        SimNodeConfig(camera_hz=2, detector_lead_s=0.4)
    # Exactly one period (as rounded in a parameter file) is the lockstep setting.
    SimNodeConfig(joint_state_hz=30, clock_hz=30, motion_lead_s=0.0333333, policy_lead_s=0.1,
                  camera_hz=2, detector_lead_s=0.5)
    SimNodeConfig(joint_state_hz=30, motion_lead_s=0.0)  # 0: no pacing at all


def test_the_sim_nodes_defaults_are_the_schedules_rates():
    from craft_ros.sim_schedule import Rates
    from nodes.sim_config import SimNodeConfig

    assert SimNodeConfig().rates == Rates(240, 0, 120, 30)
    assert SimNodeConfig(clock_hz=60).rates.clock_hz == 60
