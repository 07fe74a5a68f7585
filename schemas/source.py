"""Safe YAML loading that remembers where every value came from.

Why not `yaml.safe_load`: it silently keeps the last of two duplicate keys,
reads `no` as False and `1:30` as 90 (YAML 1.1), and forgets line numbers,
so a validation error could not point at the line to fix. This loader
composes the node tree with PyYAML's safe machinery (no object construction
from tags), follows YAML 1.2's core schema for booleans and numbers, refuses
duplicate keys, and records a 1-based (line, column) for every path.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from .problems import MAX_SHOWN as MAX_SHOWN
from .problems import Problem as Problem
from .problems import SourceError as SourceError

Path = tuple[str | int, ...]

_BOOL = "tag:yaml.org,2002:bool"
_INT = "tag:yaml.org,2002:int"
_FLOAT = "tag:yaml.org,2002:float"
_MERGE = "tag:yaml.org,2002:merge"
_PLAIN_TAGS = ("tag:yaml.org,2002:map", "tag:yaml.org,2002:seq")


# libyaml's parser where PyYAML has it (ten times faster on a 10,000-point matrix); the
# resolver, the constructors and the node tree are the same safe Python ones either way.
_SafeBase = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class _Loader(_SafeBase):  # type: ignore[misc,valid-type]  # chosen at run time
    """SafeLoader with YAML 1.2 core-schema scalars."""


_Loader.yaml_implicit_resolvers = {
    first: [r for r in resolvers if r[0] not in (_BOOL, _INT, _FLOAT)]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_Loader.add_implicit_resolver(
    _BOOL, re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$"), list("tTfF")
)
_Loader.add_implicit_resolver(_INT, re.compile(r"^[-+]?[0-9]+$"), list("-+0123456789"))
_Loader.add_implicit_resolver(
    _FLOAT,
    re.compile(
        r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
        r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$"
    ),
    list("-+0123456789."),
)


def _construct_int(loader: _Loader, node: ScalarNode) -> int:
    text = loader.construct_scalar(node)
    if len(text.lstrip("+-")) > MAX_INT_DIGITS:  # Python refuses to convert such an int anyway
        raise yaml.constructor.ConstructorError(
            None,
            None,
            f"an integer of {len(text):,} digits is not a number cts can use",
            node.start_mark,
        )
    return int(text)


_Loader.add_constructor(_INT, _construct_int)


@dataclass(frozen=True)
class Mark:
    line: int
    column: int


@dataclass
class SourceDoc:
    """Plain data from a YAML file and the place of every value and key in it."""

    file: str
    data: Any
    value_marks: dict[Path, Mark] = field(default_factory=dict)
    key_marks: dict[Path, Mark] = field(default_factory=dict)

    def mark_for(self, path: Path, *, key: bool = False) -> Mark:
        """The mark of the deepest recorded prefix of `path` (the file's start if none)."""
        marks = self.key_marks if key else self.value_marks
        for end in range(len(path), -1, -1):
            found = marks.get(path[:end]) or (self.value_marks.get(path[:end]) if key else None)
            if found is not None:
                return found
        return Mark(1, 1)


def _mark(node: Node) -> Mark:
    return Mark(node.start_mark.line + 1, node.start_mark.column + 1)


# Bounds on building the document, so that no file can take unbounded time or
# memory: an alias or merge-key "bomb" repeats parts of a small file exponentially,
# and a recursive alias (&r [*r]) never ends. A 100,000-point matrix written out
# point by point has about 700,000 values, each built once, and a depth of 6.
MAX_VALUES = 1_000_000
MAX_REPEATS = 100_000  # values built again through an alias or a merge key
MAX_DEPTH = 32
MAX_INT_DIGITS = 30


def _too_deep() -> str:
    return f"nested deeper than {MAX_DEPTH} levels"


class _Bound(Exception):
    """The document is beyond a bound: building stops at once."""

    def __init__(self, problem: Problem) -> None:
        self.problem = problem


class _Builder:
    def __init__(self, loader: _Loader, doc: SourceDoc) -> None:
        self.loader = loader
        self.doc = doc
        self.problems: list[Problem] = []
        self.values = 0
        self.repeats = 0
        self._seen: set[int] = set()

    def problem(self, node: Node, message: str) -> None:
        m = _mark(node)
        self.problems.append(Problem(self.doc.file, m.line, m.column, message))

    def build(self, node: Node, path: Path) -> Any:
        self.values += 1
        if id(node) in self._seen:
            self.repeats += 1
        else:
            self._seen.add(id(node))
        if self.values > MAX_VALUES or self.repeats > MAX_REPEATS:
            m = _mark(node)
            what = (
                f"{MAX_VALUES:,} values"
                if self.values > MAX_VALUES
                else (f"{MAX_REPEATS:,} repeated values")
            )
            raise _Bound(
                Problem(
                    self.doc.file,
                    m.line,
                    m.column,
                    f"the document expands to more than {what} (aliases or merge "
                    "keys repeat parts of it): refused",
                )
            )
        if len(path) > MAX_DEPTH:
            m = _mark(node)
            raise _Bound(
                Problem(
                    self.doc.file, m.line, m.column, f"{_too_deep()} (a recursive alias?): refused"
                )
            )
        self.doc.value_marks.setdefault(path, _mark(node))
        if isinstance(node, (MappingNode, SequenceNode)) and node.tag not in _PLAIN_TAGS:
            self.problem(node, f"tag {node.tag} is not allowed: plain YAML only")
            return None
        if isinstance(node, MappingNode):
            return self._mapping(node, path)
        if isinstance(node, SequenceNode):
            return [self.build(item, (*path, i)) for i, item in enumerate(node.value)]
        assert isinstance(node, ScalarNode)
        try:
            value = self.loader.construct_object(node, deep=True)
        except yaml.YAMLError as exc:
            self.problem(node, f"cannot read value: {getattr(exc, 'problem', exc)}")
            return None
        if isinstance(value, str) and "\0" in value:
            # No file name, program, argument or host can hold one: refused here, before
            # any of them reaches the system (and after the rig moved, a run would crash).
            self.problem(node, "text with a NUL character (\\0) in it: refused")
            return None
        return value

    def _mapping(self, node: MappingNode, path: Path) -> dict[str, Any]:
        result: dict[str, Any] = {}
        first_seen: dict[str, Mark] = {}
        merged: dict[str, Any] = {}
        for key_node, value_node in node.value:
            if key_node.tag == _MERGE:
                for source in _merge_sources(value_node):
                    merged.update(self._mapping(source, path))
                continue
            key = self.build(key_node, (*path, "<key>"))
            if not isinstance(key, str):
                self.problem(key_node, f"keys must be text, got {key!r}")
                continue
            if key in first_seen:
                first = first_seen[key]
                self.problem(
                    key_node,
                    f"duplicate key '{join_path((*path, key))}' (first given at line {first.line});"
                    " YAML forbids it",
                )
                continue
            first_seen[key] = _mark(key_node)
            self.doc.key_marks[(*path, key)] = _mark(key_node)
            result[key] = self.build(value_node, (*path, key))
        return {**merged, **result}


def _merge_sources(node: Node) -> list[MappingNode]:
    if isinstance(node, MappingNode):
        return [node]
    if isinstance(node, SequenceNode):
        return [n for n in node.value if isinstance(n, MappingNode)]
    return []


def join_path(path: Path) -> str:
    """A path as a person writes it: runs[0].points[2].x_mm."""
    text = ""
    for part in path:
        if isinstance(part, int):
            text += f"[{part}]"
        else:
            text += f".{part}" if text else str(part)
    return text or "(document)"


def _first_line(exc: Exception) -> str:
    return str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__


def load_yaml(text: str, file: str) -> SourceDoc:
    """Parse one YAML document; raises SourceError with every problem found."""
    doc = SourceDoc(file=file, data=None)
    try:
        loader = _Loader(text)
    except yaml.YAMLError as exc:  # e.g. control characters, caught while reading the stream
        raise SourceError([Problem(file, 1, 1, f"YAML error: {_first_line(exc)}")]) from None
    try:
        root = loader.get_single_node()
        if root is None:
            raise SourceError([Problem(file, 1, 1, "the file is empty")])
        builder = _Builder(loader, doc)
        doc.data = builder.build(root, ())
    except _Bound as exc:
        raise SourceError([exc.problem]) from None
    except RecursionError:  # PyYAML's pure-Python composer recurses once per level
        raise SourceError([Problem(file, 1, 1, f"{_too_deep()}: refused")]) from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line, col = (mark.line + 1, mark.column + 1) if mark else (1, 1)
        what = exc.problem or exc.context or "invalid YAML"
        if exc.problem and exc.context and exc.context_mark is not None:
            what += f" ({exc.context} started at line {exc.context_mark.line + 1})"
        raise SourceError([Problem(file, line, col, f"YAML syntax error: {what}")]) from None
    except yaml.YAMLError as exc:
        raise SourceError([Problem(file, 1, 1, f"YAML error: {_first_line(exc)}")]) from None
    finally:
        loader.dispose()
    if builder.problems:
        raise SourceError(builder.problems)
    return doc
