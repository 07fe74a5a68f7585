"""The operator in the control room: every question the runner asks, and two ways to answer.

`TerminalOperator` asks a person at the terminal; `AutoOperator` (`--yes`)
answers for scripted and simulated runs. The runner logs every answer.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from enum import StrEnum
from typing import Protocol, TextIO

from campaign.runner.measurement import PointResult


class Decision(StrEnum):
    """What became of one attempt at one point (the `decision` of a /cts/point message)."""

    ACCEPTED = "accepted"
    REPEATED = "repeated"
    SKIPPED = "skipped"
    ABORTED = "aborted"


class Recovery(StrEnum):
    """What to do after a fault or an interrupt stopped the movers."""

    RETRY = "retry"
    SKIP = "skip"
    ABORT = "abort"


class ConditionsChoice(StrEnum):
    """What to do when the tunnel's measured conditions are out of tolerance at a point."""

    WAIT = "wait"  # wait for the tunnel, then read the conditions again
    ACCEPT = "accept"  # take the data at these conditions
    SKIP = "skip"
    ABORT = "abort"


@dataclass(frozen=True)
class Answer:
    decision: Decision
    note: str = ""


class Operator(Protocol):
    name: str
    interactive: bool  # a person answers: the runner writes everything out before asking

    def confirm(self, question: str) -> bool:
        """A yes/no question (home the rig? resume with a changed matrix?)."""
        ...

    def set_conditions(self, instruction: str) -> bool:
        """Ask for tunnel conditions or a sting change; False means abort."""
        ...

    def review(self, result: PointResult) -> Answer:
        """Accept, repeat, skip or abort a measured point, with an optional note."""
        ...

    def recover(self, problem: str) -> Recovery:
        """After a fault or Ctrl-C: retry the point, skip it, or abort the campaign."""
        ...

    def step_failed(self, problem: str) -> Recovery:
        """After a failed, timed-out, malformed or interrupted acquisition (or conditions
        reading): run it again at the same pose, skip the point, or abort."""
        ...

    def conditions_out(self, problem: str) -> ConditionsChoice:
        """The tunnel's measured conditions are out of tolerance: wait and read again,
        accept them, skip the point, or abort."""
        ...


@dataclass
class AutoOperator:
    """`--yes`: accepts every point; a point out of tolerance is repeated once, then
    accepted with a note saying so. Faults and interrupts abort: nothing is retried
    without a person deciding it."""

    name: str = "auto (--yes)"
    repeats_out_of_tolerance: int = 1
    interactive: bool = False

    def confirm(self, question: str) -> bool:
        return True

    def set_conditions(self, instruction: str) -> bool:
        return True

    def review(self, result: PointResult) -> Answer:
        if result.in_tolerance:
            return Answer(Decision.ACCEPTED)
        if result.attempt <= self.repeats_out_of_tolerance:
            return Answer(Decision.REPEATED, "out of tolerance: repeated by --yes")
        return Answer(Decision.ACCEPTED, "out of tolerance: accepted by --yes")

    def recover(self, problem: str) -> Recovery:
        return Recovery.ABORT

    def step_failed(self, problem: str) -> Recovery:
        return Recovery.ABORT  # no data is taken, and nothing retried, without a person

    def conditions_out(self, problem: str) -> ConditionsChoice:
        return ConditionsChoice.ABORT


class TerminalOperator:
    """A person at the terminal. Reads lines from `stdin`; end of input means abort."""

    interactive = True

    def __init__(self, name: str, stdin: TextIO | None = None, stdout: TextIO | None = None):
        self.name = name
        self.stdin = stdin or sys.stdin
        self.stdout = stdout or sys.stdout

    def _ask(self, prompt: str) -> str | None:
        self.stdout.write(prompt)
        self.stdout.flush()
        line = self.stdin.readline()
        if not line:  # end of input: nobody is there to answer
            return None
        return line.strip()

    def confirm(self, question: str) -> bool:
        while True:
            answer = self._ask(f"{question} [y/n] ")
            if answer is None:
                return False
            if answer.lower() in ("y", "yes"):
                return True
            if answer.lower() in ("n", "no"):
                return False

    def set_conditions(self, instruction: str) -> bool:
        # The instruction itself is already on the screen (the runner shows it).
        answer = self._ask("  Press Enter when done, or type 'abort': ")
        return answer is not None and answer.lower() not in ("abort", "q")

    def review(self, result: PointResult) -> Answer:
        note = ""
        while True:
            answer = self._ask("  [a]ccept (Enter), [r]epeat, [s]kip, [n]ote, a[b]ort? ")
            if answer is None:
                return Answer(Decision.ABORTED, note or "end of operator input")
            choice = answer.lower()
            if choice in ("", "a", "accept"):
                return Answer(Decision.ACCEPTED, note)
            if choice in ("r", "repeat"):
                return Answer(Decision.REPEATED, note)
            if choice in ("s", "skip"):
                return Answer(Decision.SKIPPED, note)
            if choice in ("b", "abort"):
                return Answer(Decision.ABORTED, note)
            if choice in ("n", "note"):
                text = self._ask("  note: ")
                note = (f"{note}; {text}" if note else text) if text else note
                continue
            self.stdout.write(f"  '{answer}' is not one of a, r, s, n, b\n")

    def recover(self, problem: str) -> Recovery:
        while True:
            # The problem itself is already on the screen (the runner shows it).
            answer = self._ask("  [r]etry the point, [s]kip it, or a[b]ort? ")
            if answer is None:
                return Recovery.ABORT
            choice = answer.lower()
            if choice in ("r", "retry"):
                return Recovery.RETRY
            if choice in ("s", "skip"):
                return Recovery.SKIP
            if choice in ("b", "abort"):
                return Recovery.ABORT

    def step_failed(self, problem: str) -> Recovery:
        while True:
            # The problem itself is already on the screen (the runner shows it).
            answer = self._ask("  [r]un it again, [s]kip the point, or a[b]ort? ")
            if answer is None:
                return Recovery.ABORT
            choice = answer.lower()
            if choice in ("r", "retry", "run"):
                return Recovery.RETRY
            if choice in ("s", "skip"):
                return Recovery.SKIP
            if choice in ("b", "abort"):
                return Recovery.ABORT

    def conditions_out(self, problem: str) -> ConditionsChoice:
        while True:
            answer = self._ask(
                "  [w]ait and read again (Enter), [a]ccept these conditions, [s]kip, a[b]ort? "
            )
            if answer is None:
                return ConditionsChoice.ABORT
            choice = answer.lower()
            if choice in ("", "w", "wait"):
                return ConditionsChoice.WAIT
            if choice in ("a", "accept"):
                return ConditionsChoice.ACCEPT
            if choice in ("s", "skip"):
                return ConditionsChoice.SKIP
            if choice in ("b", "abort"):
                return ConditionsChoice.ABORT
