"""``uav-wet report``: the README's results table: several policies on one scenario, each over the
same evaluation episodes (``uav-wet evaluate``), as Markdown rows with 95 % confidence intervals.

Per policy: all-satisfied rate, H_total and HoE area mean +- the 95 % half-width of a normal
interval (1.96 s / sqrt(n) over the episodes), UAV energy left (mean over episodes of the mean
final B_u, and the lowest), the share of episodes with every B_u >= B_u^min, and the median slots
to all satisfied (an episode that never gets there counts as T + 1, docs/interfaces.md).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from uav_wet.experiments.stats import ci95

# What the columns mean, printed under the table.
LEGEND = ('H_total: eq. (8), the HoE of the devices unsatisfied at T summed over t = 1..T.\n'
          "HoE area: every device's H_i[t] summed over t = 1..T, satisfied or not.\n"
          'mean +- 95 % CI: 1.96 s / sqrt(n) over the episodes. slots: the median of slots to all '
          'satisfied,\nT + 1 for an episode that never gets there.')
COLUMNS = ('policy', 'all satisfied', 'H_total', 'HoE area', 'UAV energy left mean / min [W*s]',
           'B_u >= B_min', 'slots')


def summarise(result: dict[str, Any], n_slots: int) -> dict[str, float]:
    """Table figures from the output of :func:`uav_wet.act.evaluate.evaluate`."""
    eps = result['episodes']
    h = np.array([e['h_total'] for e in eps])
    area = np.array([e['hoe_area'] for e in eps])
    energy = np.array([np.mean(e['uav_battery_final']) for e in eps])
    slots = np.array([e['slots_to_all_satisfied'] if e['slots_to_all_satisfied'] is not None
                      else n_slots + 1 for e in eps])
    s = result['summary']
    return {'episodes': len(eps), 'all_satisfied_rate': s['all_satisfied_rate'],
            'h_total_mean': float(h.mean()), 'h_total_ci95': ci95(h),
            'hoe_area_mean': float(area.mean()), 'hoe_area_ci95': ci95(area),
            'uav_energy_mean': float(energy.mean()), 'uav_energy_min': s['uav_battery_final_min'],
            'battery_constraint_rate': s['battery_constraint_rate'],
            'slots_median': float(np.median(slots))}


def markdown_row(name: str, r: dict[str, float]) -> str:
    slots = r['slots_median']
    slots_text = str(int(slots)) if slots.is_integer() else f'{slots:g}'
    return (f'| {name} | {r["all_satisfied_rate"]:.2f} | {r["h_total_mean"]:.1f} +- '
            f'{r["h_total_ci95"]:.1f} | {r["hoe_area_mean"]:.1f} +- {r["hoe_area_ci95"]:.1f} | '
            f'{r["uav_energy_mean"]:.0f} / {r["uav_energy_min"]:.0f} | '
            f'{r["battery_constraint_rate"]:.2f} | {slots_text} |')


