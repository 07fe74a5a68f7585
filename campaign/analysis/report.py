"""report.html: one self-contained page (styles inline, PNGs as base64, no external asset)."""

from __future__ import annotations

import base64
import html
from pathlib import Path

import pandas as pd

from campaign.analysis.stats import Summary
from campaign.analysis.tables import TextTable, all_tables, headline

MAX_POINT_ROWS = 2000  # the full table is in points.csv; a page this long is still usable
_STYLE = """
body{font-family:system-ui,sans-serif;margin:2em auto;max-width:1300px;color:#222}
h1{font-size:1.5em}h2{font-size:1.15em;margin-top:1.8em;border-bottom:1px solid #ccc}
table{border-collapse:collapse;margin:.5em 0;font-size:.9em}
th,td{border:1px solid #ccc;padding:3px 8px;text-align:right}th{background:#f3f3f3}
td:first-child,th:first-child{text-align:left}.note{color:#555;font-size:.85em}
.warn{color:#b00;font-weight:bold}img{max-width:100%;border:1px solid #ddd}
.scroll{max-height:500px;overflow:auto;display:inline-block}
"""


def _table(t: TextTable) -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c in t.columns)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(v)}</td>" for v in row) + "</tr>" for row in t.rows
    )
    note = f'<p class="note">{html.escape(t.note)}</p>' if t.note else ""
    empty = "" if t.rows else '<p class="note">none</p>'
    return f"<h2>{html.escape(t.title)}</h2><table><tr>{head}</tr>{body}</table>{empty}{note}"


def _image(title: str, png: Path) -> str:
    data = base64.b64encode(png.read_bytes()).decode("ascii")
    alt = html.escape(title)
    return f'<h2>{alt}</h2><img alt="{alt}" src="data:image/png;base64,{data}">'


def _points(table: pd.DataFrame) -> str:
    shown = table.head(MAX_POINT_ROWS).drop(columns=["log_time_ns"], errors="ignore")
    cut = len(table) - len(shown)
    more = f'<p class="note">first {len(shown)} of {len(table)} rows; all in points.csv</p>'
    body = shown.to_html(index=False, float_format=lambda v: f"{v:.4f}", na_rep="-", border=0)
    return (
        f'<h2>Every decision (points.csv)</h2><div class="scroll">{body}</div>{more if cut else ""}'
    )


def _warn(line: str) -> str:
    """Unfinished logs and missing earlier logs stand out."""
    return ' class="warn"' if "unfinished" in line or line.startswith("warning") else ""


def render(summary: Summary, table: pd.DataFrame, plots: dict[str, Path]) -> str:
    """The whole page as a string."""
    lines = headline(summary)
    parts = [
        f"<!DOCTYPE html><html><head><meta charset='utf-8'>"
        f"<title>cts analyze: {html.escape(summary.campaign)}</title><style>{_STYLE}</style>"
        f"</head><body><h1>Campaign {html.escape(summary.campaign)}</h1>",
        "".join(f"<p{_warn(line)}>{html.escape(line)}</p>" for line in lines),
        *(_table(t) for t in all_tables(summary)),
        *(_image(title, png) for title, png in plots.items()),
        _points(table),
        "</body></html>",
    ]
    return "\n".join(parts)


def write_report(summary: Summary, table: pd.DataFrame, plots: dict[str, Path], out: Path) -> Path:
    out.write_text(render(summary, table, plots), encoding="utf-8")
    return out
