"""The operator in the control room: every question the runner asks, and two ways to answer.

`TerminalOperator` asks a person at the terminal; `AutoOperator` (`--yes`)
answers for scripted and simulated runs. The runner logs every answer.

What precedes motion under new conditions (the tunnel set, the sting changed, a
fault reset, the movers homed) takes a typed word, never a bare Enter, and
whatever was typed before a question was on the screen is thrown away: a key
pressed twice at one prompt must not answer the next one.
"""

from __future__ import annotations

import io
import sys
import termios
from dataclasses import dataclass
from enum import StrEnum
from typing import Protocol, TextIO

from campaign.decisions import Answer as Answer
from campaign.decisions import ConditionsChoice as ConditionsChoice
from campaign.decisions import Decision as Decision
from campaign.decisions import Recovery as Recovery
from campaign.runner.measurement import PointResult


class Action(StrEnum):
    """What the runner does to the rig only on a person's deliberate word (the word itself)."""

    RESET = "reset"  # clear a fault or an e-stop
    HOME = "home"  # reference the movers on the potentiometers


class Flying(StrEnum):
    """How a captive trajectory goes on (docs/trajectory.md): the operator's answer before
    it starts, after each step in step mode, and after a Ctrl-C stopped the movers."""

    CONTINUOUS = "continuous"  # fly on without asking (Ctrl-C stops it)
    STEP = "step"  # fly one rig pose, then ask again
    STOP = "stop"  # end the trajectory here, at the last pose measured
    ABORT = "abort"  # abort the campaign (the trajectory resumes from its log)


_ACTION_PROMPT = {
    Action.RESET: "Type 'reset' to reset it, or 'abort': ",
    Action.HOME: "Type 'home' to reference them, or 'abort': ",
}


class Operator(Protocol):
    name: str
    interactive: bool  # a person answers: the runner writes everything out before asking

    def confirm(self, question: str) -> bool:
        """A yes/no question (resume with a changed matrix?)."""
        ...

    def set_conditions(self, instruction: str) -> bool:
        """Ask for tunnel conditions or a sting change; False means abort."""
        ...

    def permit(self, action: Action, situation: str) -> bool:
        """Whether the runner may reset the CTS or home the movers now; False means abort."""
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

    def fly(self, situation: str) -> Flying:
        """A captive trajectory: before its first move (continuous, step or abort), after
        each rig pose in step mode (step on, continuous, stop or abort), and after a Ctrl-C
        stopped the movers (continuous, step, stop or abort)."""
        ...


@dataclass
class AutoOperator:
    """`--yes`: accepts every point; a point out of tolerance is repeated once, then
    accepted with a note saying so. Faults and interrupts abort: nothing is retried
    without a person deciding it.

    It resets a fault or homes the movers only on a simulated rig (`simulator`, which
    the caller sets from the driver): on anything else that takes a person."""

    name: str = "auto"  # cts run --yes names the operator given (or the login name)
    repeats_out_of_tolerance: int = 1
    interactive: bool = False
    simulator: bool = False

    def confirm(self, question: str) -> bool:
        return True

    def set_conditions(self, instruction: str) -> bool:
        return True

    def permit(self, action: Action, situation: str) -> bool:
        return self.simulator

    def review(self, result: PointResult) -> Answer:
        if result.in_tolerance:
            return Answer(Decision.ACCEPTED)
        if result.attempt <= self.repeats_out_of_tolerance:
            return Answer(Decision.REPEATED, reason="out of tolerance: repeated by --yes")
        return Answer(Decision.ACCEPTED, reason="out of tolerance: accepted by --yes")

    def recover(self, problem: str) -> Recovery:
        return Recovery.ABORT

    def step_failed(self, problem: str) -> Recovery:
        return Recovery.ABORT  # no data is taken, and nothing retried, without a person

    def conditions_out(self, problem: str) -> ConditionsChoice:
        return ConditionsChoice.ABORT

    def fly(self, situation: str) -> Flying:
        # Continuous from the start; a Ctrl-C under --yes aborts (nothing without a person).
        return Flying.ABORT if situation == "interrupted" else Flying.CONTINUOUS


class TerminalOperator:
    """A person at the terminal. Reads lines from `stdin`; end of input means abort."""

    interactive = True

    def __init__(self, name: str, stdin: TextIO | None = None, stdout: TextIO | None = None):
        self.name = name
        self.stdin = stdin or sys.stdin
        self.stdout = stdout or sys.stdout

    def _ask(self, prompt: str) -> str | None:
        self._discard_typed_ahead()
        self.stdout.write(prompt)
        self.stdout.flush()
        # On a terminal (canonical mode) one read returns one line, so nothing typed
        # after it waits in Python's buffer: the next _ask's flush reaches all of it.
        line = self.stdin.readline()
        if not line:  # end of input: nobody is there to answer
            return None
        return line.strip()

    def _discard_typed_ahead(self) -> None:
        """Throw away what was typed before this question was on the screen: it answered
        an earlier one (a double Enter) or nothing at all. Piped input is a script: kept."""
        try:
            if self.stdin.isatty():
                termios.tcflush(self.stdin.fileno(), termios.TCIFLUSH)
        except (AttributeError, ValueError, OSError, io.UnsupportedOperation, termios.error):
            pass  # no terminal to flush (closed, or a stream without a file): nothing queued

    def _word(self, prompt: str, word: str) -> bool:
        """True once the operator types `word`; 'abort' or end of input is False. A bare
        Enter, or anything else, asks again: it is too easily pressed by mistake."""
        while True:
            answer = self._ask(prompt)
            if answer is None:
                return False
            choice = answer.lower()
            if choice == word:
                return True
            if choice in ("abort", "q"):
                return False
            self.stdout.write(f"  type '{word}' to go on, or 'abort'\n")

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
        return self._word("  Type 'go' when done, or 'abort': ", "go")

    def permit(self, action: Action, situation: str) -> bool:
        return self._word(f"{situation} {_ACTION_PROMPT[action]}", action.value)

    def review(self, result: PointResult) -> Answer:
        note = ""
        p = result.planned.point
        where = f"{p.run} point {p.index}, attempt {result.attempt}"
        while True:
            answer = self._ask("  [a]ccept (Enter), [r]epeat, [s]kip, [n]ote, a[b]ort? ")
            if answer is None:
                return Answer(Decision.ABORTED, note, "end of operator input")
            choice = answer.lower()
            if choice in ("", "a", "accept"):
                self._said(f"accepted {where}")
                return Answer(Decision.ACCEPTED, note)
            if choice in ("r", "repeat"):
                self._said(f"repeating {p.run} point {p.index}: backing off and moving again")
                return Answer(Decision.REPEATED, note, "repeated by the operator")
            if choice in ("s", "skip"):
                why = self._ask("  reason for skipping (Enter for none): ")
                self._said(f"skipped {where}" + (f": {why}" if why else ""))
                return Answer(Decision.SKIPPED, note, why or "skipped by the operator")
            if choice in ("b", "abort"):
                park = self._abort_choice()
                if park is None:
                    continue
                return Answer(Decision.ABORTED, note, "aborted by the operator", park=park)
            if choice in ("n", "note"):
                text = self._ask("  note: ")
                note = (f"{note}; {text}" if note else text) if text else note
                continue
            self.stdout.write(f"  '{answer}' is not one of a, r, s, n, b\n")

    def _said(self, text: str) -> None:
        """One line confirming what was decided, before anything moves on."""
        self.stdout.write(f"  -> {text}\n")
        self.stdout.flush()

    def _abort_choice(self) -> bool | None:
        """Abort is final: confirm it, and choose where the movers end. True: park (a
        checked move), False: stay, None: not aborting after all."""
        while True:
            answer = self._ask(
                "  Abort the campaign? [p]ark the movers (checked move), [s]tay where they "
                "are, or [c]ancel: "
            )
            if answer is None:
                return False  # nobody there: abort, and move nothing more
            choice = answer.lower()
            if choice in ("p", "park"):
                self._said("aborting: the movers go to park")
                return True
            if choice in ("s", "stay"):
                self._said("aborting: the movers stay where they are")
                return False
            if choice in ("c", "cancel"):
                return None
            self.stdout.write(f"  '{answer}' is not one of p, s, c\n")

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
                park = self._abort_choice()
                if park is None:
                    continue
                return Recovery.ABORT_AND_PARK if park else Recovery.ABORT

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

    def fly(self, situation: str) -> Flying:
        """`situation`: "start", "step" or "interrupted" (the runner has shown what)."""
        if situation == "start":  # motion under new conditions: a deliberate word
            while True:
                answer = self._ask(
                    "  Type 'go' to fly it continuously (Ctrl-C stops it), 'step' to confirm "
                    "each step, or 'abort': "
                )
                choice = "abort" if answer is None else answer.lower()
                if choice == "go":
                    return Flying.CONTINUOUS
                if choice == "step":
                    return Flying.STEP
                if choice in ("abort", "q"):
                    return Flying.ABORT
        prompt = (
            "  [Enter] next step, [c]ontinuous, [s]top the trajectory here, a[b]ort? "
            if situation == "step"
            else "  [c]ontinue, [t] step by step, [s]top the trajectory here, a[b]ort? "
        )
        while True:
            answer = self._ask(prompt)
            if answer is None:
                return Flying.ABORT
            choice = answer.lower()
            if situation == "step" and choice in ("", "n", "next"):
                return Flying.STEP
            if choice in ("c", "continue", "continuous"):
                return Flying.CONTINUOUS
            if situation != "step" and choice in ("t", "step"):
                return Flying.STEP
            if choice in ("s", "stop"):
                return Flying.STOP
            if choice in ("b", "abort"):
                return Flying.ABORT
