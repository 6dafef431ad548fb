"""Viewer node: a Foxglove WebSocket server on 127.0.0.1 showing the graph live.

It only subscribes, and only to what a client watches: each channel of craft_ros.view is
advertised while its source topic has a publisher, and the node subscribes to a source while
a client is subscribed to its channel (the status sources, rare and latched, always). With no
client it encodes nothing. Cameras go out JPEG-compressed at most image_hz.
"""

from __future__ import annotations

import functools
import queue
import sys
from typing import Any

import foxglove
from foxglove.websocket import ChannelView, Client, ServerListener
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import String

from craft_ros.bags.writer import typestore
from craft_ros.codec import CodecError
from craft_ros.errors import ConfigError
from craft_ros.perception import DetectionReport
from craft_ros.view import (
    HOST,
    STATUS_SCHEMA,
    STATUS_SOURCES,
    Feed,
    RateGate,
    ViewChannel,
    ViewStatus,
    cdr_stamp_ns,
    detection_shapes,
    encode_jpeg,
    image_array,
    offered,
    path_shapes,
    url,
    view_channels,
)
from msgs_py.messages import from_time, msg_class
from nodes.common import main_for, make_executor, subscription
from nodes.parameters import declare_config
from nodes.viewer_messages import ViewerConfig, marker_array, view_qos

WATCH_S = 0.2  # a channel just subscribed starts flowing within this (wall seconds)


class _Listener(ServerListener):
    """The server's callbacks (on its own thread): note what was subscribed."""

    def __init__(self, subscribed: queue.SimpleQueue[int]) -> None:
        self.subscribed = subscribed

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        self.subscribed.put(channel.id)


class ViewerNode(Node):
    """Serves the graph's topics to Foxglove clients."""

    def __init__(self) -> None:
        super().__init__("viewer")
        self.config = declare_config(self, ViewerConfig)
        self.plan = view_channels(image_hz=self.config.image_hz)
        self.status = ViewStatus(total=self.config.episodes)
        self.latest_ns = 0  # the newest stamp seen: the receive time of what has none
        self.fg = foxglove.Context()
        self.channels: dict[str, Any] = {}  # advertised: name -> foxglove channel
        self.subs: dict[str, list[Any]] = {}  # watched: name -> its ROS subscriptions
        self.gates: dict[str, RateGate] = {}
        self.last: dict[str, bytes] = {}  # latched sources: the last message, for new clients
        self._new: queue.SimpleQueue[int] = queue.SimpleQueue()
        port = self.config.port
        try:
            self.server = foxglove.start_server(
                name="craft", host=HOST, port=port, context=self.fg,
                server_listener=_Listener(self._new))
        except RuntimeError as e:
            reason = str(e).split("FoxgloveError: ", 1)[-1]
            raise ConfigError(f"cannot serve the live view on {url(port)}: {reason}") from None
        for topic in STATUS_SOURCES:
            subscription(self, topic, functools.partial(self.on_status, topic.name))
        self.create_timer(self.config.poll_s, self.refresh)
        # Who watches what, read from the server: a few calls into it, a few times a second.
        self.create_timer(WATCH_S, self.reconcile)
        self.refresh()
        self.get_logger().info(f"live view on {url(port)}")

    def refresh(self) -> None:
        """Advertise the channels whose sources have publishers now; withdraw the others."""
        counts = {ch.sources[0].name: self.count_publishers(ch.sources[0].name)
                  for ch in self.plan}
        want = {ch.name for ch in offered(self.plan, counts)}
        for ch in self.plan:
            if ch.name in want and ch.name not in self.channels:
                self.channels[ch.name] = self._advertise(ch)
            elif ch.name not in want and ch.name in self.channels:
                self._unwatch(ch)
                self.channels.pop(ch.name).close()
        self.reconcile()

    def _advertise(self, ch: ViewChannel) -> Any:
        if ch.feed is Feed.STATUS:
            return foxglove.Channel(ch.name, schema=STATUS_SCHEMA, context=self.fg)
        msgdef, _ = typestore().generate_msgdef(ch.schema, ros_version=2)
        schema = foxglove.Schema(name=ch.schema, encoding="ros2msg", data=msgdef.encode())
        return foxglove.Channel(ch.name, schema=schema, message_encoding="cdr", context=self.fg)

    def reconcile(self) -> None:
        """Subscribe to the sources of watched channels, unsubscribe from the others; give
        channels just subscribed to what a late joiner is owed (status, latched messages)."""
        fresh = set()
        while not self._new.empty():
            fresh.add(self._new.get())
        for ch in self.plan:
            fg = self.channels.get(ch.name)
            watched = fg is not None and fg.has_sinks()
            joined = watched and fg is not None and fg.id() in fresh
            if ch.feed is Feed.STATUS:
                if joined:
                    self.publish_status()
                continue
            if watched and ch.name not in self.subs:
                self._watch(ch)
            elif not watched and ch.name in self.subs:
                self._unwatch(ch)
            elif joined and fg is not None and ch.name in self.last:
                fg.log(self.last[ch.name], log_time=self.latest_ns)

    def _watch(self, ch: ViewChannel) -> None:
        source = ch.sources[0]
        self.gates[ch.name] = RateGate(ch.max_hz)
        raw = ch.feed in (Feed.RAW, Feed.IMAGE)
        callback = {Feed.RAW: self.on_raw, Feed.IMAGE: self.on_image,
                    Feed.DETECTION: self.on_detection, Feed.PATH: self.on_path}[ch.feed]
        self.subs[ch.name] = [self.create_subscription(
            msg_class(source.type), source.name, functools.partial(callback, ch),
            view_qos(source), raw=raw)]

    def _unwatch(self, ch: ViewChannel) -> None:
        for sub in self.subs.pop(ch.name, []):
            self.destroy_subscription(sub)

    def _log(self, ch: ViewChannel, data: bytes, stamp_ns: int | None) -> None:
        if stamp_ns:
            self.latest_ns = stamp_ns
        fg = self.channels.get(ch.name)
        if fg is not None:
            fg.log(data, log_time=stamp_ns or self.latest_ns)

    def on_raw(self, ch: ViewChannel, data: bytes) -> None:
        if ch.latched:
            self.last[ch.name] = data
        if self.gates[ch.name].due():
            self._log(ch, data, cdr_stamp_ns(data, ch.sources[0].type))

    def on_image(self, ch: ViewChannel, data: bytes) -> None:
        if not self.gates[ch.name].due():
            return  # before decoding: frames over the rate cost only their delivery
        msg = deserialize_message(data, Image)
        try:
            bgr = image_array(msg.height, msg.width, msg.encoding, msg.step, msg.data)
        except ValueError as e:
            self.get_logger().warning(f"{ch.sources[0].name}: {e}", once=True)
            return
        jpeg = encode_jpeg(bgr, self.config.jpeg_quality)
        out = CompressedImage(header=msg.header, format="jpeg", data=jpeg)
        self._log(ch, serialize_message(out), from_time(msg.header.stamp))

    def on_detection(self, ch: ViewChannel, msg: String) -> None:
        if not self.gates[ch.name].due():
            return
        try:
            report = DetectionReport.from_json(msg.data)
        except CodecError:
            return
        stamp = report.stamp_ns or self.latest_ns
        self._log(ch, serialize_message(marker_array(detection_shapes(report), stamp)), stamp)

    def on_path(self, ch: ViewChannel, msg: Any) -> None:
        positions = [list(p.positions) for p in msg.points]
        stamp = from_time(msg.header.stamp) or self.latest_ns
        shapes = path_shapes(list(msg.joint_names), positions)
        self._log(ch, serialize_message(marker_array(shapes, stamp)), stamp)

    def on_status(self, topic: str, msg: String) -> None:
        status = self.status.fold(topic, msg.data)
        if status != self.status:
            self.status = status
            self.publish_status()

    def publish_status(self) -> None:
        fg = self.channels.get(next(ch.name for ch in self.plan if ch.feed is Feed.STATUS))
        if fg is not None and fg.has_sinks():
            fg.log(self.status.to_dict(), log_time=self.latest_ns)

    def run(self) -> None:
        """Spin until shutdown on the events executor (see nodes.common.make_executor): with
        a client the callbacks run at the joint-state rate, and the wait-set executor's
        rebuild per callback was most of their cost (it has no guard conditions, hence the
        reconcile timer)."""
        executor = make_executor()
        executor.add_node(self)
        try:
            while self.context.ok():
                executor.spin_once(timeout_sec=0.5)
        finally:
            executor.shutdown()

    def destroy_node(self) -> None:
        server = getattr(self, "server", None)
        if server is not None:
            server.stop()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Console entry point."""
    sys.exit(main_for(ViewerNode, "viewer", args))


if __name__ == "__main__":
    main()
