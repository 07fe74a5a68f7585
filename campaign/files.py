"""Writing the files a command makes for the user: whole or not at all, never over one unasked.

A rig file, a plot or a report is written to a temporary file in the same folder,
fsynced, then given its name in one step (a rename, or a link when it must not
replace anything), and the folder fsynced: a crash, a kill or a full disk leaves
either the old file or the new one, never a torn one, and the temporary file is
removed. A name that exists already is refused (`InvalidInput`, exit 2) unless
the command was given `--force`; `check_outputs` says so before anything moves.
"""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
from pathlib import Path

from campaign.errors import InvalidInput, RunFailed


def fsync_dir(folder: Path) -> None:
    """The directory entry itself durable (a rename or link is in the directory)."""
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def same_file(a: Path, b: Path) -> bool:
    """Whether two paths name one file (through symlinks and hard links)."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return a.resolve() == b.resolve()


def check_outputs(outputs: list[tuple[str, Path | None]], force: bool) -> None:
    """Refuse (exit 2) an output that exists, unless `force`, and one that is not a file we
    could write: run before the command does anything else. `outputs`: (what, path)."""
    seen: list[Path] = []
    for what, path in outputs:
        if path is None:
            continue
        if any(same_file(path, other) or path == other for other in seen):
            raise InvalidInput(f"{path}: given as two outputs; give each its own name")
        seen.append(path)
        if path.is_dir():
            raise InvalidInput(f"{path}: the {what} is a folder")
        if (path.exists() or path.is_symlink()) and not force:
            raise InvalidInput(f"{path}: the {what} exists; --force replaces it")
        if not path.parent.is_dir():
            raise InvalidInput(f"{path}: the folder {path.parent} does not exist")


def write_whole(path: Path, data: bytes | str, replace: bool = False) -> None:
    """`data` under `path`, whole or not at all (the module's docstring). Without `replace`
    an existing file is never overwritten (FileExistsError). A failed write (a full disk)
    raises RunFailed with one line, and whatever was under `path` is as it was."""
    raw = data.encode() if isinstance(data, str) else data
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(raw)
                f.flush()
                os.fsync(f.fileno())
        except OSError as exc:
            kept = "is unchanged" if path.exists() else "was not written"
            raise RunFailed(f"cannot write {path}: {exc.strerror or exc}; {path} {kept}") from None
        if replace:
            os.replace(tmp, path)
        else:
            _link_new(Path(tmp), path)
        fsync_dir(path.parent)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)


def _link_new(tmp: Path, path: Path) -> None:
    try:
        os.link(tmp, path)  # fails rather than replace an existing file
    except OSError as exc:
        if exc.errno not in (errno.EPERM, errno.ENOTSUP, errno.EXDEV, errno.EMLINK):
            raise
        # A file system without hard links: the name is taken exclusively, then replaced.
        os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644))
        os.replace(tmp, path)
