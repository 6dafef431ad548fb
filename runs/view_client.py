"""A Foxglove WebSocket client that watches live views the way a person's app would: it
subscribes to every channel each view advertises and takes everything sent (counted, not
decoded). `craft bench collect --view` runs one beside a collection.

It speaks the protocol with a plain WebSocket library (`websockets`, a dev dependency), not
the SDK: JSON `advertise` ops, `subscribe` with channel ids, binary frames (opcode 0x01).
"""

from __future__ import annotations

import asyncio
import json
import threading
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

from craft_ros.errors import ConfigError
from craft_ros.view import url

SUBPROTOCOLS = ("foxglove.websocket.v1", "foxglove.sdk.v1")  # one protocol, renamed


@dataclass
class ViewStats:
    """What a client took from the views."""

    connections: int = 0
    messages: Counter[str] = field(default_factory=Counter)
    bytes: int = 0

    def to_dict(self) -> dict[str, Any]:
        return {"connections": self.connections, "bytes": self.bytes,
                "messages": dict(sorted(self.messages.items()))}


class ViewClient:
    """Watches the views on `ports` from a thread until stop(), reconnecting whenever one
    goes away (a graph restarting, or not up yet)."""

    def __init__(self, ports: list[int]) -> None:
        try:
            import websockets  # noqa: F401
        except ImportError:
            raise ConfigError("a view client needs websockets: pip install -e '.[dev]'") \
                from None
        self.ports = ports
        self.stats = ViewStats()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=lambda: asyncio.run(self._main()),
                                        name="view-client", daemon=True)

    def start(self) -> ViewClient:
        self._thread.start()
        return self

    def stop(self) -> ViewStats:
        self._stop.set()
        self._thread.join(timeout=10)
        return self.stats

    async def _main(self) -> None:
        await asyncio.gather(*(self._watch(p) for p in self.ports))

    async def _watch(self, port: int) -> None:
        import websockets
        from websockets.typing import Subprotocol

        while not self._stop.is_set():
            try:
                protocols = [Subprotocol(p) for p in SUBPROTOCOLS]
                async with websockets.connect(url(port), subprotocols=protocols,
                                              max_size=None, open_timeout=2) as ws:
                    self.stats.connections += 1
                    await self._session(ws)
            except (OSError, TimeoutError, websockets.WebSocketException):
                await asyncio.sleep(0.2)

    async def _session(self, ws: Any) -> None:
        topics: dict[int, str] = {}  # subscription id (= channel id) -> topic
        while not self._stop.is_set():
            try:
                frame = await asyncio.wait_for(ws.recv(), 0.2)
            except TimeoutError:
                continue
            if isinstance(frame, bytes):
                if frame[:1] == b"\x01":
                    sub = int.from_bytes(frame[1:5], "little")
                    self.stats.messages[topics.get(sub, "?")] += 1
                    self.stats.bytes += len(frame)
                continue
            op = json.loads(frame)
            if op.get("op") == "advertise":
                new = [ch for ch in op["channels"] if ch["id"] not in topics]
                topics |= {ch["id"]: ch["topic"] for ch in new}
                await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                    {"id": ch["id"], "channelId": ch["id"]} for ch in new]}))

