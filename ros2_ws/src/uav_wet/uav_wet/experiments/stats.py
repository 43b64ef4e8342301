"""Small statistics shared by the results table and the training curves, and the comparison of
two groups of seeds (:func:`compare`: the difference with its Welch interval, Hedges' g, and the
smallest difference the seeds could have detected)."""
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


# 80 % quantiles of Student's t by degrees of freedom (the power term of a detectable difference)
T80 = {1: 1.376, 2: 1.061, 3: 0.978, 4: 0.941, 5: 0.920, 6: 0.906, 7: 0.896, 8: 0.889,
       9: 0.883, 10: 0.879, 15: 0.866, 20: 0.860, 30: 0.854}


def _t(table: dict[int, float], df: float, normal: float) -> float:
    """The quantile of ``table`` at ``df`` degrees of freedom, rounded down to a listed df (a
    wider interval, never a narrower one); the normal quantile beyond 30."""
    if df > 30:
        return normal
    return table[max(k for k in table if k <= max(df, 1))]


def t_ci95(values: Any) -> tuple[float, float]:
    """Mean and the half-width of its 95 % Student-t interval (over seeds; None values left
    out; half-width 0 for one value, NaN mean for none)."""
    v = np.array([x for x in values if x is not None], dtype=np.float64)
    if v.size < 2:
        return (float(v.mean()) if v.size else math.nan), 0.0
    t = _t(T975, v.size - 1, 1.96)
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


def compare(a: Any, b: Any) -> dict[str, float]:
    """Group ``a`` against group ``b`` (one value per seed each, None left out): the difference
    of means ``diff`` = mean(a) - mean(b) with its 95 % Welch interval ``[lo, hi]`` (Student t
    at the Welch-Satterthwaite degrees of freedom ``df``), Hedges' ``g`` (the difference over
    the pooled standard deviation, small-sample corrected; NaN when both groups are constant),
    and ``detectable``: the smallest true difference these seeds would find at the 5 % level
    with 80 % power, (t_0.975 + t_0.8) sqrt(s_a^2 / n_a + s_b^2 / n_b). NaNs where a group has
    fewer than 2 values."""
    x = np.array([v for v in a if v is not None], dtype=np.float64)
    y = np.array([v for v in b if v is not None], dtype=np.float64)
    out = {'n_a': int(x.size), 'n_b': int(y.size), 'diff': math.nan, 'lo': math.nan,
           'hi': math.nan, 'df': math.nan, 'g': math.nan, 'detectable': math.nan}
    if x.size < 2 or y.size < 2:
        return out
    va, vb = x.var(ddof=1) / x.size, y.var(ddof=1) / y.size
    se = math.sqrt(va + vb)
    diff = float(x.mean() - y.mean())
    df = (va + vb) ** 2 / (va ** 2 / (x.size - 1) + vb ** 2 / (y.size - 1)) if se > 0 else \
        float(x.size + y.size - 2)
    t975, t80 = _t(T975, df, 1.96), _t(T80, df, 0.842)
    n = x.size + y.size
    pooled = math.sqrt(((x.size - 1) * x.var(ddof=1) + (y.size - 1) * y.var(ddof=1)) / (n - 2))
    g = diff / pooled * (1.0 - 3.0 / (4.0 * n - 9.0)) if pooled > 0 else math.nan
    out.update(diff=diff, lo=diff - t975 * se, hi=diff + t975 * se, df=float(df), g=float(g),
               detectable=(t975 + t80) * se)
    return out


__all__ = ['T80', 'T975', 'bootstrap_ci95', 'ci95', 'compare', 't_ci95']
