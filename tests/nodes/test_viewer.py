"""The live view end to end: `craft launch sim --view PORT` as a real process, and a plain
WebSocket client speaking the Foxglove protocol to it (not the SDK: `websockets`), decoding
what arrives with the schemas the server advertised."""

from __future__ import annotations

import asyncio
import json
import os
import re
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import websockets
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from craft_ros.view import STATUS_CHANNEL, Shape, compressed_topic
from msgs_py import contract as c
from nodes.viewer_messages import marker_array
from tests.conftest import Probe, wait_for

ROOT = Path(__file__).resolve().parents[2]
SUBPROTOCOLS = ["foxglove.websocket.v1", "foxglove.sdk.v1"]  # the same protocol, renamed
IMAGE = compressed_topic("table")
WATCHED = (IMAGE, c.JOINT_STATES.name, c.TF.name, c.TF_STATIC.name, STATUS_CHANNEL)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Client:
    """A minimal Foxglove WebSocket client: advertised channels, subscriptions, and the
    binary message frames (opcode 0x01: subscription id u32 LE, receive time u64 LE,
    payload)."""

    def __init__(self, ws: Any) -> None:
        self.ws = ws
        self.channels: dict[str, dict[str, Any]] = {}
        self.server_info: dict[str, Any] = {}
        self.messages: dict[str, list[tuple[int, bytes]]] = defaultdict(list)
        self._topic_of: dict[int, str] = {}

    async def handle(self, frame: str | bytes) -> None:
        if isinstance(frame, bytes):
            assert frame[0] == 0x01, f"unexpected binary opcode {frame[0]}"
            sub, stamp = struct.unpack_from("<IQ", frame, 1)
            self.messages[self._topic_of[sub]].append((stamp, frame[13:]))
            return
        op = json.loads(frame)
        if op["op"] == "serverInfo":
            self.server_info = op
        elif op["op"] == "advertise":
            self.channels |= {ch["topic"]: ch for ch in op["channels"]}
        elif op["op"] == "unadvertise":
            gone = set(op["channelIds"])
            self.channels = {t: ch for t, ch in self.channels.items() if ch["id"] not in gone}

    async def until(self, done: Any, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while not done():
            left = end - time.monotonic()
            if left <= 0:
                return False
            try:
                await self.handle(await asyncio.wait_for(self.ws.recv(), left))
            except TimeoutError:
                return False
        return True

    async def subscribe(self, topics: tuple[str, ...]) -> None:
        subs = []
        for i, topic in enumerate(topics):
            self._topic_of[i] = topic
            subs.append({"id": i, "channelId": self.channels[topic]["id"]})
        await self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))


def decode(channel: dict[str, Any], payload: bytes) -> Any:
    """A message decoded with its channel's advertised schema alone."""
    if channel["encoding"] == "json":
        return json.loads(payload)
    assert (channel["encoding"], channel["schemaEncoding"]) == ("cdr", "ros2msg")
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(channel["schema"], channel["schemaName"]))
    return store.deserialize_cdr(payload, channel["schemaName"])


@pytest.fixture
def viewed_sim(tmp_path: Path) -> Iterator[tuple[int, int, subprocess.Popen[str]]]:
    """`craft launch sim --view PORT`: (port, domain id, process), stopped with Ctrl-C."""
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-c", "from craft_cli.main import main; main()", "launch", "sim",
         "--view", str(port), "--log-dir", str(tmp_path / "logs")],
        cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, text=True,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    try:
        first = proc.stdout.readline() if proc.stdout else ""
        assert first.startswith(f"live view: ws://127.0.0.1:{port} "), first
        lines: list[str] = []
        reader = threading.Thread(target=lambda: lines.extend(proc.stderr or []), daemon=True)
        reader.start()
        assert wait_for(lambda: any("ROS_DOMAIN_ID=" in ln for ln in lines), 60), lines
        domain = int(re.search(r"ROS_DOMAIN_ID=(\d+)", "".join(lines)).group(1))  # type: ignore[union-attr]
        yield port, domain, proc
    finally:
        with_signal = proc.poll() is None
        if with_signal:
            os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


@pytest.mark.graph
def test_a_foxglove_client_sees_cameras_joints_and_tf(viewed_sim):
    port, domain, proc = viewed_sim
    probe = Probe(domain, name="view_probe")
    table_rgb = c.color_topic("table")

    def readers() -> int:
        probe.spin_for(0.05)
        return int(probe.node.count_subscribers(table_rgb))

    async def session() -> Client:
        ws = None
        end = time.monotonic() + 60
        while ws is None:
            try:
                ws = await websockets.connect(f"ws://127.0.0.1:{port}",
                                              subprotocols=SUBPROTOCOLS, max_size=None)
            except OSError:
                assert time.monotonic() < end, "the view never listened"
                await asyncio.sleep(0.2)
        async with ws:
            assert ws.subprotocol in SUBPROTOCOLS
            client = Client(ws)
            assert await client.until(lambda: set(WATCHED) <= set(client.channels), 60), \
                sorted(client.channels)
            assert client.server_info["op"] == "serverInfo"
            # Nothing watched yet: the viewer takes no camera frames at all.
            assert readers() == 0
            await client.subscribe(WATCHED)
            assert await client.until(lambda: all(client.messages[t] for t in WATCHED), 60), \
                {t: len(client.messages[t]) for t in WATCHED}
            assert wait_for(lambda: readers() == 1, 10)
        return client

    try:
        client = asyncio.run(session())
        ch = client.channels
        assert {t: (ch[t]["schemaName"], ch[t]["encoding"]) for t in WATCHED[:4]} == {
            IMAGE: ("sensor_msgs/msg/CompressedImage", "cdr"),
            c.JOINT_STATES.name: (c.JOINT_STATES.type, "cdr"),
            c.TF.name: (c.TF.type, "cdr"), c.TF_STATIC.name: (c.TF_STATIC.type, "cdr")}
        # The sim latches the arm's URDF, so the 3D panel can draw the arm from /tf.
        assert (ch[c.ROBOT_DESCRIPTION.name]["schemaName"],
                ch[c.ROBOT_DESCRIPTION.name]["encoding"]) == (c.ROBOT_DESCRIPTION.type, "cdr")

        stamp, payload = client.messages[IMAGE][0]
        image = decode(ch[IMAGE], payload)
        assert image.format == "jpeg"
        assert image.header.frame_id == c.optical_frame("table")
        assert stamp == image.header.stamp.sec * 10**9 + image.header.stamp.nanosec
        pixels = cv2.imdecode(np.frombuffer(bytes(image.data), np.uint8), cv2.IMREAD_COLOR)
        assert pixels.shape == (128, 128, 3)
        assert pixels.std() > 5

        stamp, payload = client.messages[c.JOINT_STATES.name][-1]
        joints = decode(ch[c.JOINT_STATES.name], payload)
        assert tuple(joints.name) == c.JOINT_NAMES
        assert len(joints.position) == 9
        assert stamp == joints.header.stamp.sec * 10**9 + joints.header.stamp.nanosec

        tf = decode(ch[c.TF.name], client.messages[c.TF.name][-1][1])
        assert "panda_link1" in {t.child_frame_id for t in tf.transforms}
        static = decode(ch[c.TF_STATIC.name], client.messages[c.TF_STATIC.name][0][1])
        assert c.optical_frame("table") in {t.child_frame_id for t in static.transforms}

        status = decode(ch[STATUS_CHANNEL], client.messages[STATUS_CHANNEL][0][1])
        assert set(status) >= {"stage", "instruction", "episodes", "recorder"}
        assert ch[STATUS_CHANNEL]["schemaEncoding"] == "jsonschema"

        # The client gone, the viewer lets go of the cameras again.
        assert wait_for(lambda: readers() == 0, 15)
        assert proc.poll() is None
    finally:
        probe.close()


def test_markers_clear_then_draw_in_the_base_frame():
    shapes = (Shape("detection", "sphere", ((0.5, 0.0, 0.1),), (0, 1, 0, 1), 0.04),
              Shape("path", "line_strip", ((0, 0, 0), (0.1, 0.2, 0.3)), (1, 0, 0, 1), 0.01),
              Shape("label", "text", ((0, 0, 0.2),), (1, 1, 1, 1), 0.03, "red_cube"))
    msg = marker_array(shapes, 1_500_000_000)
    first, sphere, line, text = msg.markers
    assert first.action == first.DELETEALL
    assert sphere.type == sphere.SPHERE
    assert sphere.pose.position.x == 0.5
    assert sphere.header.frame_id == c.BASE_FRAME
    assert sphere.header.stamp.sec == 1
    assert sphere.scale.x == sphere.scale.z == 0.04
    assert line.type == line.LINE_STRIP
    assert [p.z for p in line.points] == [0, 0.3]
    assert text.type == text.TEXT_VIEW_FACING
    assert text.text == "red_cube"
    assert len({m.id for m in msg.markers[1:]}) == 3
