"""Reading sessions back: the analysis of stored records (the paper's figures and tables), the
figures, and the offline HTML report."""

from rehabarm.report.html import write_report

__all__ = ["write_report"]
