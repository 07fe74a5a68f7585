"""Post-run analysis of campaign logs (`cts analyze`, docs/analysis.md).

from campaign.analysis import load, summarize
data = load(["entry-1.mcap", "entry-1-resumed.mcap"])
data.points, data.samples, data.events   # pandas DataFrames
summary = summarize(data)


What the other rooms use is this room's face: the imports below, one name a line
(importing this room loads pandas and pyarrow: only `cts analyze` and notebooks do, so
its face is imported at once; a name here shares the name of its module `load`, which a
lazy face could not serve). To add a name, add its line.
"""

from campaign.analysis.export import points_table as points_table
from campaign.analysis.export import report_files as report_files
from campaign.analysis.export import write_all as write_all
from campaign.analysis.load import AnalysisError as AnalysisError
from campaign.analysis.load import CampaignData as CampaignData
from campaign.analysis.load import LogInfo as LogInfo
from campaign.analysis.load import load as load
from campaign.analysis.stats import Summary as Summary
from campaign.analysis.stats import summarize as summarize
from campaign.analysis.tables import TextTable as TextTable
from campaign.analysis.tables import all_tables as all_tables
from campaign.analysis.tables import headline as headline
