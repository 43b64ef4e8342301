"""``uav-wet evaluate``: a policy (a trained actor or a baseline) over seeded episodes
(:func:`uav_wet.act.evaluate.evaluate`), its summary printed and, with ``--json``, every
episode's figures written (layout: docs/interfaces.md)."""
from __future__ import annotations

import argparse

from uav_wet.act.baselines import BASELINES
from uav_wet.act.evaluate import episode_record, evaluate, format_summary, resolve_policy
from uav_wet.cli.common import POLICY_HELP, seeded_episodes
from uav_wet.errors import UserError
from uav_wet.fileio import save_json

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
    p.add_argument('--allow-scenario-change', action='store_true',
                   help='evaluate a trained policy on a scenario other than its own (a study '
                        'outside it): every parameter that differs is named, and the results '
                        'are marked with them')


def run(args: argparse.Namespace) -> int:
    params, episodes, seed = seeded_episodes(args)
    try:
        policy = resolve_policy(args.policy, params, seed,
                                allow_change=args.allow_scenario_change)
    except UserError as exc:
        if 'trained for a different scenario' not in str(exc):
            raise
        raise UserError(f'{exc} (--allow-scenario-change evaluates it there anyway, the '
                        'results marked as outside its scenario)') from None
    changes = list(getattr(policy, 'scenario_changes', []))
    result = evaluate(params, policy, episodes, seed, record=args.plots is not None)
    print(f'policy {args.policy} on {args.params}, seeds {seed}..{seed + episodes - 1}')
    if changes:  # marked: these are results outside the policy's scenario
        result = {'scenario_changes': changes, **result}
        result['summary'] = {**result['summary'], 'outside_training_scenario': True}
        print(f"OUTSIDE THE POLICY'S SCENARIO ({len(changes)} parameters differ): "
              + '; '.join(changes))
    print(format_summary(result['summary'], params))
    from uav_wet.sim.bounds import bounds
    limits = bounds(params, episodes, seed)['summary']  # what these episodes allow at best
    result['bounds'] = limits
    med, T = limits['slots_to_all_satisfied_at_least_median'], params.scenario.n_slots
    print(f'{"limits (uav-wet bound)":<28} slots to all satisfied >= '
          f'{med:g}{" (impossible)" if med > T else ""} (med), UAV energy floor '
          f'{limits["uav_energy_floor_ws"]:.1f} of {limits["uav_energy_available_ws"]:.1f} W*s')
    if args.plots is not None:
        from uav_wet.viz.plots import plot_episode
        paths = plot_episode(params, episode_record(result.pop('record'), 0), args.plots)
        print(f'plots of episode 0 (seed {seed}): {", ".join(str(p) for p in paths)}')
    if args.json is not None:
        save_json(args.json, result)
    return 0
