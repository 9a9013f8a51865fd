"""Confidence intervals as the paper computes them, plus a Wilson interval from statsmodels."""

from __future__ import annotations

import math

import numpy as np

Z95 = 1.96
"""The 95 % normal quantile, as the paper rounds it."""


def rate_ci(successes: int, n: int) -> float:
    """Half-width of the normal-approximation 95 % interval of a rate: 1.96·√(p(1−p)/n) (fraction)."""
    if n <= 0:
        return float("nan")
    p = successes / n
    return Z95 * math.sqrt(p * (1.0 - p) / n)


def mean_ci(values: object) -> tuple[float, float]:
    """Mean and 95 % half-width 1.96·s/√n (sample std); used for steps and for Avg. rows over objects."""
    x = np.asarray(values, dtype=float)
    if len(x) == 0:
        return float("nan"), float("nan")
    if len(x) == 1:
        return float(x[0]), 0.0
    return float(x.mean()), float(Z95 * x.std(ddof=1) / math.sqrt(len(x)))


def wilson_interval(successes: int, n: int) -> tuple[float, float]:
    """95 % Wilson score interval of a rate (fractions), from statsmodels."""
    from statsmodels.stats.proportion import proportion_confint

    low, high = proportion_confint(successes, n, alpha=0.05, method="wilson")
    return float(low), float(high)
