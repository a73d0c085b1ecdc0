"""The synthetic sweeps and their reports (``tests/report_sweeps.py``, shared with ``tests/tasks/``)."""

from report_sweeps import reports, sweeps  # noqa: F401
