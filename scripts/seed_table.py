"""Seed tables from training-run folders: per group, mean +- 95 % CI (Student t over seeds) of
each run's ``best/`` actor evaluated on seeds 0-99 (never used in training), and of figures of its
training curves. The figures of each run are cached in OUT.json (delete it to recompute).

Usage (from the repository root):
    .venv/bin/python scripts/seed_table.py PARAMS OUT.json LABEL=RUN [LABEL=RUN ...]
Runs given with the same label are seeds of one group.
"""
import csv
import json
import math
from pathlib import Path
import sys

import numpy as np

from uav_wet.act.evaluate import evaluate
from uav_wet.act.policy_files import load_policy
from uav_wet.params import load_params

T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365}
KEYS = ['all_satisfied', 'h_total', 'hoe_area', 'slots', 'best_eval_all_satisfied',
        'dagger_eval_all_satisfied', 'train_return', 'train_h_total', 'train_hoe_area',
        'best_time_s', 'updates']


def _rows(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with path.open() as f:
        return list(csv.DictReader(f))


def run_figures(run: str, params, cache: dict, out: Path) -> dict:
    if run in cache:
        return cache[run]
    folder = Path(run)
    best = folder / 'best'
    res = evaluate(params, load_policy(best, params), 100, 0)
    slots = [e['slots_to_all_satisfied'] if e['slots_to_all_satisfied'] is not None
             else params.scenario.n_slots + 1 for e in res['episodes']]
    rows = [r for r in _rows(folder / 'progress.csv') if r.get('return')]
    evals = [r for r in rows if r.get('eval_all_satisfied_rate')]
    imitation = _rows(folder / 'imitation.csv')
    cfg = json.loads((best / 'policy.json').read_text())
    fig = {
        'all_satisfied': res['summary']['all_satisfied_rate'],
        'h_total': res['summary']['h_total_mean'],
        'hoe_area': res['summary']['hoe_area_mean'],
        'slots': float(np.median(slots)),
        'battery_ok': res['summary']['battery_constraint_rate'],
        'train_h_total': float(np.mean([float(r['h_total']) for r in rows])) if rows else None,
        'train_hoe_area': float(np.mean([float(r['hoe_area']) for r in rows])) if rows else None,
        'train_return': float(np.mean([float(r['return']) for r in rows])) if rows else None,
        'best_eval_all_satisfied': max(float(r['eval_all_satisfied_rate'])
                                       for r in evals + imitation) if evals + imitation else None,
        'dagger_eval_all_satisfied': float(imitation[-1]['eval_all_satisfied_rate'])
        if imitation else None,
        'best_time_s': cfg.get('training_time_s'),
        'updates': int(rows[-1]['updates']) if rows else 0,
    }
    cache[run] = fig
    out.write_text(json.dumps(cache, indent=1))
    return fig


def ci(values: list) -> tuple[float, float]:
    """Mean and the half-width of its 95 % Student-t interval over seeds (0 for one seed)."""
    v = np.array([x for x in values if x is not None], dtype=float)
    if v.size < 2:
        return (float(v.mean()) if v.size else math.nan), 0.0
    return float(v.mean()), T975.get(v.size - 1, 1.96) * float(v.std(ddof=1)) / math.sqrt(v.size)


def _cell(value) -> str:
    if value is None:
        return '-'
    return f'{value:.2f}' if abs(value) < 10 else f'{value:.0f}'


def main(argv: list[str]) -> None:
    if len(argv) < 3:
        raise SystemExit(__doc__)
    params, out = load_params(argv[0]), Path(argv[1])
    cache = json.loads(out.read_text()) if out.exists() else {}
    groups: dict[str, list[str]] = {}
    for item in argv[2:]:
        label, sep, run = item.partition('=')
        if not sep:
            raise SystemExit(f'expected LABEL=RUN, got {item!r}')
        groups.setdefault(label, []).append(run)
    print('| group | seeds | ' + ' | '.join(KEYS) + ' |')
    print('|---|---:|' + '---:|' * len(KEYS))
    for label, runs in groups.items():
        figs = [run_figures(r, params, cache, out) for r in runs]
        cells = []
        for k in KEYS:
            m, h = ci([f[k] for f in figs])
            cells.append(f'{m:.2f} +- {h:.2f}' if 'all_satisfied' in k else f'{m:.1f} +- {h:.1f}')
        print(f'| {label} | {len(runs)} | ' + ' | '.join(cells) + ' |')
        print('| per seed | | ' + ' | '.join(', '.join(_cell(f[k]) for f in figs)
                                            for k in KEYS) + ' |')


if __name__ == '__main__':
    main(sys.argv[1:])
