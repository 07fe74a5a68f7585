"""Turn pydantic's validation errors into FILE:LINE:COLUMN problems a person can fix."""

from __future__ import annotations

import difflib
from typing import TYPE_CHECKING, Any, TypeVar

from pydantic import BaseModel, ValidationError

from .source import Path, Problem, SourceDoc, SourceError, join_path

if TYPE_CHECKING:
    from pydantic_core import ErrorDetails  # pydantic's own, installed with it

M = TypeVar("M", bound=BaseModel)


def known_fields(model: type[BaseModel]) -> set[str]:
    """Every field name reachable from `model`, for 'did you mean' suggestions."""
    names: set[str] = set()
    seen: set[type] = set()

    def walk(cls: type[BaseModel]) -> None:
        if cls in seen:
            return
        seen.add(cls)
        for name, info in cls.model_fields.items():
            names.add(info.alias or name)
            for sub in _models_in(info.annotation):
                walk(sub)

    walk(model)
    return names


def _models_in(annotation: Any) -> list[type[BaseModel]]:
    found = []
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        found.append(annotation)
    for arg in getattr(annotation, "__args__", ()) or ():
        found.extend(_models_in(arg))
    return found


def _clean_loc(loc: tuple[Any, ...]) -> Path:
    # pydantic puts union member and validator names into loc; keep only data keys.
    return tuple(p for p in loc if isinstance(p, int) or not _is_internal(p))


_INTERNAL_PREFIXES = ("function-", "tagged-union", "list[", "dict[", "union[", "<")
_INTERNAL_NAMES = ("float", "int", "str", "bool", "list", "dict", "constrained-float")


def _is_internal(part: str) -> bool:
    """Parts of a pydantic error location that are not keys of the file: validator and
    union member names, and the run matrix's own discriminator tags ("<pose>")."""
    return part.startswith(_INTERNAL_PREFIXES) or part in _INTERNAL_NAMES or part[:1].isupper()


def problem_for(doc: SourceDoc, error: ErrorDetails, fields: set[str]) -> Problem:
    path = _clean_loc(error["loc"])
    kind = error["type"]
    where = join_path(path)
    value = error.get("input")
    if kind == "extra_forbidden":
        key = str(path[-1]) if path else "?"
        hint = difflib.get_close_matches(key, sorted(fields), n=1)
        suggestion = f"; did you mean '{hint[0]}'?" if hint else ""
        mark = doc.mark_for(path, key=True)
        message = f"{where}: unknown key '{key}'{suggestion}"
    elif kind == "missing":
        mark = doc.mark_for(path[:-1])
        message = f"{where}: required field is missing"
    elif kind == "finite_number":
        mark = doc.mark_for(path)
        message = f"{where}: must be a finite number, got {value!r}"
    elif kind in _NUMBER_KINDS:
        mark = doc.mark_for(path)
        expected = "a whole number" if kind.startswith("int") else "a number"
        message = f"{where}: expected {expected}, got {_got(value)}"
    elif kind in _SHAPE_KINDS:  # the matrix's own "a number or a list" discriminators
        mark = doc.mark_for(path)
        message = f"{where}: {error['msg']}, got {_got(value)}"
    else:
        mark = doc.mark_for(path)
        text = error["msg"]
        if text.startswith("Value error, "):
            text = text.removeprefix("Value error, ")
        message = f"{where}: {text}"
    return Problem(doc.file, mark.line, mark.column, message)


_NUMBER_KINDS = ("float_type", "float_parsing", "int_type", "int_parsing", "int_from_float")
_SHAPE_KINDS = ("number_or_list", "axis_value")


def _got(value: Any) -> str:
    """What was written instead, in the words of the file: a quoted number is text."""
    if isinstance(value, str):
        hint = " (write numbers without quotes)" if _looks_numeric(value) else ""
        return f"text {value!r}{hint}"
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "nothing (null)"
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return "a list"
    return repr(value)


def _looks_numeric(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def validate_doc(model: type[M], doc: SourceDoc, context: dict[str, Any] | None = None) -> M:
    """Validate plain data against `model`; raises SourceError with every problem."""
    try:
        return model.model_validate(doc.data, context=context)
    except ValidationError as exc:
        raise SourceError(problems_of(model, doc, exc)) from None


def problems_of(model: type[BaseModel], doc: SourceDoc, exc: ValidationError) -> list[Problem]:
    """Every problem of a failed validation, once each, in the file's order."""
    fields = known_fields(model)
    return _unique([problem_for(doc, err, fields) for err in _one_per_number(exc.errors())])


def error_paths(exc: ValidationError) -> list[Path]:
    """Where in the data each problem of a failed validation is (keys and list indices)."""
    return [_clean_loc(err["loc"]) for err in exc.errors()]


def _one_per_number(errors: list[ErrorDetails]) -> list[ErrorDetails]:
    """A number field is a float-or-int union: pydantic reports both members' errors; the
    whole-number one is dropped where the same place also has the number one."""
    floats = {_clean_loc(e["loc"]) for e in errors if e["type"].startswith("float")}
    return [
        e for e in errors if not (e["type"].startswith("int") and _clean_loc(e["loc"]) in floats)
    ]


def _unique(problems: list[Problem]) -> list[Problem]:
    seen: set[str] = set()
    result = []
    for p in sorted(problems, key=lambda p: (p.line, p.column)):
        if str(p) not in seen:
            seen.add(str(p))
            result.append(p)
    return result
