"""Sweep reports: ``dcomm-report <dir>`` reads runs' metrics.json, train.csv and Hydra overrides and writes
Markdown, CSV tables (mean and 95% t-CI over seeds, thesis numbers beside) and PNG figures."""

from dcomm.report.collect import Collection, ReportError, Run, Sweep, collect

__all__ = ["Collection", "ReportError", "Run", "Sweep", "collect"]
