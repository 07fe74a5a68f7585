"""A Foxglove WebSocket client for the live view's test, run as a process of its own so that
its work is not the campaign's: `python live_client.py PORT` connects (retrying until the
server listens; `-` for PORT: the first line of its stdin gives the port), opens a second
connection that subscribes to everything and then never reads (a stalled viewer), subscribes
to everything itself, tries to advertise a channel of its own (a read-only server refuses),
and prints one JSON line when the server closes: the messages received per topic, the first
/cts/pose, the server's capabilities."""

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
            elif isinstance(message, str):
                op = json.loads(message).get("op")
                received[f"op:{op}"] = received.get(f"op:{op}", 0) + 1
        hung.close()
    print(
        json.dumps(
            {"received": received, "pose": first_pose, "capabilities": info.get("capabilities")}
        ),
        flush=True,
    )


if __name__ == "__main__":
    main(int(sys.stdin.readline() if sys.argv[1] == "-" else sys.argv[1]))
