"""The live view: `cts run --live [HOST:]PORT` serves the log's channels to Foxglove while the
campaign runs, over the Foxglove WebSocket protocol (the Foxglove SDK's server).

Rules (docs/log-format.md, "Live view"):
- it binds to 127.0.0.1 unless a host is given: `--live 8765` is local only,
  `--live 0.0.0.0:8765` is what it says;
- it is read-only: the server advertises no capability (no client publishing,
  no services, no parameters), so no client can send anything to the rig;
- `/cts/samples` and `/cts/pose` go to the viewers at most 10 Hz of the
  host's clock (the log has every one: `campaign.log.writer`);
- no viewer can delay the campaign. The server runs in a process of its own
  (`python -I`, `server_command`: nothing is imported from the current
  directory), so neither its sockets nor its locks nor its interpreter lock
  are the runner's, and there is no thread in the runner's process. The log writer
  collects the messages and hands them over
  five times a second as one batch (`send`: one marshal, one non-blocking write
  to the server's pipe); while the server has not taken the last batch, the
  next one's samples and poses are dropped (below). The SDK's per-client queues
  drop in their turn, so a stalled viewer costs the others nothing either.

Nothing but the samples and poses is ever dropped: a batch the server has not
taken leaves its other messages (events, decisions, conditions, acquisitions,
markers) queued for the next, and the close sends what is left. A viewer that
connects late first gets the state: when a client subscribes to a state-like
channel the server sends its latest message again (the last `/cts/frame`,
`/cts/scene`, `/cts/point`, `/cts/event` and its `/foxglove/log` line,
`/cts/acquisition`, the last `/cts/conditions` of each kind: acknowledged,
measured) and every `/cts/markers` message. The SDK cannot send to one client
alone, so a viewer already subscribed gets those once more: the latest state
again, never an old one.

The Foxglove SDK is imported only in the server's process.
"""

from __future__ import annotations

import contextlib
import ipaddress
import json
import marshal
import os
import select
import struct
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any, BinaryIO

from campaign.log.channels import (
    ACQUISITION,
    CONDITIONS,
    EVENT,
    FOXGLOVE_LOG,
    FRAME,
    MARKERS,
    POINT,
    POSE_TRANSFORM,
    SAMPLE,
    SCENE,
    Channel,
)

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
START_TIMEOUT_S = 20.0
READ_PERIOD_S = 0.05  # the server reads the pipe this often
SUBSCRIPTION_BURST = 40.0  # subscription changes a client may make at once...
SUBSCRIPTION_RATE = 10.0  # ... and a second after that; beyond, it is ignored
RESEND_PERIOD_S = 1.0  # a topic's latched messages go again at most this often
SERVER_NICENESS = 10  # the server yields the CPU to the campaign
_PIPE_BYTES = 1 << 20  # the pipe's buffer where the system allows (Linux F_SETPIPE_SZ)
# Sent again to a late subscriber: the last message (of conditions, the last of each kind).
_LAST = tuple(c.topic for c in (FRAME, SCENE, POINT, EVENT, FOXGLOVE_LOG, ACQUISITION, CONDITIONS))
_ALL = (MARKERS.topic,)  # ... every one
# What a batch the server has not taken may lose: a stream, thinned already to 10 Hz.
_DROPPABLE = frozenset((SAMPLE.topic, POSE_TRANSFORM.topic))
MAX_KEPT = 100_000  # messages kept for the server at most (hours of a campaign's events)
CLOSE_TIMEOUT_S = 2.0  # the close waits this long at most for the server to take the rest
LINGER_S = 0.5  # the server sends on this long after the campaign's last message
STOP_TIMEOUT_S = 0.5  # then the SDK's stop gets this long before the process just ends

# The pipe's records: a channel (kind C: length, JSON of its topic and schema) or a batch
# of messages (kind B: length, marshal of a list of (topic, JSON, log time ns)).
_CHANNEL = struct.Struct("<cI")
_BATCH = struct.Struct("<cI")


class LiveAddressError(ValueError):
    """A --live address that is not [HOST:]PORT."""


class LiveViewError(RuntimeError):
    """The live view's server did not start (port taken, host not ours, SDK missing)."""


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


# The server's process: isolated (-I: no PYTHON* variable, no user site, and neither the
# current directory nor a script's folder on sys.path), given the runner's own import path.
_BOOT = (
    "import json, sys; sys.path[:0] = json.loads(sys.argv[1]); "
    "from campaign.log.live import main; sys.exit(main(sys.argv[2:]))"
)


def server_command(host: str, port: int) -> list[str]:
    """How the server is started: `python -I`, so that no module in the current directory
    (a `foxglove.py` there) is ever imported, with the runner's import path less every
    entry that is the current directory or relative to it, and this package's folder last
    (it names only what the path before it does not have)."""
    here = os.path.realpath(os.getcwd())
    path = [p for p in sys.path if p and os.path.isabs(p) and os.path.realpath(p) != here]
    path.append(str(Path(__file__).resolve().parents[2]))  # this very campaign package
    return [sys.executable, "-I", "-c", _BOOT, json.dumps(path), host, str(port)]


class LiveView:
    """The runner's side of the live view: a server process fed from the log writer
    (`LogWriter(live=...)`) without ever waiting for it."""

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT) -> None:
        self.host = host
        self._proc = subprocess.Popen(
            server_command(host, port),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            start_new_session=True,  # the operator's Ctrl-C is the runner's, not the server's
        )
        assert self._proc.stdin is not None and self._proc.stdout is not None
        self._pipe: IO[bytes] = self._proc.stdin
        self.port = self._started(self._proc.stdout)
        self._fd = fd = self._pipe.fileno()
        with contextlib.suppress(AttributeError, OSError):  # a larger pipe where it can be had
            import fcntl

            fcntl.fcntl(fd, getattr(fcntl, "F_SETPIPE_SZ", 1031), _PIPE_BYTES)
        os.set_blocking(fd, False)
        self._ids: dict[str, int] = {}
        self._pending = memoryview(b"")  # the part of a batch the pipe did not take yet
        self._kept: list[tuple[str, bytes, int]] = []  # not sent yet: never to be dropped
        self.sent = 0  # messages written to the server's pipe
        self.dropped = 0  # samples and poses dropped because the server was behind
        self.send_s = 0.0  # the runner's time in send(), on its thread's CPU clock

    def _started(self, out: IO[bytes]) -> int:
        ready, _, _ = select.select([out], [], [], START_TIMEOUT_S)
        line = out.readline().decode(errors="replace").strip() if ready else ""
        word, _, rest = line.partition(" ")
        if word == "ok" and rest.isdigit():
            return int(rest)
        self._proc.kill()
        self._proc.wait()
        raise LiveViewError(rest or line or "the server did not start")

    @property
    def returncode(self) -> int | None:
        """The server process's exit status once closed (0: it ended by itself)."""
        return self._proc.returncode

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    def register(self, channel: Channel) -> None:
        if channel.topic in self._ids:
            return
        self._ids[channel.topic] = len(self._ids) + 1
        doc = json.dumps(
            {"topic": channel.topic, "schema_name": channel.schema_name, "schema": channel.schema}
        ).encode()
        self._write(_CHANNEL.pack(b"C", len(doc)) + doc, force=True)

    def send(self, messages: list[tuple[str, bytes, int]]) -> None:
        """Hand a batch of (topic, JSON, log time ns) over; returns at once. When the server
        has not taken the last batch yet, its samples and poses are dropped and the rest is
        kept for the next (events, decisions, conditions: every one reaches the viewers)."""
        start = time.thread_time()
        if messages:
            if self._flush():
                self._send_batch(self._kept + messages)
                self._kept = []
            else:
                kept = [m for m in messages if m[0] not in _DROPPABLE]
                self.dropped += len(messages) - len(kept)
                self._kept.extend(kept)
                if len(self._kept) > MAX_KEPT:  # a server stuck for hours: the oldest go
                    self.dropped += len(self._kept) - MAX_KEPT
                    del self._kept[: len(self._kept) - MAX_KEPT]
        self.send_s += time.thread_time() - start

    def _send_batch(self, messages: list[tuple[str, bytes, int]]) -> None:
        blob = marshal.dumps(messages)
        self._write(_BATCH.pack(b"B", len(blob)) + blob)
        self.sent += len(messages)

    def _flush(self) -> bool:
        """Write what is left of the last batch; True when it all went."""
        if self._pending:
            try:
                n = os.write(self._fd, self._pending)
            except (BlockingIOError, BrokenPipeError, OSError):
                return False  # full (or gone): the viewers wait, never the campaign
            self._pending = self._pending[n:]
        return not self._pending

    def _write(self, record: bytes, force: bool = False) -> None:
        if self._pending and force:  # a channel's record is not dropped: it goes after
            self._pending = memoryview(bytes(self._pending) + record)
            return
        self._pending = memoryview(record)
        self._flush()

    def close(self) -> None:
        """Send what is left (waiting up to CLOSE_TIMEOUT_S for the server to take it: the
        campaign is over), then stop the server."""
        deadline = time.monotonic() + CLOSE_TIMEOUT_S
        while time.monotonic() < deadline:
            if not self._flush():
                with contextlib.suppress(OSError, ValueError):
                    select.select([], [self._fd], [], 0.05)
                continue
            if not self._kept:
                break
            self._send_batch(self._kept)
            self._kept = []
        with contextlib.suppress(OSError):
            self._pipe.close()
        try:
            self._proc.wait(timeout=3.0 + LINGER_S)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()

    def __enter__(self) -> LiveView:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --- the server's process -------------------------------------------------------------------


class _PolledPipe:
    """The server's end of the pipe, read every READ_PERIOD_S: the runner's writes then
    land in the pipe's buffer without waking this process each time."""

    def __init__(self, stream: BinaryIO, idle: Callable[[], None] = lambda: None) -> None:
        self._fd = stream.fileno()
        os.set_blocking(self._fd, False)
        self._buffer = bytearray()
        self._ended = False
        self._idle = idle  # called while waiting: a late subscriber is answered at once

    def read(self, n: int) -> bytes | None:
        """Exactly n bytes, waiting for them; None at the end of the stream."""
        while len(self._buffer) < n:
            if self._ended:
                return None
            try:
                chunk = os.read(self._fd, _PIPE_BYTES)
            except BlockingIOError:
                self._idle()
                time.sleep(READ_PERIOD_S)
                continue
            if not chunk:
                self._ended = True
            self._buffer += chunk
        data = bytes(self._buffer[:n])
        del self._buffer[:n]
        return data


class _Latched:
    """What a late subscriber gets first: the latest message of each state-like channel (of
    /cts/conditions, the latest of each kind) and every /cts/markers message."""

    def __init__(self) -> None:
        self.messages: dict[tuple[str, str], list[tuple[bytes, int]]] = {}

    def keep(self, topic: str, data: bytes, t: int) -> None:
        if topic in _ALL:
            self.messages.setdefault((topic, ""), []).append((data, t))
        elif topic in _LAST:
            self.messages[(topic, _kind(topic, data))] = [(data, t)]

    def of(self, topic: str) -> list[tuple[bytes, int]]:
        found = [m for (t, _), kept in self.messages.items() if t == topic for m in kept]
        return sorted(found, key=lambda m: m[1])


def _kind(topic: str, data: bytes) -> str:
    """The kind a latest message is kept by: a conditions message's (acknowledged or
    measured), else one for the channel."""
    if topic != CONDITIONS.topic:
        return ""
    try:
        return str(json.loads(data).get("kind", "acknowledged"))
    except (ValueError, AttributeError):
        return ""


class Subscriptions:
    """What one client's subscriptions may cost the server: each client has a budget of
    subscription changes (SUBSCRIPTION_BURST, refilled at SUBSCRIPTION_RATE a second); a
    client beyond it is ignored (its subscribing sends nothing again) until the budget
    refills. The latched messages a late subscriber gets are sent again at most once every
    RESEND_PERIOD_S per topic, however many clients subscribe meanwhile."""

    def __init__(self) -> None:
        self._budget: dict[int, tuple[float, float]] = {}  # client -> (tokens, at)
        self._due: dict[str, float] = {}  # topic -> when it may be sent again
        self.pending: set[str] = set()
        self.ignored = 0  # subscription changes beyond a client's budget

    def change(self, client: int, topic: str | None, now: float) -> None:
        """A subscribe (topic: what to send again) or an unsubscribe (None) by a client."""
        tokens, at = self._budget.get(client, (SUBSCRIPTION_BURST, now))
        tokens = min(SUBSCRIPTION_BURST, tokens + (now - at) * SUBSCRIPTION_RATE)
        if tokens < 1:
            self._budget[client] = (tokens, now)
            self.ignored += 1
            return
        self._budget[client] = (tokens - 1, now)
        if topic is not None:
            self.pending.add(topic)

    def due(self, now: float) -> list[str]:
        """The topics to send again now (each at most once every RESEND_PERIOD_S)."""
        topics = [t for t in self.pending if self._due.get(t, 0.0) <= now]
        for topic in topics:
            self.pending.discard(topic)
            self._due[topic] = now + RESEND_PERIOD_S
        return sorted(topics)


def serve(host: str, port: int, stream: BinaryIO, out: Any) -> int:
    """Serve the records read from `stream` until it ends; `ok PORT` on `out` once listening."""
    with contextlib.suppress(OSError):
        os.nice(SERVER_NICENESS)  # the campaign before any viewer, whatever a client does
    try:
        import threading

        import foxglove

        subscriptions = Subscriptions()
        lock = threading.Lock()  # the SDK calls the listener on its own threads

        class Listener(foxglove.websocket.ServerListener):
            def on_subscribe(self, client: Any, channel: Any) -> None:
                resent = channel.topic if channel.topic in (*_LAST, *_ALL) else None
                with lock:
                    subscriptions.change(client.id, resent, time.monotonic())

            def on_unsubscribe(self, client: Any, channel: Any) -> None:
                with lock:
                    subscriptions.change(client.id, None, time.monotonic())

        context = foxglove.Context()
        server = foxglove.start_server(
            name="cts",
            host=host,
            port=port,
            capabilities=[],
            server_listener=Listener(),
            context=context,
        )
    except Exception as exc:  # the SDK's error: the port is taken, the host is not ours
        print(f"error {exc}", file=out, flush=True)
        return 1
    print(f"ok {server.port}", file=out, flush=True)
    channels: dict[str, Any] = {}
    latched = _Latched()

    def answer_subscribers() -> None:
        """The state, to the channels a client just subscribed to (the SDK's threads queued
        them, within each client's budget; this one logs, each topic at most once every
        RESEND_PERIOD_S): called between records and while the pipe is quiet."""
        with lock:
            again = subscriptions.due(time.monotonic())
        for topic in again:
            for data, t in latched.of(topic):
                channels[topic].log(data, log_time=t)

    pipe = _PolledPipe(stream, answer_subscribers)
    try:
        while (head := pipe.read(_CHANNEL.size)) is not None:
            kind, n = _CHANNEL.unpack(head)
            body = pipe.read(n)
            if body is None:
                break
            answer_subscribers()
            if kind == b"C":
                doc = json.loads(body)
                schema = foxglove.Schema(
                    name=doc["schema_name"],
                    encoding="jsonschema",
                    data=json.dumps(doc["schema"]).encode(),
                )
                channels[doc["topic"]] = foxglove.Channel(
                    doc["topic"], schema=schema, message_encoding="json", context=context
                )
                continue
            for topic, data, t in marshal.loads(body):
                latched.keep(topic, data, t)
                channel = channels.get(topic)
                if channel is not None:
                    channel.log(data, log_time=t)
        # The campaign is over: the last messages reach the viewers (and a late one the
        # state) before the server stops.
        end = time.monotonic() + LINGER_S
        while time.monotonic() < end:  # (a subscriber kept waiting by the resend period too)
            answer_subscribers()
            time.sleep(READ_PERIOD_S)
    finally:
        _stop_within(server, STOP_TIMEOUT_S)
    return 0


def _stop_within(server: Any, timeout_s: float) -> None:
    """The SDK server's stop, never longer than `timeout_s`. With a client flooding it with
    subscription changes, its stop waits on callbacks into this process that do not end
    (measured: it never returned, and the campaign's close waited its whole timeout and
    then killed the server): then the process ends and the OS closes the connections."""
    import threading

    done = threading.Event()

    def stop() -> None:
        server.stop()
        done.set()

    threading.Thread(target=stop, name="stop", daemon=True).start()
    if not done.wait(timeout_s):
        sys.stdout.flush()
        os._exit(0)


def main(argv: list[str]) -> int:
    """The server's process: `HOST PORT` (started by LiveView, `server_command`)."""
    return serve(argv[0], int(argv[1]), sys.stdin.buffer, sys.stdout)


if __name__ == "__main__":  # python -m campaign.log.live HOST PORT
    sys.exit(main(sys.argv[1:]))
