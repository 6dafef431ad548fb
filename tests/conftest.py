"""Shared test machinery: real graphs on private ROS domains, and a probe node to watch them."""

from __future__ import annotations

import os
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

# Discovery must stay on this machine; set before any rclpy context exists.
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from launch_py.description import LaunchDescription
from launch_py.launcher import Launcher
from msgs_py.contract import Topic
from msgs_py.messages import msg_class
from nodes.common import qos_profile


class Probe:
    """A test-side rclpy node on a graph's domain that records what it receives."""

    def __init__(self, domain_id: int, name: str = "probe") -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.received: dict[str, list[Any]] = defaultdict(list)
        self._subs: list[Any] = []

    def subscribe(self, topic: Topic, raw: bool = False) -> list[Any]:
        """Record every message of a contract topic; returns the list that fills up."""
        store = self.received[topic.name]
        self._subs.append(self.node.create_subscription(
            msg_class(topic.type), topic.name, store.append, qos_profile(topic.qos), raw=raw))
        return store

    def spin_until(self, done: Callable[[], bool], timeout: float) -> bool:
        """Spin until done() is true or timeout (wall seconds) passes."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if done():
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return done()

    def spin_for(self, seconds: float) -> None:
        """Spin for a while."""
        self.spin_until(lambda: False, seconds)

    def call(self, srv_type: Any, name: str, request: Any, timeout: float = 20.0) -> Any:
        """Call a service and wait for the response."""
        client = self.node.create_client(srv_type, name)
        if not self.spin_until(client.service_is_ready, timeout):
            raise TimeoutError(f"service {name} not available")
        future = client.call_async(request)
        if not self.spin_until(future.done, timeout):
            raise TimeoutError(f"service {name} did not answer")
        return future.result()

    def close(self) -> None:
        """Destroy the node and its context."""
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def launch(tmp_path: Path) -> Iterator[Callable[..., Launcher]]:
    """Start graphs (real processes) that are shut down after the test."""
    started: list[Launcher] = []

    def start(desc: LaunchDescription, **kwargs: Any) -> Launcher:
        kwargs.setdefault("log_dir", tmp_path / f"logs-{desc.name}-{len(started)}")
        launcher = Launcher(desc, **kwargs).start()
        started.append(launcher)
        return launcher

    yield start
    for launcher in started:
        launcher.shutdown(grace=3.0)


@pytest.fixture
def probe_factory() -> Iterator[Callable[[int], Probe]]:
    """Probe nodes on given domains, closed after the test."""
    probes: list[Probe] = []

    def make(domain_id: int) -> Probe:
        p = Probe(domain_id, name=f"probe{len(probes)}")
        probes.append(p)
        return p

    yield make
    for p in probes:
        p.close()
