"""``uav-wet report --sweep DIR``: the results table of a sweep, one row per group (method, and
scenario or grid values where the sweep has several) with a 95 % interval over its seeds and
each seed's value: mean +- the Student-t half-width for quantities, mean [lo, hi] of a
percentile bootstrap for shares (all satisfied), which stays inside [0, 1].

Per trial: its ``best/`` actor (chosen on the training-time evaluation seeds) evaluated on the
evaluation episodes (default seeds 0-99, never used in training), and figures of its training
run from ``progress.csv``: the mean training H_total, the last and the best training-time
evaluation, the training time and the updates. The figures of each trial are cached in
``DIR/report.json`` next to the trial's ``progress.csv`` modification time, so a report of a
sweep that is still running recomputes only what changed.

With several groups, each is compared with the first (the sweep's first method, MAGRL in
``sweeps/fig2*.yaml``) on the quantities of :data:`COMPARED`: the difference of means with its
95 % Welch interval, Hedges' g, and the smallest difference the seeds could have detected (5 %
level, 80 % power; :func:`uav_wet.experiments.stats.compare`), so that overlapping intervals
are read as "not shown" with the size of what could have been shown.
"""
from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np

from uav_wet.errors import UserError
from uav_wet.experiments.stats import bootstrap_ci95, compare, t_ci95

CACHE = 'report.json'
COLUMNS = [  # (key, header, format)
    ('all_satisfied', 'best/: all satisfied', '.2f'),
    ('h_total', 'best/: H_total', '.1f'),
    ('hoe_area', 'best/: HoE area', '.1f'),
    ('slots', 'best/: median slots', '.1f'),
    ('train_h_total', 'training H_total (mean over the run)', '.0f'),
    ('last_eval_all_satisfied', 'last training-time eval: all satisfied', '.2f'),
    ('best_eval_all_satisfied', 'best training-time eval: all satisfied', '.2f'),
    ('training_time_s', 'training time [s]', '.0f'),
    ('updates', 'updates', '.0f'),
]
SHARES = ('all_satisfied', 'last_eval_all_satisfied', 'best_eval_all_satisfied')  # in [0, 1]
# Compared between groups (lower is better for each): the paper's Fig. 2 quantity during
# training, and the evaluation of each trial's best/.
COMPARED = (('train_h_total', 'training H_total (mean over the run)', '.0f'),
            ('h_total', 'best/: H_total', '.1f'), ('hoe_area', 'best/: HoE area', '.1f'))


def _rows(path: Path) -> list[dict[str, str]]:
    if not path.exists():
        return []
    with path.open(newline='') as f:
        return list(csv.DictReader(f))


def trial_figures(folder: Path, episodes: int, seed: int) -> dict[str, Any]:
    """The figures of one trial's run folder."""
    from uav_wet.act.evaluate import evaluate
    from uav_wet.act.policy_files import load_policy
    from uav_wet.params import load_params

    config = json.loads((folder / 'config.json').read_text())
    params = load_params(config['args']['params'])
    rows = [r for r in _rows(folder / 'progress.csv') if r.get('return')]
    evals = [r for r in rows if r.get('eval_all_satisfied_rate')]
    imitation = [r for r in _rows(folder / 'imitation.csv') if r.get('eval_all_satisfied_rate')]
    fig: dict[str, Any] = {
        'train_h_total': float(np.mean([float(r['h_total']) for r in rows])) if rows else None,
        'last_eval_all_satisfied': float(evals[-1]['eval_all_satisfied_rate']) if evals
        else None,
        'best_eval_all_satisfied': max(float(r['eval_all_satisfied_rate'])
                                       for r in imitation + evals) if imitation + evals else None,
        'training_time_s': float(rows[-1]['time_s']) if rows else None,
        'updates': float(rows[-1]['updates']) if rows else None,
        'episodes_trained': int(float(rows[-1]['episodes'])) if rows else 0,
    }
    best = folder / 'best'
    if (best / 'policy.json').exists():
        res = evaluate(params, load_policy(best, params), episodes, seed)
        n = params.scenario.n_slots
        slots = [e['slots_to_all_satisfied'] if e['slots_to_all_satisfied'] is not None
                 else n + 1 for e in res['episodes']]
        s = res['summary']
        fig.update(all_satisfied=s['all_satisfied_rate'], h_total=s['h_total_mean'],
                   hoe_area=s['hoe_area_mean'], slots=float(np.median(slots)))
    return fig


def sweep_table(folder: str | Path, episodes: int = 100, seed: int = 0) -> dict[str, Any]:
    """Per group: its trials' figures and, per column, (mean, 95 % half-width) over seeds."""
    from uav_wet.experiments.sweep import sweep_runs

    folder = Path(folder)
    runs = sweep_runs(folder)
    cache_path = folder / CACHE
    try:
        cache = json.loads(cache_path.read_text())
    except (OSError, ValueError):
        cache = {}
    key = f'episodes={episodes} seed={seed}'
    groups: dict[str, dict[str, Any]] = {}
    for group, run in runs:
        stamp = (run / 'progress.csv').stat().st_mtime
        hit = cache.get(run.name)
        if not (hit and hit.get('stamp') == stamp and hit.get('key') == key):
            try:
                hit = {'stamp': stamp, 'key': key, 'figures': trial_figures(run, episodes, seed)}
            except (OSError, ValueError, KeyError) as e:
                raise UserError(f'trial {run} is not readable: {e}') from None
            cache[run.name] = hit
            cache_path.write_text(json.dumps(cache, indent=1))
        g = groups.setdefault(group, {'trials': {}})
        g['trials'][run.name] = hit['figures']
    for g in groups.values():
        figs = list(g['trials'].values())
        g['columns'] = {k: (bootstrap_ci95 if k in SHARES else t_ci95)([f.get(k) for f in figs])
                        for k, _, _ in COLUMNS}
    return {'folder': str(folder), 'episodes': episodes, 'seed': seed, 'groups': groups,
            'comparisons': comparisons(groups)}


def comparisons(groups: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """Every group after the first against the first, per quantity of :data:`COMPARED`."""
    names = list(groups)
    if len(names) < 2:
        return []
    ref = list(groups[names[0]]['trials'].values())
    out = []
    for name in names[1:]:
        figs = list(groups[name]['trials'].values())
        for key, _, _ in COMPARED:
            out.append({'group': name, 'reference': names[0], 'quantity': key,
                        **compare([f.get(key) for f in figs], [f.get(key) for f in ref])})
    return out


def _cell(figures: tuple[float, ...], fmt: str) -> str:
    """``mean +- half`` (Student t) or ``mean [lo, hi]`` (bootstrap), '-' without a figure."""
    mean = figures[0]
    if mean != mean:  # NaN: no trial has the figure yet
        return '-'
    if len(figures) == 3:
        return f'{mean:{fmt}} [{figures[1]:{fmt}}, {figures[2]:{fmt}}]'
    return f'{mean:{fmt}} +- {figures[1]:{fmt}}'


def markdown(table: dict[str, Any]) -> str:
    head = ['group', 'seeds', *(h for _, h, _ in COLUMNS)]
    lines = [f'{table["folder"]}: `best/` of each trial on {table["episodes"]} episodes from '
             f'seed {table["seed"]}; 95 % intervals over seeds: mean +- half-width (Student t), '
             'shares as mean [lo, hi] (percentile bootstrap); per seed below. HoE area: the sum '
             "over t = 1..T of every device's H_i[t].",
             '', '| ' + ' | '.join(head) + ' |', '|---|---:|' + '---:|' * len(COLUMNS)]
    for name, g in table['groups'].items():
        cells = [_cell(g['columns'][k], fmt) for k, _, fmt in COLUMNS]
        lines.append(f'| {name} | {len(g["trials"])} | ' + ' | '.join(cells) + ' |')
        per_seed = [', '.join('-' if f.get(k) is None else f'{f[k]:{fmt}}'
                              for f in g['trials'].values()) for k, _, fmt in COLUMNS]
        lines.append('| per seed | | ' + ' | '.join(per_seed) + ' |')
    if table.get('comparisons'):
        ref = table['comparisons'][0]['reference']
        lines += ['', f'Against {ref} (difference of means, group - {ref}, with its 95 % Welch '
                  "interval; Hedges' g; the smallest difference these seeds detect at the 5 % "
                  'level with 80 % power; "-" with fewer than 2 seeds):', '',
                  '| group | quantity | difference [95 % CI] | g | detectable |',
                  '|---|---|---:|---:|---:|']
        fmts = {k: (h, f) for k, h, f in COMPARED}
        for c in table['comparisons']:
            head, fmt = fmts[c['quantity']]
            if c['diff'] != c['diff']:
                lines.append(f'| {c["group"]} | {head} | - | - | - |')
                continue
            g = '-' if c['g'] != c['g'] else f'{c["g"]:+.2f}'
            lines.append(f'| {c["group"]} | {head} | {c["diff"]:+{fmt}} [{c["lo"]:{fmt}}, '
                         f'{c["hi"]:{fmt}}] | {g} | {c["detectable"]:{fmt}} |')
    return '\n'.join(lines)
