"""The launcher with real processes: isolation, failure detection, restart, signals, CLI errors."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from launch_py.description import LaunchDescription, OnExit
from launch_py.graphs import sim_graph
from launch_py.launcher import ExitReason
from msgs_py import contract as c
from tests.conftest import wait_for

pytestmark = pytest.mark.graph


def quiet_sim(seed: int, on_exit: OnExit = OnExit.SHUTDOWN) -> LaunchDescription:
    desc = sim_graph().with_overrides("sim", cameras_enabled=False, seed=seed)
    return replace(desc, nodes=(replace(desc.nodes[0], on_exit=on_exit),))


def test_two_graphs_on_different_domains_do_not_cross_talk(launch, probe_factory):
    a = launch(quiet_sim(seed=1))
    b = launch(quiet_sim(seed=2))
    assert a.domain_id != b.domain_id
    pa, pb = probe_factory(a.domain_id), probe_factory(b.domain_id)
    scenes_a, scenes_b = pa.subscribe(c.SIM_SCENE), pb.subscribe(c.SIM_SCENE)
    clock_a = pa.subscribe(c.CLOCK)
    assert pa.spin_until(lambda: bool(scenes_a) and len(clock_a) > 100, timeout=60)
    assert pb.spin_until(lambda: bool(scenes_b), timeout=60)
    seen = len(clock_a)
    assert pa.spin_until(lambda: len(clock_a) > seen + 100, timeout=60)  # a while longer
    assert {json.loads(s.data)["seed"] for s in scenes_a} == {1}
    assert {json.loads(s.data)["seed"] for s in scenes_b} == {2}
    # Each graph holds one publisher of /clock: its own.
    assert pa.node.count_publishers("/clock") == 1


def test_killed_node_is_detected_and_reported(launch):
    graph = launch(quiet_sim(seed=3))
    sim = graph.processes["sim"]
    assert wait_for(lambda: any("sim ready" in line for line in sim.tail), timeout=60)
    os.kill(sim.popen.pid, signal.SIGKILL)
    assert graph.wait(timeout=20) is ExitReason.NODE_FAILED
    report = "\n".join(graph.events)
    assert f"/sim (nodes.sim_node) exited with code {-signal.SIGKILL}" in report
    assert "sim ready" in report  # its last log lines come with the report


def test_restart_policy_brings_the_node_back(launch, probe_factory):
    graph = launch(quiet_sim(seed=4, on_exit=OnExit.RESTART))
    probe = probe_factory(graph.domain_id)
    scenes = probe.subscribe(c.SIM_SCENE)
    assert probe.spin_until(lambda: bool(scenes), timeout=60)
    first_pid = graph.processes["sim"].popen.pid
    os.kill(first_pid, signal.SIGKILL)
    assert graph.wait(timeout=2) is None  # still running after the restart
    assert graph.processes["sim"].popen.pid != first_pid
    assert graph.processes["sim"].restarts == 1
    count = len(scenes)
    assert probe.spin_until(lambda: len(scenes) > count, timeout=60)  # the new sim publishes


def craft(*args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", "from craft_cli.main import main; main()", *args],
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGHUP])  # SIGHUP: terminal closed
def test_craft_launch_stops_cleanly_on_sigint(tmp_path, sig):
    proc = subprocess.Popen(
        [sys.executable, "-c", "from craft_cli.main import main; main()", "launch", "sim",
         "--log-dir", str(tmp_path)], stderr=subprocess.PIPE, text=True)
    log = tmp_path / "sim.log"
    assert wait_for(lambda: log.exists() and "sim ready" in log.read_text(), timeout=60)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert "started on ROS_DOMAIN_ID=" in err


@pytest.mark.parametrize(("params", "message"), [
    ("sim: [unclosed\n", "invalid YAML"),
    ("sim:\n  ros__parameters:\n    objects: [unicorn]\n", "unknown object 'unicorn'"),
    ("sim:\n  ros__parameters:\n    camera_hz: -30\n", "camera_hz=-30 is out of range [1, 1000]"),
    ("sim:\n  ros__parameters:\n    split: sideways\n", "split='sideways' is not one of"),
])
def test_bad_parameters_give_one_line_error_and_exit_2(tmp_path: Path, params, message):
    path = tmp_path / "bad.yaml"
    path.write_text(params)
    result = craft("launch", "sim", "--params", str(path), "--log-dir", str(tmp_path / "logs"))
    assert result.returncode == 2, result.stderr
    error_lines = [ln for ln in result.stderr.splitlines() if "error" in ln]
    assert any(message in ln for ln in error_lines), result.stderr


def test_unreadable_params_file_is_named(tmp_path):
    result = craft("launch", "sim", "--params", str(tmp_path / "missing.yaml"))
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0
    assert "cannot read parameter file" in result.stderr
