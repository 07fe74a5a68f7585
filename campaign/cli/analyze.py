"""`cts analyze`: how well the positioner did, from the campaign's logs (docs/analysis.md)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from campaign import output
from campaign.cli.options import Format, JsonOption, TableFormatOption, chosen_format
from campaign.errors import InvalidInput

if TYPE_CHECKING:
    from campaign.analysis import TextTable


def _print(t: TextTable) -> None:
    """A table of the summary on stdout, never cut (cells are text, never markup: "[mm]"
    stays); its note after it; an empty one is one line."""
    from rich.markup import escape
    from rich.table import Table

    if not t.rows:
        output.plain(f"{t.title}.")
        return
    table = Table(title=t.title, header_style="bold")
    for k, name in enumerate(t.columns):
        table.add_column(escape(name), justify="left" if k == 0 else "right")
    for row in t.rows:
        table.add_row(*(escape(v) for v in row))
    output.print_table(table, [t.note] if t.note else [])


def analyze(
    logs: Annotated[
        list[Path],
        typer.Argument(
            help="Campaign logs (.mcap): one, or every log of a resumed campaign.",
            show_default=False,
            metavar="LOG.mcap",
        ),
    ],
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            help="Write points.csv/.parquet, samples.parquet, summary.json, "
            "PNG plots and report.html here.",
        ),
    ] = None,
    fmt: TableFormatOption = Format.table,
    as_json: JsonOption = False,
    force: Annotated[
        bool, typer.Option("--force", help="Replace the files an earlier --out left there.")
    ] = False,
) -> None:
    """Summarise a campaign: points, errors, tolerance, repeatability, times against the plan."""
    fmt = chosen_format(as_json, fmt)
    # pandas and pyarrow load here, for this command only.
    from campaign.analysis import (
        AnalysisError,
        all_tables,
        headline,
        load,
        points_table,
        summarize,
        write_all,
    )

    if out is not None and out.is_dir():  # before anything is read: nothing replaced unasked
        from campaign.analysis import report_files
        from campaign.files import check_outputs

        check_outputs([("report's file", path) for path in report_files(out)], force)
    try:
        data = load(logs)
    except AnalysisError as exc:
        raise InvalidInput(str(exc)) from None
    summary = summarize(data)
    for line in headline(summary):  # the data on stdout stays pure for csv and json
        output.plain(line) if fmt is Format.table else output.message(line)
    if fmt is Format.json:
        output.print_json(summary.as_json())
    elif fmt is Format.csv:
        output.plain(points_table(data).to_csv(index=False).rstrip("\n"))
    else:
        for table in all_tables(summary):
            _print(table)
    if out is not None:
        try:
            written = write_all(data, summary, out)
        except OSError as exc:
            raise InvalidInput(f"cannot write to {out}: {exc}") from None
        output.message(f"wrote {len(written.files)} files to {out}; open {written.report}")
