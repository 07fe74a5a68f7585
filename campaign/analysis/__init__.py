"""Post-run analysis of campaign logs (`cts analyze`, docs/analysis.md).

from campaign.analysis import load, summarize
data = load(["entry-1.mcap", "entry-1-resumed.mcap"])
data.points, data.samples, data.events   # pandas DataFrames
summary = summarize(data)
"""

from campaign.analysis.load import AnalysisError, CampaignData, LogInfo, load
from campaign.analysis.stats import Summary, summarize

__all__ = ["AnalysisError", "CampaignData", "LogInfo", "Summary", "load", "summarize"]
