"""``uav-wet demo --out DIR`` (what ``make demo`` runs).

1. Evaluates the shipped actor ``policies/paper_test`` (``--policy``) on
   ``params/paper_test.yaml`` over a few seeds in-process, prints a table per episode (devices
   satisfied, H_total, UAV energy left, slots to all satisfied), compares it with the route
   planner and greedy on the same episodes (the ``uav-wet report`` table), and writes the PNG
   plots of the first episode (paper Figs. 3-5) to DIR.
2. Runs the whole ROS 2 system (world_sim, one uav_agent process per UAV with the shipped actor
   ``policies/paper_test``, central_controller) for one lockstep episode with ``uav-wet up``,
   prints its result, checks it against the in-process evaluation of the same actor and seed,
   and writes that episode's plots to DIR/ros/.
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path
import subprocess
import sys

import numpy as np

from uav_wet.act.evaluate import episode_record, evaluate, format_summary
from uav_wet.cli.common import POLICY_HELP
from uav_wet.errors import UserError
from uav_wet.experiments.report import COLUMNS, LEGEND, markdown_row, summarise
from uav_wet.fileio import save_json
from uav_wet.params import load_params
from uav_wet.paths import REPO

HELP = ('The shipped actor on the paper test scenario, against the planner and greedy: tables '
        'and episode plots; then the same actor over ROS 2.')
DEFAULT_PARAMS = Path('params') / 'paper_test.yaml'
SHIPPED = Path('policies') / 'paper_test'


def table(result: dict, n_devices: int) -> str:
    """The per-episode table: seed, devices satisfied, H_total, UAV energy left [W*s] per UAV,
    slots to all satisfied ('-' when never)."""
    lines = [f'{"seed":>5} {"satisfied":>9} {"H_total":>8} {"slots":>5}  UAV energy left [W*s]']
    for ep in result['episodes']:
        slots = ep['slots_to_all_satisfied']
        energy = ' '.join(f'{b:9.1f}' for b in ep['uav_battery_final'])
        lines.append(f'{ep["seed"]:>5} {sum(ep["satisfied"]):>5} / {n_devices:<1} '
                     f'{ep["h_total"]:>8.1f} {"-" if slots is None else slots:>5}  {energy}')
    return '\n'.join(lines)


def ros_episode(params_path: Path, policy: Path, seed: int, out: Path) -> dict[str, np.ndarray]:
    """One lockstep episode of the ROS 2 system via ``uav-wet up``; returns the recorded OUT
    arrays plus ``device_xy``. Discovery stays on loopback, on a domain of its own."""
    out.mkdir(parents=True, exist_ok=True)
    record = out / 'episode.npz'
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=str(os.environ.get('ROS_DOMAIN_ID', 40 + os.getpid() % 60)))
    cmd = [sys.executable, '-m', 'uav_wet.cli', 'up', '--params', str(params_path),
           '--policy', str(policy), '--seed', str(seed), '--exit-after-episode',
           '--record', str(record), '--experience', str(out / 'experience.uwx'),
           '--log-dir', str(out / 'logs')]
    proc = subprocess.run(cmd, env=env, timeout=300)
    if proc.returncode != 0 or not record.exists():
        raise UserError(f'the ROS 2 system exited with status {proc.returncode}; node logs are '
                        f'in {out / "logs"}')
    with np.load(record) as f:
        rec = {k: f[k] for k in f.files}
    with np.load(record.with_suffix('.inputs.npz')) as f:
        rec['device_xy'] = f['device_xy']
    return rec


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--out', default='demo_out', help='output folder (default demo_out)')
    parser.add_argument('--params', help=f'parameter file (default <repo>/{DEFAULT_PARAMS})')
    parser.add_argument('--policy', default='',
                        help=f'{POLICY_HELP} (default the shipped {SHIPPED})')
    parser.add_argument('--episodes', type=int, default=5, help='episodes (default 5)')
    parser.add_argument('--seed', type=int, default=0, help='first seed (default 0)')
    parser.add_argument('--no-ros', dest='ros', action='store_false',
                        help='skip the ROS 2 part (shipped actor over world/agent/controller)')


def run(args: argparse.Namespace) -> int:
    from uav_wet.viz.plots import plot_episode

    params_path = Path(args.params) if args.params else REPO / DEFAULT_PARAMS
    params = load_params(params_path)
    policy = args.policy or str(REPO / SHIPPED)
    result = evaluate(params, policy, args.episodes, args.seed, record=True)
    rows = [markdown_row(name, summarise(evaluate(params, spec, args.episodes, args.seed),
                                         params.scenario.n_slots))
            for name, spec in (('this policy', policy), ('planner', 'planner'),
                               ('greedy', 'greedy'))]
    out = Path(args.out)
    paths = plot_episode(params, episode_record(result.pop('record'), 0), out)
    save_json(out / 'evaluation.json', result)
    print(f'{policy} on {params_path} (T = {params.scenario.n_slots} slots, '
          f'B_u^min = {params.energy.uav_battery_min:g} W*s)')
    print(table(result, params.scenario.n_devices))
    print()
    print(format_summary(result['summary'], params))
    print(f'\nagainst the baselines, the same {args.episodes} episodes:\n')
    print('| ' + ' | '.join(COLUMNS) + ' |')
    print('|---|' + '---:|' * (len(COLUMNS) - 1))
    print('\n'.join(rows))
    print(f'\n{LEGEND}')
    print(f'\nwrote {out / "evaluation.json"} and the plots of seed {args.seed}:')
    for p in paths:
        print(f'  {p}')
    if args.ros:
        return ros_part(params, params_path, args.seed, out)
    return 0


def ros_part(params, params_path: Path, seed: int, out: Path) -> int:
    """Part 2 of the demo: the shipped actor deployed over ROS 2, checked against in-process."""
    policy = REPO / SHIPPED
    print(f'\nROS 2: world_sim + {params.scenario.n_uavs} uav_agent processes ({policy}) + '
          f'central_controller, lockstep, seed {seed}')
    print('  (how it was trained, and how it compares: policies/paper_test/README.md)')
    from uav_wet.viz.plots import plot_episode

    rec = ros_episode(params_path, policy, seed, out / 'ros')
    local = evaluate(params, str(policy), 1, seed, record=True)
    paths = plot_episode(params, rec, out / 'ros')
    same = np.array_equal(episode_record(local['record'], 0)['uav_xy'], rec['uav_xy'])
    print(f'  same trajectory as in-process `uav-wet evaluate --seed {seed}`: '
          f'{"yes" if same else "NO"}')
    print(f'  experience of every slot: {out / "ros" / "experience.uwx"}')
    for p in paths:
        print(f'  {p}')
    return 0 if same else 1
