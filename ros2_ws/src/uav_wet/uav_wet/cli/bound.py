"""``uav-wet bound``: what a scenario allows at best, per seed (:mod:`uav_wet.sim.bounds`): a lower
bound on the slots to all devices satisfied and the UAV energy floor against B_u^max - B_u^min,
so that a figure of ``uav-wet evaluate`` is read against what is possible."""
from __future__ import annotations

import argparse

from uav_wet.cli.common import seeded_episodes
from uav_wet.fileio import save_json

HELP = 'Limits of a scenario per seed: slots to all satisfied at least, UAV energy at least.'


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--params', required=True, help='scenario parameter file (YAML)')
    p.add_argument('--param', action='append', default=[], metavar='GROUP.KEY=VALUE',
                   help='change one parameter of the file (repeatable)')
    p.add_argument('--episodes', default='100', help='number of episodes N >= 1 (default 100)')
    p.add_argument('--seed', default='0', help='episode k uses seed S + k (default 0)')
    p.add_argument('--json', metavar='OUT.json', help='write per-episode bounds and summary')


def format_bounds(summary: dict, params) -> str:
    T = params.scenario.n_slots
    med = summary['slots_to_all_satisfied_at_least_median']
    rows = [
        ('slots to all satisfied >= (med)', f'{med:g}' if med <= T else f'> {T} (impossible)'),
        ('all satisfiable within T', f'{100 * summary["all_satisfiable_rate"]:.1f} %'),
        ('UAV energy floor', f'{summary["uav_energy_floor_ws"]:.1f} W*s of '
                             f'{summary["uav_energy_available_ws"]:.1f} above B_min '
                             f'({summary["cheapest_speed_m_s"]:g} m/s every slot, '
                             f'{summary["cheapest_power_w"]:g} W)'),
        ('battery constraint possible', 'yes' if summary['battery_constraint_possible']
         else 'no: the floor exceeds B_max - B_min'),
        ('hovered charging fits (est.)', f'{100 * summary["hovered_charging_fits_rate"]:.1f} % '
                                         'of episodes')]
    return '\n'.join(f'{k:<32} {v}' for k, v in rows)


def run(args: argparse.Namespace) -> int:
    from uav_wet.sim.bounds import bounds

    params, episodes, seed = seeded_episodes(args)
    result = bounds(params, episodes, seed)
    print(f'limits of {args.params}, seeds {seed}..{seed + episodes - 1}')
    print(format_bounds(result['summary'], params))
    if args.json is not None:
        save_json(args.json, result)
    return 0
