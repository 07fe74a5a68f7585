"""One session per campaign at a time: its logs are locked while a session writes or resumes.

A session holds an exclusive `flock` on the log it writes and on every log of
the chain it resumes, for as long as it runs. A second `cts run --resume` of
the same chain (or of a log still being written) is refused at once, before
anything moves, instead of doing the same points twice.
"""

from __future__ import annotations

import fcntl
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import BinaryIO

from campaign.log.reader import open_log


class CampaignLocked(Exception):
    """Another session holds this campaign's log."""


def lock_file(file: BinaryIO, path: Path) -> None:
    """An exclusive lock on an open file, or CampaignLocked at once (never waits)."""
    try:
        fcntl.flock(file.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise CampaignLocked(
            f"{path} is in use by another cts session (a run, or another --resume of the "
            "same campaign): one session per campaign at a time"
        ) from None


@contextmanager
def locked_chain(paths: list[Path]) -> Iterator[None]:
    """Every log of a resumed chain locked while the block runs."""
    with ExitStack() as stack:
        for path in paths:
            file = stack.enter_context(open_log(path))
            lock_file(file, path)
        yield
