"""The retry loop the serial and CAN links share (`drivers.link.RetryingLink`), on a
scripted wire: what each kind of received frame makes the loop do."""

import pytest

from drivers.can.link import CanLink
from drivers.link import RESEND, ReplyTimeout, RetryingLink
from drivers.messages import ACK, Command, FrameError, Nak, Op, Reply
from drivers.serial.link import SerialLink
from drivers.sim.link import SimLink

BAD_CRC = object()
GARBAGE = object()
LATE = object()


class ScriptedLink(RetryingLink[str, object]):
    """Each attempt reads the next list of `script`; an exhausted list is the deadline."""

    def __init__(self, script, retries=3):
        super().__init__("scripted", reply_timeout_s=1.0, retries=retries, heartbeat_period_s=None)
        self.script = list(script)
        self.sent: list[str] = []
        self.estops = 0
        self._incoming: list[object] = []

    def _encode(self, seq, command):
        return [f"{seq}:{command.op.name}:a", f"{seq}:{command.op.name}:b"]

    def _send(self, frame):
        self.sent.append(frame)
        if frame.endswith(":b"):
            self._incoming = list(self.script.pop(0)) if self.script else []

    def _receive(self, deadline):
        return self._incoming.pop(0) if self._incoming else None

    def _reply_reader(self, seq, command):
        def read(frame):
            if frame is BAD_CRC:
                raise FrameError("CRC mismatch", Nak.CRC)
            if frame is GARBAGE:
                raise FrameError("not a frame")
            if frame is LATE:
                return None
            return frame

        return read

    def _send_estop_frame(self):
        self.estops += 1
        raise OSError("the port is gone")


def test_the_first_reply_is_returned():
    link = ScriptedLink([[ACK]])
    assert link.transact(Command(Op.HOME)) is ACK
    assert link.sent == ["1:HOME:a", "1:HOME:b"]


def test_invalid_and_late_frames_are_ignored_within_one_attempt():
    reply = Reply(nak=Nak.BUSY)
    link = ScriptedLink([[GARBAGE, LATE, reply]])
    assert link.transact(Command(Op.MOVE, (1, 2, 3))) is reply
    assert len(link.sent) == 2  # no resend


def test_a_bad_crc_or_a_resend_request_resends_at_once():
    link = ScriptedLink([[BAD_CRC, ACK], [RESEND, ACK], [ACK]])
    assert link.transact(Command(Op.STATUS)) is ACK
    # A read-only exchange carries the host's own count (0 first), one number for all.
    assert link.sent == ["0:STATUS:a", "0:STATUS:b"] * 3


def test_silence_after_every_retry_raises_reply_timeout_with_the_corrupt_count():
    link = ScriptedLink([[BAD_CRC], [], [BAD_CRC, ACK], [ACK]], retries=2)
    with pytest.raises(ReplyTimeout) as info:
        link.transact(Command(Op.STATUS))
    assert info.value.corrupt_frames == 2
    assert len(link.sent) == 6  # three attempts
    assert link.transact(Command(Op.STOP)) is ACK  # read-only: NEXT was not consumed
    assert link.sent[-1] == "1:STOP:b"


def test_the_e_stop_never_raises():
    link = ScriptedLink([])
    link.send_estop()
    assert link.estops == 1


def test_every_link_uses_the_shared_loop():
    assert issubclass(SerialLink, RetryingLink) and issubclass(CanLink, RetryingLink)
    assert SerialLink.transact is RetryingLink.transact is CanLink.transact
    assert issubclass(SimLink, RetryingLink)  # the in-process one: the same host rules
    assert SimLink.probe is RetryingLink.probe
