"""``uav-wet bench <target> [--json]``: speed benchmarks that print their figures (run by hand).

Targets are registered in :data:`TARGETS` as ``'module:function'`` (the core's in
:mod:`uav_wet.bench`, the ROS 2 system's in :mod:`uav_wet_ros.bench`); each function takes the
parsed arguments and returns a JSON-serialisable dict.
"""
from __future__ import annotations

import argparse
import importlib
import json
import signal

from uav_wet.cli.common import POLICY_HELP
from uav_wet.errors import UserError
from uav_wet.paths import REPO

HELP = 'Speed benchmarks (prints figures; JSON with --json).'

TARGETS = {
    'sim': 'uav_wet.bench.sim:bench_sim',
    'train': 'uav_wet.bench.train:bench_train_cli',
    'choice': 'uav_wet.bench.choice:bench_choice',
    'decide': 'uav_wet.bench.decide:bench_decide',
    'ros': 'uav_wet_ros.bench.system:bench_ros',
    'distributed': 'uav_wet_ros.bench.system:bench_distributed',
    'floor': 'uav_wet_ros.bench.floor:bench_floor',
    'record': 'uav_wet_ros.bench.record:bench_record',
    'view': 'uav_wet_ros.bench.record:bench_view',
    'soak': 'uav_wet_ros.bench.soak:bench_soak',
    'flood': 'uav_wet_ros.bench.flood:bench_flood',
    'cli-soak': 'uav_wet_ros.bench.cli_soak:bench_cli_soak',
    'sweep': 'uav_wet.bench.sweep:bench_sweep',
}
HOSTS_TARGET = 'uav_wet_ros.bench.multihost:bench_hosts'  # bench distributed --hosts N


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('target', choices=sorted(TARGETS), help='what to measure')
    p.add_argument('--json', action='store_true', help='print the figures as JSON only')
    p.add_argument('--params', default=str(REPO / 'params' / 'paper_train.yaml'),
                   help='scenario (default: the training scenario)')
    p.add_argument('--param', action='append', default=[], metavar='GROUP.KEY=VALUE',
                   help='decide: change one parameter of --params, e.g. scenario.n_uavs=6 '
                   '(repeatable)')
    p.add_argument('--seed', type=int, default=0, help='seed of the initial conditions/actions')
    p.add_argument('--seconds', type=float, default=2.0, help='minimum timing per figure')
    p.add_argument('--n-envs', type=int, nargs='+', default=[1, 64, 1024, 4096],
                   help='batch sizes of the sim benchmark')
    p.add_argument('--loop-envs', type=int, default=16,
                   help='environments stepped one at a time in the loop baseline')
    p.add_argument('--episodes', type=int, default=96,
                   help='sweep: training episodes of each of the 4 trials; decide: the most '
                   'episodes timed')
    p.add_argument('--minutes', type=float, default=30.0,
                   help='soak, cli-soak: how long uav-wet up runs (default 30)')
    p.add_argument('--announce-s', type=float, default=None,
                   help="cli-soak: the Fast DDS announcement period of the nodes and the CLI "
                   "(default: the shipped profiles' 1 s)")
    p.add_argument('--rejoin-every-min', type=float, default=5.0,
                   help="cli-soak: kill UAV 1's agent every this many minutes and time its "
                   'new process to its first command (default 5; 0: never)')
    p.add_argument('--log-dir', default='', help="cli-soak: keep the nodes' logs here")
    p.add_argument('--rate', type=float, default=20.0,
                   help='flood: slots per second of the realtime world (default 20)')
    p.add_argument('--flood-seconds', type=float, default=20.0,
                   help='flood: the least length of each phase (default 20)')
    p.add_argument('--hosts', type=int, default=0,
                   help='distributed: split the system over this many hosts, network namespaces '
                   'of this machine (root): the controller on one, a simulator on each other')
    p.add_argument('--policy', default=None,
                   help=f"ros, flood, decide: the agents' policy, {POLICY_HELP} (default: ros "
                        'an untrained mlp actor of the paper size, flood greedy, decide '
                        'planner)')


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def run(args: argparse.Namespace) -> int:
    if args.seconds <= 0:
        raise UserError(f'--seconds must be > 0, got {args.seconds}')
    if any(n < 1 for n in args.n_envs) or args.loop_envs < 1:
        raise UserError('--n-envs and --loop-envs must be >= 1')
    target = TARGETS[args.target]
    if args.target == 'distributed' and args.hosts:
        target = HOSTS_TARGET
    module, func = target.split(':')
    # SIGTERM as Ctrl-C, so that a bench that starts nodes stops them (its finally blocks)
    before = signal.signal(signal.SIGTERM, _interrupt)
    try:
        result = getattr(importlib.import_module(module), func)(args)
    finally:
        signal.signal(signal.SIGTERM, before)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        for key, value in result.items():
            print(f'{key}: {value}')
    return 0
