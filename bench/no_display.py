"""A display that shows nothing, for the benchmarks that time the runner in their own process
(campaign.runner.display.Display's every method, none of them drawing)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager


class NoDisplay:
    def message(self, text: str) -> None: ...
    def point_started(self, *args: object) -> None: ...
    def sample(self, *args: object) -> None: ...
    def point_measured(self, result: object) -> None: ...
    def close(self) -> None: ...

    @contextmanager
    def running(self, what: str, timeout_s: float) -> Iterator[None]:
        yield
