"""Reading campaign logs: finished, cut off by a crash, damaged, or crafted.

A finished log is a normal MCAP file. An unfinished one (the process was
killed) has no summary and no footer and may end in a torn record; the
standard readers refuse it. This reader walks the records from the start,
parsing the few record types a campaign log uses directly with `struct`
(much faster than decoding message by message through the generic reader),
and stops at a torn tail, keeping everything before it.

A damaged record (a chunk that fails its CRC or does not decompress, a record
no MCAP writer makes) does not end the reading: it is listed in `RawLog.lost`
with where it was, why it is unreadable and what it held (the message counts
per topic, from the message indexes that follow a chunk or from the summary),
and the reader goes on at the next record. Where the damage hides where that
is, the summary of a finished log says where every chunk, attachment and
metadata record starts; an unfinished log is searched for the next chunk.

The file is streamed, never read whole: at most one record is in memory at a
time (a chunk of at most MAX_CHUNK_BYTES, compressed and uncompressed) beside
what is kept, and every length a record declares is checked against the file
and the bounds before anything is read or allocated for it. Any file gets a
`RawLog` or a `LogFormatError` (or an `OSError` for the file itself).
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
import struct
import zlib
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import zstandard

from campaign.log.channels import (
    CHANNELS_METADATA,
    METADATA_CRC_KEY,
    OUTCOME_METADATA,
    metadata_crc,
)
from schemas.files import FileRefused, regular_file

MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 1, 2, 3, 4, 5, 6
_OP_MESSAGE_INDEX, _OP_CHUNK_INDEX, _OP_ATTACHMENT, _OP_ATTACHMENT_INDEX = 7, 8, 9, 10
_OP_STATISTICS, _OP_METADATA, _OP_METADATA_INDEX, _OP_SUMMARY_OFFSET = 11, 12, 13, 14
_OP_DATA_END = 15
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_RECORD = struct.Struct("<BQ")
_MESSAGE = struct.Struct("<HIQQ")
_CHUNK_HEAD = struct.Struct("<QQQI")
_FOOTER = struct.Struct("<BQQQI")  # opcode, length 20, summary start, offsets start, CRC
_FOOTER_BYTES = _FOOTER.size + len(MAGIC)

# Bounds, each far above what cts writes (256 KiB chunks, small metadata) and what other
# MCAP tools write (1 MiB chunks by default): a length beyond one is damage, not data.
MAX_CHUNK_BYTES = 64 << 20  # a chunk, compressed and uncompressed
MAX_RECORD_BYTES = 16 << 20  # a record read whole: metadata, a channel, a message, an index
MAX_SUMMARY_BYTES = 64 << 20
MAX_KEPT_ATTACHMENT_BYTES = 64 << 20  # a bigger attachment is skipped, and said so
MAX_SCAN_CANDIDATES = 100_000  # places that look like a record but are none, before giving up
MAX_LOST_PARTS = 1000  # unreadable parts listed before reading stops
_STREAM_BYTES = 1 << 20  # an attachment is checked this much at a time
_SCAN_BYTES = 4 << 20  # the window searched for the next record after damage
_ATTACHMENT_HEAD_BYTES = 1 << 16  # an attachment's times, name, media type and size
_HEADER_RECORDS = 1000  # a log's header is among its first records (cts writes it fourth)

# Where each record may be. Private records (0x80 and up) are none that cts writes: one in
# a campaign log is damage (a chunk's opcode with its high bit flipped is 0x86).
_DATA_SECTION = {
    _OP_HEADER,
    _OP_SCHEMA,
    _OP_CHANNEL,
    _OP_MESSAGE,
    _OP_CHUNK,
    _OP_MESSAGE_INDEX,
    _OP_ATTACHMENT,
    _OP_METADATA,
    _OP_DATA_END,
}
_SUMMARY_SECTION = {
    _OP_SCHEMA,
    _OP_CHANNEL,
    _OP_CHUNK_INDEX,
    _OP_ATTACHMENT_INDEX,
    _OP_STATISTICS,
    _OP_METADATA_INDEX,
    _OP_SUMMARY_OFFSET,
    _OP_FOOTER,
}
# The longest record of each kind a log can end in when it is cut off by a crash: a
# longer one running past the end is damage, not a torn tail.
_LONGEST = {
    _OP_CHUNK: MAX_CHUNK_BYTES + 1024,
    _OP_ATTACHMENT: MAX_KEPT_ATTACHMENT_BYTES + (1 << 17),
    _OP_METADATA: MAX_RECORD_BYTES,
    _OP_MESSAGE_INDEX: MAX_RECORD_BYTES,
    _OP_MESSAGE: MAX_RECORD_BYTES,
    _OP_CHANNEL: MAX_RECORD_BYTES,
    _OP_SCHEMA: MAX_RECORD_BYTES,
    _OP_DATA_END: 4,
}
_SKIPPED = {  # not read at all: nothing in them is needed
    _OP_HEADER,
    _OP_SCHEMA,  # the schemas are the ones in campaign.log.channels
    _OP_CHUNK_INDEX,
    _OP_ATTACHMENT_INDEX,
    _OP_STATISTICS,
    _OP_METADATA_INDEX,
    _OP_SUMMARY_OFFSET,
}
# What the search after damage looks for, where it is in its record, and the record's
# opcode: a chunk's compression, the name of a metadata record cts writes.
_MARKS = (
    (b"\x03\x00\x00\x00lz4", _RECORD.size + _CHUNK_HEAD.size, _OP_CHUNK),
    (b"\x04\x00\x00\x00zstd", _RECORD.size + _CHUNK_HEAD.size, _OP_CHUNK),
    (b"\x03\x00\x00\x00cts", _RECORD.size, _OP_METADATA),
    (b"\x0b\x00\x00\x00cts.outcome", _RECORD.size, _OP_METADATA),
    (b"\x0c\x00\x00\x00cts.channels", _RECORD.size, _OP_METADATA),
)
_MARK_REACH = max(len(mark) + at for mark, at, _ in _MARKS)


_UNNAMED: list[tuple[int, bytes]] = []  # what a channel not named yet keeps: nothing here


class LogFormatError(Exception):
    """Not a campaign log at all (wrong magic, unreadable)."""


class _Damaged(Exception):
    """A record that cannot be read (the reason is for a person)."""


@dataclass(frozen=True)
class LostPart:
    """A part of a log that could not be read: where it is, why, and what it held."""

    start: int  # byte offset of its record
    end: int | None  # where the next readable record starts (None: nothing after it)
    kind: str  # "chunk", "attachment", "metadata", "record", "messages"
    why: str
    name: str = ""  # an attachment's or a metadata record's name, where the log says it
    held: dict[str, int] | None = None  # messages per topic; None: not known

    def may_hold(self, topic: str) -> bool:
        """Whether messages of `topic` may have been in it."""
        if self.kind in ("attachment", "metadata"):
            return False
        return self.held is None or topic in self.held

    def describe(self) -> str:
        where = (
            f"at bytes {self.start:,}-{self.end:,}"
            if self.end is not None
            else f"from byte {self.start:,} to the end"
        )
        what = f"{self.kind} '{self.name}'" if self.name else self.kind
        if self.kind == "messages":
            return f"{self.why}; what they were is not known"
        if self.kind in ("attachment", "metadata"):
            return f"{what} {where} is unreadable ({self.why})"
        if self.held is None:
            held = "what it held is not known"
        elif not self.held:
            held = "it held no message"
        else:
            held = "it held " + ", ".join(f"{n} {t}" for t, n in sorted(self.held.items()))
        return f"{what} {where} is unreadable ({self.why}): {held}"


@dataclass
class RawLog:
    """Every readable record of a log, grouped for the campaign code."""

    path: Path
    complete: bool = False  # footer and closing magic read: the writer finished cleanly
    end_reason: str = ""  # why reading stopped early, for a person
    bytes_read: int = 0  # where the last complete record read in order ends
    bytes_total: int = 0
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: dict[str, bytes] = field(default_factory=dict)
    damaged: list[str] = field(default_factory=list)  # attachments failing a CRC or hash
    lost: list[LostPart] = field(default_factory=list)  # the parts that could not be read
    topics: dict[int, str] = field(default_factory=dict)
    # topic -> (log_time_ns, JSON payload) in file order
    messages: dict[str, list[tuple[int, bytes]]] = field(default_factory=dict)
    sha256: str = ""  # of the whole file, when read_log was asked for it

    def payloads(self, topic: str) -> list[bytes]:
        return [data for _, data in self.messages.get(topic, [])]

    def decode(self, topic: str) -> list[dict[str, Any]]:
        """Messages of one topic as dicts (one json.loads for the whole topic).

        Raises ValueError (never another error) for a payload that is not JSON: not
        UTF-8, NaN or Infinity (not JSON, though Python reads them), nested too deep."""
        payloads = self.payloads(topic)
        if not payloads:
            return []
        try:
            messages = json.loads(b"[" + b",".join(payloads) + b"]", parse_constant=_no_constant)
        except RecursionError:
            raise ValueError(f"a {topic} message is nested too deeply") from None
        if not all(isinstance(m, dict) for m in messages):
            raise ValueError(f"a {topic} message is not a JSON object")
        return list(messages)

    def may_lack(self, topic: str) -> bool:
        """Whether a part that could not be read may have held messages of `topic`."""
        return any(part.may_hold(topic) for part in self.lost)

    @property
    def ending(self) -> str:
        """How the session said it ended (its `cts.outcome` record), or that it did not."""
        o = self.metadata.get(OUTCOME_METADATA)
        if o is None:
            if any(p.name == OUTCOME_METADATA for p in self.lost):
                return "its closing record is in a damaged part of the log"
            return "no closing record (the session did not end: killed, or the log cut off)"
        how = o.get("ended", "?")
        if o.get("cause"):
            how += f": {o['cause']}"
        counts = ", ".join(
            f"{o[k]} {k.replace('_', ' ')}" for k in ("accepted", "skipped", "not_done") if k in o
        )
        return f"{how} ({counts})" if counts else how

    @property
    def recovery_note(self) -> str:
        lost = "".join(f"; DAMAGED: {part.describe()}" for part in self.lost)
        if self.complete:
            return f"finished, but damaged{lost}" if lost else "finished cleanly"
        return (
            f"unfinished log: read {self.bytes_read:,} of {self.bytes_total:,} bytes up to the "
            f"last complete record ({self.end_reason}){lost}"
        )


def _checked(values: dict[str, str]) -> dict[str, str]:
    """A metadata record's values, its checksum checked where it has one (cts's have)."""
    recorded = values.pop(METADATA_CRC_KEY, None)
    if recorded is not None and recorded != metadata_crc(values):
        raise _Damaged("its CRC does not match")
    return values


def _no_constant(name: str) -> float:
    raise ValueError(f"{name} is not JSON")


class _Cursor:
    __slots__ = ("buf", "pos")

    def __init__(self, buf: bytes | memoryview, pos: int = 0) -> None:
        self.buf = buf
        self.pos = pos

    def u16(self) -> int:
        v: int
        (v,) = _U16.unpack_from(self.buf, self.pos)
        self.pos += 2
        return v

    def u32(self) -> int:
        v: int
        (v,) = _U32.unpack_from(self.buf, self.pos)
        self.pos += 4
        return v

    def u64(self) -> int:
        v: int
        (v,) = _U64.unpack_from(self.buf, self.pos)
        self.pos += 8
        return v

    def raw(self, n: int) -> bytes:
        if self.pos + n > len(self.buf):
            raise struct.error("field runs past the record")
        data = bytes(self.buf[self.pos : self.pos + n])
        self.pos += n
        return data

    def text(self) -> str:
        return self.raw(self.u32()).decode("utf-8")

    def text_map(self) -> dict[str, str]:
        end = self.u32() + self.pos
        if end > len(self.buf):
            raise struct.error("map runs past the record")
        result = {}
        while self.pos < end:
            key = self.text()
            result[key] = self.text()
        return result


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    """A chunk's records, never more than the `size` it declares (checked by the caller
    against MAX_CHUNK_BYTES); _Damaged for anything that does not decompress to it."""
    if compression == "":
        out = data
    elif compression == "zstd":
        try:
            out = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        except zstandard.ZstdError as exc:
            raise _Damaged(f"it does not decompress: {exc}") from None
    elif compression == "lz4":  # what cts writes; zstd from older logs and other tools
        import lz4.frame  # an mcap dependency; it ships no type information

        try:
            out = lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=size)
        except RuntimeError as exc:  # lz4's error for data that is not an LZ4 frame
            raise _Damaged(f"it does not decompress: {exc}") from None
    else:
        raise _Damaged(f"unknown compression {compression[:20]!r}")
    if len(out) != size:
        raise _Damaged(f"it decompresses to {len(out):,} bytes, not the {size:,} it declares")
    return out


@dataclass
class _Summary:
    """What a finished log's summary says: its channels, and where its records start."""

    section: int = 0  # where the summary section starts
    channels: dict[int, str] = field(default_factory=dict)
    starts: list[int] = field(default_factory=list)  # sorted record offsets
    chunks: dict[int, dict[int, int]] = field(default_factory=dict)  # offset -> channel: index
    names: dict[int, tuple[str, str]] = field(default_factory=dict)  # offset -> (kind, name)


class _Reader:
    """One pass over a log's file, by positioned reads (nothing whole in memory)."""

    def __init__(
        self,
        fd: int,
        log: RawLog,
        topics: frozenset[str] | None,
        keep: Callable[[str], bool],
    ) -> None:
        self.fd = fd
        self.log = log
        self.size = log.bytes_total
        self.wanted = topics
        self.keep = keep
        self.ids: dict[int, list[tuple[int, bytes]] | None] = {}  # channel -> its list, or not
        self.orphans: dict[int, list[tuple[int, bytes]]] = {}  # channels not named (yet)
        self._summary: _Summary | bool | None = False  # False: not read yet
        self.damage_seen = False
        self.candidates = 0  # places the search after damage looked at
        self.in_summary = False  # past the data section's end record

    # --- reading the file ---------------------------------------------------------------

    def read(self, pos: int, n: int) -> bytes:
        data = os.pread(self.fd, n, pos)
        if len(data) != n:
            raise _Damaged("the file ends inside it")
        return data

    def header(self, pos: int) -> tuple[int, int] | None:
        """A plausible record header at pos: (opcode, length), or None."""
        if pos + _RECORD.size > self.size:
            return None
        op, length = _RECORD.unpack(os.pread(self.fd, _RECORD.size, pos))
        if not _OP_HEADER <= op <= _OP_DATA_END or pos + _RECORD.size + length > self.size:
            return None
        return op, length

    # --- the walk -------------------------------------------------------------------------

    def walk(self) -> None:
        pos = len(MAGIC)
        self.log.bytes_read = pos
        while True:
            if pos + _RECORD.size > self.size:
                if pos < self.size:
                    self.log.end_reason = "the file ends inside a record header"
                else:
                    self.log.end_reason = "the file ends after a complete record, without a summary"
                return
            op, length = _RECORD.unpack(os.pread(self.fd, _RECORD.size, pos))
            start = pos + _RECORD.size
            end = start + length
            try:
                if op not in (_SUMMARY_SECTION if self.in_summary else _DATA_SECTION):
                    where = "the summary" if self.in_summary else "the data section"
                    raise _Damaged(f"opcode {op:#04x} has no place in {where}")
                if end > self.size:
                    # A log cut off by a crash ends in a torn record: one it could have
                    # written, with nothing readable after it (a finished log, with its
                    # summary, has none).
                    torn = self.summary() is None and length <= _LONGEST.get(op, 0)
                    if torn and self.scan(pos + 1) is None:
                        self.log.end_reason = "the last record was cut off"
                        return
                    raise _Damaged(f"its length {length:,} runs past the end of the file")
                if op == _OP_FOOTER:
                    return self.footer(pos, length)
                self.record(op, pos, length)
            except _Damaged as exc:
                after = self.lose(pos, op, end, str(exc))
                if after is None:
                    return
                pos = after
                continue
            pos = end
            if not self.damage_seen:
                self.log.bytes_read = pos

    def footer(self, pos: int, length: int) -> None:
        """The footer closes the file: finished cleanly only with the closing magic after it."""
        end = pos + _RECORD.size + length
        if length != _FOOTER.size - _RECORD.size or end + len(MAGIC) < self.size:
            raise _Damaged("a footer that does not end the file")
        if os.pread(self.fd, len(MAGIC), end) == MAGIC:
            self.log.complete = True
            self.log.bytes_read = self.size
        else:
            self.log.end_reason = "the file ends inside its closing magic"

    def record(self, op: int, pos: int, length: int) -> None:
        start = pos + _RECORD.size
        if op == _OP_CHUNK:
            self.chunk(start, length)
        elif op == _OP_ATTACHMENT:
            self.attachment(start, length)
        elif op == _OP_MESSAGE_INDEX:
            # Checked, not read: a chunk whose opcode a flipped bit made 0x07 is not skipped.
            head = self.read(start, min(length, 6))
            if len(head) < 6 or _U32.unpack_from(head, 2)[0] != length - 6 or length % 16 != 6:
                raise _Damaged("a message index whose length does not match its entries")
        elif op == _OP_DATA_END:
            self.in_summary = True
        elif op == _OP_HEADER and pos != len(MAGIC):
            raise _Damaged("a header after the start of the file")
        elif op in _SKIPPED:
            return  # not read at all: nothing of it is needed
        elif length > MAX_RECORD_BYTES:
            raise _Damaged(f"a record of {length:,} bytes (at most {MAX_RECORD_BYTES:,})")
        else:
            body = self.read(start, length)
            try:
                if op == _OP_MESSAGE:
                    self.message(memoryview(body))
                elif op == _OP_CHANNEL:
                    self.channel(body)
                elif op == _OP_METADATA:
                    c = _Cursor(body)
                    name = c.text()
                    self.log.metadata[name] = _checked(c.text_map())
            except (struct.error, UnicodeDecodeError) as exc:
                raise _Damaged(str(exc)) from None

    def channel(self, body: bytes) -> None:
        c = _Cursor(body)
        channel_id, _schema = c.u16(), c.u16()
        topic = c.text()
        self.log.topics[channel_id] = topic
        if self.wanted is None or topic in self.wanted:
            self.ids[channel_id] = self.log.messages.setdefault(topic, [])
        else:
            self.ids[channel_id] = None

    def message(self, body: memoryview) -> None:
        channel_id, _seq, log_time, _pub = _MESSAGE.unpack_from(body, 0)
        kept = self.ids.get(channel_id, _UNNAMED)
        if kept is _UNNAMED:  # a channel not named yet (its record may be damaged)
            self.orphans.setdefault(channel_id, []).append((log_time, bytes(body[_MESSAGE.size :])))
        elif kept is not None:
            kept.append((log_time, bytes(body[_MESSAGE.size :])))

    def chunk(self, start: int, length: int) -> None:
        data = self._chunk_data(start, length)
        # Whole or not at all: a chunk found bad halfway leaves nothing of it behind.
        saved = self._save()
        try:
            self.records_in(memoryview(data))
        except (_Damaged, struct.error, UnicodeDecodeError) as exc:
            self._restore(saved)
            raise _Damaged(f"a record inside it is damaged ({exc})") from None

    def _chunk_data(self, start: int, length: int) -> bytes:
        """A chunk's records, decompressed and checked against its CRC."""
        if length > MAX_CHUNK_BYTES + 1024:
            raise _Damaged(f"a chunk of {length:,} bytes (at most {MAX_CHUNK_BYTES:,})")
        body = self.read(start, length)
        try:
            c = _Cursor(body)
            _t0, _t1, size, crc = _CHUNK_HEAD.unpack_from(body, 0)
            c.pos = _CHUNK_HEAD.size
            compression = c.text()
            stored = c.u64()
            if stored != len(body) - c.pos:
                raise _Damaged(f"its records' length {stored:,} does not match the chunk's")
            if size > MAX_CHUNK_BYTES:
                raise _Damaged(f"it declares {size:,} bytes (at most {MAX_CHUNK_BYTES:,})")
            data = _decompress(compression, body[c.pos :], size)
        except (struct.error, UnicodeDecodeError) as exc:
            raise _Damaged(f"its header is unreadable ({exc})") from None
        if crc and zlib.crc32(data) != crc:
            raise _Damaged("its CRC does not match")
        return data

    def _save(self) -> tuple[Any, ...]:
        lengths = [(kept, len(kept)) for kept in self._lists()]
        return (
            lengths,
            dict(self.log.messages),
            dict(self.ids),
            set(self.orphans),
            dict(self.log.topics),
        )

    def _restore(self, saved: tuple[Any, ...]) -> None:
        lengths, messages, ids, orphans, topics = saved
        for kept, n in lengths:
            del kept[n:]
        self.log.messages, self.ids, self.log.topics = messages, ids, topics
        for channel_id in set(self.orphans) - orphans:
            del self.orphans[channel_id]

    def _lists(self) -> Iterable[list[tuple[int, bytes]]]:
        yield from self.log.messages.values()
        yield from self.orphans.values()

    def records_in(self, buf: memoryview) -> None:
        """The records of one chunk: schemas, channels and messages only."""
        pos, end = 0, len(buf)
        ids, orphans = self.ids, self.orphans
        while pos < end:
            if pos + _RECORD.size > end:
                raise _Damaged("a record header runs past the chunk")
            op, length = _RECORD.unpack_from(buf, pos)
            start = pos + _RECORD.size
            pos = start + length
            if pos > end:
                raise _Damaged("a record runs past its chunk")
            if op == _OP_MESSAGE:  # the hot path, without a cursor
                if length < _MESSAGE.size:
                    raise _Damaged("a message shorter than its header")
                channel_id, _seq, log_time, _pub = _MESSAGE.unpack_from(buf, start)
                kept = ids.get(channel_id, _UNNAMED)
                if kept is _UNNAMED:
                    orphans.setdefault(channel_id, []).append(
                        (log_time, bytes(buf[start + _MESSAGE.size : pos]))
                    )
                elif kept is not None:
                    kept.append((log_time, bytes(buf[start + _MESSAGE.size : pos])))
            elif op == _OP_CHANNEL:
                self.channel(bytes(buf[start:pos]))
            elif op != _OP_SCHEMA:
                raise _Damaged(f"opcode {op:#04x} has no place in a chunk")

    def attachment(self, start: int, length: int) -> None:
        """Checked against its CRC while it is read, a piece at a time; kept if wanted."""
        head = self.read(start, min(length, _ATTACHMENT_HEAD_BYTES))
        try:
            c = _Cursor(head)
            c.u64(), c.u64()  # log and create times
            name = c.text()
            c.text()  # media type
            size = c.u64()
        except (struct.error, UnicodeDecodeError) as exc:
            raise _Damaged(f"its header is unreadable ({exc})") from None
        if c.pos + size + 4 != length:
            raise _Damaged(f"attachment {name[:100]!r}: its length does not match its data")
        if not self.keep(name):
            return  # not asked for: neither read nor checked
        if size > MAX_KEPT_ATTACHMENT_BYTES:
            self.log.damaged.append(
                f"attachment {name}: {size:,} bytes, more than the {MAX_KEPT_ATTACHMENT_BYTES:,} "
                "bytes read: not read"
            )
            return
        crc = zlib.crc32(head[: c.pos])
        pieces = []
        at, left = start + c.pos, size
        while left:
            piece = self.read(at, min(left, _STREAM_BYTES))
            crc = zlib.crc32(piece, crc)
            pieces.append(piece)
            at, left = at + len(piece), left - len(piece)
        (recorded,) = _U32.unpack(self.read(at, 4))
        self.log.attachments[name] = b"".join(pieces)
        # The CRC covers every field before it; 0 means "not computed".
        if recorded and crc != recorded:
            self.log.damaged.append(f"attachment {name}: its CRC does not match its bytes")

    # --- damage ---------------------------------------------------------------------------

    def lose(self, pos: int, op: int, end: int, why: str) -> int | None:
        """Record the unreadable record at pos; where reading goes on (None: nowhere)."""
        self.damage_seen = True
        summary = self.summary()
        # Its own length, where it still leads to a record (and not past the next one the
        # summary knows): nothing between is skipped unread.
        natural = end if end > pos and self.header(end) is not None else None
        after: int | None
        if isinstance(summary, _Summary):
            known = next((s for s in summary.starts if s > pos), None)
            after = (
                natural if natural is not None and known is not None and natural <= known else known
            )
            if after is not None and after >= summary.section:
                self.in_summary = True
        else:
            after = natural if natural is not None else self.scan(pos + 1)
        kind, name = "record", ""
        # Read on past its own end (where a scan found a record), a torn attachment or
        # metadata record may hide any records after it, chunks of decisions among them:
        # then it is an unknown record, which may have held anything.
        torn = natural is None or after != natural
        if isinstance(summary, _Summary) and pos in summary.names:
            kind, name = summary.names[pos]
        elif op == _OP_CHUNK:
            kind = "chunk"
        elif op == _OP_ATTACHMENT and not torn:
            kind = "attachment"
        elif op == _OP_METADATA and not torn:
            kind = "metadata"
        held = self.held(pos, end, summary) if kind in ("chunk", "record") else None
        self.log.lost.append(LostPart(pos, after, kind, why, name, held))
        if len(self.log.lost) >= MAX_LOST_PARTS:
            self.log.end_reason = f"{MAX_LOST_PARTS} unreadable parts: reading stopped there"
            return None
        if after is None:
            self.log.end_reason = "nothing readable after the damage"
        return after

    def held(self, pos: int, end: int, summary: _Summary | None) -> dict[str, int] | None:
        """What a lost chunk held, from its message indexes: the summary's, or the ones
        written right after it."""
        indexes: dict[int, int] = {}
        if summary is not None:
            if pos not in summary.chunks:
                return None
            indexes = summary.chunks[pos]
        else:
            at = end
            while (h := self.header(at)) is not None and h[0] == _OP_MESSAGE_INDEX:
                channel_id = _U16.unpack(os.pread(self.fd, 2, at + _RECORD.size))[0]
                indexes[channel_id] = at
                at += _RECORD.size + h[1]
            if not indexes:
                return None
        channels = self.channel_names()
        held: dict[str, int] = {}
        for channel_id, at in indexes.items():
            h = self.header(at)
            topic = channels.get(channel_id)
            if h is None or h[0] != _OP_MESSAGE_INDEX or topic is None:
                return None
            (entries,) = _U32.unpack(os.pread(self.fd, 4, at + _RECORD.size + 2))
            held[topic] = held.get(topic, 0) + entries // 16
        return held

    def scan(self, pos: int) -> int | None:
        """The next record after damage in a log without a summary: a chunk, found by its
        compression field, or a metadata record cts writes, by its name; each checked by its
        header (and a chunk by its CRC when it is read)."""
        buffer = bytearray(_SCAN_BYTES + _MARK_REACH)  # one buffer for every window
        while pos < self.size:
            got = os.preadv(self.fd, [buffer], pos)
            window = buffer if got == len(buffer) else bytes(buffer[:got])
            hits = []
            for mark, at_mark, op in _MARKS:
                # A byte of the name first (memchr: zeros, a lost sector, go by at once).
                if mark[4:5] not in window:
                    continue
                at = window.find(mark, at_mark)
                while 0 <= at < _SCAN_BYTES + at_mark:
                    hits.append((at - at_mark, op))
                    at = window.find(mark, at + 1)
            for offset, op in sorted(hits):
                self.candidates += 1
                if self.candidates > MAX_SCAN_CANDIDATES:
                    return None
                h = self.header(pos + offset)
                if h is not None and h[0] == op and self.readable(pos + offset, *h):
                    return pos + offset
            pos += _SCAN_BYTES
        return None

    def readable(self, pos: int, op: int, length: int) -> bool:
        """Whether the chunk or metadata record at pos reads (a chunk: decompresses to its
        size and CRC), without keeping anything of it."""
        try:
            if op == _OP_CHUNK:
                self._chunk_data(pos + _RECORD.size, length)
            else:
                c = _Cursor(self.read(pos + _RECORD.size, min(length, MAX_RECORD_BYTES)))
                c.text(), c.text_map()
                return c.pos == length
        except (_Damaged, struct.error, UnicodeDecodeError):
            return False
        return True

    def summary(self) -> _Summary | None:
        """A finished log's summary (read once, when first needed); None when there is no
        valid one."""
        if self._summary is False:
            self._summary = self._read_summary()
        assert self._summary is not True
        return self._summary

    def _read_summary(self) -> _Summary | None:
        if self.size < len(MAGIC) + _FOOTER_BYTES:
            return None
        tail = os.pread(self.fd, _FOOTER_BYTES, self.size - _FOOTER_BYTES)
        if tail[_FOOTER.size :] != MAGIC:
            return None
        op, length, start, _offsets, crc = _FOOTER.unpack_from(tail)
        footer_at = self.size - _FOOTER_BYTES
        if op != _OP_FOOTER or length != 20 or not len(MAGIC) <= start <= footer_at:
            return None
        if footer_at - start > MAX_SUMMARY_BYTES:
            return None
        data = os.pread(self.fd, footer_at - start, start)
        if crc and zlib.crc32(tail[: _FOOTER.size - 4], zlib.crc32(data)) != crc:
            return None
        summary = _Summary(section=start, starts=[start, footer_at])
        pos = 0
        try:
            while pos + _RECORD.size <= len(data):
                op, length = _RECORD.unpack_from(data, pos)
                body = memoryview(data)[pos + _RECORD.size : pos + _RECORD.size + length]
                pos += _RECORD.size + length
                self._summary_record(summary, op, _Cursor(body))
        except (struct.error, UnicodeDecodeError):
            return None
        summary.starts = sorted(set(summary.starts))
        return summary

    @staticmethod
    def _summary_record(summary: _Summary, op: int, c: _Cursor) -> None:
        if op == _OP_CHANNEL:
            channel_id, _schema = c.u16(), c.u16()
            summary.channels[channel_id] = c.text()
        elif op == _OP_CHUNK_INDEX:
            c.u64(), c.u64()
            offset, _length = c.u64(), c.u64()
            end = c.u32() + c.pos
            indexes = {}
            while c.pos < end:
                channel_id = c.u16()
                indexes[channel_id] = c.u64()
            summary.chunks[offset] = indexes
            summary.starts.append(offset)
            summary.names[offset] = ("chunk", "")
        elif op in (_OP_ATTACHMENT_INDEX, _OP_METADATA_INDEX):
            offset, _length = c.u64(), c.u64()
            if op == _OP_ATTACHMENT_INDEX:
                c.u64(), c.u64(), c.u64()  # times, data size
            summary.starts.append(offset)
            kind = "attachment" if op == _OP_ATTACHMENT_INDEX else "metadata"
            summary.names[offset] = (kind, c.text())

    def channel_names(self) -> dict[int, str]:
        """Every channel's topic the log still says: its channel records, the summary's,
        and the `cts.channels` metadata the writer adds for this very case."""
        named = {
            int(number): topic
            for number, topic in self.log.metadata.get(CHANNELS_METADATA, {}).items()
            if number.isdigit() and len(number) < 6
        }
        summary = self.summary()
        if summary is not None:
            named.update(summary.channels)
        named.update(self.log.topics)
        return named

    # --- the end --------------------------------------------------------------------------

    def settle_orphans(self) -> None:
        """Messages of channels the walk never saw named: named by the summary, or lost."""
        if not self.orphans:
            return
        named = self.channel_names()
        unnamed = 0
        for channel_id, messages in self.orphans.items():
            topic = named.get(channel_id)
            if topic is None:
                unnamed += len(messages)
                continue
            if self.wanted is None or topic in self.wanted:
                kept = self.log.messages.setdefault(topic, [])
                kept[:0] = messages  # they came before any the walk could name
        if unnamed:
            self.log.lost.append(
                LostPart(
                    0,
                    None,
                    "messages",
                    f"{unnamed:,} messages are on channels no readable record names",
                )
            )


def read_log(
    path: Path,
    topics: Iterable[str] | None = None,
    attachments: Callable[[str], bool] | None = None,
    digest: bool = False,
    file: BinaryIO | None = None,
) -> RawLog:
    """Every readable record of a campaign log; never raises for a torn tail or damage.

    `topics`: keep only these topics' messages (all when None); `attachments`: keep only
    the attachments whose name it accepts (all when None); `digest`: the whole file's
    sha256 too. `file`: the log already open (and locked: campaign.log.lock), read
    through its descriptor. Raises OSError (schemas.files.FileRefused for a FIFO, a
    device, a directory: refused before reading) and LogFormatError for a file that is
    not MCAP, or too large to be held in memory.
    """
    if file is None:
        with open_log(path) as opened:
            return read_log(path, topics, attachments, digest, opened)
    info = os.fstat(file.fileno())
    if not stat.S_ISREG(info.st_mode):
        raise FileRefused("not a regular file: refused before reading")
    log = RawLog(path=path, bytes_total=info.st_size)
    fd = file.fileno()
    head = os.pread(fd, len(MAGIC), 0)
    if len(head) < len(MAGIC) and MAGIC.startswith(head):
        # killed as the file was being created: nothing in it yet
        log.end_reason = "the file ends inside its opening magic"
        return log
    if head != MAGIC:
        raise LogFormatError(f"{path}: not an MCAP file")
    wanted = None if topics is None else frozenset(topics)
    reader = _Reader(fd, log, wanted, attachments or (lambda name: True))
    try:
        reader.walk()
        reader.settle_orphans()
        if digest:
            log.sha256 = file_sha256(file)
    except MemoryError:
        raise LogFormatError(
            f"{path}: its {log.bytes_total:,} bytes hold more than this computer's memory can take"
        ) from None
    if log.complete:
        log.end_reason = ""
    _check_hashes(log)
    return log


def read_header(path: Path) -> dict[str, str] | None:
    """A log's `cts` metadata (its header), found without reading a message; None when the
    file is not a readable log or has no header."""
    try:
        with open_log(path) as file:
            fd, size = file.fileno(), os.fstat(file.fileno()).st_size
            if os.pread(fd, len(MAGIC), 0) != MAGIC:
                return None
            reader = _Reader(fd, RawLog(path=path, bytes_total=size), frozenset(), lambda n: False)
            pos = len(MAGIC)
            for _ in range(_HEADER_RECORDS):
                if (h := reader.header(pos)) is None:
                    break
                op, length = h
                if op == _OP_METADATA and length <= MAX_RECORD_BYTES:
                    c = _Cursor(os.pread(fd, length, pos + _RECORD.size))
                    if c.text() == "cts":
                        return _checked(c.text_map())
                pos += _RECORD.size + length
    except (OSError, struct.error, UnicodeDecodeError, _Damaged):
        pass
    return None


def open_log(path: Path) -> BinaryIO:
    """A log's file, open for reading: a regular file only (a FIFO is refused before it could
    block the open, and again after it, should the name have changed in between)."""
    regular_file(path)
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise FileRefused("not a regular file: refused before reading")
    return os.fdopen(fd, "rb")


def file_sha256(file: BinaryIO) -> str:
    """The sha256 of a whole open file, streamed (its position is not used)."""
    fd = file.fileno()
    digest = hashlib.sha256()
    buffer = bytearray(_STREAM_BYTES)
    view, at = memoryview(buffer), 0
    while got := os.preadv(fd, [buffer], at):
        digest.update(view[:got])
        at += got
    return digest.hexdigest()


def _check_hashes(log: RawLog) -> None:
    """The attached matrix and rig file against the sha256 the header recorded for them."""
    meta = log.metadata.get("cts", {})
    for role in ("matrix", "rig"):
        recorded = meta.get(f"{role}_sha256", "")
        for name, data in log.attachments.items():
            if recorded and name.startswith(f"{role}/"):
                if hashlib.sha256(data).hexdigest() != recorded:
                    log.damaged.append(
                        f"attachment {name}: its sha256 differs from the one the log recorded"
                    )
