"""The intervals of the results tables: Student t for quantities, a bootstrap that stays inside
[0, 1] for shares."""
import math

import numpy as np
import pytest

from uav_wet.experiments.stats import bootstrap_ci95, ci95, t_ci95
from uav_wet.experiments.sweep_report import _cell


def test_bootstrap_of_shares_stays_in_the_unit_interval():
    for values in ([0.6, 1.0, 0.9], [0.0, 1.0, 1.0], [0.05, 0.1, 0.31], [1.0, 1.0, 1.0]):
        mean, lo, hi = bootstrap_ci95(values)
        assert 0.0 <= lo <= mean <= hi <= 1.0
        assert mean == pytest.approx(np.mean(values))
    # The Student-t half-width of the same shares leaves [0, 1]: why shares are bootstrapped.
    mean, half = t_ci95([0.0, 1.0, 1.0])
    assert mean + half > 1.0 and mean - half < 0.0
    assert bootstrap_ci95([0.5, 0.7]) == bootstrap_ci95([0.5, 0.7])  # seeded
    assert bootstrap_ci95([0.4]) == (0.4, 0.4, 0.4)
    assert all(math.isnan(v) for v in bootstrap_ci95([None]))


def test_t_interval_and_normal_interval():
    mean, half = t_ci95([1.0, 2.0, 3.0])
    assert mean == 2.0 and half == pytest.approx(4.303 * 1.0 / math.sqrt(3))
    assert t_ci95([5.0]) == (5.0, 0.0)
    assert ci95(np.array([1.0, 3.0])) == pytest.approx(1.96 * math.sqrt(2) / math.sqrt(2))


def test_table_cells():
    assert _cell((0.83, 0.6, 1.0), '.2f') == '0.83 [0.60, 1.00]'
    assert _cell((65.0, 6.9), '.1f') == '65.0 +- 6.9'
    assert _cell((math.nan, 0.0), '.1f') == '-'
