"""Fault scenarios on every backend: each raises its typed error, leaves the movers
stopped, and is followed by no further motion command on the wire."""

import pytest
from backends import BACKENDS, WIRED, device_still, start, wait_until

from cts_core.steps import StepTargets
from drivers.errors import (
    CorruptLink,
    DriverFailed,
    DriverTimeout,
    HeartbeatLost,
    LimitSwitchTripped,
    LinkLost,
    PresenceTripped,
    Stall,
)
from drivers.messages import Op
from drivers.sim.faults import StallAt, SwitchAt
from drivers.status import Fault, State

# 10 mm -> 60 mm on X, with the Y movers along: 10+ s of rig time.
FAR = StepTargets(dx_steps=12000, dyf_steps=2000, dym_steps=4000)
SHORT = StepTargets(dx_steps=4000, dyf_steps=1000, dym_steps=1000)
MOTION = (Op.MOVE, Op.HOME)


@pytest.fixture(params=BACKENDS)
def backend(request):
    rigged = start(request.param)
    yield rigged
    rigged.close()


def assert_latched_and_silent(rigged, mark):
    """No motion command went out after `mark`, and a new move is refused without sending."""
    assert not [op for op in rigged.ops_since(mark) if op in MOTION]
    before = len(rigged.sent)
    with pytest.raises(DriverFailed):
        rigged.driver.move_to(SHORT)
    # Nothing from the refused call: only the heartbeat thread may have spoken meanwhile.
    assert [c for c in rigged.sent[before:] if c.op is not Op.HEARTBEAT] == []
    assert device_still(rigged.device)


def test_limit_switch_trip_stops_at_the_switch(backend):
    backend.device.model.inject(SwitchAt("dyf_max", 0.3))
    op = backend.driver.move_to(FAR)
    mark = len(backend.sent)
    with pytest.raises(LimitSwitchTripped) as info:
        op.wait(timeout_s=60)
    assert info.value.axis == "dyf"
    st = backend.device.status()
    assert st.state is State.FAULT and st.fault is Fault.LIMIT and st.switches.dyf_max
    # Halted where the switch tripped: 30 % of the straight line from (2000, 0, 0).
    assert int(st.steps.dx_steps) == pytest.approx(2000 + 0.3 * 10000, abs=2)
    assert int(st.steps.dym_steps) == pytest.approx(0.3 * 4000, abs=2)
    assert_latched_and_silent(backend, mark)


def test_stall_is_detected_and_loses_the_reference(backend):
    backend.device.model.inject(StallAt("dx", 0.4))
    op = backend.driver.move_to(FAR)
    mark = len(backend.sent)
    with pytest.raises(Stall) as info:
        op.wait(timeout_s=60)
    assert info.value.axis == "dx"
    assert backend.device.status().fault is Fault.STALL
    model = backend.device.model
    # The carriage stopped at 40 %, the motor ran on by the detection tolerance.
    carriage_dx = float(model.carriage_mm()[0])
    assert carriage_dx == pytest.approx(10.0 + 0.4 * 50.0, abs=0.02)
    assert_latched_and_silent(backend, mark)
    assert backend.driver.reset_fault().state is State.UNREFERENCED


@pytest.mark.parametrize("kind", BACKENDS)
def test_presence_sensor_halts_the_move(kind):
    # The sensor is set from the test's thread while the move runs: at a tenth of the
    # usual speed-up the move lasts over half a second of wall time, so a loaded machine cannot let
    # it end before the sensor is set (the test ends as soon as it trips).
    backend = start(kind, scale=20.0)
    try:
        op = backend.driver.move_to(FAR)
        mark = len(backend.sent)
        backend.device.model.presence = True
        with pytest.raises(PresenceTripped):
            op.wait(timeout_s=60)
        assert backend.device.status().fault is Fault.PRESENCE
        assert_latched_and_silent(backend, mark)
    finally:
        backend.close()


@pytest.mark.parametrize("kind", BACKENDS)
def test_lost_replies_to_a_move_raise_timeout_and_e_stop(kind):
    rigged = start(kind, scale=1.0)
    try:
        # No heartbeat meanwhile: its reply would take one of the drops (the probes and
        # resends feed the device's 3 s watchdog).
        rigged.driver.heartbeat_enabled = False
        # The link held from before the fault to the end of the move's retries: a heartbeat
        # already on its way is answered first, and one that had passed its check before the
        # switch finds the link failed when it gets its turn, so it never goes on the wire.
        with rigged.driver.holding_link():
            # The first try, and all three retries with the STATUS asked before each.
            rigged.device.link_faults.drop_replies = 7
            mark = len(rigged.sent)
            with pytest.raises(DriverTimeout):
                rigged.driver.move_to(FAR)
        # The device got the move (the ack was lost), resends were not re-executed,
        # and the host's e-stop halted it.
        assert rigged.ops_since(mark) == [Op.MOVE] + [Op.STATUS, Op.MOVE] * 3 + [Op.HEARTBEAT]
        assert rigged.device.model.moves_started[-1] == (12000, 2000, 4000)
        assert len(rigged.device.model.moves_started) == 1
        wait_until(lambda: rigged.device.model.state is State.ESTOP, what="e-stop")
        assert_latched_and_silent(rigged, mark + 7)  # after the resends
    finally:
        rigged.close()


def test_corrupted_replies_raise_corrupt_link_and_e_stop(backend):
    op = backend.driver.move_to(FAR)
    mark = len(backend.sent)
    backend.device.link_faults.corrupt_replies = 4
    with pytest.raises(CorruptLink):
        op.wait(timeout_s=60)
    wait_until(lambda: backend.device.model.state is State.ESTOP, what="e-stop")
    assert_latched_and_silent(backend, mark)


def test_one_corrupted_reply_is_retried_transparently(backend):
    backend.device.link_faults.corrupt_replies = 1
    st = backend.driver.move_to(SHORT).wait(timeout_s=60)
    assert (int(st.steps.dx_steps), int(st.steps.dyf_steps), int(st.steps.dym_steps)) == (
        4000,
        1000,
        1000,
    )
    assert backend.device.model.moves_started == [(4000, 1000, 1000)]


@pytest.mark.parametrize("kind", WIRED)
def test_link_lost_mid_move(kind):
    # Real time and a 10 s move: the device's watchdog (0.3 s) stops it mid-way.
    rigged = start(kind, scale=1.0, heartbeat_timeout_s=0.3)
    try:
        op = rigged.driver.move_to(FAR)
        mark = len(rigged.sent)
        rigged.device.link_faults.lose_link_after_commands = 2
        with pytest.raises(LinkLost):
            op.wait(timeout_s=60)
        wait_until(lambda: device_still(rigged.device), what="device stopped")
        st = rigged.device.status()
        assert st.fault is Fault.HEARTBEAT and st.state is State.FAULT
        assert int(st.steps.dx_steps) < 12000  # stopped on the way
        assert_latched_and_silent(rigged, mark)
    finally:
        rigged.close()


@pytest.mark.parametrize("kind", ("serial-pty", "serial-tcp"))
def test_port_closing_mid_move_is_link_lost(kind):
    rigged = start(kind, scale=1.0, heartbeat_timeout_s=0.3)
    try:
        op = rigged.driver.move_to(FAR)
        mark = len(rigged.sent)
        rigged.server.disconnect()
        with pytest.raises(LinkLost):
            op.wait(timeout_s=60)
        wait_until(lambda: device_still(rigged.device), what="device stopped")
        assert int(rigged.device.status().steps.dx_steps) < 12000
        assert_latched_and_silent(rigged, mark)
    finally:
        rigged.close()


@pytest.mark.parametrize("kind", WIRED)
def test_heartbeat_loss_stops_the_movers(kind):
    rigged = start(kind, scale=1.0, heartbeat_timeout_s=0.3)
    try:
        rigged.driver.heartbeat_enabled = False  # a frozen host: nothing on the wire
        op = rigged.driver.move_to(FAR)
        mark = len(rigged.sent)
        wait_until(lambda: rigged.device.model.state is State.FAULT, what="watchdog")
        with pytest.raises(HeartbeatLost):
            op.wait(timeout_s=60)
        st = rigged.device.status()
        assert st.fault is Fault.HEARTBEAT and int(st.steps.dx_steps) < 12000
        assert_latched_and_silent(rigged, mark)
    finally:
        rigged.close()


@pytest.mark.parametrize("kind", WIRED)
def test_a_link_loss_seen_first_by_the_heartbeat_reaches_the_caller_once(kind):
    rigged = start(kind, heartbeat_timeout_s=0.3)
    try:
        mark = len(rigged.sent)
        rigged.device.link_faults.lose_link_after_commands = 0
        wait_until(lambda: rigged.driver.link_failed, what="heartbeat failure")
        with pytest.raises(LinkLost):
            rigged.driver.status()
        with pytest.raises(DriverFailed):
            rigged.driver.status()
        assert set(rigged.ops_since(mark)) == {Op.HEARTBEAT}
        assert_latched_and_silent(rigged, mark)
    finally:
        rigged.close()
