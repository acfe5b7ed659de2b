"""A minimal client of Foxglove's WebSocket protocol (the tests' and the benchmark's).

foxglove-sdk 0.30 speaks ``foxglove.sdk.v1``, the successor of
``foxglove.websocket.v1`` with the same operations; the client offers both. Text
frames are JSON operations (serverInfo, advertise, parameterValues, …); binary
frames with opcode 1 are message data: subscription id (u32), log time (u64, ns),
payload (here JSON). Needs the ``websockets`` package (a test dependency).
"""

from __future__ import annotations

import json
import struct
import threading
import time

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


class FoxgloveClient:
    """A minimal client of the Foxglove WebSocket protocol: text ops (JSON) and binary
    message data (opcode 1, subscription id u32, log time u64, payload)."""

    def __init__(self, url: str) -> None:
        from websockets.sync.client import connect

        self.ws = connect(url, subprotocols=SUBPROTOCOLS, open_timeout=20, legacy=True)
        self.channels: dict[str, dict] = {}
        self.ops: list[dict] = []
        self.messages: dict[str, list[tuple[int, dict]]] = {}
        self._topic_of: dict[int, str] = {}
        self._lock = threading.RLock()
        self._running = True
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while self._running:
            try:
                frame = self.ws.recv(timeout=0.2)
            except TimeoutError:
                continue
            except Exception:  # noqa: BLE001 - the connection closed
                return
            with self._lock:
                if isinstance(frame, str):
                    op = json.loads(frame)
                    self.ops.append(op)
                    if op["op"] == "advertise":
                        self.channels.update({c["topic"]: c for c in op["channels"]})
                elif frame[0] == 1:
                    _, sub, log_time = struct.unpack_from("<BIQ", frame)
                    self.messages.setdefault(self._topic_of[sub], []).append(
                        (log_time, json.loads(frame[13:])))

    def wait(self, predicate, timeout: float = 30.0) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                if predicate():
                    return True
            time.sleep(0.05)
        return False

    def subscribe(self, topics) -> None:
        """Subscribe these advertised topics (ids 1, 2, … in this order)."""
        with self._lock:
            subscriptions = []
            for i, topic in enumerate(topics, start=1):
                self._topic_of[i] = topic
                subscriptions.append({"id": i, "channelId": self.channels[topic]["id"]})
        self.send({"op": "subscribe", "subscriptions": subscriptions})

    def send(self, op: dict) -> None:
        self.ws.send(json.dumps(op))

    def replies(self, name: str) -> list[dict]:
        with self._lock:
            return [op for op in self.ops if op["op"] == name]

    def close(self) -> None:
        self._running = False
        self._thread.join(5)
        self.ws.close()
