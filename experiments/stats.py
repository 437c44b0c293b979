"""Aggregates over seeds as rliable reports them: median, interquartile mean (IQM) and a 95 %
percentile-bootstrap confidence interval of the IQM, resampling runs (seeded, so a table is
reproducible)."""

from __future__ import annotations

import numpy as np
from scipy.stats import trim_mean

RESAMPLES = 2000


def iqm(values: np.ndarray) -> float:
    """Mean of the middle 50 % of the values (the top and bottom quarter trimmed)."""
    return float(trim_mean(np.asarray(values, dtype=float), 0.25))


def aggregate(values: list, seed: int = 0) -> dict:
    """``median``, ``iqm``, ``ci`` (95 % bootstrap of the IQM), ``min``, ``max`` and ``n`` of
    the non-missing values; ``missing`` counts the None ones (a goal never solved, a flat
    run's MI)."""
    vals = np.array([v for v in values if v is not None], dtype=float)
    out = {"n": len(vals), "missing": len(values) - len(vals)}
    if len(vals) == 0:
        return {**out, "median": None, "iqm": None, "ci": None, "min": None, "max": None}
    rng = np.random.default_rng(seed)
    samples = vals[rng.integers(len(vals), size=(RESAMPLES, len(vals)))]
    boot = trim_mean(samples, 0.25, axis=1)
    low, high = np.percentile(boot, [2.5, 97.5])
    return {
        **out,
        "median": float(np.median(vals)),
        "iqm": iqm(vals),
        "ci": [float(low), float(high)],
        "min": float(vals.min()),
        "max": float(vals.max()),
    }


def cell(stats: dict) -> str:
    """A table cell: ``median · IQM [CI] (min–max)`` (``n/a`` when every value is missing)."""
    if stats["median"] is None:
        return "n/a"
    low, high = stats["ci"]
    text = f"{stats['median']:.3g} · {stats['iqm']:.3g} [{low:.3g}, {high:.3g}]"
    text += f" ({stats['min']:.3g}–{stats['max']:.3g})"
    return text + (f" ({stats['missing']} n/a)" if stats["missing"] else "")
