"""Small statistics shared by the results table and the training curves."""
from __future__ import annotations

import math
from typing import Any

import numpy as np


def ci95(values: np.ndarray, axis: int | None = None) -> Any:
    """Half-width of the normal 95 % interval of the mean, 1.96 s / sqrt(n), over all values
    (a float) or along ``axis`` (an array); 0 where there are fewer than 2 values."""
    v = np.asarray(values, dtype=np.float64)
    n = v.size if axis is None else v.shape[axis]
    if n < 2:
        return 0.0 if axis is None else np.zeros(np.delete(v.shape, axis))
    half = 1.96 * v.std(axis=axis, ddof=1) / math.sqrt(n)
    return float(half) if axis is None else half


# 97.5 % quantiles of Student's t by degrees of freedom (few seeds: the normal 1.96 is too short)
T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306,
        9: 2.262, 10: 2.228, 15: 2.131, 20: 2.086, 30: 2.042}


def t_ci95(values: Any) -> tuple[float, float]:
    """Mean and the half-width of its 95 % Student-t interval (over seeds; None values left
    out; half-width 0 for one value, NaN mean for none)."""
    v = np.array([x for x in values if x is not None], dtype=np.float64)
    if v.size < 2:
        return (float(v.mean()) if v.size else math.nan), 0.0
    df = v.size - 1
    t = T975.get(df) or T975[max(k for k in T975 if k <= df)] if df <= 30 else 1.96
    return float(v.mean()), t * float(v.std(ddof=1)) / math.sqrt(v.size)


def bootstrap_ci95(values: Any, resamples: int = 10_000,
                   seed: int = 0) -> tuple[float, float, float]:
    """Mean and the 95 % percentile-bootstrap interval ``(mean, lo, hi)`` of the mean of
    ``values`` (None left out), from ``resamples`` resamples with replacement drawn from
    ``seed``: an interval that stays within the values' range (a share over seeds stays in
    [0, 1]; the stratified bootstrap of rliable, Agarwal et al. 2021, with one stratum). One
    value: (v, v, v); none: NaNs."""
    v = np.array([x for x in values if x is not None], dtype=np.float64)
    if v.size == 0:
        return math.nan, math.nan, math.nan
    means = v[np.random.default_rng(seed).integers(0, v.size, (resamples, v.size))].mean(1)
    lo, hi = np.percentile(means, (2.5, 97.5))
    return float(v.mean()), float(lo), float(hi)


__all__ = ['T975', 'bootstrap_ci95', 'ci95', 't_ci95']
