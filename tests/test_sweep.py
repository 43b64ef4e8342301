"""``uav-wet sweep`` on Ray Tune: the sweep file, the trials, and a real tiny sweep (2 methods x
2 seeds of the smoke recipe) interrupted with Ctrl-C, resumed with the same command, reported and
plotted; every Ray socket on loopback."""
from __future__ import annotations

import csv
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest

from uav_wet.errors import UserError
from uav_wet.experiments.sweep import seed_list, Sweep

REPO = Path(__file__).resolve().parents[1]
TEST = str(REPO / 'params' / 'paper_test.yaml')


def test_seed_lists():
    assert seed_list('0-2', 's') == [0, 1, 2] and seed_list('0,3,5-6', 's') == [0, 3, 5, 6]
    assert seed_list(4, 's') == [4] and seed_list([1, '2-3'], 's') == [1, 2, 3]
    for bad in ('a', '', True, '-1'):
        with pytest.raises(UserError, match='seed'):
            seed_list(bad, 's')


def test_trials_are_the_product_with_variants_and_a_grid():
    sw = Sweep.from_dict({'params': TEST, 'methods': 'magrl,magrl-g', 'seeds': '0-1',
                          'recipe': 'smoke', 'set': {'episodes': '6'},
                          'grid': {'width': [8, 16]},
                          'variants': {'a': {}, 'b': {'recipe': 'choice_rl', 'bc_weight': 0}}},
                         'test')
    trials = sw.trials()
    assert len(trials) == 2 * 2 * 2 * 2
    t = next(t for t in trials if t.name == 'paper_test_magrl-g_b_s1_width16')
    assert t.recipe == 'choice_rl' and t.group == 'magrl-g b width16'
    assert t.settings == {'episodes': 6, 'bc_weight': 0.0, 'width': 16, 'params': TEST,
                          'method': 'magrl-g', 'seed': 1}
    assert {x.recipe for x in trials if '_a_' in x.name} == {'smoke'}
    for raw, match in (({'params': TEST, 'methods': ['magrl', 'mine']}, 'mine'),
                       ({'params': TEST, 'set': {'widht': 3}}, 'widht'),
                       ({'params': TEST, 'set': {'seed': 3}}, 'set by the sweep'),
                       ({'params': TEST, 'grid': {'width': []}}, 'non-empty'),
                       ({'params': 'nowhere.yaml'}, 'does not exist'),
                       ({'params': TEST, 'early_stop': {'mode': 'max'}}, 'metric'),
                       ({'params': TEST, 'seed': 3}, 'unknown key')):
        with pytest.raises(UserError, match=match):
            Sweep.from_dict(raw, 'test')


def test_shipped_sweep_files_load():
    from uav_wet.experiments.sweep import load_sweep
    sizes = {p.stem: len(Sweep.from_dict(load_sweep(str(p)), p.name).trials())
             for p in (REPO / 'sweeps').glob('*.yaml')}
    assert sizes['fig2'] == 12 and sizes['hard'] == 18 and sizes['smoke'] == 4
    assert sizes['fig2_10'] == 40


def _descendants(pid: int) -> set[int]:
    parents: dict[int, int] = {}
    for stat in Path('/proc').glob('[0-9]*/stat'):
        try:
            parents[int(stat.parent.name)] = int(stat.read_text().rsplit(')', 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            pass
    out, frontier = {pid}, {pid}
    while frontier:
        frontier = {c for c, p in parents.items() if p in frontier} - out
        out |= frontier
    return out


def _bound_addresses(pids: set[int]) -> set[str]:
    """Local addresses of the TCP listeners and UDP sockets that processes ``pids`` hold."""
    inodes = set()
    for pid in pids:
        for fd in Path(f'/proc/{pid}/fd').glob('*'):
            try:
                link = os.readlink(fd)
            except OSError:
                continue
            if link.startswith('socket:['):
                inodes.add(link[8:-1])
    out = set()
    for table in ('tcp', 'tcp6', 'udp', 'udp6'):
        try:
            lines = Path(f'/proc/net/{table}').read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            f = line.split()
            if f[9] in inodes and (table.startswith('udp') or f[3] == '0A'):  # 0A: LISTEN
                out.add(f'{table} {f[1]}')
    return out


def _loopback(entry: str) -> bool:
    table, addr = entry.split()
    host = addr.split(':')[0]
    if table.endswith('6'):  # ::1, or ::ffff:127.x.x.x (IPv4-mapped)
        return host == '00000000000000000000000001000000' or (
            host[:24] == '0000000000000000FFFF0000' and host[-2:] == '7F')
    return host[-2:] == '7F'  # 127.x.x.x, little-endian hex


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline='') as f:
        return list(csv.DictReader(f))


def test_sweep_interrupted_resumes_and_reports(tmp_path):
    out = tmp_path / 'sweep'
    cmd = [sys.executable, '-m', 'uav_wet.cli', 'sweep', str(REPO / 'sweeps' / 'smoke.yaml'),
           '--set', 'episodes=8', '--set', 'checkpoint_every=1', '--cpus', '2', '--out',
           str(out)]
    env = {**os.environ, 'PYTHONUNBUFFERED': '1'}
    log = open(tmp_path / 'first.log', 'w')
    proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)
    names = ['paper_test_magrl_s0', 'paper_test_magrl_s1', 'paper_test_magrl-g_s0',
             'paper_test_magrl-g_s1']
    addresses: set[str] = set()
    deadline = time.monotonic() + 300
    try:
        # Ctrl-C once some trial is part-way (a checkpoint, not finished)
        while time.monotonic() < deadline and proc.poll() is None:
            addresses |= _bound_addresses(_descendants(proc.pid))
            if any((out / n / 'checkpoint.pt').exists() and not (out / n / 'trial.json').exists()
                   for n in names):
                break
            time.sleep(0.2)
        assert proc.poll() is None, (tmp_path / 'first.log').read_text()[-3000:]
        addresses |= _bound_addresses(_descendants(proc.pid))
        os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
        assert proc.wait(120) != 0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        log.close()
    assert addresses, 'the sweep bound no socket: the probe is broken'
    assert all(_loopback(a) for a in addresses), sorted(addresses)
    first_done = {n: (out / n / 'trial.json').stat().st_mtime_ns for n in names
                  if (out / n / 'trial.json').exists()}
    assert len(first_done) < len(names)
    first = (tmp_path / 'first.log').read_text()
    assert 'Tuner.restore' not in first and 'run the same command again' in first, first[-2000:]

    again = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stdout[-3000:] + again.stderr[-3000:]
    assert f'{len(first_done)} finished' in again.stdout
    assert 'uav-wet sweep: 4 of 4 trials finished' in again.stdout
    finished = [line for line in again.stdout.splitlines()
                if line.startswith('uav-wet sweep: trial ') and ' finished (' in line]
    assert [line.rsplit('(', 1)[1] for line in finished] == \
        [f'{k} of 4)' for k in range(len(first_done) + 1, 5)], again.stdout
    for n in names:
        assert json.loads((out / n / 'trial.json').read_text())['status'] == 'done'
        rows = _rows(out / n / 'progress.csv')
        assert [int(r['iteration']) for r in rows] == [1, 2, 3, 4]  # each once, none lost
    for n, stamp in first_done.items():  # a finished trial is not run again
        assert (out / n / 'trial.json').stat().st_mtime_ns == stamp
    third = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert third.returncode == 0 and '4 finished, 0 to resume, 0 to start' in third.stdout
    assert 'uav-wet sweep: 4 of 4 trials finished' in third.stdout

    # a resumed trial's progress.csv equals an uninterrupted uav-wet train run's
    from uav_wet.marl.settings import args_with
    from uav_wet.marl.train import train
    resumed = next(n for n in names if n not in first_done)
    method, seed = resumed.split('_')[2], int(resumed[-1])
    train(args_with('smoke', params=TEST, method=method, seed=seed, episodes=8,
                    checkpoint_every=1, out=str(tmp_path / 'plain'), progress=False))
    from uav_wet.bench.sweep import comparable_rows
    plain = comparable_rows(tmp_path / 'plain' / 'progress.csv')
    assert len(plain) == 4 and comparable_rows(out / resumed / 'progress.csv') == plain

    report = subprocess.run([sys.executable, '-m', 'uav_wet.cli', 'report', '--sweep', str(out),
                             '--episodes', '3'], capture_output=True, text=True, timeout=300)
    assert report.returncode == 0, report.stderr[-2000:]
    assert '| magrl | 2 |' in report.stdout and '| magrl-g | 2 |' in report.stdout
    shares = [line.split(' | ')[2] for line in report.stdout.splitlines()
              if line.startswith('| magrl') and line.split(' | ')[1].isdigit()]  # group rows
    assert len(shares) == 2
    assert '| magrl-g | best/: HoE area |' in report.stdout  # against magrl, the first group
    for cell in shares:  # a share over seeds: mean [lo, hi] inside [0, 1]
        lo, hi = (float(v) for v in cell.split('[')[1].rstrip(']').split(','))
        assert 0.0 <= lo <= hi <= 1.0, cell
    plots = subprocess.run([sys.executable, '-m', 'uav_wet.cli', 'plot', 'curves', '--sweep',
                            str(out), '--out', str(tmp_path / 'fig'), '--window', '1'],
                           capture_output=True, text=True, timeout=300)
    assert plots.returncode == 0, plots.stderr[-2000:]
    assert (tmp_path / 'fig' / 'training_h_total.png').stat().st_size > 1000


def test_early_stopping_marks_the_trials_it_stops(tmp_path):
    """ASHA (a sweep's early_stop) ends trials at its rungs; they are finished, not resumed."""
    sweep = tmp_path / 'asha.yaml'
    sweep.write_text(f'params: {TEST}\nmethods: [magrl]\nseeds: 0-1\nrecipe: smoke\n'
                     'set: {episodes: 8}\n'
                     'early_stop: {metric: return, mode: max, grace: 1, max_t: 1}\n')
    cmd = [sys.executable, '-m', 'uav_wet.cli', 'sweep', str(sweep), '--cpus', '2', '--out',
           str(tmp_path / 'out')]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    for seed in (0, 1):
        folder = tmp_path / 'out' / f'paper_test_magrl_s{seed}'
        assert json.loads((folder / 'trial.json').read_text())['status'] == 'stopped_early'
        assert len(_rows(folder / 'progress.csv')) < 4  # stopped before its 4 iterations
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert '2 finished, 0 to resume, 0 to start' in again.stdout
