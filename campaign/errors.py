"""Failures the command line turns into one stderr line and an exit code."""

from __future__ import annotations

EXIT_OK = 0
EXIT_FAILED = 1  # aborted or failed during a run
EXIT_INVALID = 2  # invalid input: nothing was moved
EXIT_SAFETY = 3  # refused for safety: nothing was moved


class CliFailure(Exception):
    """Raised by a command; `campaign.cli.main` prints `message` and exits with `code`."""

    code = EXIT_FAILED

    def __init__(self, message: str) -> None:
        self.message = message
        super().__init__(message)


class InvalidInput(CliFailure):
    code = EXIT_INVALID


class SafetyRefusal(CliFailure):
    code = EXIT_SAFETY


class RunFailed(CliFailure):
    code = EXIT_FAILED


class StdoutClosed(CliFailure):
    """stdout was closed under a command (piped into `head`): it stops there, and says so."""

    def __init__(self) -> None:
        super().__init__("stdout was closed (broken pipe): the output stopped there")
