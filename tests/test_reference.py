"""The thesis's reference tables (``dcomm.reference``) ship with the package."""

from __future__ import annotations


def test_thesis_reference_tables_ship_with_the_package():
    from dcomm.reference import load

    t2 = {r["levels"]: float(r["val_accuracy"]) for r in load("table2")}
    assert t2["16"] == 0.7767 and set(t2) == {"real", "16", "8", "4", "2"}
    t3 = load("table3")
    assert len(t3) == 20 and t3[-2]["bits_per_edge"] == "3840"


def test_unknown_table_names_the_known_ones():
    import pytest

    from dcomm.reference import load

    with pytest.raises(ValueError, match="table must be one of table2, table3; got 'table9'"):
        load("table9")
