"""The graph split across hosts: network namespaces joined by veth pairs to a bridge on a private
test subnet (made and removed by the test; root only: skipped with the reason elsewhere), one
"host" each. ``uav-wet up --nodes controller --discovery subnet`` on one and ``--nodes
world,agents`` on another make one system: every slot of the world's episodes reaches the
controller on the other host once."""
from __future__ import annotations

import os
from pathlib import Path
import sys
import time

import numpy as np
import pytest

pytest.importorskip('rclpy')

from support import assert_the_flood_spares_its_target, TEST, wait_for  # noqa: E402

from uav_wet_ros.bench.netns import Hosts, NetnsUnavailableError, SUBNET  # noqa: E402
from uav_wet_ros.bench.netns import stop as _stop  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.multihost]


def _hosts(multicast: bool, n: int = 3) -> Hosts:
    env = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
           'ROS_DOMAIN_ID': str(40 + os.getpid() % 50), 'PYTHONUNBUFFERED': '1'}
    h = Hosts(n, multicast, env)
    try:
        h.make()
    except NetnsUnavailableError as exc:
        pytest.skip(f'cannot make network namespaces here: {exc}')
    return h


@pytest.fixture
def hosts():
    h = _hosts(True)
    try:
        yield h
    finally:
        h.close()


@pytest.fixture
def unicast_hosts():
    """Hosts whose network carries no multicast: DDS's own discovery finds nothing there."""
    h = _hosts(False)
    try:
        yield h
    finally:
        h.close()


def test_a_controller_on_one_host_records_every_slot_of_a_world_on_another(hosts, tmp_path):
    _split_system(hosts, tmp_path)


def test_a_discovery_server_joins_hosts_without_multicast(unicast_hosts, tmp_path):
    """No multicast: Fast DDS's discovery server (``uav-wet discovery-server``) on one host,
    ``ROS_DISCOVERY_SERVER`` on every node: the same system."""
    address = f'{SUBNET}.1:11811'
    server = unicast_hosts.run(0, sys.executable, '-m', 'uav_wet.cli', 'discovery-server',
                               '--address', f'{SUBNET}.1', log=tmp_path / 'server.log')
    try:
        _split_system(unicast_hosts, tmp_path, {'ROS_DISCOVERY_SERVER': address})
    finally:
        _stop(server)


def _split_system(hosts: Hosts, tmp_path: Path, env: dict | None = None) -> None:
    from uav_wet.params import load_params
    from uav_wet.records.experience import read_experience

    x = tmp_path / 'x.uwx'
    ctrl = hosts.up(0, '--params', TEST, '--nodes', 'controller', '--discovery', 'subnet',
                    '--experience', str(x), '--log-dir', str(tmp_path / 'a'),
                    log=tmp_path / 'a.log', env=env)
    sim = None
    try:
        wait_for(lambda: ']: active' in _text(tmp_path / 'a' / 'controller.log')
                 or ctrl.poll() is not None, 60, 'the controller active')
        assert ctrl.poll() is None, _text(tmp_path / 'a.log')
        sim = hosts.up(1, '--params', TEST, '--nodes', 'world,agents', '--discovery', 'subnet',
                       '--policy', 'greedy', '--exit-after-episode', '--episodes', '3',
                       '--experience', '', '--log-dir', str(tmp_path / 'b'),
                       log=tmp_path / 'b.log', env=env)
        code = sim.wait(120)
        assert code == 0, _text(tmp_path / 'b.log') + _text(tmp_path / 'b' / 'world.log')
        time.sleep(1.0)  # the last slots written
    finally:
        if sim is not None:
            _stop(sim)
        assert _stop(ctrl) == 0, _text(tmp_path / 'a.log')
    world = _text(tmp_path / 'b' / 'world.log')
    assert 'no controller after' not in world  # slot 0 waited for the controller
    n = load_params(TEST).scenario.n_slots
    _, rec = read_experience(x)
    for e in range(3):
        slots = np.sort(rec['slot'][rec['episode'] == e])
        np.testing.assert_array_equal(slots, np.arange(n), err_msg=f'episode {e}')
    assert rec['slot'].size == 3 * n
    assert 'system_manager' in _text(tmp_path / 'a' / 'manager.log')


def _text(path: Path) -> str:
    return path.read_text(errors='replace') if path.exists() else ''


def test_trust_by_origin_holds_across_hosts(hosts, tmp_path):
    """A realtime world and its agents on one host, the controller on another, and a process
    on a third that floods UAV 0's command topic with forged commands: the world refuses them
    (foreign: not the agent it took the topic from), ignores that process from then on, UAV 0
    keeps its commands, and the controller still gets every slot once."""
    import json

    from uav_wet.records.experience import read_experience

    x = tmp_path / 'x.uwx'
    ctrl = hosts.up(0, '--params', TEST, '--nodes', 'controller', '--discovery', 'subnet',
                    '--experience', str(x), '--log-dir', str(tmp_path / 'a'),
                    log=tmp_path / 'a.log')
    sim = flooder = None
    try:
        wait_for(lambda: ']: active' in _text(tmp_path / 'a' / 'controller.log')
                 or ctrl.poll() is not None, 60, 'the controller active')
        sim = hosts.up(1, '--params', TEST, '--nodes', 'world,agents', '--discovery', 'subnet',
                       '--policy', 'greedy', '--mode', 'realtime', '--world-param',
                       'rate:=20.0', '--exit-after-episode', '--episodes', '3',
                       '--stats-dir', str(tmp_path / 'stats'), '--log-dir',
                       str(tmp_path / 'b'), log=tmp_path / 'b.log')
        wait_for(lambda: 'first command' in _text(tmp_path / 'b' / 'uav0.log')
                 or sim.poll() is not None, 60, "UAV 0's first command")
        env = {**hosts.env, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}
        flooder = hosts.run(2, sys.executable, '-m', 'uav_wet_ros.bench.flood',
                            '/uav0/command', 'latched', '0', log=tmp_path / 'flood.log',
                            env=env)
        wait_for(lambda: 'ignored from now on' in _text(tmp_path / 'b' / 'world.log')
                 or sim.poll() is not None, 30, 'the forger ignored')
        assert sim.wait(60) == 0, _text(tmp_path / 'b.log')
        time.sleep(1.0)
    finally:
        if flooder is not None:
            _stop(flooder)
        if sim is not None:
            _stop(sim)
        assert _stop(ctrl) == 0, _text(tmp_path / 'a.log')
    sent = json.loads(_text(tmp_path / 'flood.log').strip().splitlines()[-1])['sent']
    world = _text(tmp_path / 'b' / 'world.log')
    assert world.count('ignored from now on') == 1, world
    faults = json.loads((tmp_path / 'stats' / 'world.json').read_text())['faults']
    assert faults['foreign'][0] > 0 and sent > faults['foreign'][0], (sent, faults)
    # UAV 1, not flooded, misses what a loaded machine makes any realtime UAV miss; UAV 0 may
    # miss at most 5 % of the 300 slots more
    assert_the_flood_spares_its_target(faults['missing'], 300, str(faults))
    _, rec = read_experience(x)
    for e in range(3):
        np.testing.assert_array_equal(np.sort(rec['slot'][rec['episode'] == e]),
                                      np.arange(100), err_msg=f'episode {e}')


@pytest.mark.slow
def test_training_with_the_controller_on_one_host_and_a_simulator_on_each_of_two(hosts,
                                                                                  tmp_path):
    """``--train --sims 2``: the learner on host 0, simulator 0 on host 1 and simulator 1 on
    host 2 (``--sims-here``): the run finishes, with experience from both simulators, the
    agents of both hosts act with the controller's weights (version >= 2), and the simulator
    hosts end when the learning host's run does."""
    import json

    from uav_wet.records.experience import read_experience

    small = ['width:=16', 'depth:=2', 'global_hidden:=16', 'att_dim:=8',
             'learning_starts:=200', 'batch_size:=32', 'n_envs:=2', 'eval_every:=2',
             'eval_episodes:=2', 'speed_map:=cartesian', 'train_xi2:=1e-6', 'episodes:=6']
    out, stats = tmp_path / 'run', tmp_path / 'stats'
    common = ['--params', TEST, '--train', '--sims', '2', '--discovery', 'subnet',
              '--stats-dir', str(stats)]
    ctrl = hosts.up(0, *common, '--nodes', 'controller', '--out', str(out),
                    *(a for p in small for a in ('--train-param', p)),
                    '--log-dir', str(tmp_path / 'a'), log=tmp_path / 'a.log')
    sims = [hosts.up(j + 1, *common, '--nodes', 'world,agents', '--sims-here', str(j),
                     '--log-dir', str(tmp_path / f's{j}'), log=tmp_path / f's{j}.log')
            for j in range(2)]
    try:
        assert ctrl.wait(300) == 0, _text(tmp_path / 'a.log') + _text(
            tmp_path / 'a' / 'controller.log')
        for j, p in enumerate(sims):  # the simulator hosts end with the learning host's run
            assert p.wait(60) == 0, _text(tmp_path / f's{j}.log')
            assert 'its training run is done' in _text(tmp_path / f's{j}' / 'manager.log')
    finally:
        for p in sims:
            _stop(p)
        _stop(ctrl)
    _, x = read_experience(out / 'experience.uwx')
    assert len(np.unique(x['run'])) == 2  # experience from both simulators
    version = json.loads((out / 'version.json').read_text())['version']
    assert version >= 2
    for j in range(2):
        for k in range(2):
            agent = json.loads((stats / f'sim{j}_uav{k}.json').read_text())
            assert agent['policy_version'] >= 2 and agent['weights_refused'] == 0, agent
