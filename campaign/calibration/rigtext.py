"""A rig file's text with some values replaced, every comment kept (docs/calibration.md).

The file is never round-tripped through a YAML dumper (which would drop the
comments that say where each value comes from): the YAML parser's own node
tree says where each value stands in the text (its first and last character),
and only that stretch is replaced. A number is written where the old one stood,
in a block line or inside a flow mapping, even one that spans lines; a value
the file does not have yet (`theta_offset_deg`, a linearity table, the
calibration record) is added at the end of its mapping, in the mapping's own
style. The changed line's comment becomes the calibration's: the date, the
value replaced, the residual.

Whatever the layout, the result is parsed again and must hold exactly the old
values with the changes made; anything the editor cannot change that way (an
alias, a quoted number, a value on several lines) raises `Uneditable` with the
reason, and `cts calibrate` then writes the calibrated file whole instead
(`render_whole`), saying why. `check_editable` runs the same edit with stand-in
values, so a command knows before the rig moves.
"""

from __future__ import annotations

import copy
import datetime
import json
import math
from dataclasses import dataclass
from typing import Any

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

LINE_WIDTH = 96  # where a long flow sequence written here wraps


@dataclass(frozen=True)
class Change:
    """One value to write: its path in the file, e.g. ("axes", "dx", "pot", "counts_per_mm"),
    a number or a whole structure (mappings, lists, numbers, text: a linearity table, the
    calibration record), and the note for its comment (e.g. "residual RMS 0.012 mm")."""

    path: tuple[str, ...]
    value: Any
    note: str


class Uneditable(ValueError):
    """The file's layout is one the editor cannot change by its values alone (the reason)."""


def number(value: float) -> str:
    """A value as written in the file: as short as it stays exact to 1e-9 relative (fixed
    point, or with an exponent where that is shorter: a covariance's 1.28683e-05)."""
    if value == int(value) and abs(value) < 1e15:
        return str(int(value))
    found = []
    for digits in range(1, 13):
        text = f"{value:.{digits}f}".rstrip("0")
        if abs(float(text) - value) <= 1e-9 * abs(value):
            found.append(text)
            break
    for digits in range(1, 18):
        text = f"{value:.{digits}g}"
        if abs(float(text) - value) <= 1e-9 * abs(value):
            found.append(text)
            break
    return min(found, key=len) if found else repr(value)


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


# --- rendering values as YAML text ------------------------------------------------------------


def _scalar(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        if not math.isfinite(value):
            raise Uneditable(f"{value!r} cannot be written in a rig file")
        return number(float(value))
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a YAML double-quoted one
    if value is None:
        return "null"
    raise Uneditable(f"a {type(value).__name__} cannot be written as a value")


def flow(value: Any) -> str:
    """A value on one line, in flow style."""
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {flow(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(flow(v) for v in value) + "]"
    return _scalar(value)


def wrap(text: str, column: int, indent: int) -> str:
    """A flow text that starts at `column`, broken after its commas (outside quotes) onto
    lines of `indent` spaces wherever a line would pass LINE_WIDTH."""
    out: list[str] = []
    line_len, quote, k = column, None, 0
    piece_start = 0
    while k < len(text):
        ch = text[k]
        if quote:
            if ch == "\\":
                k += 1
            elif ch == quote:
                quote = None
        elif ch == '"':
            quote = ch
        elif ch == "," and text[k + 1 : k + 2] == " ":
            piece = text[piece_start : k + 1]
            if line_len + len(piece) > LINE_WIDTH and out:
                out.append("\n" + " " * indent)
                line_len = indent
                piece = piece.lstrip()
            out.append(piece)
            line_len += len(piece)
            piece_start = k + 1
        k += 1
    piece = text[piece_start:]
    if line_len + len(piece) > LINE_WIDTH and out:
        out.append("\n" + " " * indent)
        piece = piece.lstrip()
    out.append(piece)
    return "".join(out)


def _wrapped_list(values: list[Any] | tuple[Any, ...], first: str, indent: int) -> list[str]:
    """`first` + a flow sequence, wrapped onto lines indented `indent` past LINE_WIDTH."""
    lines, line = [], first + "["
    items = [flow(v) for v in values]
    for k, item in enumerate(items):
        piece = item + (", " if k < len(items) - 1 else "]")
        if len(line) + len(piece) > LINE_WIDTH and not line.endswith("["):
            lines.append(line.rstrip())
            line = " " * indent
        line += piece
    if not items:
        line += "]"
    lines.append(line)
    return lines


def block(key: str, value: Any, indent: int) -> list[str]:
    """`key: value` in block style at `indent`, as lines (without newlines)."""
    pad = " " * indent
    if isinstance(value, dict):
        small = f"{pad}{key}: {flow(value)}"
        if all(not isinstance(v, dict | list | tuple) for v in value.values()):
            if len(small) <= LINE_WIDTH or not value:
                return [small]  # a few numbers: one line, as the rig files write them
        lines = [f"{pad}{key}:"]
        for k, v in value.items():
            lines += block(k, v, indent + 2)
        return lines
    if isinstance(value, list | tuple):
        if value and all(isinstance(v, list | tuple) for v in value):
            return [f"{pad}{key}:", *(f"{pad}  - {flow(v)}" for v in value)]
        return _wrapped_list(value, f"{pad}{key}: ", indent + 4)
    return [f"{pad}{key}: {_scalar(value)}"]


# --- where a value stands ---------------------------------------------------------------------


def _compose(text: str) -> MappingNode:
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as exc:
        raise Uneditable(f"the file does not parse: {exc}") from None
    if not isinstance(node, MappingNode):
        raise Uneditable("the file is not a mapping")
    return node


def _entry(mapping: MappingNode, key: str) -> tuple[ScalarNode, Node] | None:
    for key_node, value_node in mapping.value:
        if key_node.tag == "tag:yaml.org,2002:merge":
            raise Uneditable(f"a merge key (<<) next to '{key}': the editor cannot tell where")
        if isinstance(key_node, ScalarNode) and key_node.value == key:
            return key_node, value_node
    return None


def _shared(root: Node, target: Node) -> bool:
    """Whether `target` (or a node it holds) is reached by more than one path: an anchor
    that an alias repeats, so that editing it would change other values too."""
    seen: dict[int, int] = {}
    stack = [root]
    while stack:
        node = stack.pop()
        seen[id(node)] = seen.get(id(node), 0) + 1
        if seen[id(node)] > 1:
            continue
        if isinstance(node, MappingNode):
            stack += [n for pair in node.value for n in pair]
        elif isinstance(node, SequenceNode):
            stack += list(node.value)
    inner = [target]
    while inner:
        node = inner.pop()
        if seen.get(id(node), 0) > 1:
            return True
        if isinstance(node, MappingNode):
            inner += [n for pair in node.value for n in pair]
        elif isinstance(node, SequenceNode):
            inner += list(node.value)
    return False


def _last_line(node: Node) -> int:
    """The last line (0-based) that holds part of a node's value."""
    if isinstance(node, MappingNode | SequenceNode) and not node.flow_style:
        children: list[Node] = []
        for item in node.value:
            children += list(item) if isinstance(item, tuple) else [item]
        return max((_last_line(c) for c in children), default=node.start_mark.line)
    end = node.end_mark
    # A scalar or a flow collection ends exactly at end_mark (column 0: the line before).
    return end.line - 1 if end.column == 0 and end.line > node.start_mark.line else end.line


@dataclass
class _Place:
    parent: MappingNode  # the deepest mapping on the path that exists
    depth: int  # how many keys of the path lead to it
    key: ScalarNode | None  # the key of the path's last element, when it exists
    value: Node | None


def _locate(root: MappingNode, path: tuple[str, ...]) -> _Place:
    node: MappingNode = root
    for depth, key in enumerate(path):
        found = _entry(node, key)
        if found is None:
            return _Place(node, depth, None, None)
        key_node, value = found
        if depth == len(path) - 1:
            return _Place(node, depth, key_node, value)
        if not isinstance(value, MappingNode):
            raise Uneditable(f"{'.'.join(path[: depth + 1])} is not a mapping")
        node = value
    raise Uneditable("an empty path")


# --- the edit ---------------------------------------------------------------------------------


def _newline(text: str) -> str:
    return "\r\n" if "\r\n" in text else "\n"


def _stamp_line(lines: list[str], i: int, stamp: str, note: str, nl: str) -> None:
    body = lines[i].rstrip("\r\n")
    value_part, comment = _split_comment(body)
    if comment.startswith(f"# {stamp}:"):
        comment = f"{comment}; {note}"
    else:
        comment = f"# {stamp}: {note}"
    lines[i] = f"{value_part.rstrip()}  {comment}{nl}"


def _nest(path: tuple[str, ...], value: Any) -> Any:
    for key in reversed(path):
        value = {key: value}
    return value


def _apply_one(text: str, change: Change, stamp: str) -> tuple[str, str]:
    """The text with one change made, and the value it replaced ("absent" if added)."""
    nl = _newline(text)
    root = _compose(text)
    place = _locate(root, change.path)
    structured = isinstance(change.value, dict | list | tuple)
    if place.value is not None:
        value = place.value
        where = ".".join(change.path)
        if text[value.start_mark.index : value.start_mark.index + 1] in ("&", "*", "!") or (
            _shared(root, value)
        ):
            raise Uneditable(
                f"{where} has an anchor, an alias or a tag: other values may repeat it"
            )
        if isinstance(value, ScalarNode) and (
            value.style or value.start_mark.line != value.end_mark.line
        ):
            raise Uneditable(f"{where} is quoted or spans lines: not a number the editor writes")
        block_value = isinstance(value, MappingNode | SequenceNode) and not value.flow_style
        if not block_value:
            start, end = value.start_mark.index, value.end_mark.index
            old = text[start:end] if not structured else "replaced"
            new_value = flow(change.value) if structured else _scalar(change.value)
            text = text[:start] + new_value + text[end:]
            line = value.start_mark.line
        else:
            # A block value: its lines go, the new one comes in their place, at the key's column.
            assert place.key is not None
            lines = text.splitlines(keepends=True)
            first, last = place.key.start_mark.line, _last_line(value)
            new_lines = block(change.path[-1], change.value, place.key.start_mark.column)
            lines[first : last + 1] = [f"{s}{nl}" for s in new_lines]
            text, line, old = "".join(lines), first, "replaced"
    else:
        rest = change.path[place.depth :]
        value_text = _nest(rest[1:], change.value)
        parent = place.parent
        if parent.flow_style:
            close = parent.end_mark.index - 1
            if text[close] != "}":
                raise Uneditable(f"cannot find the end of the mapping of {rest[0]}")
            sep = ", " if parent.value else ""
            line_start = text.rfind("\n", 0, close) + 1
            owner = text[line_start:]
            indent = len(owner) - len(owner.lstrip(" ")) + 4  # past the key that holds it
            inserted = wrap(f"{sep}{rest[0]}: {flow(value_text)}", close - line_start, indent)
            text = f"{text[:close]}{inserted}{text[close:]}"
            # The stamp goes where the mapping closes, replacing the comment that ends it.
            line = parent.end_mark.line + inserted.count("\n")
        else:
            lines = text.splitlines(keepends=True)
            if lines and not lines[-1].endswith(("\n", "\r")):
                lines[-1] += nl
            if parent.value:
                column = parent.value[0][0].start_mark.column
                at = max(_last_line(k) for pair in parent.value for k in pair) + 1
            else:
                raise Uneditable(f"{'.'.join(change.path[: place.depth])} is an empty mapping")
            if parent is root:
                at = len(lines)  # the end of the file: after any trailing comment lines
            new_lines = block(rest[0], value_text, column)
            lines[at:at] = [f"{s}{nl}" for s in new_lines]
            text, line = "".join(lines), at
        old = "absent"
    lines = text.splitlines(keepends=True)
    note = f"{change.path[-1]} was {old}" + (f", {change.note}" if change.note else "")
    _stamp_line(lines, line, stamp, note, nl)
    return "".join(lines), old


def _set(doc: dict[str, Any], path: tuple[str, ...], value: Any) -> None:
    for key in path[:-1]:
        doc = doc.setdefault(key, {})
        if not isinstance(doc, dict):
            raise Uneditable(f"{'.'.join(path)}: {key} is not a mapping")
    doc[path[-1]] = _plain(value)


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def _same(a: Any, b: Any) -> bool:
    """Equal documents, numbers to 1e-9 relative (`number` writes them so)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if _is_number(a) and _is_number(b):
        return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-12)
    return type(a) is type(b) and a == b


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _data(text: str) -> Any:
    from schemas.source import SourceError, load_yaml

    try:
        return load_yaml(text, "rig file").data
    except SourceError as exc:
        raise Uneditable(f"the edited file would not parse: {exc}") from None


def expected_document(text: str, changes: list[Change]) -> dict[str, Any]:
    """The rig file's data with the changes made: what any edit must read back as."""
    doc = copy.deepcopy(_data(text))
    if not isinstance(doc, dict):
        raise Uneditable("the file is not a mapping")
    for change in changes:
        _set(doc, change.path, change.value)
    return doc


def apply_changes(text: str, changes: list[Change], stamp: str) -> tuple[str, dict[str, str]]:
    """The text with every change made, and each change's previous value (as written;
    "absent" for a value added, "replaced" for a structure). `stamp`, e.g.
    "CALIBRATED 2026-12-13 by cts calibrate pots", opens each changed line's comment.
    Raises Uneditable when the layout does not let the values change alone."""
    expected = expected_document(text, changes)
    previous: dict[str, str] = {}
    for change in changes:
        text, previous[".".join(change.path)] = _apply_one(text, change, stamp)
    if not _same(_data(text), expected):
        raise Uneditable("the edit would change more than the values asked for")
    return text, previous


def check_editable(text: str, changes: list[Change]) -> str:
    """'' when the file takes these changes (stand-ins of the values a calibration will
    write, of the same shapes), else why not: run before anything moves."""
    try:
        apply_changes(text, changes, "CHECK")
    except Uneditable as exc:
        return str(exc)
    return ""


def render_whole(text: str, changes: list[Change], header: str) -> str:
    """The calibrated rig file written whole (block style, its comments lost but `header`),
    for a file the editor cannot change in place."""
    doc = expected_document(text, changes)
    lines = [f"# {line}" for line in header.splitlines()]
    for key, value in doc.items():
        lines += block(key, value, 0)
    return "\n".join(lines) + "\n"


def stamp(command: str) -> str:
    """The comment's opening for today's calibration by `cts calibrate COMMAND`."""
    return f"CALIBRATED {datetime.date.today().isoformat()} by cts calibrate {command}"
