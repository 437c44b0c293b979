"""The seed aggregates every table reports."""

from __future__ import annotations

import pytest

from experiments.stats import aggregate, cell


def test_aggregate_median_iqm_interval_and_range():
    stats = aggregate([1.0, 2.0, 3.0, 4.0, 100.0, None])
    assert stats["n"] == 5 and stats["missing"] == 1
    assert stats["median"] == 3.0
    assert stats["iqm"] == pytest.approx(3.0)  # the outer quarter trimmed: mean of 2, 3, 4
    assert (stats["min"], stats["max"]) == (1.0, 100.0)
    low, high = stats["ci"]
    assert low <= stats["iqm"] <= high
    assert aggregate([1.0, 2.0, 3.0, 4.0, 100.0]) == {**stats, "missing": 0}  # seeded
    assert cell(stats) == f"3 · 3 [{low:.3g}, {high:.3g}] (1–100) (1 n/a)"


def test_aggregate_of_nothing_is_not_available():
    assert cell(aggregate([None, None])) == "n/a"
