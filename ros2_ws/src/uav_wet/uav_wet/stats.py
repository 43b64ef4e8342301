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


__all__ = ['ci95']
