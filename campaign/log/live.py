"""The live view: `cts run --live [HOST:]PORT` serves the log's channels to Foxglove while the
campaign runs, over the Foxglove WebSocket protocol (the Foxglove SDK's server).

Rules (docs/log-format.md, "Live view"):
- it binds to 127.0.0.1 unless a host is given: `--live 8765` is local only,
  `--live 0.0.0.0:8765` is what it says;
- it is read-only: the server advertises no capability (no client publishing,
  no services, no parameters), so no client can send anything to the rig;
- no viewer can delay the campaign: the log writer hands each message over
  with one append to a bounded queue (the oldest is dropped when it is full)
  and a thread of its own feeds the SDK, whose per-client queues drop in
  their turn; nothing on the runner's side ever waits for a socket.

A viewer that connects late still gets the scene: the last `/cts/frame` and
`/cts/scene` and every `/cts/markers` message are sent again when a client
subscribes to them.

The Foxglove SDK is imported here only, and this module only by `cts run --live`.
"""

from __future__ import annotations

import collections
import ipaddress
import json
import threading
from typing import Any

from campaign.log.channels import FRAME, MARKERS, SCENE, Channel

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
QUEUE_MESSAGES = 4096  # messages held for the SDK before the oldest is dropped
PUMP_PERIOD_S = 0.02  # the feeding thread wakes this often
_LAST = (FRAME.topic, SCENE.topic)  # sent again to a late subscriber: the last one
_ALL = (MARKERS.topic,)  # ... every one


class LiveAddressError(ValueError):
    """A --live address that is not [HOST:]PORT."""


def parse_address(text: str) -> tuple[str, int]:
    """`PORT`, `HOST:PORT` or `[IPV6]:PORT` → (host, port); the host defaults to 127.0.0.1."""
    text = text.strip()
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host, port_text = DEFAULT_HOST, text
    elif host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    elif ":" in host:
        raise LiveAddressError(f"--live {text!r}: write an IPv6 host in brackets, [::1]:8765")
    if not host:
        raise LiveAddressError(f"--live {text!r}: the host before ':' is empty")
    if not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
        raise LiveAddressError(f"--live {text!r}: the port must be a number from 0 to 65535")
    return host, int(port_text)


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class LiveView:
    """A Foxglove WebSocket server fed from the log writer (`LogWriter(live=...)`)."""

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                 queue_messages: int = QUEUE_MESSAGES) -> None:  # fmt: skip
        import foxglove  # the SDK only when a live view is asked for

        self._foxglove = foxglove
        self.host = host
        self._context = foxglove.Context()
        self._queue: collections.deque[tuple[str, bytes, int]] = collections.deque(
            maxlen=queue_messages
        )
        self._channels: dict[str, Any] = {}
        self._latched: dict[str, list[tuple[bytes, int]]] = {t: [] for t in (*_LAST, *_ALL)}
        self._resend: collections.deque[str] = collections.deque()
        self.offered = 0
        self.sent = 0
        self._stop = threading.Event()
        self._server = foxglove.start_server(
            name="cts",
            host=host,
            port=port,
            capabilities=[],  # read-only: nothing a client could send is accepted
            server_listener=_listener(foxglove, self._resend),
            context=self._context,
        )
        self.port: int = self._server.port
        self._thread = threading.Thread(target=self._pump, name="cts-live", daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    @property
    def dropped(self) -> int:
        """Messages the queue dropped because the feeding thread was behind."""
        return self.offered - self.sent - len(self._queue)

    def register(self, channel: Channel) -> None:
        if channel.topic in self._channels:
            return
        schema = self._foxglove.Schema(
            name=channel.schema_name,
            encoding="jsonschema",
            data=json.dumps(channel.schema).encode(),
        )
        self._channels[channel.topic] = self._foxglove.Channel(
            channel.topic, schema=schema, message_encoding="json", context=self._context
        )

    def offer(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """Hand one message over; returns at once (a full queue drops its oldest)."""
        self.offered += 1
        self._queue.append((topic, data, log_time_ns))

    def _pump(self) -> None:
        while not self._stop.is_set():
            self._drain()
            self._stop.wait(PUMP_PERIOD_S)
        self._drain()

    def _drain(self) -> None:
        while self._resend:
            topic = self._resend.popleft()
            for data, t in list(self._latched.get(topic, ())):
                self._log(topic, data, t)
        while self._queue:
            topic, data, t = self._queue.popleft()
            self.sent += 1
            kept = self._latched.get(topic)
            if kept is not None:
                if topic in _LAST:
                    kept.clear()
                kept.append((data, t))
            self._log(topic, data, t)

    def _log(self, topic: str, data: bytes, t: int) -> None:
        channel = self._channels.get(topic)
        if channel is not None:
            channel.log(data, log_time=t)

    def close(self) -> None:
        """Send what is queued, then stop the server."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._server.stop()

    def __enter__(self) -> LiveView:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _listener(foxglove: Any, resend: collections.deque[str]) -> Any:
    """The SDK's server listener: notes a subscription to a latched topic, nothing else."""

    class Listener(foxglove.websocket.ServerListener):  # type: ignore[misc]
        def on_subscribe(self, client: Any, channel: Any) -> None:
            if channel.topic in (*_LAST, *_ALL):
                resend.append(channel.topic)

    return Listener()
