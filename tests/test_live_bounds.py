"""What one live-view client can cost (issue 26, item 15).

A client looping subscribe/unsubscribe on /cts/markers and /cts/scene made the server send
every latched marker again at each subscribe, to every viewer, and drove it to 76 % of a
core. Each client now has a budget of subscription changes (beyond it, it is ignored), the
latched messages go again at most once a period per topic, and the server runs niced below
the campaign. What it costs the campaign in time is bench/live_view.py's figure.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from campaign.log import live
from campaign.log.channels import ALL_CHANNELS, MARKERS, SAMPLE

HERE = Path(__file__).parent


def test_a_client_beyond_its_budget_of_subscription_changes_is_ignored():
    s = live.Subscriptions()
    burst = int(live.SUBSCRIPTION_BURST)
    for k in range(10 * burst):
        s.change(1, MARKERS.topic if k % 2 == 0 else None, now=0.0)
    assert s.ignored == 9 * burst
    assert s.due(0.0) == [MARKERS.topic]  # however many subscribes: one resend
    s.change(2, MARKERS.topic, now=0.0)  # another client has its own budget
    assert s.due(0.5) == [] and s.pending == {MARKERS.topic}  # not again within the period
    assert s.due(live.RESEND_PERIOD_S) == [MARKERS.topic]
    s.change(1, "/cts/scene", now=0.05)  # still out of budget: a refill of half a change
    assert s.pending == set()
    s.change(1, "/cts/scene", now=1.0)  # refilled at SUBSCRIPTION_RATE a second
    assert s.pending == {"/cts/scene"}


def test_a_looping_client_makes_the_server_send_nothing_twice_to_the_others():
    """A viewer subscribed to /cts/markers gets each latched marker again only when the
    period allows, not once per subscribe of the looping client; the server yields the CPU."""
    pytest.importorskip("foxglove")
    markers = 50
    with live.LiveView("127.0.0.1", 0) as view:
        assert os.getpriority(os.PRIO_PROCESS, view._proc.pid) >= live.SERVER_NICENESS
        viewer = subprocess.Popen(
            [sys.executable, str(HERE / "live_client.py"), str(view.port)],
            stdout=subprocess.PIPE,
            text=True,
        )
        for channel in ALL_CHANNELS:
            view.register(channel)
        marker = json.dumps({"deletions": [], "entities": []}).encode()
        view.send([(MARKERS.topic, marker, k) for k in range(markers)])
        time.sleep(1.0)  # the viewer connects and subscribes: it gets the markers again
        churn_start_s = time.monotonic()
        churn = subprocess.Popen(
            [sys.executable, str(HERE / "live_churn_client.py"), str(view.port), "2"],
            stdout=subprocess.PIPE,
            text=True,
        )
        deadline = time.monotonic() + 60  # the client loops 2 s: never wait for ever
        while churn.poll() is None and time.monotonic() < deadline:
            view.send([(SAMPLE.topic, b'{"run": "R"}', time.time_ns())])  # as a campaign's
            time.sleep(0.2)
        if churn.poll() is None:
            churn.kill()
            viewer.kill()
            pytest.fail("the looping client did not end within 60 s (blocked in its websockets)")
        churned = json.loads(churn.communicate(timeout=60)[0])
        churn_s = time.monotonic() - churn_start_s  # its start under load included
    seen = json.loads(viewer.communicate(timeout=60)[0])["received"]
    assert churned["changes"] > 10 * live.SUBSCRIPTION_BURST  # it really looped
    # The viewer's own subscribe, then at most one resend per period while the client
    # loops (as long as it ran: a loaded machine starts it late), and one at its end.
    periods = 2 + math.ceil(churn_s / live.RESEND_PERIOD_S)
    assert markers <= seen.get(MARKERS.topic, 0) <= markers * periods, seen


def test_a_looping_client_never_keeps_the_server_from_ending_at_the_close():
    """With a client looping subscribe/unsubscribe, the SDK's stop never returned: the
    campaign's close waited its whole timeout (3.5 s) and then killed the server (-9). The
    server now ends by itself once its stop has had STOP_TIMEOUT_S."""
    pytest.importorskip("foxglove")
    view = live.LiveView("127.0.0.1", 0)
    churn = subprocess.Popen(
        [sys.executable, str(HERE / "live_churn_client.py"), str(view.port), "30"],
        stdout=subprocess.DEVNULL,
    )
    try:
        for channel in ALL_CHANNELS:
            view.register(channel)
        deadline = time.monotonic() + 30
        while not _connected(view) and time.monotonic() < deadline:
            view.send([(SAMPLE.topic, b'{"run": "R"}', time.time_ns())])
            time.sleep(0.1)
        assert _connected(view), "the looping client never connected"
        time.sleep(1.0)  # it loops
        view.close()
        assert view.returncode == 0  # it ended itself, not killed by the close
    finally:
        churn.kill()
        churn.wait(timeout=10)


def _connected(view: live.LiveView) -> bool:
    """Whether a TCP connection to the view's port is established (Linux's /proc/net/tcp:
    local port in hex, state 01), so that the test cannot pass before the client loops."""
    port = f":{view.port:04X}"
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with open(table) as rows:
            for row in rows.readlines()[1:]:
                fields = row.split()
                if fields[1].endswith(port) and fields[3] == "01":
                    return True
    return False
