"""The seed aggregates every table reports."""

from __future__ import annotations

import pytest

from experiments.stats import aggregate, cell, ratio_cell, steps_ratio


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


def test_steps_ratio_is_the_ratio_of_medians_with_an_interval_that_holds_it():
    slow, fast = [80.0, 90.0, 100.0, 110.0, 120.0], [40.0, 45.0, 50.0, 55.0, 60.0]
    stats = steps_ratio(slow, fast)
    assert stats["medians"] == [100.0, 50.0] and stats["ratio"] == 2.0
    low, high = stats["ci"]
    assert low <= 2.0 <= high and high < 4.0  # resamples of 5 runs each
    assert steps_ratio(slow, fast) == stats  # seeded
    assert steps_ratio([3.0, 3.0], [1.0, 1.0, 1.0])["ci"] == [3.0, 3.0]  # no spread, no width
    assert ratio_cell(stats) == f"2 [{low:.3g}, {high:.3g}]"


def test_a_run_that_never_gets_there_counts_as_infinitely_many_steps():
    # dropping it would make the side that failed look faster: median of 10, 20 is 15
    stats = steps_ratio([10.0, 20.0, None], [20.0, 20.0, 20.0])
    assert stats["never"] == [1, 0] and stats["medians"] == [20.0, 20.0]
    assert stats["ratio"] == 1.0 and stats["ci"][1] is None  # some resamples: 2 of 3 never
    assert ratio_cell(stats).endswith("inf] (never: 1 / 0)")
    never = steps_ratio([None, None], [5.0])
    assert never["medians"] == [None, 5.0] and never["ratio"] is None
    assert ratio_cell(never).startswith("inf [inf, inf]")
    assert ratio_cell(steps_ratio([None], [None])) == "n/a"
