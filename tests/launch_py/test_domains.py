"""Domain leases are exclusive while held."""

from __future__ import annotations

import pytest

from launch_py.domains import graph_environment, lease_domain, ros_environment
from launch_py.errors import LaunchError


def test_leases_are_exclusive_and_released():
    with lease_domain() as a, lease_domain() as b:
        assert a.domain_id != b.domain_id
        with pytest.raises(LaunchError, match=f"domain id {a.domain_id} is in use"):
            lease_domain(a.domain_id)
    again = lease_domain(a.domain_id)
    assert again.domain_id == a.domain_id
    again.release()


def test_environment_is_local_and_on_the_domain():
    env = graph_environment(17, base={})
    assert env["ROS_DOMAIN_ID"] == "17"
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"


def test_out_of_range_domain():
    with pytest.raises(LaunchError, match="out of range"):
        lease_domain(500)


def test_ros_environment_keeps_discovery_local_unless_chosen():
    assert ros_environment(5, {"ROS_DOMAIN_ID": "9"}) == {
        "ROS_DOMAIN_ID": "5", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    assert ros_environment(None, {"ROS_DOMAIN_ID": "9"}) == {
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}  # the environment's domain stays
    assert ros_environment(None, {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}) == {
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    with pytest.raises(LaunchError, match="domain id 233 out of range"):
        ros_environment(233, {})
