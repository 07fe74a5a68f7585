"""Reading campaign logs, finished or cut off by a crash.

A finished log is a normal MCAP file. An unfinished one (the process was
killed) has no summary and no footer and may end in a torn record; the
standard readers refuse it. This reader walks the records from the start and
stops at the first one that is incomplete or fails its CRC, keeping
everything before it. It parses the few record types a campaign log uses
directly with `struct`, which is also much faster than decoding message by
message through the generic reader.
"""

from __future__ import annotations

import hashlib
import json
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zstandard

from campaign.log.channels import OUTCOME_METADATA
from schemas.files import regular_file

MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 1, 2, 3, 4, 5, 6
_OP_ATTACHMENT, _OP_METADATA, _OP_DATA_END = 9, 12, 15
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_RECORD = struct.Struct("<BQ")
_MESSAGE = struct.Struct("<HIQQ")


class LogFormatError(Exception):
    """Not a campaign log at all (wrong magic, unreadable)."""


@dataclass
class RawLog:
    """Every complete record of a log, grouped for the campaign code."""

    path: Path
    complete: bool = False  # footer and closing magic read: the writer finished cleanly
    end_reason: str = ""  # why reading stopped early, for a person
    bytes_read: int = 0
    bytes_total: int = 0
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: dict[str, bytes] = field(default_factory=dict)
    damaged: list[str] = field(default_factory=list)  # what failed its checksum or hash
    topics: dict[int, str] = field(default_factory=dict)
    # topic -> (log_time_ns, JSON payload) in file order
    messages: dict[str, list[tuple[int, bytes]]] = field(default_factory=dict)

    def payloads(self, topic: str) -> list[bytes]:
        return [data for _, data in self.messages.get(topic, [])]

    def decode(self, topic: str) -> list[dict[str, Any]]:
        """Messages of one topic as dicts (one json.loads for the whole topic)."""
        payloads = self.payloads(topic)
        if not payloads:
            return []
        messages: list[dict[str, Any]] = json.loads(b"[" + b",".join(payloads) + b"]")
        return messages

    @property
    def ending(self) -> str:
        """How the session said it ended (its `cts.outcome` record), or that it did not."""
        o = self.metadata.get(OUTCOME_METADATA)
        if o is None:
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
        if self.complete:
            return "finished cleanly"
        return (
            f"unfinished log: read {self.bytes_read:,} of {self.bytes_total:,} bytes up to the "
            f"last complete record ({self.end_reason})"
        )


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
        result = {}
        while self.pos < end:
            key = self.text()
            result[key] = self.text()
        return result


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == "lz4":  # what cts writes; zstd from older logs and other tools
        import lz4.frame  # an mcap dependency; it ships no type information

        decompressed: bytes = lz4.frame.decompress(data)
        return decompressed
    raise LogFormatError(f"unsupported chunk compression '{compression}'")


class _Walker:
    def __init__(self, log: RawLog) -> None:
        self.log = log

    def record(self, op: int, body: memoryview) -> None:
        c = _Cursor(body)
        if op == _OP_MESSAGE:
            self.message(body)
        elif op == _OP_CHUNK:
            c.u64(), c.u64()  # message start and end times
            size, crc = c.u64(), c.u32()
            compression = c.text()
            length = c.u64()
            data = _decompress(compression, c.raw(length), size)
            if crc and zlib.crc32(data) != crc:
                raise struct.error("chunk CRC mismatch")
            self.records(memoryview(data), 0, len(data), inner=True)
        elif op == _OP_SCHEMA:
            pass  # the schemas are the ones in campaign.log.channels
        elif op == _OP_CHANNEL:
            channel_id, _schema = c.u16(), c.u16()
            topic = c.text()
            self.log.topics[channel_id] = topic
            self.log.messages.setdefault(topic, [])
        elif op == _OP_METADATA:
            name = c.text()
            self.log.metadata[name] = c.text_map()
        elif op == _OP_ATTACHMENT:
            c.u64(), c.u64()
            name = c.text()
            c.text()  # media type
            data = c.raw(c.u64())
            end = c.pos
            crc = c.u32()
            self.log.attachments[name] = data
            # The CRC covers every field before it; 0 means "not computed".
            if crc and zlib.crc32(body[:end]) != crc:
                self.log.damaged.append(f"attachment {name}: its CRC does not match its bytes")
        # The footer is handled where records are walked: it must close the file.

    def message(self, body: memoryview) -> None:
        channel_id, _seq, log_time, _pub = _MESSAGE.unpack_from(body, 0)
        topic = self.log.topics.get(channel_id)
        if topic is not None:
            self.log.messages[topic].append((log_time, bytes(body[_MESSAGE.size :])))

    def records(self, buf: memoryview, pos: int, end: int, inner: bool = False) -> int:
        """Walk records in buf[pos:end]; returns where the last complete one ended."""
        while pos + _RECORD.size <= end:
            op, length = _RECORD.unpack_from(buf, pos)
            start = pos + _RECORD.size
            if start + length > end:
                if inner:
                    raise struct.error("record runs past its chunk")
                self.log.end_reason = "the last record was cut off"
                return pos
            body = buf[start : start + length]
            if op == _OP_MESSAGE:
                self.message(body)  # the hot path, without a cursor
            else:
                self.record(op, body)
            pos = start + length
            if not inner:
                self.log.bytes_read = pos
            if op == _OP_FOOTER:
                # Finished cleanly only with the closing magic after the footer.
                if bytes(buf[pos : pos + len(MAGIC)]) == MAGIC:
                    self.log.complete = True
                else:
                    self.log.end_reason = "the file ends inside its closing magic"
                return pos
        if not inner and pos < end:
            self.log.end_reason = "the file ends inside a record header"
        return pos


def read_log(path: Path) -> RawLog:
    """Every complete record of a campaign log; never raises for a torn tail.

    Raises OSError (schemas.files.FileRefused for a FIFO, a device, a directory:
    refused before reading) and LogFormatError for a file that is not MCAP.
    """
    regular_file(path)
    data = path.read_bytes()
    log = RawLog(path=path, bytes_total=len(data))
    if MAGIC.startswith(data):  # killed as the file was being created: nothing in it yet
        log.end_reason = "the file ends inside its opening magic"
        return log
    if not data.startswith(MAGIC):
        raise LogFormatError(f"{path}: not an MCAP file")
    buf = memoryview(data)
    walker = _Walker(log)
    log.bytes_read = len(MAGIC)
    try:
        walker.records(buf, len(MAGIC), len(buf))
    except (struct.error, zstandard.ZstdError, UnicodeDecodeError) as exc:
        # A torn or corrupt record: keep everything before it.
        log.end_reason = f"a damaged record ({exc})"
    if log.complete:
        log.end_reason = ""
    elif not log.end_reason:
        log.end_reason = "the file ends after a complete record, without a summary"
    _check_hashes(log)
    return log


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
