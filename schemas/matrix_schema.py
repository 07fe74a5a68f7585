"""The published JSON Schema of the run-matrix format, generated from the models."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .matrix import matrix_model
from .steps import STEP_SCHEMAS, StepSchema

SCHEMA_PATH = Path(__file__).with_name("run-matrix.schema.json")


def run_matrix_schema(steps: tuple[StepSchema, ...] = STEP_SCHEMAS) -> dict[str, Any]:
    """JSON Schema (draft 2020-12) of a run-matrix file with these kinds of step."""
    body = matrix_model(steps).model_json_schema()
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "cts run matrix",
        **{k: v for k, v in body.items() if k != "title"},
    }
