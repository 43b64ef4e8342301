"""``python -m uav_wet.demo --out DIR`` (what ``make demo`` runs).

Evaluates the greedy baseline on ``params/paper_test.yaml`` over a few seeds, prints a table per
episode (devices satisfied, H_total, UAV energy left, slots to all satisfied) and writes the PNG
plots of the first episode (paper Figs. 3-5) and the evaluation JSON to DIR.
"""
from __future__ import annotations

import argparse
from pathlib import Path
import sys

from uav_wet.errors import UserError
from uav_wet.evaluate import episode_record, evaluate, format_summary, write_json_atomic
from uav_wet.params import load_params

DEFAULT_PARAMS = Path('params') / 'paper_test.yaml'


def repo_root(start: Path | None = None) -> Path:
    """The repository root: the first folder above this package (or ``start``) that holds
    ``params/paper_test.yaml``; the working directory if there is none."""
    here = (start or Path(__file__)).resolve()
    for folder in [here, *here.parents]:
        if (folder / DEFAULT_PARAMS).is_file():
            return folder
    return Path.cwd()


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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='python -m uav_wet.demo',
        description='Greedy baseline on the paper test scenario: table and episode plots.')
    parser.add_argument('--out', default='demo_out', help='output folder (default demo_out)')
    parser.add_argument('--params', help=f'parameter file (default <repo>/{DEFAULT_PARAMS})')
    parser.add_argument('--policy', default='greedy', help='policy (default greedy)')
    parser.add_argument('--episodes', type=int, default=5, help='episodes (default 5)')
    parser.add_argument('--seed', type=int, default=0, help='first seed (default 0)')
    args = parser.parse_args(argv)
    try:
        params_path = Path(args.params) if args.params else repo_root() / DEFAULT_PARAMS
        params = load_params(params_path)
        result = evaluate(params, args.policy, args.episodes, args.seed, record=True)
        out = Path(args.out)
        from uav_wet.plots import plot_episode
        paths = plot_episode(params, episode_record(result.pop('record'), 0), out)
        write_json_atomic(out / 'evaluation.json', result)
    except UserError as exc:
        print(f'uav_wet.demo: error: {exc}', file=sys.stderr)
        return 2
    print(f'{args.policy} on {params_path} (T = {params.scenario.n_slots} slots, '
          f'B_u^min = {params.energy.uav_battery_min:g} W*s)')
    print(table(result, params.scenario.n_devices))
    print()
    print(format_summary(result['summary'], params))
    print(f'\nwrote {out / "evaluation.json"} and the plots of seed {args.seed}:')
    for p in paths:
        print(f'  {p}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
