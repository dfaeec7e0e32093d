"""Run reports: ``summary.json``, ``summary.md``, time series (CSV, ``.mat``) and figures.

Importing this package imports none of its modules (so the command line can start the drawing
workers of :mod:`.pool` before numpy, scipy and the rest are loaded); :func:`summary_table` and
:func:`write_run` load theirs on first use. Figures load matplotlib when drawn.
"""
__all__ = ["summary_table", "write_run"]


def __getattr__(name: str):
    if name == "summary_table":
        from .summary import summary_table

        return summary_table
    if name == "write_run":
        from .writer import write_run

        return write_run
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
