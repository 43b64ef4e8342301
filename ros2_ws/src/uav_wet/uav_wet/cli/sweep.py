"""``uav-wet sweep``: a sweep file and/or flags (:class:`uav_wet.experiments.sweep.Sweep`) run
as Ray Tune trials in one resumable folder (:func:`uav_wet.experiments.sweep.run_sweep`)."""
from __future__ import annotations

import argparse

from uav_wet.experiments.sweep import load_sweep, run_sweep, Sweep

HELP = 'Run many training runs (methods x seeds x scenarios x a grid) as Ray Tune trials.'


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('file', nargs='?', default='', metavar='SWEEP.yaml',
                   help='a sweep file (sweeps/NAME.yaml); the flags below override its keys')
    p.add_argument('--params', action='append', default=[], metavar='P.yaml',
                   help='scenario file (repeatable)')
    p.add_argument('--methods', default='', help='comma-separated methods, e.g. magrl,magrl-g')
    p.add_argument('--seeds', default='', help='seeds, e.g. 0-2 or 0,3,5')
    p.add_argument('--recipe', default='', help='a recipe of uav-wet train, e.g. smoke')
    p.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                   help='a setting of every trial (uav-wet train --set; repeatable)')
    p.add_argument('--out', required=True, help='the sweep folder (a restart continues it)')
    p.add_argument('--cpus', type=int, default=0,
                   help='CPUs of the private Ray (default: all); one trial per CPU')
    p.add_argument('--address', default='', help='join this Ray cluster (ray start --head ...)')
    p.add_argument('--device', default='cpu', choices=('cpu', 'cuda'),
                   help="the learners' torch device")
    p.add_argument('--gpu-per-trial', type=float, default=0.25,
                   help='with --device cuda: the GPU fraction of each trial')
    p.add_argument('--dry-run', action='store_true', help='list the trials and their state')


def resolve(args: argparse.Namespace) -> Sweep:
    from uav_wet.marl.settings import parse_items

    raw = load_sweep(args.file) if args.file else {}
    where = args.file or 'the sweep flags'
    if args.params:
        raw['params'] = args.params
    if args.methods:
        raw['methods'] = args.methods
    if args.seeds:
        raw['seeds'] = args.seeds
    if args.recipe:
        raw['recipe'] = args.recipe
    if args.set:
        raw['set'] = {**(raw.get('set') or {}), **parse_items(args.set, '--set')}
    if args.device != 'cpu':
        raw['set'] = {**(raw.get('set') or {}), 'device': args.device}
    return Sweep.from_dict(raw, where)


def run(args: argparse.Namespace) -> int:
    import shlex
    import sys

    return run_sweep(resolve(args), args.out, address=args.address, cpus=args.cpus,
                     gpu_per_trial=args.gpu_per_trial if args.device == 'cuda' else 0.0,
                     dry_run=args.dry_run, command=shlex.join(['uav-wet', *sys.argv[1:]]))
