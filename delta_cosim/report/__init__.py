"""Run reports: ``summary.json``, ``summary.md``, time series (CSV, ``.mat``) and figures.

Importing this package does not import matplotlib; figures load it when drawn.
"""
from .summary import summary_table
from .writer import write_run

__all__ = ["summary_table", "write_run"]
