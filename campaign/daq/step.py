"""One step of the tunnel's side at a point: a program or a TCP service (docs/acquisition.md).

A program is started without a shell, with a cleaned environment, in the run
matrix's folder; it gets the request as JSON on stdin and as CTS_* variables
and prints one JSON object on stdout. Its stdout is capped at MAX_OUTPUT_BYTES
(it is killed beyond), only the tail of its stderr is kept, and when it has
answered, overrun its timeout or been stopped by Ctrl-C its whole process group
is killed, and so is every process it left behind that escaped the group
(`setsid`): cts is their subreaper while it runs (`_Reaper`). A TCP service
gets one JSON line and answers one JSON line within the timeout.

The files a reply names are confined to the matrix's folder (or the step's
`files_in`), symbolic links resolved first; they are hashed while read, never
whole in memory, within the step's timeout, and at most MAX_ATTACH_TOTAL_BYTES
of them are attached per run.

Nothing here raises for what the tunnel's side does: every failure is a
`StepOutcome` with `ok` False and a `problem` a person reads (`run_step` is
total: even a failure of cts's own code here is a failed step, not a crash).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import selectors
import signal
import socket
import stat
import subprocess
import sys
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
MAX_ATTACH_TOTAL_BYTES = 256 << 20  # a run's attachments beyond this are hashed, not attached
_HASH_PIECE = 1 << 20
_EXIT_POLL_S = 0.05  # while its outputs are open, whether the program ended is asked this often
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
    """Run the step once with this request; never raises for what the other side does.

    Every exception but an abort (campaign.interrupts.AbortSignal, a BaseException) is a
    failed step: a Ctrl-C an interrupted one (the operator is asked), anything else, even
    a fault of this very code, one the operator sees, never a crash of the campaign."""
    started = time.monotonic()
    try:
        if spec.tcp:
            return _run_tcp(spec, request)
        return _run_program(spec, request)
    except KeyboardInterrupt:  # outside a program's exchange: hashing the reply's files
        return StepOutcome(
            False,
            "interrupted by Ctrl-C: the step was stopped",
            None,
            duration_s=time.monotonic() - started,
            interrupted=True,
        )
    except Exception as exc:  # the step fails, not the campaign: the operator decides
        return StepOutcome(
            False,
            f"the step failed in cts ({type(exc).__name__}: {str(exc)[:200]})",
            None,
            duration_s=time.monotonic() - started,
        )


# --- a program ----------------------------------------------------------------------------


def _run_program(spec: StepSpec, request: dict[str, Any]) -> StepOutcome:
    started = time.monotonic()
    program = resolve_program(spec.command[0], spec.folder)
    if program is None:
        return StepOutcome(False, f"no executable program '{spec.command[0]}'", None)
    data = (json.dumps(request, separators=(",", ":"), allow_nan=False) + "\n").encode()
    reaper = _Reaper()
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
    except (OSError, ValueError) as exc:  # ValueError: a NUL in an argument
        reaper.cancel()
        return StepOutcome(False, f"cannot start '{spec.command[0][:200]}': {exc}", None)
    io = _Exchange(proc, data, started + spec.timeout_s)
    try:
        io.run()
    except KeyboardInterrupt:
        io.interrupted = True
    finally:
        io.finish()
        reaper.close(proc.pid)  # what it left behind, outside its group too
    return io.outcome(spec, started)


class _Exchange:
    """stdin written, stdout (capped) and stderr (tail) read, all within one deadline."""

    def __init__(self, proc: subprocess.Popen[bytes], data: bytes, deadline: float) -> None:
        self.proc = proc
        self.data = memoryview(data)
        self.deadline = deadline
        self.stdout = bytearray()
        self.stderr = bytearray()
        self.too_much = self.timed_out = self.interrupted = self.exited = False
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
                ready = sel.select(min(left, _EXIT_POLL_S))
                for key, _ in ready:
                    if key.fileobj is proc.stdin:
                        self._write(sel)
                    elif not self._read(sel, key.fileobj):
                        return
                if not ready and _exited(proc.pid):
                    # It ended, but a child of it holds its outputs open: what it printed
                    # is its answer (the child is killed with its group).
                    self._drain(sel)
                    break
            # Both outputs closed: it should end now. Waited for without reaping it, so that
            # its process id (its group's) cannot be another's when the group is killed.
            while not _exited(proc.pid):
                if time.monotonic() >= self.deadline:
                    self.timed_out = True
                    return
                time.sleep(0.002)
            self.exited = True
        finally:
            sel.close()

    def _drain(self, sel: selectors.BaseSelector) -> None:
        """What the outputs hold now, without waiting for their end."""
        for key in list(sel.get_map().values()):
            if key.fileobj is self.proc.stdin:
                continue
            for _ in range(MAX_OUTPUT_BYTES // 65536 + 2):
                before = len(self.stdout) + len(self.stderr)
                if (
                    not self._read(sel, key.fileobj)
                    or len(self.stdout) + len(self.stderr) == before
                ):
                    break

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
        """The program's whole process group killed, whether it answered or not (a child it
        left running would outlive the acquisition), then it is reaped; pipes closed."""
        proc = self.proc
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # its id is still its own: not yet reaped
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
    """The reply, or None and what is wrong with it; for any bytes at all, nothing else
    (a reply is the other side's: it may hold anything)."""
    try:
        return _parse_reply(data)
    except (RecursionError, ValueError, TypeError, OverflowError, MemoryError) as exc:
        return None, f"not a reply cts can read ({type(exc).__name__})"


def _parse_reply(data: bytes) -> tuple[Reply | None, str]:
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
    if not isinstance(status, str) or status not in STATUSES:
        return None, f"status {_shown(status)} is not 'ok' or 'error'"
    values = obj.get("values", {})
    if not isinstance(values, dict) or len(values) > MAX_VALUES:
        return None, f"values must be an object of at most {MAX_VALUES} named numbers"
    checked: dict[str, float] = {}
    for name, value in values.items():
        shown = _one_line(name[:100]).encode("utf-8", errors="replace").decode("utf-8")
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            return None, f"values.{shown} is not a number"
        try:
            number = float(value)  # an integer of 400 digits is too large for one
        except OverflowError:
            number = math.inf
        if not math.isfinite(number) or not _plain(name) or not 0 < len(name) <= 100:
            return None, f"values.{shown} must be a finite number with a name of 1-100 chars"
        checked[name] = number
    files = obj.get("files", [])
    if (
        not isinstance(files, list)
        or len(files) > MAX_FILES
        or not all(isinstance(f, str) and 0 < len(f) <= 4096 for f in files)
    ):
        return None, f"files must be a list of at most {MAX_FILES} paths"
    for k, name in enumerate(files):
        if "\0" in name or not _unicode(name):
            return None, f"files[{k}] is no path (a NUL, or not valid Unicode)"
    message = obj.get("message", "")
    if not isinstance(message, str):
        return None, "message is not text"
    if not _unicode(message):
        return None, "message is not valid Unicode"
    return Reply(status, checked, tuple(files), _one_line(message[:MAX_MESSAGE_CHARS])), ""


def _unicode(text: str) -> bool:
    """Text that can be written out (JSON lets a lone surrogate through, UTF-8 does not)."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def _plain(name: str) -> bool:
    """A value's name a terminal shows as it is: printable, valid Unicode."""
    return name.isprintable() and _unicode(name)


def _one_line(text: str) -> str:
    """The message as one line for the operator: a control character (a newline, an
    escape sequence the terminal would obey) is shown as a space."""
    return "".join(c if c.isprintable() else " " for c in text)


def _shown(value: object, limit: int = 50) -> str:
    """A part of a reply, briefly and safely, for the problem a person reads."""
    text = value if isinstance(value, str) else type(value).__name__
    return repr(text[:limit].encode("utf-8", errors="replace").decode("utf-8"))


def _no_constant(name: str) -> float:
    raise ValueError(f"{name} is not JSON")


def _finished(spec: StepSpec, reply: Reply, common: dict[str, Any]) -> StepOutcome:
    files = _file_records(spec, reply.files)
    missing = [f for f in files if f.error]
    problem = ""
    if reply.status == "error":
        problem = f"the DAQ reported an error: {reply.message or '(no message)'}"
    elif missing:
        problem = f"file {missing[0].path}: {missing[0].error}"
    return StepOutcome(not problem, problem, reply, files=files, **common)


def files_root(spec: StepSpec) -> Path:
    """The folder the files a reply names must be in: the step's `files_in` (relative to
    the matrix's folder), else the matrix's folder; its real path."""
    named = getattr(spec.model, "files_in", None)
    folder = spec.folder / named if named else spec.folder
    return Path(os.path.realpath(folder))


def _file_records(spec: StepSpec, names: tuple[str, ...]) -> tuple[FileRecord, ...]:
    """Every file of a reply, each hashed within the step's timeout (a budget of its own,
    from when the reply came), the attachments within MAX_ATTACH_TOTAL_BYTES together."""
    root = files_root(spec)
    deadline = time.monotonic() + spec.timeout_s
    budget = MAX_ATTACH_TOTAL_BYTES if spec.attach else 0
    records = []
    for name in names:
        record = file_record(spec.folder, name, budget, root, deadline)
        if record.data is not None:
            budget -= len(record.data)
        records.append(record)
    return tuple(records)


def file_record(
    folder: Path,
    name: str,
    keep: bool | int,
    root: Path | None = None,
    deadline: float = math.inf,
) -> FileRecord:
    """Size and sha256 of a file the reply names (relative to the matrix's folder), read a
    piece at a time; its bytes too when it is to be attached (`keep`: True, or how many
    bytes may still be attached) and not larger than MAX_ATTACH_BYTES.

    The file must be a regular file inside `root` (the matrix's folder unless given), its
    symbolic links resolved before the check, and it must be hashed before `deadline`."""
    limit = MAX_ATTACH_BYTES if keep is True else min(int(keep), MAX_ATTACH_BYTES)
    inside = Path(os.path.realpath(folder)) if root is None else root
    try:
        path = Path(os.path.realpath(name if os.path.isabs(name) else folder / name))
        if not path.is_relative_to(inside):
            return FileRecord(name, error=f"outside {inside}: refused (docs/acquisition.md)")
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOFOLLOW | os.O_CLOEXEC)
    except FileNotFoundError:
        return FileRecord(name, error="no such file")
    except (OSError, ValueError) as exc:  # ValueError: a NUL (the decoder refuses one)
        return FileRecord(name, error=f"cannot read: {exc}")
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):  # a FIFO would block, a device never end
            return FileRecord(name, error="not a regular file")
        digest = hashlib.sha256()
        kept = bytearray() if keep and st.st_size <= limit else None
        size = 0
        while chunk := os.read(fd, _HASH_PIECE):
            digest.update(chunk)
            size += len(chunk)
            if kept is not None:
                if size > limit:  # it grew since fstat: hashed, not attached
                    kept = None
                else:
                    kept += chunk
            if time.monotonic() > deadline:
                return FileRecord(
                    name, error=f"not hashed within the step's timeout ({size:,} bytes read)"
                )
        # A file too big to attach is still hashed: the log names it, the DAQ keeps it.
        return FileRecord(name, size, digest.hexdigest(), "", None if kept is None else bytes(kept))
    except OSError as exc:
        return FileRecord(name, error=f"cannot read: {exc}")
    finally:
        os.close(fd)


def _exited(pid: int) -> bool:
    """Whether the child has ended, without reaping it (its id stays its own)."""
    try:
        return os.waitid(os.P_PID, pid, os.WEXITED | os.WNOHANG | os.WNOWAIT) is not None
    except ChildProcessError:
        return True


class _Reaper:
    """Every process a DAQ program leaves behind, killed once it is done, even one that
    left its process group (`setsid`): while a program runs, cts is a child subreaper
    (Linux `PR_SET_CHILD_SUBREAPER`), so what it orphans becomes cts's child, not init's;
    at `close` every child of cts that was not there before is killed with its group and
    reaped. Where the system has no subreapers, such a process escapes (docs/acquisition.md)."""

    def __init__(self) -> None:
        self.before = _children()
        self.active = _subreaper(True)

    def cancel(self) -> None:
        """Nothing was started: cts is no subreaper any more."""
        if self.active:
            _subreaper(False)

    def close(self, group: int) -> int:
        """Kill and reap what the program left (its `group` was killed already: once it
        is empty every orphan of it has reached cts); how many there were."""
        if not self.active:
            return 0
        killed: set[int] = set()
        unreaped: set[int] = set()
        try:
            end = time.monotonic() + 2.0
            while time.monotonic() < end:
                left = _children() - self.before - killed
                for pid in left:
                    _kill_with_group(pid)
                killed |= left
                unreaped |= left
                _reap(unreaped, 0.0)  # the group's killed members, reparented here: reaped
                if not left and not _group_alive(group):
                    break
                time.sleep(0.002)
        finally:
            _subreaper(False)
        _reap(unreaped, time.monotonic() + 1.0)
        return len(killed)


def _group_alive(group: int) -> bool:
    try:
        os.killpg(group, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _kill_with_group(pid: int) -> None:
    """SIGKILL to a process and, where it leads one (setsid), to its process group."""
    try:
        if os.getpgid(pid) == pid:
            os.killpg(pid, signal.SIGKILL)
        os.kill(pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def _reap(pids: set[int], deadline: float) -> None:
    """Reap the children killed (no zombie left in cts), waiting for them until the
    deadline (none: those that have ended)."""
    while True:
        for pid in list(pids):
            try:
                if os.waitpid(pid, os.WNOHANG)[0]:
                    pids.discard(pid)
            except ChildProcessError:
                pids.discard(pid)
        if not pids or time.monotonic() >= deadline:
            return
        time.sleep(0.005)


def _subreaper(on: bool) -> bool:
    """Make this process a child subreaper (Linux); False where it cannot be one."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        return bool(libc.prctl(36, 1 if on else 0, 0, 0, 0) == 0)  # PR_SET_CHILD_SUBREAPER
    except (OSError, AttributeError):
        return False


def _children() -> set[int]:
    """The process ids of this process's children (Linux /proc)."""
    me = os.getpid()
    found: set[int] = set()
    try:
        tasks = os.listdir(f"/proc/{me}/task")
        for task in tasks:
            with open(f"/proc/{me}/task/{task}/children") as f:
                found.update(int(pid) for pid in f.read().split())
        return found
    except OSError:
        pass
    for entry in os.listdir("/proc"):  # a kernel without the children files
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    if int(f.read().rsplit(")", 1)[1].split()[1]) == me:
                        found.add(int(entry))
            except (OSError, ValueError, IndexError):
                pass
    return found
