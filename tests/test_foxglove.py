"""The rig in Foxglove: the scene and frames in every log, valid against Foxglove's published
JSON Schemas, and the live view over the Foxglove WebSocket protocol during a --yes run."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from runner_support import POINTS, write_matrix

from campaign.log.channels import foxglove_schema
from campaign.log.foxglove_scene import scene_update, sting_points_mm, triangulate
from campaign.log.live import LiveAddressError, parse_address
from campaign.log.reader import read_log
from campaign.log.writer import LIVE_THINNED_PERIOD_NS
from campaign.runner import AutoOperator, RunRequest, run_campaign
from cts_core.clearance import store_vertices
from cts_core.kinematics import inverse, nodes
from cts_core.scene import scene_for
from schemas.rig import load_rig

REPO = Path(__file__).parent.parent
SCHEMA_OF = {
    "foxglove.SceneUpdate": "SceneUpdate",
    "foxglove.FrameTransform": "FrameTransform",
    "foxglove.Log": "Log",
}


@pytest.fixture(scope="module")
def live_run(tmp_path_factory):
    """One --yes campaign on sim:inf served live to the clients of tests/live_client.py, a
    process of their own: one receives, one subscribes and never reads."""
    from campaign.log import live

    folder = tmp_path_factory.mktemp("fox")
    views = []
    init = live.LiveView.__init__
    # The client starts with the campaign, as before, and learns the port the server got
    # (port 0: the system's choice) the moment it listens: no port picked beforehand that
    # another test's socket could take meanwhile.
    client = subprocess.Popen(
        [sys.executable, str(Path(__file__).with_name("live_client.py")), "-"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert client.stdin is not None

    def keep(self, *args, **kwargs):
        init(self, *args, **kwargs)
        views.append(self)
        client.stdin.write(f"{self.port}\n")
        client.stdin.flush()

    request = RunRequest(
        matrix=write_matrix(folder),
        rig=None,
        driver="sim:inf",
        log=folder / "run.mcap",
        operator=AutoOperator(simulator=True),
        yes=True,
        live="127.0.0.1:0",
    )
    try:
        with pytest.MonkeyPatch.context() as patch:
            patch.setattr(live.LiveView, "__init__", keep)
            run_campaign(request)
        out, _ = client.communicate(timeout=60)
    finally:
        if client.poll() is None:  # the run failed before the client could finish
            client.kill()
            client.wait()
    report = json.loads(out.strip().splitlines()[-1])
    return read_log(folder / "run.mcap"), report, views[0]


@pytest.fixture(scope="module")
def logged(live_run):
    return live_run[0]


def _quat_rotate(q: dict, v: np.ndarray) -> np.ndarray:
    w, u = q["w"], np.array([q["x"], q["y"], q["z"]])
    return v + 2 * w * np.cross(u, v) + 2 * np.cross(u, np.cross(u, v))


def test_every_foxglove_message_is_valid_against_the_published_schema(logged):
    validators = {
        name: jsonschema.Draft202012Validator(foxglove_schema(file))
        for name, file in SCHEMA_OF.items()
    }
    for schema in validators.values():
        jsonschema.Draft202012Validator.check_schema(schema.schema)
    counted = {}
    for topic in (
        "/cts/scene",
        "/cts/markers",
        "/cts/frame",
        "/cts/pose",
        "/cts/pose/commanded",
        "/foxglove/log",
    ):
        messages = logged.decode(topic)
        assert messages, topic
        kind = {
            "/cts/scene": "foxglove.SceneUpdate",
            "/cts/markers": "foxglove.SceneUpdate",
            "/foxglove/log": "foxglove.Log",
        }.get(topic, "foxglove.FrameTransform")
        for message in messages:
            validators[kind].validate(message)
        counted[topic] = len(messages)
    assert counted["/cts/markers"] == POINTS  # one per decision, all accepted
    assert counted["/cts/scene"] == counted["/cts/frame"] >= 2  # at least once per theta
    assert counted["/cts/pose/commanded"] == len(logged.decode("/cts/command"))  # one per leg


def test_the_log_registers_the_published_schemas_for_the_foxglove_channels(logged):
    from mcap.reader import make_reader

    with open(logged.path, "rb") as f:
        summary = make_reader(f).get_summary()
    by_topic = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
    for topic in ("/cts/scene", "/cts/markers", "/cts/frame", "/cts/pose", "/cts/pose/commanded"):
        schema = by_topic[topic]
        assert json.loads(schema.data) == foxglove_schema(SCHEMA_OF[schema.name]), topic
    assert by_topic["/cts/point"].name == "cts.PointDecision"


def test_the_pitch_plane_stands_upright_model_y_is_world_z(logged):
    frame = logged.decode("/cts/frame")[0]
    assert (frame["parent_frame_id"], frame["child_frame_id"]) == ("world", "cts_model_frame")
    q = frame["rotation"]
    np.testing.assert_allclose(_quat_rotate(q, np.array([1.0, 0, 0])), [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(_quat_rotate(q, np.array([0, 1.0, 0])), [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(_quat_rotate(q, np.array([0, 0, 1.0])), [0, -1, 0], atol=1e-12)


def test_the_store_frame_puts_the_outline_where_the_collision_check_does():
    rig = load_rig("ttp")
    scene = scene_for(rig)
    x, y, alpha = 40.0, -25.0, 6.0
    from campaign.log.foxglove_scene import encode_pose_frame

    frame = json.loads(encode_pose_frame(0, "store", x, y, alpha))
    body = np.c_[scene.store.vertices_mm, np.zeros(len(scene.store.vertices_mm))] / 1000
    t = frame["translation"]
    offset = np.array([t["x"], t["y"], t["z"]])
    drawn = np.array([_quat_rotate(frame["rotation"], v) for v in body]) + offset
    checked = store_vertices(scene, np.array([[x, y]]), np.array([alpha]))[0] / 1000
    np.testing.assert_allclose(drawn[:, :2], checked, atol=1e-9)
    assert np.all(drawn[:, 2] == 0)


@pytest.mark.parametrize("theta", [0.0, 4.0, -6.0])
def test_the_sting_drawn_in_the_store_frame_meets_p2_and_p1_of_the_kinematics(theta):
    rig = load_rig("ttp")
    scene = scene_for(rig)
    x, y, alpha = 30.0, -30.0, 3.0
    m = inverse(x, y, alpha, theta, rig.geometry)
    n = nodes(m.dx_mm, m.dyf_mm, m.dym_mm, theta, rig.geometry)
    a = math.radians(alpha)
    rot = np.array([[math.cos(a), math.sin(a)], [-math.sin(a), math.cos(a)]])  # body -> model
    pm, p2, p1 = (np.array([x, y]) + rot @ np.array(p) for p in sting_points_mm(scene, theta))
    np.testing.assert_allclose(pm, [float(n.pm_x_mm), float(n.pm_y_mm)], atol=1e-6)
    np.testing.assert_allclose(p2, [float(n.p2_x_mm), float(n.p2_y_mm)], atol=1e-6)
    np.testing.assert_allclose(p1, [float(n.p1_x_mm), float(n.p1_y_mm)], atol=1e-6)


def test_the_scene_holds_walls_parent_store_sting_and_the_commanded_outline():
    rig = load_rig("ttp")
    scene = scene_for(rig)
    update = scene_update(scene, 0.0, 123)
    ids = {e["id"]: e for e in update["entities"]}
    assert set(ids) == {
        "walls",
        *(b.name for b in scene.model.parent),
        "store",
        "sting",
        "store commanded",
    }
    walls = ids["walls"]["cubes"]
    s, hole = scene.model.section, scene.model.access_hole
    assert len(walls) == 3  # the floor and the two plates either side of the access hole
    upper = sorted(walls[1:], key=lambda c: c["pose"]["position"]["x"])
    up_end = upper[0]["pose"]["position"]["x"] + upper[0]["size"]["x"] / 2
    down_start = upper[1]["pose"]["position"]["x"] - upper[1]["size"]["x"] / 2
    assert (up_end, down_start) == pytest.approx((hole.x_min_mm / 1000, hole.x_max_mm / 1000))
    floor_top = walls[0]["pose"]["position"]["y"] + walls[0]["size"]["y"] / 2
    assert floor_top == pytest.approx(s.floor_y_mm / 1000)
    assert ids["store"]["frame_id"] == "store" and ids["store"]["frame_locked"]
    assert ids["store commanded"]["frame_id"] == "store_commanded"
    mesh = ids["store"]["triangles"][0]
    k = len(scene.store.vertices_mm)
    # A closed solid: faces (2 (k - 2) triangles, fewer where vertices are collinear) and
    # 2 k side triangles, every index a vertex of the top or bottom outline.
    assert len(mesh["points"]) == 2 * k and max(mesh["indices"]) == 2 * k - 1
    assert len(mesh["indices"]) % 3 == 0 and len(mesh["indices"]) // 3 <= 2 * (k - 2) + 2 * k


def test_ear_clipping_covers_a_concave_polygon_exactly():
    v = np.array([(0, 0), (4, 0), (4, 4), (2, 1), (0, 4)], dtype=float)  # a notch at the top
    triangles = triangulate(v)

    def area(a, b, c):
        (ux, uy), (wx, wy) = v[b] - v[a], v[c] - v[a]
        return abs(ux * wy - uy * wx) / 2

    total = sum(area(*tri) for tri in triangles)
    assert len(triangles) == 3 and total == pytest.approx(16 - 6)
    assert sorted(triangulate(v[::-1])) != []  # clockwise works too


def test_the_markers_say_the_verdict_of_each_point(logged):
    points = logged.decode("/cts/point")
    markers = logged.decode("/cts/markers")
    for point, marker in zip(points, markers, strict=True):
        (e,) = marker["entities"]
        assert e["id"] == f"point {point['run']} {point['index']}"
        assert e["spheres"][0]["color"]["g"] > e["spheres"][0]["color"]["r"]  # in tolerance
        assert e["spheres"][0]["pose"]["position"]["x"] == pytest.approx(
            point["measured"]["x_mm"] / 1000, abs=1e-6
        )
        assert e["texts"][0]["text"] == f"{point['run']}/{point['index']}"


@pytest.mark.parametrize(
    ("text", "address"),
    [
        ("8765", ("127.0.0.1", 8765)),
        ("0.0.0.0:9000", ("0.0.0.0", 9000)),
        ("[::1]:8765", ("::1", 8765)),
        ("localhost:0", ("localhost", 0)),
    ],
)
def test_the_live_address_binds_to_loopback_unless_a_host_is_given(text, address):
    assert parse_address(text) == address


@pytest.mark.parametrize("text", ["", "x", ":8765", "::1:8765", "1.2.3.4:99999", "h:-1"])
def test_a_bad_live_address_is_refused(text):
    with pytest.raises(LiveAddressError):
        parse_address(text)


# --- the live view ------------------------------------------------------------------------


def live_thinned(messages, period_ns=LIVE_THINNED_PERIOD_NS):
    """The log times of the messages a viewer gets of a thinned channel: the first, then
    each one at least `period_ns` after the last one taken."""
    taken, due = [], 0
    for t, _ in messages:
        if t >= due:
            taken.append(t)
            due = t + period_ns
    return taken


def test_a_live_client_receives_the_run_and_a_stalled_one_costs_the_campaign_nothing(
    live_run, capsys
):
    """A real client gets the run; a stalled one blocks nothing (no batch dropped)."""
    logged, report, view = live_run
    received = report["received"]
    assert report["capabilities"] == []  # read-only: no publishing, services or parameters
    assert received.get("/cts/point") == POINTS
    assert received.get("/cts/scene", 0) >= 1
    # /cts/pose reaches viewers at most 10 Hz of the host's clock (docs/log-format.md): the
    # client got every pose that rule passes from its first one on, but for the last batch
    # (the server may stop before sending it). A fixed count would be a bound on the
    # machine's speed: the poses are as many as the tenths of a second the campaign lasts.
    first = report["pose"]["timestamp"]
    since_first = [
        t
        for t in live_thinned(logged.messages["/cts/pose"])
        if t >= first["sec"] * 10**9 + first["nsec"]
    ]
    assert len(since_first) - 3 <= received.get("/cts/pose", 0) <= len(since_first)
    assert len(since_first) >= 2  # more than the first: a stream
    assert received.get("/cts/markers") == POINTS
    assert report["pose"]["child_frame_id"] == "store"
    # Every event reaches the client, `finished` too (issue 23 item 19): those from its
    # subscription on (the first one may be the latest one before it, sent on subscribing).
    got = [k for i, k in enumerate(report["events"]) if i == 0 or k != report["events"][i - 1]]
    kinds = [e["kind"] for e in logged.decode("/cts/event")]
    assert got and got[-1] == "finished"
    assert got == kinds[len(kinds) - len(got) :]
    messages = sum(len(m) for m in logged.messages.values())
    thinned = len(logged.messages["/cts/samples"]) + len(logged.messages["/cts/pose"])
    # Every message but the samples and poses beyond 10 Hz of the host's clock, none dropped.
    assert messages - thinned < view.sent < messages - 0.5 * thinned and view.dropped == 0
    # What it costs the campaign is bench/live_view.py's figure, not a timed test.
    assert logged.decode("/cts/point")[-1]["decision"] == "accepted"


def test_the_foxglove_layout_shows_only_what_the_log_has():
    """docs/foxglove-layout.json: the 3D scene, a plot per mover, the error per point, the
    log panel, the DAQ's reply and the tunnel's conditions measured against requested
    (issue 23 item 21); every topic and field it names is a channel of the log and its
    schema's, every filter a field of it with a value its schema allows."""
    from campaign.log.channels import ALL_CHANNELS

    layout = json.loads((REPO / "docs" / "foxglove-layout.json").read_text())
    panels = layout["configById"]
    kinds = sorted(name.split("!")[0] for name in panels)
    assert kinds == ["3D", "Plot", "Plot", "Plot", "Plot", "Plot", "RawMessages", "RosOut"]
    schemas = {c.topic: c.schema for c in ALL_CHANNELS}

    def checked(value):
        """A message path with its filter ({field=="value"}) checked and taken off."""
        topic, _, rest = value.partition(".")
        if "{" in topic:
            topic, _, where = topic.partition("{")
            field, literal = re.fullmatch(r'(\w+)=="([\w-]+)"\}', where).groups()
            node = schemas[topic]["properties"][field]
            assert literal in node["enum"], value
        return ".".join([topic, rest]) if rest else topic

    def has(schema, path):
        for key in path:
            options = schema.get("anyOf", [schema])
            schema = next(
                (o["properties"][key] for o in options if key in o.get("properties", {})), None
            )
            if schema is None:
                return False
        return True

    for name, config in panels.items():
        values = [series["value"] for series in config.get("paths", [])]
        values += [config["topicPath"]] if "topicPath" in config else []
        for value in values:
            topic, *fields = checked(value).split(".")
            assert topic in schemas and has(schemas[topic], fields), (name, value)
        for topic in config.get("topics", {}):
            assert topic in schemas, (name, topic)
    assert panels["RosOut!log"]["topicToRender"] == "/foxglove/log"
    # The DAQ panel: every acquisition's reply (status, named values, files, message).
    assert panels["RawMessages!daq"]["topicPath"] == '/cts/acquisition{phase=="done"}.reply'
    # The conditions panel: the measured Mach number and pressure against the requested.
    plotted = {series["value"] for series in panels["Plot!conditions"]["paths"]}
    assert plotted == {
        '/cts/conditions{kind=="measured"}.measured_mach',
        "/cts/conditions.mach",
        '/cts/conditions{kind=="measured"}.measured_pressure_bar',
        "/cts/conditions.pressure_bar",
    }

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])

    assert sorted(leaves(layout["layout"])) == sorted(panels)


def test_a_late_viewer_gets_the_state_at_once_while_the_campaign_waits(tmp_path):
    """Issue 23 item 19: a viewer that connects while the operator is at the decision
    prompt of R1 point 2 gets, at once (the campaign sends nothing meanwhile), the run's
    acknowledged conditions, the scene, the last decision and the last event, and every
    marker; then the campaign goes on and ends as usual."""
    from terminal_support import Terminal

    matrix = write_matrix(tmp_path)
    log = tmp_path / "run.mcap"
    args = [sys.executable, "-m", "campaign", "run", str(matrix), "--driver", "sim:inf"]
    term = Terminal([*args, "--log", str(log), "--live", "127.0.0.1:0"], cwd=tmp_path)
    term.expect("cts: live view (read-only) on ws://127.0.0.1:")
    term.expect(", open to")
    port = int(re.search(r"ws://127\.0\.0\.1:(\d+)", term.shown).group(1))
    term.expect("Type 'home' to reference them, or 'abort':")
    term.send("home")
    term.expect("Type 'go' when done, or 'abort':")
    term.send("go")
    term.expect("a[b]ort?")
    term.send("a")
    term.expect("a[b]ort?")  # R1 point 2: the campaign waits for the operator
    viewer = subprocess.run(
        [
            sys.executable,
            str(Path(__file__).with_name("live_client.py")),
            "--snapshot",
            "3",
            str(port),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert viewer.returncode == 0, viewer.stderr
    got = json.loads(viewer.stdout.strip().splitlines()[-1])
    assert [(c["run"], c.get("kind", "acknowledged")) for c in got["conditions"]] == [
        ("R1", "acknowledged")
    ]
    assert got["topics"]["/cts/scene"] == 1 and got["topics"]["/cts/frame"] == 1
    assert got["points"] == [["R1", 1]] and got["topics"]["/cts/markers"] == 1
    assert got["events"] == ["home"]  # the latest: `started`, then the homing
    assert got["topics"]["/foxglove/log"] == 1
    term.send("b")
    term.expect("Abort the campaign?")
    term.send("s")
    assert term.wait() == 1


def test_the_live_view_speaks_foxglove_sdk_v1_only():
    """Issue 23 item 20, as documented: the server (the Foxglove SDK's) accepts a viewer
    that offers `foxglove.sdk.v1` and refuses one that offers only the older
    `foxglove.websocket.v1` (a viewer from before the SDK: HTTP 400 at the handshake)."""
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    from campaign.log.live import LiveView

    with LiveView("127.0.0.1", 0) as view:
        url = f"ws://127.0.0.1:{view.port}"
        with connect(url, subprotocols=["foxglove.websocket.v1", "foxglove.sdk.v1"]) as ws:
            assert ws.subprotocol == "foxglove.sdk.v1"
        with pytest.raises(InvalidStatus) as info:
            connect(url, subprotocols=["foxglove.websocket.v1"], open_timeout=5)
        assert info.value.response.status_code == 400
    for page in ("README.md", "docs/log-format.md"):
        text = (REPO / page).read_text()
        assert "`foxglove.sdk.v1`" in text and "Lichtblick" in text, page
