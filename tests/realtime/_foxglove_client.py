"""A minimal client of the Foxglove WebSocket protocol for the tests: it reads the
server's ``serverInfo`` and ``advertise`` messages, subscribes to channels and decodes
the binary message-data frames (opcode 1: u32 subscription id, u64 log time in ns,
payload; little-endian). Loopback only.

The protocol's subprotocol was ``foxglove.websocket.v1``; foxglove-sdk's server (from
its 0.x releases with the SDK name) accepts the same protocol under the name
``foxglove.sdk.v1`` only, so the client offers both and the server picks."""

from __future__ import annotations

import json
import socket
import struct
import time
from contextlib import ExitStack
from dataclasses import dataclass
from typing import Any

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")
MESSAGE_DATA = 1


@dataclass(frozen=True)
class Received:
    topic: str
    log_time: int
    body: dict[str, Any]


class FoxgloveClient:
    """Connect to ``ws://127.0.0.1:PORT`` (retrying until ``timeout``)."""

    def __init__(
        self,
        port: int,
        *,
        timeout: float = 60.0,
        max_queue: int | None = 1024,
        receive_buffer: int | None = None,
    ) -> None:
        end = time.monotonic() + timeout
        self._stack = ExitStack()
        while True:
            try:
                sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
                if receive_buffer is not None:  # before connecting: it sets the TCP window
                    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, receive_buffer)
                try:
                    sock.connect(("127.0.0.1", port))
                except OSError:
                    sock.close()
                    raise
                connecting = connect(
                    f"ws://127.0.0.1:{port}",
                    sock=sock,
                    subprotocols=list(SUBPROTOCOLS),  # type: ignore[arg-type]
                    open_timeout=5,
                    max_queue=max_queue,
                )
                self.ws: ClientConnection = self._stack.enter_context(connecting)
                break
            except (OSError, TimeoutError):
                if time.monotonic() > end:
                    raise
                time.sleep(0.05)
        assert self.ws.subprotocol in SUBPROTOCOLS
        self.server_info: dict[str, Any] | None = None
        self.channels: dict[int, dict[str, Any]] = {}
        self.subscriptions: dict[int, dict[str, Any]] = {}

    def _handle_text(self, text: str) -> None:
        body = json.loads(text)
        if body["op"] == "serverInfo":
            self.server_info = body
        elif body["op"] == "advertise":
            for channel in body["channels"]:
                self.channels[channel["id"]] = channel

    def wait_for_channels(self, topics: set[str], timeout: float = 30.0) -> None:
        """Read text messages until every topic in ``topics`` is advertised."""
        end = time.monotonic() + timeout
        while {c["topic"] for c in self.channels.values()} < topics:
            remaining = end - time.monotonic()
            assert remaining > 0, f"not advertised in time: {topics}"
            frame = self.ws.recv(timeout=remaining)
            if isinstance(frame, str):
                self._handle_text(frame)

    def subscribe_all(self) -> None:
        subs = []
        for k, channel in enumerate(self.channels.values(), start=1):
            self.subscriptions[k] = channel
            subs.append({"id": k, "channelId": channel["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def read_all(self, timeout: float = 120.0) -> list[Received]:
        """Decode message-data frames until the server closes the connection."""
        out: list[Received] = []
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                frame = self.ws.recv(timeout=end - time.monotonic())
            except (ConnectionClosed, TimeoutError):
                break
            if isinstance(frame, str):
                self._handle_text(frame)
                continue
            if frame[0] != MESSAGE_DATA:
                continue
            sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
            channel = self.subscriptions[sub_id]
            if channel["encoding"] == "json":
                out.append(Received(channel["topic"], log_time, json.loads(frame[13:])))
            else:
                out.append(Received(channel["topic"], log_time, {"bytes": len(frame) - 13}))
        return out

    def close(self) -> None:
        self._stack.close()


if __name__ == "__main__":  # a client in a process of its own (bench/realtime.py --foxglove)
    import sys

    # PORT TOPIC,TOPIC,...: subscribe to everything once these are advertised, read all
    # until the server closes, print how many messages arrived
    client = FoxgloveClient(int(sys.argv[1]))
    client.wait_for_channels(set(sys.argv[2].split(",")))
    client.subscribe_all()
    print(len(client.read_all(timeout=3600)), flush=True)
    client.close()
