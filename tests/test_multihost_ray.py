"""``uav-wet sweep --address`` on a real Ray cluster over "hosts" (network namespaces on a private
test subnet, uav_wet_ros.bench.netns; root only, skipped with the reason elsewhere): the head on
host 0, a worker on host 1, and the sweep started on host 2 (a node of no CPUs: the machine a
user types on). Trials run on both CPU nodes and land in the sweep folder, storage every host
sees; after the head is killed mid-sweep and the cluster started again, the same command
finishes the sweep, each unfinished trial from its checkpoint."""
from __future__ import annotations

import csv
import json
import os
from pathlib import Path
import secrets
import shutil
import sys
import time

import pytest
from support import REPO

from uav_wet_ros.bench.netns import address, Hosts, NetnsUnavailableError
from uav_wet_ros.bench.netns import stop as _stop

pytestmark = [pytest.mark.multihost, pytest.mark.slow]

PORT = 6379  # the head's GCS port (Ray's default)
NAMES = ['paper_test_magrl_s0', 'paper_test_magrl_s1', 'paper_test_magrl-g_s0',
         'paper_test_magrl-g_s1']


@pytest.fixture
def cluster_hosts():
    token = secrets.token_hex(32)
    # Ray >= 2.61 authenticates by token: the same one on every node and the driver.
    env = {**os.environ, 'RAY_AUTH_MODE': 'token', 'RAY_AUTH_TOKEN': token,
           'RAY_USAGE_STATS_ENABLED': '0', 'PYTHONUNBUFFERED': '1'}
    h = Hosts(3, env=env)
    try:
        h.make()
    except NetnsUnavailableError as exc:
        pytest.skip(f'cannot make network namespaces here: {exc}')
    h.temp = Path(f'/tmp/uwray{os.getpid() % 100000}')  # short: Ray's socket paths
    try:
        yield h
    finally:
        h.close()
        shutil.rmtree(h.temp, ignore_errors=True)


def _ray(hosts: Hosts, k: int, *args: str) -> None:
    r = hosts.call(k, str(Path(sys.executable).with_name('ray')), *args, timeout=120)
    assert r.returncode == 0, f'ray {" ".join(args)} on host {k}:\n{r.stdout}\n{r.stderr}'


def _start_cluster(hosts: Hosts) -> None:
    """The head (1 CPU) on host 0, a worker (1 CPU) on host 1, a node of no CPUs on host 2."""
    head = f'{address(0)}:{PORT}'
    small = ['--object-store-memory', str(80 * 2**20), '--disable-usage-stats']
    _ray(hosts, 0, 'start', '--head', '--node-ip-address', address(0), '--port', str(PORT),
         '--num-cpus', '1', '--include-dashboard', 'false', '--temp-dir', str(hosts.temp),
         *small)
    _ray(hosts, 1, 'start', '--address', head, '--node-ip-address', address(1), '--num-cpus',
         '1', *small)
    _ray(hosts, 2, 'start', '--address', head, '--node-ip-address', address(2), '--num-cpus',
         '0', *small)


def test_a_sweep_runs_on_a_two_node_ray_cluster_and_resumes_after_the_head_restarts(
        cluster_hosts, tmp_path):
    h = cluster_hosts
    out = tmp_path / 'sweep'
    cmd = [sys.executable, '-m', 'uav_wet.cli', 'sweep', str(REPO / 'sweeps' / 'smoke.yaml'),
           '--set', 'episodes=8', '--set', 'checkpoint_every=1', '--address',
           f'{address(0)}:{PORT}', '--out', str(out)]
    _start_cluster(h)
    first = h.run(2, *cmd, log=tmp_path / 'first.log')
    try:
        # the head killed (every process of host 0, as a power cut) once a trial is part-way
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and first.poll() is None:
            if any((out / n / 'checkpoint.pt').exists() and not (out / n / 'trial.json').exists()
                   for n in NAMES):
                break
            time.sleep(0.2)
        assert first.poll() is None, (tmp_path / 'first.log').read_text()[-3000:]
        assert h.kill(0) > 0
        code = first.wait(180)
    finally:
        _stop(first)
    log = (tmp_path / 'first.log').read_text()
    assert code != 0, log[-3000:]
    for k in (1, 2):  # the rest of the old cluster (a trial there may still be running)
        h.kill(k)
    done_first = {n for n in NAMES if (out / n / 'trial.json').exists()}
    assert len(done_first) < len(NAMES), log[-3000:]

    _start_cluster(h)
    again = h.call(2, *cmd, timeout=400)
    assert again.returncode == 0, again.stdout[-3000:] + again.stderr[-3000:]
    assert 'uav-wet sweep: 4 of 4 trials finished' in again.stdout, again.stdout
    assert f'{len(done_first)} finished' in again.stdout
    hosts_seen = set()
    for n in NAMES:
        trial = json.loads((out / n / 'trial.json').read_text())
        assert trial['status'] == 'done'
        assert trial['node_ip'] in (address(0), address(1)), trial  # never the 0-CPU node
        hosts_seen.add(trial['host'])
        with (out / n / 'progress.csv').open(newline='') as f:
            rows = list(csv.DictReader(f))
        assert [int(r['iteration']) for r in rows] == [1, 2, 3, 4], n  # each once, none lost
    assert hosts_seen == {h.names[0], h.names[1]}, hosts_seen  # trials on both nodes
