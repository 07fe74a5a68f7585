"""The operator in the control room: every question the runner asks, and two ways to answer.

`TerminalOperator` asks a person at the terminal; `AutoOperator` (`--yes`)
answers for scripted and simulated runs. The runner logs every answer.

What precedes motion under new conditions (the tunnel set, the sting changed, a
fault reset, the movers homed) takes a typed word, never a bare Enter, and
whatever was typed before a question was on the screen is thrown away: a key
pressed twice at one prompt must not answer the next one.

A Ctrl-C at any question of a campaign asks what an interrupted move asks: abort
with the movers parked (a checked move) or where they are, or cancel (the question
again); a second Ctrl-C aborts. The run-control commands (pause, skip ahead, go to
a point) are typed at the decision prompt or while a point settles.
"""

from __future__ import annotations

import io
import select
import sys
import termios
from dataclasses import dataclass
from enum import StrEnum
from typing import Protocol, TextIO

from campaign.decisions import Answer as Answer
from campaign.decisions import ConditionsChoice as ConditionsChoice
from campaign.decisions import Control as Control
from campaign.decisions import Decision as Decision
from campaign.decisions import PromptAborted
from campaign.decisions import Recovery as Recovery
from campaign.decisions import RunCommand as RunCommand
from campaign.interrupts import MACHINE
from campaign.interrupts import State as SignalState
from campaign.runner.measurement import PointResult
from cts_core.uncertainty import Verdict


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
    ABORT = "abort"  # abort the campaign, the movers where they are (it resumes from its log)
    ABORT_AND_PARK = "abort-and-park"  # abort, the movers to park (a checked move)


_ACTION_PROMPT = {
    Action.RESET: "Type 'reset' to reset it, or 'abort': ",
    Action.HOME: "Type 'home' to reference them, or 'abort': ",
}
CONTROLS = "[p]ause, s[k]ip ahead, [g]o to RUN INDEX"  # the run-control commands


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

    def review(self, result: PointResult) -> Answer | RunCommand:
        """Accept, repeat, skip or abort a measured point, with an optional note; or a
        run-control command (pause, skip ahead, go to), after which it is asked again."""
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

    def held(self, problem: str) -> Recovery:
        """A limit with `stop` was exceeded: the campaign is stopped, the rig held. Skip
        the point and go on, or abort (park or stay)."""
        ...

    def poll(self) -> RunCommand | None:
        """A run-control command typed (then Enter) while the point settled; never waits."""
        ...

    def paused(self, situation: str) -> Answer | None:
        """The rig holds until the operator goes on (None) or aborts (the answer)."""
        ...

    def fly(self, situation: str) -> Flying:
        """A captive trajectory: before its first move (continuous, step or abort), after
        each rig pose in step mode (step on, continuous, stop or abort), and after a Ctrl-C
        stopped the movers (continuous, step, stop or abort); an abort parks or stays."""
        ...


@dataclass
class AutoOperator:
    """`--yes`: accepts every point; a point out of tolerance is repeated once, then
    accepted with a note saying so; an undecided one (its uncertainty cannot tell in from
    out) is accepted saying so, since a repeat would be no surer. Faults and interrupts
    abort: nothing is retried without a person deciding it.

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

    def review(self, result: PointResult) -> Answer | RunCommand:
        if result.in_tolerance:
            return Answer(Decision.ACCEPTED)
        if result.verdict is Verdict.UNDECIDED:  # a repeat would not make it any surer
            return Answer(Decision.ACCEPTED, reason="undecided: accepted by --yes")
        if result.attempt <= self.repeats_out_of_tolerance:
            return Answer(Decision.REPEATED, reason="out of tolerance: repeated by --yes")
        return Answer(Decision.ACCEPTED, reason="out of tolerance: accepted by --yes")

    def recover(self, problem: str) -> Recovery:
        return Recovery.ABORT

    def step_failed(self, problem: str) -> Recovery:
        return Recovery.ABORT  # no data is taken, and nothing retried, without a person

    def conditions_out(self, problem: str) -> ConditionsChoice:
        return ConditionsChoice.ABORT

    def held(self, problem: str) -> Recovery:
        return Recovery.ABORT  # the rig stays held: nothing moves without a person

    def poll(self) -> RunCommand | None:
        return None

    def paused(self, situation: str) -> Answer | None:
        return None

    def fly(self, situation: str) -> Flying:
        # Continuous from the start; a Ctrl-C under --yes aborts, the rig held where it
        # stopped (nothing moves without a person).
        return Flying.ABORT if situation == "interrupted" else Flying.CONTINUOUS


class TerminalOperator:
    """A person at the terminal. Reads lines from `stdin`; end of input means abort."""

    interactive = True

    def __init__(self, name: str, stdin: TextIO | None = None, stdout: TextIO | None = None):
        self.name = name
        self.stdin = stdin or sys.stdin
        self.stdout = stdout or sys.stdout

    def _ask(self, prompt: str, what: str = "a question", parkable: bool = True) -> str | None:
        """One line typed at `prompt` (`what` names it in the log); None at the end of
        the input. A campaign's first Ctrl-C here asks whether to abort (park or stay) or
        go back to the question (`parkable`: whether park is offered)."""
        while True:
            try:
                self._discard_typed_ahead()
                self.stdout.write(prompt)
                self.stdout.flush()
                # On a terminal (canonical mode) one read returns one line, so nothing typed
                # after it waits in Python's buffer: the next _ask's flush reaches all of it.
                line = self.stdin.readline()
            except KeyboardInterrupt:
                if MACHINE.state is not SignalState.INTERRUPTED:
                    raise  # not a campaign's first Ctrl-C (starting, or no campaign)
                self.stdout.write("\n")
                self._interrupted(what, parkable)
                MACHINE.handled()  # cancelled: the next Ctrl-C is a first one again
                continue
            if not line:  # end of input: nobody is there to answer
                return None
            return line.strip()

    def _interrupted(self, what: str, parkable: bool) -> None:
        """After a Ctrl-C at a question: PromptAborted (park or stay), or back to the
        question (cancel). A second Ctrl-C here aborts (campaign.interrupts)."""
        where = "[p]ark the movers (checked move), [s]tay where they are"
        if not parkable:
            where = "[s]tay where the movers are"
        options = "p, s, c" if parkable else "s, c"
        while True:
            answer = self._ask(
                f"  Ctrl-C: abort the campaign? {where}, or [c]ancel (back to the question; "
                "Ctrl-C again aborts): ",
                "the Ctrl-C question",
            )
            choice = "s" if answer is None else answer.lower()  # nobody there: stay
            if choice in ("c", "cancel"):
                return
            if choice in ("s", "stay") or (parkable and choice in ("p", "park")):
                park = choice.startswith("p")
                self._said(f"aborting: the movers {'go to park' if park else 'stay'}")
                raise PromptAborted(f"Ctrl-C at {what}: aborted by {self.name}", park=park)
            self.stdout.write(f"  '{answer}' is not one of {options}\n")

    def _discard_typed_ahead(self) -> None:
        """Throw away what was typed before this question was on the screen: it answered
        an earlier one (a double Enter) or nothing at all. Piped input is a script: kept."""
        try:
            if self.stdin.isatty():
                termios.tcflush(self.stdin.fileno(), termios.TCIFLUSH)
        except (AttributeError, ValueError, OSError, io.UnsupportedOperation, termios.error):
            pass  # no terminal to flush (closed, or a stream without a file): nothing queued

    def _word(self, prompt: str, word: str, what: str, parkable: bool = True) -> bool:
        """True once the operator types `word`; 'abort' or end of input is False. A bare
        Enter, or anything else, asks again: it is too easily pressed by mistake."""
        while True:
            answer = self._ask(prompt, what, parkable)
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
            answer = self._ask(f"{question} [y/n] ", "the question to confirm")
            if answer is None:
                return False
            if answer.lower() in ("y", "yes"):
                return True
            if answer.lower() in ("n", "no"):
                return False

    def set_conditions(self, instruction: str) -> bool:
        # The instruction itself is already on the screen (the runner shows it).
        return self._word("  Type 'go' when done, or 'abort': ", "go", "the conditions prompt")

    def permit(self, action: Action, situation: str) -> bool:
        # No park offered after a Ctrl-C: a rig in fault or not referenced moves only
        # once it is recovered.
        prompt = f"{situation} {_ACTION_PROMPT[action]}"
        return self._word(prompt, action.value, f"the '{action}' prompt", parkable=False)

    def review(self, result: PointResult) -> Answer | RunCommand:
        note = ""
        p = result.planned.point
        where = f"{p.run} point {p.index}, attempt {result.attempt}"
        while True:
            answer = self._ask(
                f"  [a]ccept (Enter), [r]epeat, [s]kip, [n]ote, a[b]ort? ({CONTROLS}) ",
                "the decision prompt",
            )
            if answer is None:
                return Answer(Decision.ABORTED, note, "end of operator input")
            choice = answer.lower()
            if choice in ("", "a", "accept"):
                self._said(f"accepted {where}")
                return Answer(Decision.ACCEPTED, note)
            if choice in ("r", "repeat"):
                self._said(f"repeating {p.run} point {p.index}: backing off and moving again")
                return Answer(Decision.REPEATED, note, f"repeated by {self.name}")
            if choice in ("s", "skip"):
                why = self._ask("  reason for skipping (Enter for none): ", "the skip's reason")
                self._said(f"skipped {where}" + (f": {why}" if why else ""))
                return Answer(Decision.SKIPPED, note, why or f"skipped by {self.name}")
            if choice in ("b", "abort"):
                park = self._abort_choice()
                if park is None:
                    continue
                return Answer(Decision.ABORTED, note, f"aborted by {self.name}", park=park)
            if choice in ("n", "note"):
                text = self._ask("  note: ", "the note")
                note = (f"{note}; {text}" if note else text) if text else note
                continue
            command = self._command(answer)
            if command is not None:
                return command
            self.stdout.write(f"  '{answer}' is not one of a, r, s, n, b, p, k, g\n")

    def poll(self) -> RunCommand | None:
        """A line typed while the point settled (a whole line: canonical mode), only on a
        terminal: piped input is the prompts' script, never read here."""
        try:
            if not self.stdin.isatty():
                return None
            ready, _, _ = select.select([self.stdin], [], [], 0)
        except (AttributeError, ValueError, OSError, io.UnsupportedOperation):
            return None
        line = self.stdin.readline().strip() if ready else ""
        if not line:
            return None
        command = self._command(line)
        if command is None:
            self.stdout.write(f"  '{line}' is not a command while settling: {CONTROLS}\n")
        return command

    def _command(self, text: str) -> RunCommand | None:
        """A run-control command: p, k, or g [RUN INDEX]; None if the text is not one."""
        word, _, rest = text.strip().partition(" ")
        word = word.lower()
        if word in ("p", "pause"):
            return RunCommand(Control.PAUSE)
        if word in ("k", "ahead") or text.strip().lower() == "skip ahead":
            why = self._ask("  reason for skipping the next point (Enter for none): ", "a reason")
            return RunCommand(Control.SKIP_AHEAD, reason=why or "")
        if word in ("g", "go", "goto"):
            target = rest.strip() or self._ask("  go to which point (RUN INDEX, e.g. R2 3)? ")
            key = point_key(target or "")
            if key is None:
                self.stdout.write(f"  '{target}' is not RUN INDEX (e.g. R2 3)\n")
                return None
            return RunCommand(Control.GO_TO, target=key)
        return None

    def paused(self, situation: str) -> Answer | None:
        while True:
            if self._word(f"{situation} Type 'go' to go on, or 'abort': ", "go", "the pause"):
                return None
            park = self._abort_choice()
            if park is not None:
                why = f"aborted by {self.name} while paused"
                return Answer(Decision.ABORTED, "", why, park=park)

    def held(self, problem: str) -> Recovery:
        while True:
            # The problem itself is already on the screen (the runner shows it).
            answer = self._ask("  [s]kip the point and go on, or a[b]ort? ", "the held campaign")
            if answer is None:
                return Recovery.ABORT  # nobody there: the rig stays held
            choice = answer.lower()
            if choice in ("s", "skip"):
                return Recovery.SKIP
            if choice in ("b", "abort"):
                park = self._abort_choice()
                if park is not None:
                    return Recovery.ABORT_AND_PARK if park else Recovery.ABORT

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
                "are, or [c]ancel: ",
                "the abort question",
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
            answer = self._ask("  [r]etry the point, [s]kip it, or a[b]ort? ", "the question")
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
            answer = self._ask(
                "  [r]un it again, [s]kip the point, or a[b]ort? ", "the failed step's question"
            )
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
                "  [w]ait and read again (Enter), [a]ccept these conditions, [s]kip, a[b]ort? ",
                "the conditions question",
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
        what = f"the trajectory's {situation} prompt"
        while True:
            choice = self._flight(situation, what)
            if choice is not Flying.ABORT:
                return choice
            park = self._abort_choice()
            if park is not None:
                return Flying.ABORT_AND_PARK if park else Flying.ABORT

    def _flight(self, situation: str, what: str) -> Flying:
        """The answer at a trajectory's prompt (ABORT still to be confirmed)."""
        if situation == "start":  # motion under new conditions: a deliberate word
            while True:
                answer = self._ask(
                    "  Type 'go' to fly it continuously (Ctrl-C stops it), 'step' to confirm "
                    "each step, or 'abort': ",
                    what,
                )
                choice = "abort" if answer is None else answer.lower()
                if choice == "go":
                    return Flying.CONTINUOUS
                if choice == "step":
                    return Flying.STEP
                if choice in ("abort", "q"):
                    return Flying.ABORT
                self.stdout.write("  type 'go', 'step' or 'abort'\n")
        prompt = (
            "  [Enter] next step, [c]ontinuous, [s]top the trajectory here, a[b]ort? "
            if situation == "step"
            else "  [c]ontinue, [t] step by step, [s]top the trajectory here, a[b]ort? "
        )
        while True:
            answer = self._ask(prompt, what)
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
            options = "Enter, c, s, b" if situation == "step" else "c, t, s, b"
            self.stdout.write(f"  '{answer}' is not one of {options}\n")


def point_key(text: str) -> tuple[str, int] | None:
    """`R2 3` (or `R2/3`) as a point's key (run, index); None if it is not one."""
    parts = text.replace("/", " ").split()
    if len(parts) != 2 or not parts[1].isdigit():
        return None
    return parts[0], int(parts[1])
