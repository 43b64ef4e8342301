"""``uav-wet plot``: the command line of :mod:`uav_wet.viz.plots` (training curves of runs, or one
evaluated episode). Apart from the library so that the plots never import the evaluator."""
from __future__ import annotations

from typing import Any

from uav_wet.cli.common import POLICY_HELP
from uav_wet.errors import UserError

HELP = ('PNG plots: training curves of runs (Fig. 2) or one evaluated episode (Figs. 3-5, '
        'optionally an animated GIF).')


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
    e = sub.add_parser('episode', help='Figs. 3-5 of one episode of a policy, or of a '
                       'recorded one (--bag)')
    e.add_argument('--params', default='', help='scenario parameter file (with --bag: only if '
                   'the bag lacks world/params)')
    e.add_argument('--policy', default='', help=POLICY_HELP)
    e.add_argument('--seed', type=int, default=0, help='episode seed (as uav-wet evaluate)')
    e.add_argument('--out', required=True, help='folder for the PNGs')
    e.add_argument('--gif', default='', metavar='OUT.gif',
                   help='also write the episode as an animated GIF (one frame per slot)')
    e.add_argument('--fps', type=int, default=10, help='frames per second of --gif (>= 1)')
    from uav_wet.cli.bag import add_episode_arguments
    add_episode_arguments(e, bag_flag=True)


def run(args: Any) -> int:
    from uav_wet.act.evaluate import episode_record, evaluate
    from uav_wet.params import load_params
    from uav_wet.viz.plots import plot_episode, plot_training_curves

    if args.what == 'curves':
        if args.window < 1:
            raise UserError(f'--window must be >= 1, got {args.window}')
        runs = list(args.runs)
        if args.sweep:
            from uav_wet.experiments.sweep import sweep_runs
            runs += [f'{group}={folder}' for group, folder in sweep_runs(args.sweep)]
        if not runs:
            raise UserError('plot curves: give run folders or --sweep DIR')
        paths = plot_training_curves(runs, args.out, args.window, args.x)
    else:
        if args.fps < 1:
            raise UserError(f'--fps must be >= 1, got {args.fps}')
        if args.bag:
            from uav_wet.cli.bag import recorded_episode
            if args.policy:
                raise UserError('plot episode: --bag plots a recorded episode; --policy is '
                                'for evaluating one (give one of them)')
            params, record = recorded_episode(args, args.params)
        else:
            if not args.params or not args.policy:
                raise UserError('plot episode: --params and --policy are required (or --bag DIR '
                                'for a recorded episode)')
            params = load_params(args.params)
            result = evaluate(params, args.policy, 1, args.seed, record=True)
            record = episode_record(result['record'], 0)
        paths = plot_episode(params, record, args.out)
        if args.gif:
            from uav_wet.viz.animation import animate_episode
            paths.append(animate_episode(params, record, args.gif, args.fps))
    for path in paths:
        print(path)
    return 0
