"""`--view [PORT]` on craft launch and craft collect: a port in use, or --view with --ray, is
one line and a non-zero exit before any graph starts."""

from __future__ import annotations

import socket
from collections.abc import Iterator

import pytest

from craft_ros.types import EpisodeKind
from craft_ros.view import DEFAULT_PORT
from runs.collection import BagState, CollectConfig, worker_graph
from runs.pool import Shard
from tests.conftest import craft_inprocess


@pytest.fixture
def busy_port() -> Iterator[int]:
    """A port on 127.0.0.1 that something listens on."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        yield int(s.getsockname()[1])


def test_launch_view_on_a_busy_port_is_one_line(capsys, busy_port, tmp_path):
    code, out, err = craft_inprocess(capsys, "launch", "sim", "--view", busy_port,
                                     "--log-dir", tmp_path)
    assert code != 0
    assert err.strip().splitlines() == [
        f"craft launch: error: --view: port {busy_port} on 127.0.0.1 is in use (Address "
        "already in use); pick another with --view PORT"]
    assert not out
    assert not list(tmp_path.iterdir())  # nothing started


def test_collect_view_checks_every_worker_port(capsys, busy_port, tmp_path):
    code, _out, err = craft_inprocess(capsys, "collect", "--mode", "srp", "--episodes", 2,
                                     "--workers", 2, "--out", tmp_path / "bags",
                                     "--view", busy_port - 1)
    assert code != 0
    assert len(err.strip().splitlines()) == 1
    assert f"port {busy_port} " in err
    assert not (tmp_path / "bags").exists()


def test_collect_view_is_for_local_graphs(capsys, tmp_path):
    code, _, err = craft_inprocess(capsys, "collect", "--mode", "srp", "--episodes", 1,
                                   "--out", tmp_path / "bags", "--view", "--ray")
    assert code != 0
    assert err.strip() == ("craft collect: error: --view serves local worker graphs; it does "
                           "not go with --ray")


def test_each_worker_graph_gets_its_own_port(tmp_path):
    config = CollectConfig(mode=EpisodeKind.SRP, episodes=4, out=tmp_path,
                           view_port=DEFAULT_PORT)
    none = BagState(frozenset(), frozenset())
    for k in (0, 1):
        desc = worker_graph(config, Shard(k, k, 2, 2), 2, none)
        assert desc.node("viewer").parameters == {"port": DEFAULT_PORT + k, "episodes": 2}
    plain = worker_graph(CollectConfig(mode=config.mode, episodes=4, out=tmp_path),
                         Shard(0, 0, 1, 4), 4, none)
    assert "viewer" not in {n.name for n in plain.nodes}
