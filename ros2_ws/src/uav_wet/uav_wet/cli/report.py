"""``uav-wet report``: the results table, several policies on one scenario over the same
evaluation episodes (:mod:`uav_wet.experiments.report`), or the table of a sweep folder
(:mod:`uav_wet.experiments.sweep_report`)."""
from __future__ import annotations

import argparse
from pathlib import Path

from uav_wet.cli.common import POLICY_HELP
from uav_wet.experiments.report import COLUMNS, LEGEND, markdown_row, summarise

HELP = 'Evaluate several policies on one scenario and print the results table (Markdown).'


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--sweep', default='', metavar='DIR',
                   help='the table of a uav-wet sweep folder instead: per group, mean +- 95 %% '
                   "CI over seeds of each trial's best/ and of its training")
    p.add_argument('--params', help='scenario parameter file')
    p.add_argument('--param', action='append', default=[], metavar='GROUP.KEY=VALUE',
                   help='change one parameter of the file, e.g. scenario.n_devices=6 '
                        '(repeatable)')
    p.add_argument('--policy', action='append', default=[], metavar='NAME=PATH_OR_METHOD',
                   help=f'{POLICY_HELP}, optionally named (repeatable)')
    p.add_argument('--episodes', type=int, default=100,
                   help='evaluation episodes (default 100)')
    p.add_argument('--seed', type=int, default=0,
                   help='episode k starts from seed S + k (default 0)')
    p.add_argument('--json', default='', metavar='OUT.json', help='also write the figures here')


def run(args: argparse.Namespace) -> int:
    from uav_wet.act.evaluate import evaluate
    from uav_wet.errors import UserError
    from uav_wet.fileio import save_json
    from uav_wet.params import load_params, override

    if args.sweep:
        from uav_wet.experiments.sweep_report import markdown, sweep_table
        table = sweep_table(args.sweep, args.episodes, args.seed)
        print(markdown(table))
        if args.json:
            save_json(args.json, table)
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
    print(f'\n{LEGEND}')
    if args.json:
        save_json(args.json, figures)
    return 0
