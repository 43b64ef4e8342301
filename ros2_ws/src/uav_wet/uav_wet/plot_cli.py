"""``uav-wet plot``: the command line of :mod:`uav_wet.plots` (training curves of runs, or one
evaluated episode). Apart from the library so that the plots never import the evaluator."""
from __future__ import annotations

from typing import Any

from uav_wet.errors import UserError

HELP = 'PNG plots: training curves of runs (Fig. 2) or one evaluated episode (Figs. 3-5).'


def add_arguments(p: Any) -> None:
    sub = p.add_subparsers(dest='what', required=True, metavar='WHAT')
    c = sub.add_parser('curves', help='Fig. 2 from `uav-wet train` run folders (grouped by '
                       'method, mean and 95 %% CI over the runs of each method)')
    c.add_argument('runs', nargs='*', help='training run folders (LABEL=FOLDER groups under '
                   'LABEL instead of the method)')
    c.add_argument('--sweep', default='', metavar='DIR',
                   help='every trial of a uav-wet sweep folder, grouped as the sweep groups them')
    c.add_argument('--out', required=True, help='folder for the PNGs')
    c.add_argument('--window', type=int, default=20, help='moving-average window (rows)')
    c.add_argument('--x', default='episodes', choices=('episodes', 'time'),
                   help='x axis: training episodes (as the paper) or training time, which also '
                        'shows the evaluations of the imitation rounds')
    e = sub.add_parser('episode', help='Figs. 3-5 of one episode of a policy')
    e.add_argument('--params', required=True, help='scenario parameter file')
    e.add_argument('--policy', required=True, help='policy folder or baseline name')
    e.add_argument('--seed', type=int, default=0, help='episode seed (as uav-wet evaluate)')
    e.add_argument('--out', required=True, help='folder for the PNGs')


def run(args: Any) -> int:
    from uav_wet.evaluate import episode_record, evaluate
    from uav_wet.params import load_params
    from uav_wet.plots import plot_episode, plot_training_curves

    if args.what == 'curves':
        if args.window < 1:
            raise UserError(f'--window must be >= 1, got {args.window}')
        runs = list(args.runs)
        if args.sweep:
            from uav_wet.sweep import sweep_runs
            runs += [f'{group}={folder}' for group, folder in sweep_runs(args.sweep)]
        if not runs:
            raise UserError('plot curves: give run folders or --sweep DIR')
        paths = plot_training_curves(runs, args.out, args.window, args.x)
    else:
        params = load_params(args.params)
        result = evaluate(params, args.policy, 1, args.seed, record=True)
        paths = plot_episode(params, episode_record(result['record'], 0), args.out)
    for path in paths:
        print(path)
    return 0
