"""Deterministic signals for the runner tests: a hook at every log write and every phase.

`Injector` counts hook events (the middle of every MCAP message record, the stop
command, each operator question, the log's finish) and raises real signals
(`signal.raise_signal`, whose Python handler runs before it returns) at chosen
events: the same as a Ctrl-C landing exactly there, without timing luck.
"""

from __future__ import annotations

import json
import signal
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

import mcap.records
import mcap.writer
from mcap.opcode import Opcode
from mcap.reader import make_reader
from runner_support import ScriptedOperator

from campaign.log.reader import read_log

INT, TERM = signal.SIGINT, signal.SIGTERM

# One point near the park position (short moves, few samples): a few dozen writes in all.
SHORT = """\
campaign: signals
runs:
  - id: R1
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 0
    settle_s: 0.05
    points:
      - {x_mm: 270, y_mm: -10, alpha_deg: 0}
"""
SHORT_HZ = 1.0  # samples per second


@dataclass
class Injector:
    """Raises `plan[n]` (signals, in order) at the n-th hook event (counted from 1)."""

    plan: dict[int, list[int]] = field(default_factory=dict)
    events: list[str] = field(default_factory=list)  # the phase of each hook event
    topics: dict[int, str] = field(default_factory=dict)

    def hook(self, phase: str) -> None:
        self.events.append(phase)
        raised: BaseException | None = None
        for signum in self.plan.get(len(self.events), ()):
            try:  # a signal that raises at once (at a question) does not stop the next one
                signal.raise_signal(signum)
            except BaseException as exc:  # re-raised below, after the others
                raised = exc
        if raised is not None:
            raise raised

    def first(self, phase: str) -> int:
        """The event number of the first hook event of this phase."""
        return self.events.index(phase) + 1


@contextmanager
def injecting(monkeypatch, injector: Injector) -> Iterator[Injector]:
    """Hooks in the MCAP writer: half-way through each message record, and in `finish`."""
    original_register = mcap.writer.Writer.register_channel
    original_finish = mcap.writer.Writer.finish

    def register_channel(self, topic, message_encoding, schema_id, metadata=None):
        channel_id = original_register(self, topic, message_encoding, schema_id, metadata or {})
        injector.topics[channel_id] = topic
        return channel_id

    def message_write(self, stream):
        stream.start_record(Opcode.MESSAGE)
        stream.write2(self.channel_id)
        stream.write4(self.sequence)
        # The record is half built here: a signal that interrupted now would tear it.
        phase = injector.topics.get(self.channel_id, "?")
        if phase == "/cts/samples":
            phase += ":" + json.loads(self.data)["phase"]
        injector.hook(phase)
        stream.write8(self.log_time)
        stream.write8(self.publish_time)
        stream.write(self.data)
        stream.finish_record()

    def finish(self):
        injector.hook("finish")
        return original_finish(self)

    monkeypatch.setattr(mcap.writer.Writer, "register_channel", register_channel)
    monkeypatch.setattr(mcap.records.Message, "write", message_write)
    monkeypatch.setattr(mcap.writer.Writer, "finish", finish)
    yield injector


class HookedDriver:
    """A driver whose stop (the first thing after a Ctrl-C) is a hook event; counts e-stops."""

    def __init__(self, driver, injector: Injector) -> None:
        self._driver, self._injector, self.estops = driver, injector, 0

    def stop(self):
        self._injector.hook("stop")
        return self._driver.stop()

    def estop(self):
        self.estops += 1
        return self._driver.estop()

    def __getattr__(self, name):
        return getattr(self._driver, name)


class HookedOperator(ScriptedOperator):
    """A scripted operator whose every question is a hook event (a Ctrl-C at the prompt)."""

    injector: Injector | None = None

    def set_conditions(self, instruction):
        self.injector.hook("prompt:conditions")
        return super().set_conditions(instruction)

    def review(self, result):
        self.injector.hook("prompt:review")
        return super().review(result)

    def recover(self, problem):
        self.injector.hook("prompt:recover")
        return super().recover(problem)


def standard_decisions(path) -> list[tuple[str, int, str]]:
    """The /cts/point decisions as mcap's own reader sees them (the log must be finished)."""
    with open(path, "rb") as f:
        messages = make_reader(f).iter_messages(topics=["/cts/point"])
        return [_key(json.loads(message.data)) for _, _, message in messages]


def our_decisions(path) -> list[tuple[str, int, str]]:
    return [_key(d) for d in read_log(path).decode("/cts/point")]


def _key(d) -> tuple[str, int, str]:
    return (d["run"], d["index"], d["decision"])
