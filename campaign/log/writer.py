"""A crash-safe MCAP campaign log.

Durability, the reason this is more than `mcap.writer.Writer`:
- `write_durable` (operator decisions, campaign events) closes the chunk in
  progress, writes it, flushes and fsyncs before returning, so a decision is
  on disk before the next move begins. `write_syncing` (a captive trajectory's
  pose) writes it out at once and fsyncs it on a thread while the runner works
  out the next move; the runner waits for that fsync before the move starts.
- Everything else is buffered and reaches the disk within `flush_interval_s`
  (1 s): every write checks the clock, and the runner calls `flush()` before
  it blocks (waiting for the operator).
- After a crash (even kill -9) the file has no summary or footer, which the
  standard MCAP readers refuse; `campaign.log.reader` reads it record by record
  up to the last complete chunk. At most the samples of the last second are lost.
- The log is written as `NAME.partial` until `publish()` (the runner calls it once
  the header, metadata and attachments are fsynced), then linked to its name:
  a log that exists under its name always says which campaign it is and which
  log it resumes, however early the session was killed.
- Every append is whole: a signal never lands inside one (each write is
  `campaign.interrupts.shielded`), and a write the disk refuses (full, over a
  size limit) is cut off at the last complete write and ends the log
  (`LogFailed`): nothing is ever appended after a torn record.

Every message also goes to the live view when there is one (`cts run --live`,
`campaign.log.live`): collected and handed over five times a second as one batch,
without waiting, never able to delay the log; `/cts/samples` and `/cts/pose` at
most 10 Hz of the host's clock.
Each `/cts/point` decision also writes its marker on `/cts/markers`.
"""

from __future__ import annotations

import errno
import functools
import hashlib
import json
import math
import os
import queue
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any, BinaryIO, ParamSpec, Protocol, TypeVar, cast

from mcap.writer import CompressionType, Writer

from campaign import __version__
from campaign.files import fsync_dir
from campaign.interrupts import MACHINE, shielded
from campaign.log.channels import (
    ALL_CHANNELS,
    CHANNELS_METADATA,
    EVENT,
    FOXGLOVE_LEVEL,
    FOXGLOVE_LOG,
    MARKERS,
    METADATA_CRC_KEY,
    POINT,
    POSE_TRANSFORM,
    SAMPLE,
    SIM_TRUE_POSE,
    Channel,
    metadata_crc,
)
from campaign.log.foxglove_scene import point_marker
from campaign.log.lock import lock_file

PROFILE = "cts"
LIVE_PERIOD_NS = 200_000_000  # the live view gets its messages five times a second
LIVE_THINNED_PERIOD_NS = 100_000_000  # ... /cts/samples and /cts/pose at most 10 Hz
_ENCODE = json.JSONEncoder(separators=(",", ":"), allow_nan=False).encode


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def now_ns() -> int:
    return time.time_ns()


class PartialLogExists(FileExistsError):
    """A `NAME.partial` left by a session killed while it started holds the name."""


class LogFailed(Exception):
    """The disk refused a write of the log (full, over a size limit, gone): the log ends at
    its last complete write, and nothing more is written to it."""

    def __init__(self, path: Path, cause: OSError, published: bool) -> None:
        self.path = path
        self.cause = cause
        self.published = published  # False: only NAME.partial existed; it was removed
        super().__init__(f"{path}: {cause.strerror or cause}")


class _LogFile:
    """The log's file, unbuffered, every write whole or an OSError (a short write, which a
    raw file may make on a full disk, is continued; nothing is left in a buffer)."""

    def __init__(self, path: Path) -> None:
        self._raw = open(path, "xb", buffering=0)
        self.size = 0

    def write(self, data: bytes) -> int:
        view = memoryview(data)
        while view:
            n = self._raw.write(view)
            if not n:  # a regular file writes something or raises; never loop forever
                raise OSError(errno.EIO, "the log's file accepted no bytes")
            self.size += n
            view = view[n:]
        return len(data)

    def tell(self) -> int:
        return self.size

    def flush(self) -> None:
        """Nothing buffered here (the MCAP writer calls it)."""

    def fileno(self) -> int:
        return self._raw.fileno()

    def close(self) -> None:
        self._raw.close()


_P = ParamSpec("_P")
_R = TypeVar("_R")


def _whole(method: Callable[_P, _R]) -> Callable[_P, _R]:
    """One append of the log, whole: no signal inside it, and a refused write ends the log."""

    @functools.wraps(method)
    def guarded(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        log = cast("LogWriter", args[0])
        with shielded():
            if log.failed is not None:
                raise log.failed
            try:
                return method(*args, **kwargs)
            except OSError as exc:
                if isinstance(exc, FileExistsError):  # publish(): the name was taken
                    raise
                raise log.fail(exc) from exc

    return guarded


class LiveSink(Protocol):
    """Where a live view takes the log's messages (campaign.log.live.LiveView): `send`
    must return at once, whatever the viewers do."""

    def register(self, channel: Channel) -> None: ...
    def send(self, messages: list[tuple[str, bytes, int]]) -> None: ...


class LogWriter:
    """Writes one campaign log. Use as a context manager: the log is finished on every exit."""

    def __init__(
        self,
        path: Path,
        flush_interval_s: float = 1.0,
        extra_channels: tuple[Channel, ...] = (),
        live: LiveSink | None = None,
    ) -> None:
        self.path = path
        self.live = live
        # The live view's batch: (topic, JSON, log time ns), handed over every LIVE_PERIOD_NS.
        self._live: list[tuple[str, bytes, int]] | None = None if live is None else []
        self._live_due_ns = 0
        self._live_next_ns = {SAMPLE.topic: 0, POSE_TRANSFORM.topic: 0, SIM_TRUE_POSE.topic: 0}
        self.flush_interval_s = flush_interval_s
        MACHINE.opening(path)  # a command's log is written under campaign.interrupts
        if path.exists() or path.is_symlink():
            raise FileExistsError(f"{path} exists")  # never overwrite an earlier log
        self._partial = path.with_name(path.name + ".partial")
        try:
            self._file = _LogFile(self._partial)
        except FileExistsError:
            raise PartialLogExists(
                f"{self._partial} exists: left by a session killed while it started (it holds "
                "no decision); remove it"
            ) from None
        lock_file(cast(BinaryIO, self._file), path)  # held until closed: nobody resumes a live log
        self.published = False
        self.failed: LogFailed | None = None
        self._good_size = 0  # the file up to here is whole records (after a flush)
        # LZ4: every decision closes a small chunk, and mcap's zstd path builds a new
        # compressor for each chunk (25 us, against LZ4's 1 us for a decision's chunk).
        self._writer = Writer(
            cast(IO[Any], self._file), compression=CompressionType.LZ4, chunk_size=256 * 1024
        )
        self._channel_ids: dict[str, int] = {}
        self._sequence = 0
        self._last_flush = time.monotonic()
        self._closed = False
        self._syncer: _Syncer | None = None  # write_syncing's fsync thread, made at first use
        try:
            self._start(extra_channels)
        except LogFailed:
            self.close()  # removes the NAME.partial: it holds nothing
            raise

    @_whole
    def _start(self, extra_channels: tuple[Channel, ...]) -> None:
        self._writer.start(profile=PROFILE, library=f"cts {__version__}")
        for channel in (*ALL_CHANNELS, *extra_channels):  # extra: e.g. the calibration's
            self._register(channel)
        names = {str(number): topic for topic, number in self._channel_ids.items()}
        self.metadata(CHANNELS_METADATA, names)
        self.flush(durable=True)

    def fail(self, cause: OSError) -> LogFailed:
        """The disk refused a write: cut the file back to its last complete write (the torn
        tail would hide from a reader whatever came after it) and write nothing more."""
        if self.failed is None:
            try:
                os.ftruncate(self._file.fileno(), self._good_size)
                os.fsync(self._file.fileno())
            except OSError:
                pass  # the reader stops at a torn record anyway
            self.failed = LogFailed(self.path, cause, self.published)
        return self.failed

    def _register(self, channel: Channel) -> None:
        schema_id = self._writer.register_schema(
            name=channel.schema_name,
            encoding="jsonschema",
            data=json.dumps(channel.schema).encode(),
        )
        self._channel_ids[channel.topic] = self._writer.register_channel(
            topic=channel.topic, message_encoding="json", schema_id=schema_id
        )
        if self.live is not None:
            self.live.register(channel)

    @_whole
    def metadata(self, name: str, values: dict[str, str]) -> None:
        """A metadata record, with its checksum (campaign.log.channels.METADATA_CRC_KEY)."""
        self._writer.add_metadata(name, {**values, METADATA_CRC_KEY: metadata_crc(values)})

    @_whole
    def attach(self, name: str, data: bytes, media_type: str = "application/yaml") -> None:
        t = now_ns()
        self._writer.add_attachment(
            create_time=t, log_time=t, name=name, media_type=media_type, data=data
        )

    @_whole
    def write(
        self, channel: Channel, payload: dict[str, Any] | bytes, log_time_ns: int | None = None
    ) -> None:
        """Buffer one message (a dict, or JSON already encoded); on disk within flush_interval_s."""
        t = now_ns() if log_time_ns is None else log_time_ns
        self._sequence += 1
        data = payload if isinstance(payload, bytes) else _ENCODE(payload).encode()
        channel_id = self._channel_ids.get(channel.topic)
        if channel_id is None:  # a channel of some logs only (a kind of step's, /sim/true_pose)
            self._register(channel)
            channel_id = self._channel_ids[channel.topic]
        self._writer.add_message(
            channel_id=channel_id,
            log_time=t,
            data=data,
            publish_time=t,
            sequence=self._sequence,
        )
        if self._live is not None:
            # Samples and poses at most 10 Hz of the host's clock (a viewer needs no more;
            # under a fast simulator the rig's clock gives far more), everything else all.
            thinned = self._live_next_ns.get(channel.topic)
            if thinned is None or t >= thinned:
                self._live.append((channel.topic, data, t))
                if thinned is not None:
                    self._live_next_ns[channel.topic] = t + LIVE_THINNED_PERIOD_NS
            if t >= self._live_due_ns:
                self._send_live(t)
        if time.monotonic() - self._last_flush >= self.flush_interval_s:
            self.flush()

    def _send_live(self, t: int) -> None:
        if self.live is not None and self._live is not None:
            batch, self._live = self._live, []
            self._live_due_ns = t + LIVE_PERIOD_NS
            self.live.send(batch)

    @_whole
    def write_durable(self, channel: Channel, payload: dict[str, Any]) -> None:
        """Write one message and return only once it is on disk (flushed and fsynced)."""
        t = now_ns()
        self.write(channel, payload, t)
        if channel.topic == POINT.topic:
            self.write(MARKERS, point_marker(payload, t), t)
        self.flush(durable=True)

    @_whole
    def write_syncing(self, channel: Channel, payload: dict[str, Any]) -> Synced:
        """Write one message and write it out to the OS now (a kill -9 of cts loses nothing);
        its fsync runs on a thread. `Synced.wait()` returns once it is on disk: call it before
        the next move, so that nothing moves past a record that is not on disk."""
        self.write(channel, payload)
        self.flush()
        if self._syncer is None:
            self._syncer = _Syncer(self._file.fileno())
        return Synced(self, self._syncer.sync())

    @_whole
    def event(self, kind: str, message: str, level: str = "info") -> None:
        """A campaign event, durable, also as a foxglove.Log line for Foxglove's Log panel."""
        t = now_ns()
        self.write(EVENT, {"kind": kind, "message": message, "level": level}, t)
        self.write(
            FOXGLOVE_LOG,
            {
                "timestamp": {"sec": t // 1_000_000_000, "nsec": t % 1_000_000_000},
                "level": FOXGLOVE_LEVEL[level],
                "message": message,
                "name": kind,
                "file": "",
                "line": 0,
            },
            t,
        )
        self.flush(durable=True)

    @_whole
    def flush(self, durable: bool = False) -> None:
        """Write the chunk in progress; with durable, also fsync. The live view gets what
        it has not had yet (the runner flushes before it waits)."""
        if self._live:
            self._send_live(now_ns())
        self._writer.flush()
        self._good_size = self._file.size
        if durable:
            os.fsync(self._file.fileno())
        self._last_flush = time.monotonic()

    @_whole
    def publish(self) -> None:
        """Everything so far durable, then the log under its name (atomically, never over
        another file). Raises FileExistsError if a file of that name appeared meanwhile."""
        if self.published:
            return
        self.flush(durable=True)
        os.link(self._partial, self.path)  # fails rather than replace an existing file
        os.unlink(self._partial)
        fsync_dir(self.path.parent)
        self.published = True

    def close(self) -> None:
        """Finish the file (summary, footer) so that every MCAP reader opens it; a log whose
        disk failed is left as it was cut (a NAME.partial, holding no decision, removed)."""
        if self._closed:
            return
        with shielded():  # a log half finished is neither finished nor recoverable as cut
            self._closed = True
            try:
                if self._syncer is not None:
                    self._syncer.stop()  # its last fsync done before the file closes
                if self.failed is None:
                    self._finish()
            finally:
                self._file.close()
                if self.failed is not None and not self.published:
                    self._partial.unlink(missing_ok=True)

    @_whole
    def _finish(self) -> None:
        self._writer.finish()
        os.fsync(self._file.fileno())
        self.publish()

    def __enter__(self) -> LogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _Ticket:
    """One fsync asked of the _Syncer: done once it returned (`error` if it failed)."""

    def __init__(self) -> None:
        self.done = threading.Event()
        self.error: OSError | None = None


class _Syncer:
    """One thread that fsyncs the log's file when asked (LogWriter.write_syncing): a thread
    made per record cost a pose more than its fsync saved (its start waits for it to run)."""

    def __init__(self, fd: int) -> None:
        self._fd = fd
        self._asked: queue.SimpleQueue[_Ticket | None] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name="log-fsync", daemon=True)
        self._thread.start()

    def sync(self) -> _Ticket:
        ticket = _Ticket()
        self._asked.put(ticket)
        return ticket

    def stop(self) -> None:
        self._asked.put(None)
        self._thread.join()

    def _run(self) -> None:
        while (ticket := self._asked.get()) is not None:
            try:
                os.fsync(self._fd)
            except OSError as exc:  # told in Synced.wait(), on the runner's thread
                ticket.error = exc
            ticket.done.set()


class Synced:
    """An fsync under way on the log's fsync thread (LogWriter.write_syncing)."""

    def __init__(self, log: LogWriter, ticket: _Ticket) -> None:
        self._log = log
        self._ticket = ticket

    def wait(self) -> None:
        """Return once the fsync is done; a refused one ends the log (LogFailed)."""
        self._ticket.done.wait()
        if self._ticket.error is not None:
            error, self._ticket.error = self._ticket.error, None
            with shielded():
                raise self._log.fail(error) from error


def finite_or_none(value: float) -> float | None:
    """JSON has no NaN: a value that could not be measured is null."""
    return value if math.isfinite(value) else None
