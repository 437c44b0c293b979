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


def steps_ratio(a: list, b: list, seed: int = 0) -> dict:
    """How many times ``b``'s steps ``a`` needs: median(a) / median(b), with a 95 %
    percentile-bootstrap CI that resamples each side's runs on its own. A None (the level
    never reached within the budget) counts as infinitely many steps, so a run that never gets
    there makes its side slower instead of dropping out. In the result an infinite median,
    ratio or bound is None (JSON has no infinity); ``never`` counts each side's None runs."""
    va, vb = (np.array([np.inf if v is None else v for v in side], dtype=float) for side in (a, b))
    out = {"n": [len(va), len(vb)], "never": [int(np.isinf(va).sum()), int(np.isinf(vb).sum())]}
    if len(va) == 0 or len(vb) == 0:
        return {**out, "medians": None, "ratio": None, "ci": None}
    rng = np.random.default_rng(seed)
    med_a = np.median(va[rng.integers(len(va), size=(RESAMPLES, len(va)))], axis=1)
    med_b = np.median(vb[rng.integers(len(vb), size=(RESAMPLES, len(vb)))], axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        boot = med_a / med_b
        point = np.median(va) / np.median(vb)
    boot = boot[~np.isnan(boot)]  # both resampled medians infinite: no ratio
    # no interpolation between resamples: between an infinite and a finite one it gives nan
    ci = np.quantile(boot, [0.025, 0.975], method="inverted_cdf") if len(boot) else None
    return {
        **out,
        "medians": [finite_or_none(np.median(va)), finite_or_none(np.median(vb))],
        "ratio": finite_or_none(point),
        "ci": None if ci is None else [finite_or_none(c) for c in ci],
    }


def finite_or_none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def ratio_cell(stats: dict) -> str:
    """``ratio [CI]`` (``inf`` where infinite), and how many runs of each side never got
    there; ``n/a`` where neither median is finite."""
    if stats["medians"] is None or stats["medians"] == [None, None]:
        return "n/a"

    def num(x: float | None) -> str:
        return "inf" if x is None else f"{x:.3g}"

    text = f"{num(stats['ratio'])} [{num(stats['ci'][0])}, {num(stats['ci'][1])}]"
    never = stats["never"]
    return text + (f" (never: {never[0]} / {never[1]})" if any(never) else "")
