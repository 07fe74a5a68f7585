"""Log messages to pandas DataFrames, fast: one columnar JSON parse per topic.

Each topic's payloads are joined into newline-delimited JSON and parsed once by
pyarrow's JSON reader with an explicit Arrow schema derived from the channel's
JSON Schema (campaign.log.channels), so the column types do not depend on what
the first messages happen to hold, and a field an older log lacks is null.
Nested objects (commanded, measured, error) become `<object>_<field>` columns.
"""

from __future__ import annotations

import io
import json
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.json as pa_json

from campaign.log import Channel

LogMessages = list[tuple[int, bytes]]  # (log_time_ns, JSON payload), as RawLog holds them
_SCALARS = {
    "number": pa.float64(),
    "integer": pa.int64(),
    "string": pa.string(),
    "boolean": pa.bool_(),
}


def mixed(schema: dict[str, Any]) -> bool:
    """A value of more than one JSON type (`in_tolerance`: true, false or "undecided"), which
    a columnar parse cannot type: read message by message instead."""
    kinds = [s for s in schema.get("anyOf", []) if s.get("type") != "null"]
    return len(kinds) > 1


def arrow_type(schema: dict[str, Any]) -> pa.DataType:
    """The Arrow type of one JSON Schema node (nullable types and enums included)."""
    if "anyOf" in schema:
        kinds = [s for s in schema["anyOf"] if s.get("type") != "null"]
        return arrow_type(kinds[0])
    if "enum" in schema:
        return pa.string() if isinstance(schema["enum"][0], str) else pa.int64()
    kind: Any = schema.get("type")  # a JSON value: a type name, a list of them, or absent
    if isinstance(kind, list):
        kind = next(k for k in kind if k != "null")
    if kind == "object":
        props = schema["properties"].items()
        return pa.struct([pa.field(k, arrow_type(v)) for k, v in props if _tabular(v)])
    return _SCALARS[kind]


def _tabular(schema: dict[str, Any]) -> bool:
    """A node that makes columns: not a list, not an object of open names (`values`)."""
    kind = schema.get("type")
    if mixed(schema):
        return False
    return kind != "array" and not (kind == "object" and "properties" not in schema)


def arrow_schema(channel: Channel) -> pa.Schema:
    """Columns of the channel's fields; lists and open objects are read from the JSON."""
    props = channel.schema["properties"]
    return pa.schema([pa.field(k, arrow_type(v)) for k, v in props.items() if _tabular(v)])


def _empty(schema: pa.Schema) -> pa.Table:
    return schema.empty_table()


def parse_table(channel: Channel, messages: LogMessages) -> pa.Table:
    """All messages of one channel as one Arrow table, with a log_time_ns column first."""
    schema = arrow_schema(channel)
    if not messages:
        table = _empty(schema)
        times = pa.array([], pa.int64())
    else:
        # Compact JSON never holds a raw newline: one message per line.
        data = b"\n".join(payload for _, payload in messages)
        table = pa_json.read_json(
            io.BytesIO(data),
            read_options=pa_json.ReadOptions(block_size=max(1 << 20, len(data) // 8 + 1)),
            parse_options=pa_json.ParseOptions(
                explicit_schema=schema, unexpected_field_behavior="ignore"
            ),
        )
        times = pa.array(np.fromiter((t for t, _ in messages), np.int64, len(messages)))
    table = table.flatten()  # struct fields become "commanded.x_mm" columns
    table = table.rename_columns([name.replace(".", "_") for name in table.column_names])
    return table.add_column(0, "log_time_ns", times)


def to_frame(channel: Channel, messages: LogMessages) -> pd.DataFrame:
    """All messages of one channel as a DataFrame, one row per message, in log order; a
    field of mixed types (`mixed`) as Python values, parsed message by message."""
    frame: pd.DataFrame = parse_table(channel, messages).to_pandas()  # pyarrow is untyped
    for name, schema in channel.schema["properties"].items():
        if mixed(schema):
            values = [json.loads(payload).get(name) for _, payload in messages]
            frame[name] = pd.Series(values, index=frame.index, dtype=object)
    return frame
