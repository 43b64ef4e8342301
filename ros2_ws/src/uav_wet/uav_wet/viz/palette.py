"""The colours every display of an episode uses (the plots' animation, the RViz markers, the
live view and its browser page): devices green once satisfied (B_i >= B^thr), else yellow to red
as their HoE grows to :data:`HOE_RED`; UAVs blue; WET discs translucent blue. RGBA in [0, 1]."""
from __future__ import annotations

import numpy as np

HOE_RED = 10.0  # HoE shown fully red
SATISFIED = (0.1, 0.8, 0.2, 1.0)
UAV = (0.2, 0.4, 1.0, 1.0)
DISC = (0.2, 0.6, 1.0, 0.3)


def hoe_rgba(hoe: float, battery: float, threshold: float) -> tuple[float, float, float, float]:
    """One device's colour from its HoE H_i and battery B_i (mW*s) against B^thr."""
    if battery >= threshold:
        return SATISFIED
    f = min(max(float(hoe) / HOE_RED, 0.0), 1.0)
    return (1.0, 0.9 * (1.0 - f), 0.0, 1.0)


def device_colors(battery: np.ndarray, hoe: np.ndarray, threshold: float) -> np.ndarray:
    """RGB (I, 3) of every device, as :func:`hoe_rgba` (vectorised)."""
    f = np.clip(np.asarray(hoe, dtype=float) / HOE_RED, 0.0, 1.0)
    rgb = np.stack([np.ones_like(f), 0.9 * (1.0 - f), np.zeros_like(f)], axis=1)
    rgb[np.asarray(battery) >= threshold] = SATISFIED[:3]
    return rgb
