"""Requests and values a local process sends to a running node: malformed parameter-service
requests and absurd parameter values are refused with the reason, counted, and leave the node
running."""
from __future__ import annotations

import math
import os
import shutil
import subprocess
import time

import pytest

pytest.importorskip('rclpy')

from support import assert_the_flood_spares_its_target, spin_until, TEST  # noqa: E402

pytestmark = pytest.mark.ros


def _call(node, ex, srv_type, name: str, request, timeout: float = 20.0):
    client = node.create_client(srv_type, name)
    spin_until(ex, lambda: client.service_is_ready(), timeout, f'service {name}')
    future = client.call_async(request)
    spin_until(ex, future.done, timeout, f'the answer of {name}')
    node.destroy_client(client)
    return future.result()


def _param(name: str, type_: int, **value):
    from rcl_interfaces.msg import Parameter, ParameterValue
    return Parameter(name=name, value=ParameterValue(type=type_, **value))


@pytest.mark.parametrize('exe,node_name,number,live', [
    ('world_sim', '/world_sim', 'rate', 'slot_timeout'),
    ('central_controller', '/central_controller', 'publish_every', 'verify_records'),
])
def test_malformed_parameter_requests_are_refused_and_the_node_lives(procs, probe, tmp_path,
                                                                   exe, node_name, number,
                                                                   live):
    """A parameter type that is no type (99), no name, an undeclared name, NOT_SET (which would
    undeclare), a string for a number: each answered with a failed result, the node still up
    and its parameters unchanged; a valid request still works."""
    from rcl_interfaces.msg import ParameterType as T
    from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically

    node, ex = probe
    args = ['--params-file', TEST]
    if exe == 'central_controller':
        args += ['-p', f'experience_path:={tmp_path / "x.uwx"}']
    proc = procs.start(exe, *args)
    bad = [_param(number, 99), _param('', T.PARAMETER_DOUBLE, double_value=1.0),
           _param('no_such_parameter', T.PARAMETER_DOUBLE, double_value=1.0),
           _param(number, T.PARAMETER_NOT_SET),
           _param(number, T.PARAMETER_STRING, string_value='fast')]
    res = _call(node, ex, SetParameters, f'{node_name}/set_parameters',
                SetParameters.Request(parameters=bad))
    assert [r.successful for r in res.results] == [False] * len(bad), res
    reasons = [r.reason for r in res.results]
    assert '99 is not a parameter type' in reasons[0] and 'without a name' in reasons[1]
    assert 'not a parameter of this node' in reasons[2] and 'not a parameter type' in reasons[3]
    atomic = _call(node, ex, SetParametersAtomically, f'{node_name}/set_parameters_atomically',
                   SetParametersAtomically.Request(parameters=bad[:1]))
    assert not atomic.result.successful
    time.sleep(0.5)
    assert proc.poll() is None, procs.log(proc)
    got = _call(node, ex, GetParameters, f'{node_name}/get_parameters',
                GetParameters.Request(names=[number]))
    assert got.values[0].type in (T.PARAMETER_INTEGER, T.PARAMETER_DOUBLE)  # still declared
    ok = _call(node, ex, SetParameters, f'{node_name}/set_parameters', SetParameters.Request(
        parameters=[_param(live, T.PARAMETER_DOUBLE, double_value=2.0) if live == 'slot_timeout'
                    else _param(live, T.PARAMETER_BOOL, bool_value=True)]))
    assert ok.results[0].successful or 'read-only' in ok.results[0].reason
    assert proc.poll() is None, procs.log(proc)
    procs.stop(proc)
    assert 'parameter request refused' in procs.log(proc)


def test_absurd_live_values_are_refused_with_their_range(procs, probe):
    """rate and slot_timeout take finite values in a stated range only (ros2 param describe
    shows it); NaN, infinities, subnormal and absurd ones are refused and the world runs on."""
    from rcl_interfaces.msg import ParameterType as T
    from rcl_interfaces.srv import DescribeParameters, SetParameters

    node, ex = probe
    proc = procs.start('world_sim', '--params-file', TEST, '-p', 'mode:=realtime',
                       '-p', 'rate:=20.0')
    for value in (math.nan, math.inf, -math.inf, 1.0e-300, 1.0e-10, 1.0e10, 0.0, -5.0):
        res = _call(node, ex, SetParameters, '/world_sim/set_parameters', SetParameters.Request(
            parameters=[_param('rate', T.PARAMETER_DOUBLE, double_value=value)]))
        assert not res.results[0].successful, value
    desc = _call(node, ex, DescribeParameters, '/world_sim/describe_parameters',
                 DescribeParameters.Request(names=['rate', 'slot_timeout']))
    for d in desc.descriptors:
        r = d.floating_point_range[0]
        assert 0.0 < r.from_value < r.to_value < 1e6 and math.isfinite(r.to_value), d
    ok = _call(node, ex, SetParameters, '/world_sim/set_parameters', SetParameters.Request(
        parameters=[_param('rate', T.PARAMETER_DOUBLE, double_value=40.0)]))
    assert ok.results[0].successful, ok
    time.sleep(0.5)
    assert proc.poll() is None, procs.log(proc)


def test_start_values_out_of_range_are_one_line_errors(procs):
    """The same ranges hold for values given at start (-p, a parameter file)."""
    for arg in ('rate:=.inf', 'slot_timeout:=1.0e+10', 'rate:=1.0e-300'):
        proc = procs.start('world_sim', '--params-file', TEST, '-p', arg)
        assert proc.wait(60) == 2, (arg, procs.log(proc))
        text = procs.log(proc)
        assert 'Traceback' not in text and arg.split(':=')[0] in text, text


def test_a_full_disk_under_the_controller_is_one_line_and_recording_resumes(procs, tmp_path,
                                                                           small_disk):
    """The controller's experience file on a tmpfs that fills: no traceback, a one-line error
    (throttled), the failures counted, the node up; once space comes back it records on, and
    every record read back is whole and a true slot of the model."""
    import json
    import os

    import numpy as np

    from uav_wet.params import load_params
    from uav_wet.records.experience import read_experience
    from uav_wet.sim.model import Model

    disk = small_disk('256k')
    stats = tmp_path / 'controller.json'
    free = os.statvfs(disk).f_bavail * os.statvfs(disk).f_frsize
    (disk / 'filler').write_bytes(b'\0' * (free - 48 * 1024))
    ctrl = procs.start('central_controller', '--params-file', TEST, '-p',
                       f'experience_path:={disk / "x.uwx"}', '-p', f'stats_path:={stats}',
                       '-p', 'log_every_s:=1.0')
    world = procs.start('world_sim', '--params-file', TEST, '-p', 'markers:=false',
                        '-p', 'wait_for_controller:=true', '-p', 'startup_timeout:=2.0')

    def stat(key: str) -> int:
        try:
            return int(json.loads(stats.read_text()).get(key, 0))
        except (OSError, ValueError):
            return 0
    deadline = time.monotonic() + 90
    while stat('write_failed') < 20 and time.monotonic() < deadline:
        time.sleep(0.2)
    assert stat('write_failed') >= 20, procs.log(ctrl)
    assert ctrl.poll() is None and world.poll() is None, procs.log(ctrl)
    before = stat('records')
    (disk / 'filler').unlink()
    while stat('records') < before + 50 and time.monotonic() < deadline + 30:
        time.sleep(0.2)
    assert stat('records') >= before + 50, procs.log(ctrl)
    procs.stop(world)
    assert procs.stop(ctrl) == 0
    log = procs.log(ctrl)
    assert 'Traceback' not in log and 'a record not written' in log
    assert log.count('a record not written') < stat('write_failed')  # throttled
    _, recs = read_experience(disk / 'x.uwx')
    n = len(recs['slot'])
    assert n == stat('records') and n >= before + 50
    why = Model(load_params(TEST)).check_transitions(
        recs['obs'], recs['action'], recs['next_obs'], recs['reward'], recs['device_xy'],
        recs['slot'])
    assert why == [None] * n
    keys = set(zip(recs['run'].tolist(), recs['episode'].tolist(), recs['slot'].tolist()))
    assert len(keys) == n and np.all(recs['slot'] >= 0)


@pytest.mark.ros_cli
@pytest.mark.skipif(shutil.which('ros2') is None, reason='no ros2 CLI on PATH (make ros2cli)')
def test_ros2_service_call_with_a_malformed_request(procs, domain):
    """The request as a user sends it with the ros2 CLI: refused, and the world runs on."""
    import rclpy
    if not hasattr(rclpy, 'InitContextManager'):
        pytest.skip("the shipped ros2cli's `service call` needs rclpy.init() as a context "
                    "manager (rclpy 8+), which this rclpy (Jazzy's 7) lacks; the same requests "
                    "go through rclpy in the tests beside this one")
    proc = procs.start('world_sim', '--params-file', TEST)
    env = {**os.environ, 'ROS_DOMAIN_ID': str(domain)}
    for request in ('{parameters: [{name: rate, value: {type: 99}}]}',
                    "{parameters: [{name: '', value: {type: 3, double_value: 1.0}}]}"):
        out = subprocess.run(['ros2', 'service', 'call', '/world_sim/set_parameters',
                              'rcl_interfaces/srv/SetParameters', request], env=env,
                             capture_output=True, text=True, timeout=60)
        assert out.returncode == 0 and 'successful=False' in out.stdout, out.stdout + out.stderr
    time.sleep(0.5)
    assert proc.poll() is None, procs.log(proc)


def test_up_records_no_experience_unless_asked(domain, tmp_path):
    """`uav-wet up` without --experience starts no controller and writes nothing where it runs;
    with --experience PATH the controller records there."""
    import signal
    import sys

    from support import wait_for

    run = tmp_path / 'cwd'
    run.mkdir()
    cmd = [sys.executable, '-m', 'uav_wet.cli', 'up', '--params', TEST, '--policy', 'hover',
           '--mode', 'realtime', '--world-param', 'rate:=50.0', '--log-dir',
           str(tmp_path / 'logs'), '--stats-dir', str(tmp_path / 'stats')]
    proc = subprocess.Popen(cmd, cwd=run, env=dict(os.environ), start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        wait_for(lambda: (tmp_path / 'logs' / 'world.log').exists() and 'episode 1' in
                 (tmp_path / 'logs' / 'world.log').read_text(), 90, 'two episodes')
        assert proc.poll() is None
        assert not (tmp_path / 'logs' / 'controller.log').exists()  # no controller started
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(60)
    assert list(run.iterdir()) == [], sorted(run.iterdir())
    assert sorted(p.name for p in (tmp_path / 'logs').iterdir()) == \
        ['manager.log', 'uav0.log', 'uav1.log', 'world.log']


@pytest.mark.slow
def test_a_controller_away_longer_than_the_worlds_history_logs_the_gap(domain, tmp_path):
    """Under up --train, the controller stopped (SIGSTOP) while the world runs past its history
    (a short one: outage_slots 64): once back it logs the slots that never arrived, with their
    count and range, counts them (lost), and training goes on (the manager told to only report
    the controller's silence)."""
    import json
    import re
    import signal

    from support import read_json, wait_for

    from uav_wet_ros.system.supervisor import ros_env, System
    from uav_wet_ros.system.up import commands, Config

    out, stats = tmp_path / 'run', tmp_path / 'stats'
    small = ['width:=16', 'depth:=2', 'global_hidden:=16', 'att_dim:=8', 'learning_starts:=200',
             'batch_size:=32', 'n_envs:=2', 'eval_every:=0', 'speed_map:=cartesian',
             'train_xi2:=1e-6', 'episodes:=100000']
    cmds = commands(Config(params_file=TEST, policy='', train=True, sims=1, out=str(out),
                           stats_dir=str(stats), train_params=small,
                           extra_world=['outage_slots:=64'],
                           manager_params=['on_failure.controller:=continue']))
    system = System(cmds, ros_env(domain), tmp_path / 'logs')
    ctrl_stats, world_stats = stats / 'controller.json', stats / 'world0.json'
    try:
        wait_for(lambda: read_json(ctrl_stats).get('records', 0) > 300, 120, 'recording')
        ctrl = system.procs['controller']
        before = read_json(world_stats).get('episodes_done', 0)
        os.killpg(ctrl.pid, signal.SIGSTOP)
        wait_for(lambda: read_json(world_stats).get('episodes_done', 0) >= before + 3, 120,
                 'the world running on for 3 episodes (300 slots, past its 64)')
        produced = (read_json(world_stats).get('episodes_done', 0) - before + 1) * 100
        os.killpg(ctrl.pid, signal.SIGCONT)
        wait_for(lambda: sum(read_json(ctrl_stats).get('lost', {}).values()) > 0, 60,
                 'the gap counted')
        updates = read_json(ctrl_stats).get('updates', 0)
        wait_for(lambda: read_json(ctrl_stats).get('updates', 0) > updates + 20, 60,
                 'training going on')
        assert ctrl.poll() is None
    finally:
        system.stop()
    log = (tmp_path / 'logs' / 'controller.log').read_text()
    lost = sum(json.loads(ctrl_stats.read_text())['lost'].values())
    found = [int(m) for m in re.findall(r'(\d+) slots of run \d+ never arrived \(episode', log)]
    # what the controller could not get: more than the world kept, at most what it produced
    assert found and sum(found) == lost and 0 < lost <= produced, (found, lost, produced)


def test_the_flooder_of_bench_flood_floods_and_reports(probe, domain):
    """`uav-wet bench flood`'s flooder (python -m uav_wet_ros.bench.flood TOPIC QOS BYTES)
    matches a latched reader, publishes forged tagged arrays as fast as it can until SIGINT, and
    prints what it sent; the reader gets thousands of them."""
    import json
    import signal
    import sys

    from std_msgs.msg import Float64MultiArray

    from uav_wet_ros.wire import topics as itf
    from uav_wet_ros.wire.arrays import untag

    node, ex = probe
    got = []
    node.create_subscription(Float64MultiArray, '/uav0/observation', got.append,
                             itf.qos_latched(itf.READER_DEPTH))
    env = {**os.environ, 'ROS_DOMAIN_ID': str(domain),
           'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    proc = subprocess.Popen([sys.executable, '-m', 'uav_wet_ros.bench.flood', '/uav0/observation',
                             'latched', '0'], env=env, stdout=subprocess.PIPE, text=True)
    try:
        spin_until(ex, lambda: len(got) >= 2000, 60, 'the flood')
    finally:
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
    sent = json.loads(out.strip().splitlines()[-1])
    assert proc.returncode == 0 and sent['sent'] >= len(got) and sent['seconds'] > 0, out
    assert untag(got[0], 3)[0] == (1, 0, 0)


@pytest.mark.slow
def test_a_flooder_is_ignored_and_the_uav_it_targets_still_acts(procs, domain, tmp_path):
    """A realtime world at 20 slots/s; one local process floods UAV 0's observation topic with
    forged samples as fast as it can from slot ~20 on. UAV 0's agent ignores the flooder's
    process inside DDS once it has refused FLOOD_COUNT of its samples within FLOOD_WINDOW_S
    (one log line) and misses at most 5 % of the 420 slots more than UAV 1 does (a 20 s flood
    at 20 Hz; support.assert_the_flood_spares_its_target)."""
    import json
    import signal
    import sys

    from support import wait_for

    stats = tmp_path / 'world.json'
    slots = ('-p', 'scenario.n_slots:=420')  # 21 s: the flood lasts for 20 of them
    world = procs.start('world_sim', '--params-file', TEST, '-p', 'mode:=realtime', *slots,
                        '-p', 'rate:=20.0', '-p', 'exit_after_episode:=true',
                        '-p', 'markers:=false', '-p', f'stats_path:={stats}')
    agents = [procs.start('uav_agent', '-r', f'__ns:=/uav{k}', '--params-file', TEST, *slots,
                          '-p', 'policy:=greedy') for k in (0, 1)]
    wait_for(lambda: 'first command' in procs.log(agents[0]), 60, "UAV 0's first command")
    flooder = subprocess.Popen([sys.executable, '-m', 'uav_wet_ros.bench.flood',
                                '/uav0/observation', 'latched', '0'], env=procs.env,
                               stdout=subprocess.PIPE, text=True)
    try:
        assert world.wait(60) == 0, procs.log(world)
    finally:
        flooder.send_signal(signal.SIGINT)
        out, _ = flooder.communicate(timeout=30)
    sent = json.loads(out.strip().splitlines()[-1])
    log = procs.log(agents[0])
    missing = json.loads(stats.read_text())['faults']['missing']
    assert sent['sent'] > 20000, sent  # a flood: thousands per second for seconds
    assert log.count('ignored from now on') == 1, log
    assert_the_flood_spares_its_target(missing, 420, log)


@pytest.mark.slow
def test_a_command_flood_keeps_the_slot_rate_and_every_uavs_commands(procs, domain, tmp_path):
    """A realtime world at 20 slots/s in 100-slot episodes: two episodes timed clean, then one
    local process floods UAV 0's command topic with forged commands as fast as it can and four
    more episodes are timed. The world ignores the flooder's process once it has refused
    FLOOD_COUNT of its samples within FLOOD_WINDOW_S: the slot rate under the flood stays
    >= 80 % of the clean rate, and beyond what each missed in the clean episodes UAV 0 misses
    at most 5 % of its commands more than UAV 1 (support.assert_the_flood_spares_its_target)."""
    import json
    import signal
    import sys

    from support import wait_for

    stats = tmp_path / 'world.json'

    def episode_end(after: int) -> tuple[dict, float]:
        end = time.monotonic() + 60
        while time.monotonic() < end:
            try:
                s = json.loads(stats.read_text())
            except (OSError, ValueError):
                s = {}
            if s.get('episodes_done', 0) > after:
                return s, time.monotonic()
            assert world.poll() is None, procs.log(world)
            time.sleep(0.02)
        raise AssertionError(f'no episode after {after} ended: {procs.log(world)}')

    slots = ('-p', 'scenario.n_slots:=100')
    world = procs.start('world_sim', '--params-file', TEST, '-p', 'mode:=realtime', *slots,
                        '-p', 'rate:=20.0', '-p', 'markers:=false', '-p', f'stats_path:={stats}')
    for k in (0, 1):
        procs.start('uav_agent', '-r', f'__ns:=/uav{k}', '--params-file', TEST, *slots,
                    '-p', 'policy:=greedy')
    s0, t0 = episode_end(0)  # the start-up episode is not timed
    s1, t1 = episode_end(s0['episodes_done'] + 1)
    flooder = subprocess.Popen([sys.executable, '-m', 'uav_wet_ros.bench.flood',
                                '/uav0/command', 'latched', '0'], env=procs.env,
                               stdout=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: 'ignored from now on' in procs.log(world), 30, 'the flooder ignored')
        s2, t2 = episode_end(s1['episodes_done'] + 3)
    finally:
        flooder.send_signal(signal.SIGINT)
        out, _ = flooder.communicate(timeout=30)
    sent = json.loads(out.strip().splitlines()[-1])
    clean = 100 * (s1['episodes_done'] - s0['episodes_done']) / (t1 - t0)
    flooded = 100 * (s2['episodes_done'] - s1['episodes_done']) / (t2 - t1)
    missing = [b - a for a, b in zip(s1['faults']['missing'], s2['faults']['missing'])]
    served = 100 * (s2['episodes_done'] - s1['episodes_done'])
    # what a loaded machine misses without any flood (late commands) is not the flood's
    before = [b - a for a, b in zip(s0['faults']['missing'], s1['faults']['missing'])]
    base = 100 * (s1['episodes_done'] - s0['episodes_done'])
    missing = [m - b * served / base for m, b in zip(missing, before)]
    assert sent['sent'] > 20000, sent  # a flood: thousands per second for seconds
    assert procs.log(world).count('ignored from now on') == 1, procs.log(world)
    assert flooded >= 0.8 * clean, (clean, flooded, procs.log(world))
    assert_the_flood_spares_its_target(missing, served, procs.log(world))



def test_forged_50_mb_arrays_leave_no_memory_behind(procs, domain):
    """Forged 50 MB commands, two a second for 4 s, to a running world: each is refused by size,
    and the world's resident memory ends within 10 % of what it was (the shipped Fast DDS
    profiles free a reader's buffer once the sample is taken)."""
    import signal
    import sys

    from support import wait_for

    from uav_wet_ros.bench.flood import BIG_BYTES
    from uav_wet_ros.bench.record import rss_mb

    world = procs.start('world_sim', '--params-file', TEST, '-p', 'markers:=false')
    wait_for(lambda: 'lockstep world' in procs.log(world), 60, 'the world')
    time.sleep(2.0)
    before = rss_mb(world.pid)
    flooder = subprocess.Popen([sys.executable, '-m', 'uav_wet_ros.bench.flood', '/uav0/command',
                                'latched', str(BIG_BYTES)], env=procs.env,
                               stdout=subprocess.PIPE, text=True)
    time.sleep(6.0)
    flooder.send_signal(signal.SIGINT)
    out, _ = flooder.communicate(timeout=30)
    time.sleep(2.0)
    after = rss_mb(world.pid)
    import json
    assert world.poll() is None, procs.log(world)
    assert json.loads(out.strip().splitlines()[-1])['sent'] >= 4, out
    assert 'a command message of 52' in procs.log(world), procs.log(world)  # 52.4 MB: refused
    assert after <= 1.10 * before, (before, after, procs.log(world))
