"""A hostile live-view client, a process of its own: `python live_churn_client.py PORT SECONDS`
connects (retrying until the server listens), then subscribes to and unsubscribes from
/cts/markers and /cts/scene as fast as it can for SECONDS, reading whatever comes, and
prints one JSON line: the subscription changes it sent and the messages it received per
topic (issue 26, item 15)."""

from __future__ import annotations

import json
import os
import sys
import time

from live_client import connected
from websockets.exceptions import ConnectionClosed

TOPICS = ("/cts/markers", "/cts/scene")


def main(port: int, seconds: float) -> None:
    ws = connected(port)
    changes, received, closed = 0, {t: 0 for t in TOPICS}, False
    with ws:
        ids: dict[int, str] = {}
        while len(ids) < len(TOPICS):
            message = ws.recv(timeout=10)
            if isinstance(message, str):
                doc = json.loads(message)
                if doc.get("op") == "advertise":
                    ids |= {c["id"]: c["topic"] for c in doc["channels"] if c["topic"] in TOPICS}
        by_subscription = dict(enumerate(ids, 1))
        stop = time.monotonic() + seconds
        subscribe = json.dumps(
            {
                "op": "subscribe",
                "subscriptions": [{"id": k, "channelId": c} for k, c in by_subscription.items()],
            }
        )
        unsubscribe = json.dumps({"op": "unsubscribe", "subscriptionIds": list(by_subscription)})
        try:
            while time.monotonic() < stop:
                ws.send(subscribe)
                ws.send(unsubscribe)
                changes += 2
                while True:  # whatever came meanwhile, without waiting
                    try:
                        message = ws.recv(timeout=0)
                    except TimeoutError:
                        break
                    if isinstance(message, bytes) and message[:1] == b"\x01":
                        topic = ids.get(
                            by_subscription.get(int.from_bytes(message[1:5], "little"), 0)
                        )
                        if topic:
                            received[topic] += 1
        except ConnectionClosed:
            closed = True
        # Said before the close, and no polite close: a hostile client may just go, and
        # websockets 14's close can wait for ever on a server it flooded.
        print(json.dumps({"changes": changes, "received": received, "closed": closed}), flush=True)
        os._exit(0)


if __name__ == "__main__":
    main(int(sys.argv[1]), float(sys.argv[2]))
