"""Reading the files a user names: regular files only, and never more than a bound.

`/dev/zero` as a run matrix grows without end and a FIFO blocks forever: both are
refused from `stat` before the file is opened. A file larger than its format's
bound is refused with the bound named, before it is read.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

# Bounds, each far above any real file of its kind: the largest matrix cts accepts
# (100,000 points) written out point by point is about 5 MB of YAML.
MAX_YAML_BYTES = 16 * 1024 * 1024
MAX_CSV_BYTES = 16 * 1024 * 1024


class FileRefused(OSError):
    """The file cannot be read as asked: missing, not a regular file, or too large."""


def regular_file(path: Path) -> os.stat_result:
    """`stat` of a regular file (symbolic links followed); FileRefused otherwise."""
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise
    except OSError as exc:  # a symbolic-link loop, a name too long, no permission
        raise FileRefused(f"cannot open: {exc.strerror or exc}") from None
    if not stat.S_ISREG(info.st_mode):
        raise FileRefused(f"not a regular file ({_kind(info.st_mode)}): refused before reading")
    return info


def read_bounded_text(path: Path, max_bytes: int) -> str:
    """The text of a regular UTF-8 file of at most `max_bytes` (a leading BOM dropped).

    Raises FileNotFoundError, FileRefused (with the reason), or UnicodeDecodeError.
    """
    info = regular_file(path)
    if info.st_size > max_bytes:
        raise FileRefused(
            f"{info.st_size:,} bytes is more than the {max_bytes:,} bytes such a file may have"
        )
    with open(path, "rb") as f:
        data = f.read(max_bytes + 1)  # the size may have changed since stat
    if len(data) > max_bytes:
        raise FileRefused(f"more than the {max_bytes:,} bytes such a file may have")
    return data.decode("utf-8-sig")


def _kind(mode: int) -> str:
    for test, name in (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "a special file"
