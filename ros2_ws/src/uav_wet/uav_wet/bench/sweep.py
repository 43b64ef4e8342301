"""``uav-wet bench sweep``: the same 4 training runs (magrl and magrl-g, seeds 0 and 1, recipe
``choice_rl``, ``--episodes`` episodes each on ``--params``) one after the other as
``uav-wet train`` commands, then as one ``uav-wet sweep`` (a private Ray, one trial per CPU);
wall times, their ratio, and whether each trial's ``progress.csv`` equals its plain run's (the
timing columns aside)."""
from __future__ import annotations

import argparse
import csv
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time

from uav_wet.errors import UserError

METHODS, SEEDS, RECIPE = ('magrl', 'magrl-g'), (0, 1), 'choice_rl'


def comparable_rows(path: Path) -> list[dict[str, str]]:
    """The rows of a progress.csv without the columns that measure time (they differ between
    two runs that compute the same)."""
    with Path(path).open(newline='') as f:
        return [{k: v for k, v in r.items() if 'time' not in k and not k.endswith('_per_s')}
                for r in csv.DictReader(f)]


def _run(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        raise UserError(f'bench sweep: {" ".join(cmd)} failed:\n{(p.stdout + p.stderr)[-2000:]}')
    return time.perf_counter() - t0


def bench_sweep(args: argparse.Namespace) -> dict:
    params = str(Path(args.params).resolve())
    episodes = int(getattr(args, 'episodes', 0) or 96)
    py = [sys.executable, '-m', 'uav_wet.cli']
    sets = ['--set', f'episodes={episodes}', '--set', 'progress=false']
    load = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix='uav-wet-bench-sweep-') as tmp:
        tmp = Path(tmp)
        sequential = 0.0
        for m in METHODS:
            for s in SEEDS:
                sequential += _run([*py, 'train', '--recipe', RECIPE, '--params', params,
                                    '--method', m, '--seed', str(s), *sets,
                                    '--out', str(tmp / 'seq' / f'{m}_s{s}')])
        swept = _run([*py, 'sweep', '--params', params, '--methods', ','.join(METHODS),
                      '--seeds', ','.join(map(str, SEEDS)), '--recipe', RECIPE, *sets[:2],
                      '--out', str(tmp / 'sweep')])
        stem = Path(params).stem
        same = all(comparable_rows(tmp / 'seq' / f'{m}_s{s}' / 'progress.csv')
                   == comparable_rows(tmp / 'sweep' / f'{stem}_{m}_s{s}' / 'progress.csv')
                   for m in METHODS for s in SEEDS)
    return {'benchmark': 'sweep', 'params': params, 'recipe': RECIPE, 'methods': METHODS,
            'seeds': SEEDS, 'episodes_per_trial': episodes, 'trials': len(METHODS) * len(SEEDS),
            'sequential_train_s': round(sequential, 1), 'sweep_s': round(swept, 1),
            'ratio': round(swept / sequential, 3), 'same_progress_csv': same,
            'load_average_before': [round(x, 2) for x in load],
            'machine_cpus': os.cpu_count(), 'targets': {'ratio': 0.6}}
