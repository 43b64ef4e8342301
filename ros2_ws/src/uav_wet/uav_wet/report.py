"""``uav-wet report``: the README's results table: several policies on one scenario, each over the
same evaluation episodes (``uav-wet evaluate``), as Markdown rows with 95 % confidence intervals.

Per policy: all-satisfied rate, H_total and HoE area mean +- the 95 % half-width of a normal
interval (1.96 s / sqrt(n) over the episodes), UAV energy left (mean over episodes of the mean
final B_u, and the lowest), the share of episodes with every B_u >= B_u^min, and the median slots
to all satisfied (an episode that never gets there counts as T + 1, docs/interfaces.md).
"""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from uav_wet.stats import ci95

HELP = 'Evaluate several policies on one scenario and print the results table (Markdown).'
COLUMNS = ('policy', 'all satisfied', 'H_total', 'HoE area', 'UAV energy left mean / min [W*s]',
           'B_u >= B_min', 'slots')


def summarise(result: dict[str, Any], n_slots: int) -> dict[str, float]:
    """Table figures from the output of :func:`uav_wet.evaluate.evaluate`."""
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


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--sweep', default='', metavar='DIR',
                   help='the table of a uav-wet sweep folder instead: per group, mean +- 95 %% '
                   "CI over seeds of each trial's best/ and of its training")
    p.add_argument('--params', help='scenario parameter file')
    p.add_argument('--param', action='append', default=[], metavar='GROUP.KEY=VALUE',
                   help='change one parameter of the file, e.g. scenario.n_devices=6 '
                        '(repeatable)')
    p.add_argument('--policy', action='append', default=[], metavar='NAME=PATH_OR_METHOD',
                   help='a policy folder or baseline, optionally named (repeatable)')
    p.add_argument('--episodes', type=int, default=100, help='evaluation episodes')
    p.add_argument('--seed', type=int, default=0, help='episode k starts from seed S + k')
    p.add_argument('--json', default='', metavar='OUT.json', help='also write the figures here')


def run(args: argparse.Namespace) -> int:
    from uav_wet.errors import UserError
    from uav_wet.evaluate import evaluate, write_json_atomic
    from uav_wet.params import load_params, override

    if args.sweep:
        from uav_wet.sweep_report import markdown, sweep_table
        table = sweep_table(args.sweep, args.episodes, args.seed)
        print(markdown(table))
        if args.json:
            write_json_atomic(args.json, table)
        return 0
    if not args.params or not args.policy:
        raise UserError('--params and at least one --policy are required (or --sweep DIR)')

    params = override(load_params(args.params), args.param)
    rows, figures = [], {}
    for item in args.policy:
        name, sep, spec = item.partition('=')
        if not sep:
            name, spec = item, item
        r = summarise(evaluate(params, spec, args.episodes, args.seed), params.scenario.n_slots)
        figures[name] = {'policy': spec, **r}
        rows.append(markdown_row(name, r))
    changed = f' ({", ".join(args.param)})' if args.param else ''
    print(f'{Path(args.params).stem}{changed}, {args.episodes} episodes from seed '
          f'{args.seed}:\n')
    print('| ' + ' | '.join(COLUMNS) + ' |')
    print('|---|' + '---:|' * (len(COLUMNS) - 1))
    print('\n'.join(rows))
    if args.json:
        write_json_atomic(args.json, figures)
    return 0
