"""One step of the tunnel's side at a point: a program or a TCP service (docs/acquisition.md).

A program is started without a shell, with a cleaned environment, in the run
matrix's folder; it gets the request as JSON on stdin and as CTS_* variables
and prints one JSON object on stdout. Its stdout is capped at MAX_OUTPUT_BYTES
(it is killed beyond), only the tail of its stderr is kept, and it is killed
(its whole process group) when it overruns its timeout or on Ctrl-C. A TCP
service gets one JSON line and answers one JSON line within the timeout.

Nothing here raises for what the tunnel's side does: every failure is a
`StepOutcome` with `ok` False and a `problem` a person reads.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import selectors
import signal
import socket
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from schemas.expand import StepSpec, resolve_program

MAX_OUTPUT_BYTES = 1 << 20  # stdout of a program, a reply line over TCP
STDERR_TAIL_BYTES = 4096
MAX_MESSAGE_CHARS = 2000
MAX_VALUES = 1000
MAX_FILES = 100
MAX_ATTACH_BYTES = 64 << 20  # a file bigger than this is hashed but not attached
KEPT_ENV = ("PATH", "HOME", "LANG", "LC_ALL", "TZ", "TMPDIR")
STATUSES = ("ok", "error")


@dataclass(frozen=True)
class Reply:
    """What the tunnel's side answered (its JSON object, checked)."""

    status: str = "ok"
    values: dict[str, float] = field(default_factory=dict)
    files: tuple[str, ...] = ()
    message: str = ""

    def as_json(self) -> dict[str, Any]:
        return {
            "status": self.status,
            "values": dict(self.values),
            "files": list(self.files),
            "message": self.message,
        }


@dataclass(frozen=True)
class FileRecord:
    """A file the reply names: its size and sha256, or why it could not be read."""

    path: str  # as the reply names it
    size: int | None = None
    sha256: str = ""
    error: str = ""
    data: bytes | None = field(default=None, repr=False)  # when it is to be attached

    def as_json(self) -> dict[str, Any]:
        return {"path": self.path, "size": self.size, "sha256": self.sha256, "error": self.error}


@dataclass(frozen=True)
class StepOutcome:
    """One run of a step, whatever became of it."""

    ok: bool
    problem: str  # empty when ok: why it failed, for a person
    reply: Reply | None  # None when nothing valid came back
    exit_code: int | None = None  # a program's; negative: killed by that signal
    connection_error: str = ""  # a TCP step's
    duration_s: float = 0.0
    stderr_tail: str = ""
    output_bytes: int = 0
    output_head: str = ""  # the start of a reply that was not valid
    timed_out: bool = False
    interrupted: bool = False  # Ctrl-C: the program was stopped
    files: tuple[FileRecord, ...] = ()


def environment(request: dict[str, Any]) -> dict[str, str]:
    """The cleaned environment of a program: a few host variables and the point as CTS_*."""
    env = {k: os.environ[k] for k in KEPT_ENV if k in os.environ}
    env.setdefault("PATH", os.defpath)
    for key in (
        "campaign",
        "run",
        "index",
        "repeat",
        "point",
        "attempt",
        "acquisition",
        "reading",
        "step",
        "mach",
        "pressure_bar",
        "theta_deg",
    ):
        if key in request:
            env[f"CTS_{key.upper()}"] = _env_text(request[key])
    for pose in ("commanded", "measured", "error"):
        values = request.get(pose) or {}
        for key, value in values.items():
            env[f"CTS_{pose.upper()}_{key.upper()}"] = _env_text(value)
    return env


def _env_text(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def run_step(spec: StepSpec, request: dict[str, Any]) -> StepOutcome:
    """Run the step once with this request; never raises for what the other side does."""
    if spec.tcp:
        return _run_tcp(spec, request)
    return _run_program(spec, request)


# --- a program ----------------------------------------------------------------------------


def _run_program(spec: StepSpec, request: dict[str, Any]) -> StepOutcome:
    started = time.monotonic()
    program = resolve_program(spec.command[0], spec.folder)
    if program is None:
        return StepOutcome(False, f"no executable program '{spec.command[0]}'", None)
    data = (json.dumps(request, separators=(",", ":"), allow_nan=False) + "\n").encode()
    try:
        proc = subprocess.Popen(
            [program, *spec.command[1:]],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            cwd=spec.folder,
            env=environment(request),
            shell=False,
            start_new_session=True,  # its own process group: killed whole, no terminal Ctrl-C
            close_fds=True,
        )
    except OSError as exc:
        return StepOutcome(False, f"cannot start '{spec.command[0]}': {exc}", None)
    io = _Exchange(proc, data, started + spec.timeout_s)
    try:
        io.run()
    except KeyboardInterrupt:
        io.interrupted = True
    finally:
        io.finish()
    return io.outcome(spec, started)


class _Exchange:
    """stdin written, stdout (capped) and stderr (tail) read, all within one deadline."""

    def __init__(self, proc: subprocess.Popen[bytes], data: bytes, deadline: float) -> None:
        self.proc = proc
        self.data = memoryview(data)
        self.deadline = deadline
        self.stdout = bytearray()
        self.stderr = bytearray()
        self.too_much = self.timed_out = self.interrupted = False
        self.exit_code: int | None = None

    def run(self) -> None:
        proc = self.proc
        assert proc.stdin and proc.stdout and proc.stderr
        sel = selectors.DefaultSelector()
        for stream in (proc.stdin, proc.stdout, proc.stderr):
            os.set_blocking(stream.fileno(), False)
        sel.register(proc.stdout, selectors.EVENT_READ)
        sel.register(proc.stderr, selectors.EVENT_READ)
        if self.data:
            sel.register(proc.stdin, selectors.EVENT_WRITE)
        else:
            proc.stdin.close()
        try:
            while sel.get_map():
                left = self.deadline - time.monotonic()
                if left <= 0:
                    self.timed_out = True
                    return
                for key, _ in sel.select(left):
                    if key.fileobj is proc.stdin:
                        self._write(sel)
                    elif not self._read(sel, key.fileobj):
                        return
            left = self.deadline - time.monotonic()  # both outputs closed: it should end now
            try:
                self.exit_code = proc.wait(timeout=max(left, 0.0))
            except subprocess.TimeoutExpired:
                self.timed_out = True
        finally:
            sel.close()

    def _write(self, sel: selectors.BaseSelector) -> None:
        stdin = self.proc.stdin
        assert stdin is not None
        try:
            sent = os.write(stdin.fileno(), self.data)
            self.data = self.data[sent:]
        except BlockingIOError:
            return
        except (BrokenPipeError, ConnectionResetError):  # it does not read its stdin: fine
            self.data = self.data[:0]
        if not self.data:
            sel.unregister(stdin)
            stdin.close()

    def _read(self, sel: selectors.BaseSelector, stream: Any) -> bool:
        try:
            chunk = os.read(stream.fileno(), 65536)
        except BlockingIOError:
            return True
        if not chunk:
            sel.unregister(stream)
            return True
        if stream is self.proc.stdout:
            self.stdout += chunk
            if len(self.stdout) > MAX_OUTPUT_BYTES:
                self.too_much = True
                return False
        else:
            self.stderr += chunk
            del self.stderr[:-STDERR_TAIL_BYTES]
        return True

    def finish(self) -> None:
        """The program's whole process group killed if it still runs; pipes closed."""
        proc = self.proc
        if self.exit_code is None:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
            try:
                self.exit_code = proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.exit_code = None
        for stream in (proc.stdin, proc.stdout, proc.stderr):
            if stream is not None and not stream.closed:
                try:
                    stream.close()
                except OSError:
                    pass

    def outcome(self, spec: StepSpec, started: float) -> StepOutcome:
        duration = time.monotonic() - started
        stderr = self.stderr.decode("utf-8", errors="replace")
        common: dict[str, Any] = {
            "exit_code": self.exit_code,
            "duration_s": duration,
            "stderr_tail": stderr,
            "output_bytes": len(self.stdout),
            "timed_out": self.timed_out,
            "interrupted": self.interrupted,
        }
        problem = ""
        if self.interrupted:
            problem = "interrupted by Ctrl-C: the program was stopped"
        elif self.too_much:
            problem = f"printed more than {MAX_OUTPUT_BYTES:,} bytes: stopped"
        elif self.timed_out:
            problem = f"no answer within {spec.timeout_s:g} s: stopped"
        elif self.exit_code != 0:
            problem = _exit_text(self.exit_code)
        if problem:
            return StepOutcome(False, problem, None, output_head=_head(self.stdout), **common)
        reply, bad = parse_reply(bytes(self.stdout))
        if reply is None:
            return StepOutcome(
                False, f"malformed reply: {bad}", None, output_head=_head(self.stdout), **common
            )
        return _finished(spec, reply, common)


def _exit_text(code: int | None) -> str:
    if code is None:
        return "did not end after being killed"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        return f"killed by {name}"
    return f"exited with code {code}"


def _head(data: bytes | bytearray) -> str:
    return bytes(data[:MAX_MESSAGE_CHARS]).decode("utf-8", errors="replace")


# --- a TCP service ------------------------------------------------------------------------


def _run_tcp(spec: StepSpec, request: dict[str, Any]) -> StepOutcome:
    started = time.monotonic()
    deadline = started + spec.timeout_s
    host, port = spec.tcp.rsplit(":", 1)
    host = host.strip("[]")
    line = (json.dumps(request, separators=(",", ":"), allow_nan=False) + "\n").encode()
    received = bytearray()
    interrupted = False
    error = ""
    try:
        with socket.create_connection((host, int(port)), timeout=spec.timeout_s) as conn:
            conn.sendall(line)
            while b"\n" not in received:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError
                conn.settimeout(left)
                chunk = conn.recv(65536)
                if not chunk:
                    break
                received += chunk
                if len(received) > MAX_OUTPUT_BYTES:
                    error = f"answered more than {MAX_OUTPUT_BYTES:,} bytes on one line"
                    break
    except KeyboardInterrupt:
        interrupted = True
    except TimeoutError:
        error = f"no answer within {spec.timeout_s:g} s"
    except OSError as exc:
        error = f"{type(exc).__name__}: {exc}"
    common: dict[str, Any] = {
        "duration_s": time.monotonic() - started,
        "output_bytes": len(received),
        "interrupted": interrupted,
        "timed_out": error.startswith("no answer"),
    }
    if interrupted:
        return StepOutcome(
            False,
            "interrupted by Ctrl-C: the connection was closed",
            None,
            connection_error="interrupted",
            **common,
        )
    if error:
        return StepOutcome(
            False,
            f"{spec.tcp}: {error}",
            None,
            connection_error=error,
            output_head=_head(received),
            **common,
        )
    if b"\n" not in received:
        return StepOutcome(
            False,
            f"{spec.tcp}: closed before a whole line came back",
            None,
            connection_error="closed",
            output_head=_head(received),
            **common,
        )
    reply, bad = parse_reply(bytes(received.split(b"\n", 1)[0]))
    if reply is None:
        return StepOutcome(
            False, f"malformed reply: {bad}", None, output_head=_head(received), **common
        )
    return _finished(spec, reply, common)


# --- the reply ----------------------------------------------------------------------------


def parse_reply(data: bytes) -> tuple[Reply | None, str]:
    """The reply, or None and what is wrong with it."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        return None, "not UTF-8"
    if not text.strip():
        return None, "nothing was printed (expected one JSON object)"
    try:
        obj = json.loads(text, parse_constant=_no_constant)
    except (ValueError, RecursionError) as exc:
        return None, f"not one JSON object ({str(exc)[:200]})"
    if not isinstance(obj, dict):
        return None, f"a JSON {type(obj).__name__}, not an object"
    status = obj.get("status", "ok")
    if status not in STATUSES:
        return None, f"status {str(status)[:50]!r} is not 'ok' or 'error'"
    values = obj.get("values", {})
    if not isinstance(values, dict) or len(values) > MAX_VALUES:
        return None, f"values must be an object of at most {MAX_VALUES} named numbers"
    checked: dict[str, float] = {}
    for name, value in values.items():
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            return None, f"values.{name[:100]} is not a number"
        if not math.isfinite(value) or not name or len(name) > 100:
            return None, f"values.{name[:100]} must be a finite number with a name of 1-100 chars"
        checked[name] = float(value)
    files = obj.get("files", [])
    if (
        not isinstance(files, list)
        or len(files) > MAX_FILES
        or not all(isinstance(f, str) and 0 < len(f) <= 4096 for f in files)
    ):
        return None, f"files must be a list of at most {MAX_FILES} paths"
    message = obj.get("message", "")
    if not isinstance(message, str):
        return None, "message is not text"
    return Reply(status, checked, tuple(files), message[:MAX_MESSAGE_CHARS]), ""


def _no_constant(name: str) -> float:
    raise ValueError(f"{name} is not JSON")


def _finished(spec: StepSpec, reply: Reply, common: dict[str, Any]) -> StepOutcome:
    files = tuple(file_record(spec.folder, f, spec.attach) for f in reply.files)
    missing = [f for f in files if f.error]
    problem = ""
    if reply.status == "error":
        problem = f"the DAQ reported an error: {reply.message or '(no message)'}"
    elif missing:
        problem = f"file {missing[0].path}: {missing[0].error}"
    return StepOutcome(not problem, problem, reply, files=files, **common)


def file_record(folder: Path, name: str, keep: bool) -> FileRecord:
    """Size and sha256 of a file the reply names (relative to the matrix's folder); its
    bytes too when it is to be attached (and not larger than MAX_ATTACH_BYTES)."""
    path = Path(name) if os.path.isabs(name) else folder / name
    try:
        st = path.stat()
        if not path.is_file():
            return FileRecord(name, error="not a regular file")
        digest = hashlib.sha256()
        kept = bytearray() if keep and st.st_size <= MAX_ATTACH_BYTES else None
        size = 0
        with open(path, "rb") as f:
            while chunk := f.read(1 << 20):
                digest.update(chunk)
                size += len(chunk)
                if kept is not None:
                    kept += chunk
        # A file too big to attach is still hashed: the log names it, the DAQ keeps it.
        return FileRecord(name, size, digest.hexdigest(), "", None if kept is None else bytes(kept))
    except FileNotFoundError:
        return FileRecord(name, error="no such file")
    except OSError as exc:
        return FileRecord(name, error=f"cannot read: {exc}")
