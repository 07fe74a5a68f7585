"""A Foxglove WebSocket client for the live view's test, run as a process of its own so that
its work is not the campaign's: `python live_client.py PORT` connects (retrying until the
server listens; `-` for PORT: the first line of its stdin gives the port), opens a second
connection that subscribes to everything and then never reads (a stalled viewer), subscribes
to everything itself, tries to advertise a channel of its own (a read-only server refuses),
and prints one JSON line when the server closes: the messages received per topic, the first
/cts/pose, the server's capabilities, and the events received (their kinds).

`python live_client.py --snapshot SECONDS PORT`: a viewer that connects late (the campaign
waits at a prompt): one connection, subscribed to everything, that reads for SECONDS and
prints what it got (per topic, the events, conditions and points)."""

from __future__ import annotations

import base64
import json
import os
import socket
import struct
import sys
import time

from websockets.sync.client import ClientConnection, connect

from campaign.log.channels import ALL_CHANNELS

PROTOCOL = "foxglove.sdk.v1"


def stalled(port: int, channel_ids: list[int]) -> socket.socket:
    s = socket.socket()
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    s.connect(("127.0.0.1", port))
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall(
        "GET / HTTP/1.1\r\nHost: localhost\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
        f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
        f"Sec-WebSocket-Protocol: {PROTOCOL}\r\n\r\n".encode()
    )
    text = json.dumps(
        {"op": "subscribe", "subscriptions": [{"id": i, "channelId": i} for i in channel_ids]}
    ).encode()
    mask = os.urandom(4)
    header = bytes([0x81, 0x80 | 126]) + struct.pack(">H", len(text))
    s.sendall(header + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(text)))
    return s


def connected(port: int) -> ClientConnection:
    """A connection to the server, retried until it listens (for 30 s at most)."""
    end = time.monotonic() + 30
    while True:
        try:
            return connect(f"ws://127.0.0.1:{port}", subprotocols=[PROTOCOL], open_timeout=1)
        except OSError:
            if time.monotonic() > end:
                raise
            time.sleep(0.01)


def main(port: int) -> None:
    ws = connected(port)
    with ws:
        info = json.loads(ws.recv(timeout=5))
        channels: dict[int, str] = {}
        while len(channels) < len(ALL_CHANNELS):  # every channel the log has
            message = json.loads(ws.recv(timeout=5))
            if message["op"] == "advertise":
                channels |= {c["id"]: c["topic"] for c in message["channels"]}
        hung = stalled(port, list(channels))
        ws.send(
            json.dumps(
                {"op": "subscribe", "subscriptions": [{"id": i, "channelId": i} for i in channels]}
            )
        )
        ws.send(
            json.dumps(
                {
                    "op": "advertise",
                    "channels": [
                        {"id": 1, "topic": "/cts/command", "encoding": "json", "schemaName": "x"}
                    ],
                }
            )
        )
        received: dict[str, int] = {}
        first_pose = None
        events: list[str] = []
        while True:
            try:
                message = ws.recv(timeout=30)
            except Exception:  # closed at the end of the campaign
                break
            if isinstance(message, bytes) and message[0] == 1:
                (sid,) = struct.unpack("<I", message[1:5])
                topic = channels[sid]
                received[topic] = received.get(topic, 0) + 1
                if topic == "/cts/pose" and first_pose is None:
                    first_pose = json.loads(message[13:])
                if topic == "/cts/event":
                    events.append(json.loads(message[13:])["kind"])
            elif isinstance(message, str):
                op = json.loads(message).get("op")
                received[f"op:{op}"] = received.get(f"op:{op}", 0) + 1
        hung.close()
    print(
        json.dumps(
            {
                "received": received,
                "pose": first_pose,
                "capabilities": info.get("capabilities"),
                "events": events,
            }
        ),
        flush=True,
    )


def subscribed(port: int) -> tuple[object, dict[int, str]]:
    """One connection with every channel the server advertised subscribed to."""
    ws = connect(f"ws://127.0.0.1:{port}", subprotocols=[PROTOCOL], open_timeout=5)
    ws.recv(timeout=5)  # serverInfo
    channels: dict[int, str] = {}
    while len(channels) < len(ALL_CHANNELS):
        message = json.loads(ws.recv(timeout=5))
        if message["op"] == "advertise":
            channels |= {c["id"]: c["topic"] for c in message["channels"]}
    subscriptions = [{"id": i, "channelId": i} for i in channels]
    ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
    return ws, channels


def snapshot(port: int, seconds: float) -> None:
    ws, channels = subscribed(port)
    received: dict[str, list[dict]] = {}
    end = time.monotonic() + seconds
    with ws:  # type: ignore[attr-defined]
        while (left := end - time.monotonic()) > 0:
            try:
                message = ws.recv(timeout=left)  # type: ignore[attr-defined]
            except TimeoutError:
                break
            if isinstance(message, bytes) and message[0] == 1:
                (sid,) = struct.unpack("<I", message[1:5])
                received.setdefault(channels[sid], []).append(json.loads(message[13:]))
    print(
        json.dumps(
            {
                "topics": {topic: len(m) for topic, m in received.items()},
                "events": [e["kind"] for e in received.get("/cts/event", [])],
                "conditions": received.get("/cts/conditions", []),
                "points": [(p["run"], p["index"]) for p in received.get("/cts/point", [])],
            }
        ),
        flush=True,
    )


if __name__ == "__main__":
    if sys.argv[1] == "--snapshot":
        snapshot(int(sys.argv[3]), float(sys.argv[2]))
    else:
        main(int(sys.stdin.readline() if sys.argv[1] == "-" else sys.argv[1]))
