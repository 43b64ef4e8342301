"""``uav-wet bench distributed --hosts N``: ``uav-wet up --train`` split over N hosts, as on N
machines: the training controller alone on host 0, one simulator (its world and agents) on
each of hosts 1 .. N-1 (``--nodes world,agents --sims-here J``), every host discovering the
others over the subnet (``--discovery subnet``). The hosts are network namespaces of this
machine (:mod:`uav_wet_ros.bench.netns`; root), so they share its cores: the figures say that
the split system works and what each host delivers, not what N machines would add.

Once the learner has passed its warm-up, over ``--seconds`` (at least 10) from the controller's
1 Hz statistics file: per host, the slots/s the controller received from its simulators, and on
the controller's host the learner's updates/s.
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path
import sys
import tempfile
import time

from uav_wet.errors import UserError
from uav_wet.paths import REPO
from uav_wet_ros.bench.netns import address, Hosts, NetnsUnavailableError, stop
from uav_wet_ros.bench.system import _read_json, learner_params, WARMUP_TRANSITIONS


def bench_hosts(args: argparse.Namespace) -> dict:
    n = int(getattr(args, 'hosts', 0) or 0)
    if n < 2:
        raise UserError(f'--hosts must be >= 2 (the controller and a simulator host), got {n}')
    params_file = str(Path(getattr(args, 'params', None) or REPO / 'params' / 'paper_train.yaml')
                      .resolve())
    seconds = max(float(getattr(args, 'seconds', 10.0) or 10.0), 10.0)
    sims = n - 1
    env = {**os.environ, 'PYTHONUNBUFFERED': '1'}
    with tempfile.TemporaryDirectory(prefix='uav-wet-bench-hosts-') as tmp:
        tmp = Path(tmp)
        stats = tmp / 'stats'
        common = ['--params', params_file, '--train', '--sims', str(sims), '--discovery',
                  'subnet', '--stats-dir', str(stats)]
        hosts = Hosts(n, env=env)
        try:
            hosts.make()
        except NetnsUnavailableError as exc:
            raise UserError(f'bench distributed --hosts runs its hosts as network namespaces: '
                            f'{exc}') from None
        procs = []
        try:
            procs.append(hosts.up(
                0, *common, '--nodes', 'controller', '--out', str(tmp / 'run'),
                *(a for p in learner_params(int(getattr(args, 'seed', 0) or 0))
                  for a in ('--train-param', p)),
                '--controller-param', 'checkpoint_every_s:=3600.0',
                '--log-dir', str(tmp / 'logs' / 'h0'), log=tmp / 'h0.log'))
            for j in range(sims):
                procs.append(hosts.up(
                    j + 1, *common, '--nodes', 'world,agents', '--sims-here', str(j),
                    '--log-dir', str(tmp / 'logs' / f'h{j + 1}'), log=tmp / f'h{j + 1}.log'))
            ctrl = stats / 'controller.json'
            deadline = time.monotonic() + 240
            while _read_json(ctrl).get('transitions', 0) < WARMUP_TRANSITIONS:
                dead = [k for k, p in enumerate(procs) if p.poll() is not None]
                if time.monotonic() > deadline or dead:
                    logs = (tmp / f'h{dead[0] if dead else 0}.log').read_text(errors='replace')
                    raise UserError(f'the system over {n} hosts did not start training '
                                    f'(host {dead[0] if dead else 0}): {logs[-2000:]}')
                time.sleep(0.5)
            a = _read_json(ctrl)
            time.sleep(seconds)
            b = _read_json(ctrl)
        finally:
            for p in reversed(procs):
                stop(p)
            hosts.close()
    dt = b['wall'] - a['wall']
    rows = [{'host': 0, 'address': address(0), 'nodes': 'controller',
             'learner_updates_per_s': round((b['updates'] - a['updates']) / dt, 2),
             'slots_per_s_received': None}]
    for j in range(sims):
        sim = f'/sim{j}'  # the controller's name of the simulator (its namespace)
        got = b['recorded'].get(sim, 0) - a['recorded'].get(sim, 0)
        rows.append({'host': j + 1, 'address': address(j + 1),
                     'nodes': f'world,agents ({sim[1:]})',
                     'learner_updates_per_s': None,
                     'slots_per_s_received': round(got / dt, 1),
                     'lost': b.get('lost', {}).get(sim, 0),
                     'refused': b.get('refused', {}).get(sim, 0)})
    total = sum(r['slots_per_s_received'] or 0 for r in rows)
    learned = (b['transitions'] - a['transitions']) / dt  # what reached the learner
    return {'benchmark': 'distributed --hosts', 'params': params_file, 'hosts': n,
            'sims': sims, 'mode': 'lockstep', 'network': '128 x 3',
            'updates_per_transition': 1 / 8, 'seconds': round(dt, 2), 'per_host': rows,
            'slots_per_s_received': round(total, 1),
            'transitions_per_s_learner': round(learned, 1),
            'learner_updates_per_s': rows[0]['learner_updates_per_s'],
            'machine_cpus': os.cpu_count(), 'python': sys.version.split()[0],
            'note': 'hosts are network namespaces of one machine: they share its cores'}
