"""Post-run analysis of campaign logs (`cts analyze`, docs/analysis.md).

from campaign.analysis import load, summarize
data = load(["entry-1.mcap", "entry-1-resumed.mcap"])
data.points, data.samples, data.events   # pandas DataFrames
summary = summarize(data)


What the other rooms use (importing this room loads pandas and pyarrow: only
`cts analyze` and notebooks do).
"""

from campaign.analysis.export import points_table, write_all
from campaign.analysis.load import AnalysisError, CampaignData, LogInfo, load
from campaign.analysis.stats import Summary, summarize
from campaign.analysis.tables import TextTable, all_tables, headline

__all__ = [
    "AnalysisError",
    "CampaignData",
    "LogInfo",
    "Summary",
    "TextTable",
    "all_tables",
    "headline",
    "load",
    "points_table",
    "summarize",
    "write_all",
]
