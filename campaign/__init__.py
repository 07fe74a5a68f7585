"""Planning, sequencing, logging, analysis and the `cts` command line."""

__version__ = "0.1.0"
