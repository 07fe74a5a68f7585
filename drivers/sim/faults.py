"""Fault injection for the simulated rig and for the links in front of it.

Motion faults (stall, switch) are armed on the model and fire at a fraction of
the next move's path; link faults are counters the wire layers consume.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass


@dataclass(frozen=True)
class StallAt:
    """Mover `axis` stops following its motor at `at_progress` (0..1) of the next move."""

    axis: str
    at_progress: float


@dataclass(frozen=True)
class SwitchAt:
    """Switch `switch` (dx_min ... dym_max, presence) trips at `at_progress` of the next move."""

    switch: str
    at_progress: float


class LinkFaults:
    """Counters the device side of a link consumes: lose commands on their way in, drop or
    corrupt replies, go silent."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.lose_commands = 0  # the next N commands never reach the device (not executed)
        self.drop_replies = 0  # the next N replies are not sent
        self.corrupt_replies = 0  # the next N replies are sent with a bad CRC
        self.lose_link_after_commands: int | None = None  # then deaf and mute for good
        self.link_dead = False

    def _take(self, name: str) -> bool:
        with self._lock:
            left = getattr(self, name)
            if left > 0:
                setattr(self, name, left - 1)
                return True
            return False

    def take_lost_command(self) -> bool:
        return self._take("lose_commands")

    def take_drop(self) -> bool:
        return self._take("drop_replies")

    def take_corrupt(self) -> bool:
        return self._take("corrupt_replies")

    def count_command(self) -> None:
        """Called for every command received; kills the link once the count runs out."""
        with self._lock:
            if self.lose_link_after_commands is not None:
                self.lose_link_after_commands -= 1
                if self.lose_link_after_commands < 0:
                    self.link_dead = True
