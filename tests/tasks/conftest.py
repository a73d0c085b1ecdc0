"""The synthetic sweeps and their reports, for the task report modules' tests (``tests/report_sweeps.py``)."""

from report_sweeps import reports, sweeps  # noqa: F401
