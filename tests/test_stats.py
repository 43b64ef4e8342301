"""The intervals of the results tables: Student t for quantities, a bootstrap that stays inside
[0, 1] for shares."""
import math

import numpy as np
import pytest

from uav_wet.experiments.stats import bootstrap_ci95, ci95, compare, t_ci95
from uav_wet.experiments.sweep_report import _cell, comparisons, markdown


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


def test_two_groups_compared_with_welch_hedges_and_the_detectable_difference():
    c = compare([1.0, 2.0, 3.0, 4.0], [2.0, 3.0, 4.0, 5.0])
    se = math.sqrt(2 * np.var([1, 2, 3, 4], ddof=1) / 4)
    assert c['diff'] == -1.0 and c['df'] == pytest.approx(6.0)
    assert (c['lo'], c['hi']) == pytest.approx((-1.0 - 2.447 * se, -1.0 + 2.447 * se))
    pooled = math.sqrt(np.var([1, 2, 3, 4], ddof=1))
    assert c['g'] == pytest.approx(-1.0 / pooled * (1 - 3 / (4 * 8 - 9)))
    assert c['detectable'] == pytest.approx((2.447 + 0.906) * se)
    # Unequal variances: Welch's degrees of freedom fall below n_a + n_b - 2 (a wider interval).
    u = compare([0.0, 10.0, 20.0], [5.0, 5.1, 5.2, 5.3, 5.4])
    assert 2.0 <= u['df'] < 3.0 and u['hi'] - u['lo'] == pytest.approx(2 * 4.303 * math.sqrt(
        np.var([0, 10, 20], ddof=1) / 3 + np.var([5.0, 5.1, 5.2, 5.3, 5.4], ddof=1) / 5))
    few = compare([1.0], [2.0, 3.0])
    assert few['n_a'] == 1 and all(math.isnan(few[k]) for k in ('diff', 'g', 'detectable'))
    same = compare([2.0, 2.0], [2.0, 2.0, None])
    assert same['diff'] == 0.0 and same['detectable'] == 0.0 and math.isnan(same['g'])


def test_a_sweep_table_compares_every_group_with_the_first():
    groups = {name: {'trials': {f's{k}': {'train_h_total': v + k, 'h_total': 0.0,
                                          'hoe_area': 60.0 + v + k} for k in range(3)},
                     'columns': {}}
              for name, v in (('magrl', 0.0), ('magrl-g', 5.0))}
    cmp = comparisons(groups)
    assert [(c['group'], c['reference'], c['quantity']) for c in cmp] == [
        ('magrl-g', 'magrl', 'train_h_total'), ('magrl-g', 'magrl', 'h_total'),
        ('magrl-g', 'magrl', 'hoe_area')]
    assert cmp[0]['diff'] == pytest.approx(5.0) and cmp[0]['g'] > 0
    from uav_wet.experiments.sweep_report import COLUMNS
    for g in groups.values():
        g['columns'] = {k: (math.nan, 0.0) for k, _, _ in COLUMNS}
    text = markdown({'folder': 'f', 'episodes': 3, 'seed': 0, 'groups': groups,
                     'comparisons': cmp})
    assert 'Against magrl' in text and '| magrl-g | best/: HoE area | +5.0 [' in text
    assert '| magrl-g | best/: H_total | +0.0 [0.0, 0.0] | - | 0.0 |' in text
