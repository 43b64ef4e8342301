"""``uav-wet evaluate``: a policy (a trained actor or a baseline) over seeded episodes
(:func:`uav_wet.act.evaluate.evaluate`), its summary printed and, with ``--json``, every
episode's figures written (layout: docs/interfaces.md)."""
from __future__ import annotations

import argparse
from pathlib import Path

from uav_wet.act.baselines import BASELINES
from uav_wet.act.evaluate import episode_record, evaluate, format_summary, resolve_policy
from uav_wet.cli.common import int_arg, POLICY_HELP
from uav_wet.errors import UserError
from uav_wet.fileio import save_json
from uav_wet.params import load_params, override

HELP = (f'Evaluate a trained policy or a baseline ({", ".join(BASELINES)}) over seeded '
        'episodes.')


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--params', required=True, help='scenario parameter file (YAML)')
    p.add_argument('--param', action='append', default=[], metavar='GROUP.KEY=VALUE',
                   help='change one parameter of the file, e.g. scenario.n_devices=6 '
                        '(repeatable)')
    p.add_argument('--policy', required=True, metavar='PATH_OR_METHOD',
                   help=POLICY_HELP)
    # Integers are parsed in run() so that a bad value is a one-line error like the others.
    p.add_argument('--episodes', default='100', help='number of episodes N >= 1 (default 100)')
    p.add_argument('--seed', default='0', help='episode k uses seed S + k (default 0)')
    p.add_argument('--json', metavar='OUT.json', help='write per-episode results and summary')
    p.add_argument('--plots', metavar='DIR', help='write PNG plots of episode 0 to DIR')


def run(args: argparse.Namespace) -> int:
    episodes = int_arg(args.episodes, '--episodes', 1)
    seed = int_arg(args.seed, '--seed', 0)
    params = override(load_params(args.params), args.param)
    if args.json is not None and Path(args.json).is_dir():
        raise UserError(f'--json {args.json!r} is a folder; give a file name')
    policy = resolve_policy(args.policy, params, seed)
    result = evaluate(params, policy, episodes, seed, record=args.plots is not None)
    print(f'policy {args.policy} on {args.params}, seeds {seed}..{seed + episodes - 1}')
    print(format_summary(result['summary'], params))
    if args.plots is not None:
        from uav_wet.viz.plots import plot_episode
        paths = plot_episode(params, episode_record(result.pop('record'), 0), args.plots)
        print(f'plots of episode 0 (seed {seed}): {", ".join(str(p) for p in paths)}')
    if args.json is not None:
        save_json(args.json, result)
    return 0
