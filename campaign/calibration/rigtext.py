"""A rig file's text with some values replaced, every comment kept (docs/calibration.md).

The file is edited line by line, never round-tripped through a YAML dumper
(which would drop the comments that say where each value comes from): on the
line that holds a value, the value is replaced where it stands (a block
`key: value` or a key inside a flow mapping `{key: value, ...}`), and the
line's comment becomes the calibration's: the date, the residual, the
previous value. A value the file does not have yet (`theta_offset_deg`) is
added as a line at the end of its block.
"""

from __future__ import annotations

import datetime
import re
from dataclasses import dataclass
from pathlib import Path

from campaign.errors import RunFailed

_KEY = re.compile(r"^(?P<indent>\s*)(?P<key>[A-Za-z_][\w]*):(?P<rest>.*)$")


@dataclass(frozen=True)
class Change:
    """One value to write: its path in the file, e.g. ("axes", "dx", "pot", "counts_per_mm")."""

    path: tuple[str, ...]
    value: float
    note: str  # the comment's text for this value, e.g. "residual RMS 0.012 mm"


def number(value: float) -> str:
    """A value as written in the file: as short as it stays exact to 1e-6 relative."""
    if value == int(value) and abs(value) < 1e15:
        return str(int(value))
    for digits in range(1, 17):
        text = f"{value:.{digits}f}".rstrip("0")
        if abs(float(text) - value) <= 1e-9 * max(1.0, abs(value)):
            return text
    return repr(value)


def _split_comment(rest: str) -> tuple[str, str]:
    """The value part and the comment (a # outside quotes, after a space)."""
    quote = None
    for i, ch in enumerate(rest):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (i == 0 or rest[i - 1] in " \t"):
            return rest[:i], rest[i:]
    return rest, ""


def _paths(lines: list[str]) -> list[tuple[tuple[str, ...], re.Match[str] | None]]:
    """Each line's block path (the keys above it and its own) and its match."""
    stack: list[tuple[int, str]] = []
    out: list[tuple[tuple[str, ...], re.Match[str] | None]] = []
    for line in lines:
        m = _KEY.match(line)
        if m is None or line.lstrip().startswith(("#", "-")):
            out.append(((), None))
            continue
        indent = len(m.group("indent"))
        while stack and stack[-1][0] >= indent:
            stack.pop()
        stack.append((indent, m.group("key")))
        out.append((tuple(k for _, k in stack), m))
    return out


def _replace_flow(value_part: str, key: str, new: str) -> tuple[str, str] | None:
    """`{a: 1, key: 2}` with key's value replaced; None when key is not in it."""
    m = re.search(rf"([{{,]\s*{re.escape(key)}\s*:\s*)([^,}}]+?)(\s*[,}}])", value_part)
    if m is None:
        return None
    old = m.group(2)
    return value_part[: m.start(2)] + new + value_part[m.end(2) :], old


def apply_changes(text: str, changes: list[Change], stamp: str) -> tuple[str, dict[str, str]]:
    """The text with every change made, and each change's previous value (as written;
    "absent" for a value added). `stamp`, e.g. "CALIBRATED 2026-12-13 cts calibrate pots",
    opens each changed line's comment. Raises KeyError for a path the file cannot take."""
    lines = text.splitlines(keepends=True)
    previous: dict[str, str] = {}
    for change in changes:
        paths = _paths(lines)
        where: tuple[int, re.Match[str] | None, str | None] | None = None
        for i, (path, m) in enumerate(paths):
            if path == change.path:
                where = (i, m, None)
                break
            if path == change.path[:-1] and m is not None and "{" in m.group("rest"):
                where = (i, m, change.path[-1])
                break
        if where is None:
            i, old = _add_line(lines, paths, change), "absent"
        else:
            i, m, flow_key = where
            assert m is not None
            value_part, comment = _split_comment(m.group("rest").rstrip("\n"))
            new = number(change.value)
            if flow_key is None:
                old = value_part.strip()
                value_part = " " + new
            else:
                replaced = _replace_flow(value_part, flow_key, new)
                if replaced is None:
                    raise KeyError(".".join(change.path))
                value_part, old = replaced
            lines[i] = f"{m.group('indent')}{m.group('key')}:{value_part.rstrip()}  {comment}"
        previous[".".join(change.path)] = old
        note = f"{change.path[-1]} was {old}" + (f", {change.note}" if change.note else "")
        body = lines[i].rstrip("\n")
        value_part, comment = _split_comment(body)
        if comment.startswith(f"# {stamp}:"):
            comment = f"{comment}; {note}"
        else:
            comment = f"# {stamp}: {note}"
        lines[i] = f"{value_part.rstrip()}  {comment}\n"
    return "".join(lines), previous


def _add_line(
    lines: list[str], paths: list[tuple[tuple[str, ...], re.Match[str] | None]], change: Change
) -> int:
    """A new `key: value` line at the end of the block change.path[:-1]; its index."""
    parent = change.path[:-1]
    last = None
    indent = ""
    for i, (path, m) in enumerate(paths):
        if len(path) > len(parent) and path[: len(parent)] == parent and m is not None:
            last, indent = i, m.group("indent")
    if last is None:
        raise KeyError(".".join(change.path))
    line = f"{indent}{change.path[-1]}: {number(change.value)}\n"
    lines.insert(last + 1, line)
    return last + 1


def stamp(command: str) -> str:
    """The comment's opening for today's calibration by `cts calibrate COMMAND`."""
    return f"CALIBRATED {datetime.date.today().isoformat()} by cts calibrate {command}"


def write_checked(text: str, out: Path) -> None:
    """The new rig file, validated as any rig file is, then written."""
    from schemas.rig import RigFile
    from schemas.source import SourceError, load_yaml
    from schemas.validation import validate_doc

    try:
        validate_doc(RigFile, load_yaml(text, str(out))).to_rig()
    except (SourceError, ValueError) as exc:
        raise RunFailed(f"the calibrated rig file would not load: {exc}") from None
    out.write_text(text)
