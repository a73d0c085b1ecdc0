"""The thesis's reported Cora numbers (Tables 2 and 3), shipped as data for side-by-side reports."""

from __future__ import annotations

import csv
from importlib import resources

TABLES = {"table2": "thesis_table2_cora_levels.csv", "table3": "thesis_table3_cora_penalty.csv"}


def load(table: str) -> list[dict[str, str]]:
    """Rows of a thesis table (``"table2"`` or ``"table3"``), comment lines skipped."""
    if table not in TABLES:
        raise ValueError(f"table must be one of {', '.join(TABLES)}; got {table!r}")
    text = resources.files(__package__).joinpath(TABLES[table]).read_text()
    return list(csv.DictReader(line for line in text.splitlines() if not line.startswith("#")))
