"""The ROS 2 user's view: the upstream ``ros2`` command line and ``ros2 launch`` against the real
nodes (marker ``ros_cli``).

These need ``ros2`` on PATH: a normal ROS 2 install has it; here ``.ci/run`` builds the upstream
CLI and launch system from ``../shared/tools/ros2cli`` (``make ros2cli``) and sources its
``env.sh``. Without it they skip and say why. Every test has its own ROS_DOMAIN_ID and
localhost-only discovery; every process is started in its own session and stopped with its group.
"""
from __future__ import annotations

import itertools
import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
import time

import numpy as np
import pytest
from support import numbers, Shell

from uav_wet.act.evaluate import episode_record, evaluate, resolve_policy
from uav_wet.params import load_params

pytestmark = [pytest.mark.ros, pytest.mark.ros_cli, pytest.mark.skipif(
    shutil.which('ros2') is None,
    reason='the ros2 command line is not on PATH (a ROS 2 install has it; here: make ros2cli, '
           'then . .ros2cli/env.sh)')]

REPO = Path(__file__).resolve().parents[1]
TEST = str(REPO / 'params' / 'paper_test.yaml')
SHIPPED = REPO / 'policies' / 'paper_test'


def world(sh: Shell, *params: str, name: str = 'world') -> subprocess.Popen:
    return sh.start('ros2', 'run', 'uav_wet_ros', 'world_sim', '--ros-args', '--params-file',
                    TEST, *itertools.chain.from_iterable(('-p', p) for p in params), name=name)


def agent(sh: Shell, k: int, *params: str) -> subprocess.Popen:
    return sh.start('ros2', 'run', 'uav_wet_ros', 'uav_agent', '--ros-args', '-r',
                    f'__ns:=/uav{k}', '--params-file', TEST,
                    *itertools.chain.from_iterable(('-p', p) for p in params), name=f'uav{k}')


def echo_once(sh: Shell, topic: str, *extra: str, timeout: float = 30.0) -> str:
    """``ros2 topic echo --once`` with the type given: it waits for the publisher (without a
    type it fails at once when the topic is not discovered yet)."""
    typ = 'std_msgs/msg/Float64MultiArray'
    r = sh.run('ros2', 'topic', 'echo', '--once', topic, typ, *extra, timeout=timeout)
    assert r.returncode == 0, r.stderr
    return r.stdout


def echo_latched(sh: Shell, topic: str, *extra: str) -> str:
    """The last sample of a latched topic: the CLI's reader must be transient-local too (with the
    type given it does not adapt to the publisher's QoS)."""
    return echo_once(sh, topic, '--qos-durability', 'transient_local', '--qos-reliability',
                     'reliable', *extra)



# -- launch ---------------------------------------------------------------------------------------
def test_launch_system_episode_equals_evaluate(sh, tmp_path):
    """``ros2 launch uav_wet_bringup system.launch.py ... exit_after_episode:=true``: every node
    ends cleanly and the recorded episode equals ``uav-wet evaluate`` of that seed bit for bit."""
    policy = str(SHIPPED) if SHIPPED.exists() else 'greedy'
    seed = 5
    rec = tmp_path / 'ep.npz'
    proc = sh.start('ros2', 'launch', 'uav_wet_bringup', 'system.launch.py',
                    f'params_file:={TEST}', f'policy:={policy}', 'n_uavs:=2', f'seed:={seed}',
                    f'record_path:={rec}', 'exit_after_episode:=true',
                    f'experience_path:={tmp_path / "x.uwx"}', name='launch')
    assert proc.wait(120) == 0, sh.log(proc)
    log = sh.log(proc)
    assert 'Traceback' not in log and 'process has died' not in log, log
    params = load_params(TEST)
    ref = episode_record(evaluate(params, resolve_policy(policy, params, seed), 1, seed,
                                  record=True)['record'], 0)
    with np.load(rec) as f:
        for key in ('uav_xy', 'uav_battery', 'device_battery', 'hoe', 'wet', 'reward'):
            np.testing.assert_array_equal(f[key], ref[key], err_msg=key)


def test_launch_train_ctrl_c_leaves_final_checkpoint(sh, tmp_path):
    """Ctrl-C in the terminal of ``ros2 launch ... train.launch.py`` (SIGINT to the process group:
    every node gets it twice, from the terminal and from launch): exit 0 within 10 s, no
    traceback, a checkpoint written after the signal, and ``policy/``."""
    out = tmp_path / 'run'
    proc = sh.start('ros2', 'launch', 'uav_wet_bringup', 'train.launch.py',
                    f'params_file:={TEST}', f'out:={out}', name='launch')
    sh.wait_log(proc, r'episode 1 of run \d+ recorded', 90)
    signalled = time.time()
    started = time.monotonic()
    assert sh.ctrl_c(proc, 30) == 0, sh.log(proc)
    assert time.monotonic() - started < 10.0
    log = sh.log(proc)
    assert 'Traceback' not in log and 'process has died' not in log, log
    assert (out / 'checkpoint.pt').stat().st_mtime > signalled
    assert {p.name for p in (out / 'policy').iterdir()} >= {'policy.json', 'actor.safetensors'}


def test_launch_with_a_damaged_policy_fails_at_once(sh, tmp_path):
    """``ros2 launch ... policy:=<damaged>``: the policy's one-line error and a non-zero exit
    within seconds (the launch file checks it before it starts any node)."""
    import shutil
    policy = tmp_path / 'policy'
    shutil.copytree(SHIPPED, policy)
    weights = policy / 'actor.safetensors'
    data = bytearray(weights.read_bytes())
    data[len(data) // 2] ^= 0xFF
    weights.write_bytes(bytes(data))
    started = time.monotonic()
    r = sh.run('ros2', 'launch', 'uav_wet_bringup', 'system.launch.py', f'params_file:={TEST}',
               f'policy:={policy}', 'exit_after_episode:=true', timeout=60)
    assert r.returncode != 0, r.stdout + r.stderr
    assert time.monotonic() - started < 60.0
    assert 'do not match their tensors_sha256' in r.stdout + r.stderr, r.stdout + r.stderr


def test_launch_respawns_an_agent_fails_on_the_world_and_leaves_none_when_killed(sh):
    """A launched system's agent killed (SIGKILL): launch respawns it and the system manager
    brings its new process up (it commands again). The world killed: ``ros2 launch`` names it,
    stops the others and exits non-zero within seconds. Then ``ros2 launch`` itself killed
    (SIGKILL: none of its clean-up runs) or hung up (SIGHUP, a closed terminal): every node
    sees its parent gone or its stop signal and stops, none alive 15 s later."""
    from support import alive, children

    def launch() -> tuple[subprocess.Popen, dict[str, int]]:
        proc = sh.start('ros2', 'launch', 'uav_wet_bringup', 'system.launch.py',
                        f'params_file:={TEST}', 'policy:=greedy', 'mode:=realtime',
                        name='launch')
        sh.wait_log(proc, r'uav1.uav_agent\]: first command', 90)
        # A restart is "up again" once the system is up; an agent that dies before, during the
        # bring-up, is brought up with the others (no "up again" line)
        sh.wait_log(proc, r'system_manager\]: system up', 60)
        found = {}
        for p in children(proc.pid):
            cmd = Path(f'/proc/{p}/cmdline').read_text()
            key = ('uav1' if '__ns:=/uav1' in cmd else 'uav0' if '__ns:=/uav0' in cmd
                   else Path(cmd.split('\0')[1]).name)
            found[key] = p
        return proc, found

    proc, nodes = launch()
    assert sorted(nodes) == ['system_manager', 'uav0', 'uav1', 'world_sim'], nodes
    os.kill(nodes['uav1'], signal.SIGKILL)
    sh.wait_log(proc, r'uav1 exited with status -9; it starts again', 30)
    sh.wait_log(proc, r'uav1.uav_agent\]: first command(.|\n)*uav1.uav_agent\]: first command', 60)
    sh.wait_log(proc, r'/uav1/uav_agent: up again', 30)
    os.kill(nodes['world_sim'], signal.SIGKILL)
    assert proc.wait(30) != 0, sh.log(proc)
    assert 'world exited with status -9' in sh.log(proc), sh.log(proc)
    for sig in (signal.SIGKILL, signal.SIGHUP):  # SIGHUP: the terminal closed
        proc, nodes = launch()
        os.kill(proc.pid, sig)
        end = time.monotonic() + 15.0
        while time.monotonic() < end and any(alive(p) for p in nodes.values()):
            time.sleep(0.2)
        left = [p for p in nodes.values() if alive(p)]
        for p in left:
            os.kill(p, signal.SIGKILL)
        assert not left, (sig, sh.log(proc))


def test_ros2_lifecycle_pauses_and_resumes_the_world(sh):
    """``ros2 lifecycle nodes`` lists the world, an agent and the controller (started with
    ``ros2 run``: autostart); ``ros2 lifecycle get`` says active; ``ros2 lifecycle set
    /world_sim deactivate`` holds the slot (/clock stops), ``activate`` resumes it; the node's
    beat on ``/diagnostics`` says its state."""
    world(sh, 'mode:=realtime', 'rate:=20.0', 'startup_uavs:=1')
    agent(sh, 0, 'policy:=hover')
    sh.start('ros2', 'run', 'uav_wet_ros', 'central_controller', '--ros-args', '--params-file',
             TEST, '-p', f'experience_path:={sh.tmp / "x.uwx"}', name='controller')

    def lifecycle(*args: str) -> str:
        # The first ros2 call starts the CLI's daemon, and a call right after can find it with
        # its graph not yet complete ("Node not found" for a node just listed): asked again.
        end = time.monotonic() + 30
        while True:
            r = sh.run('ros2', 'lifecycle', *args, timeout=30)
            if r.returncode == 0 or 'Node not found' not in r.stderr \
                    or time.monotonic() > end:
                break
            time.sleep(0.5)
        assert r.returncode == 0, r.stdout + r.stderr
        return r.stdout

    end = time.monotonic() + 30
    while time.monotonic() < end:
        nodes = set(lifecycle('nodes').split())
        if {'/world_sim', '/uav0/uav_agent', '/central_controller'} <= nodes:
            break
        time.sleep(0.5)
    assert {'/world_sim', '/uav0/uav_agent', '/central_controller'} <= nodes, nodes
    assert lifecycle('get', '/world_sim').startswith('active'), lifecycle('get', '/world_sim')

    def clock_messages(seconds: float) -> int:
        r = sh.run('timeout', '-s', 'INT', str(seconds), 'ros2', 'topic', 'echo', '/clock',
                   'rosgraph_msgs/msg/Clock', '--field', 'clock.sec', timeout=seconds + 30)
        return len(re.findall(r'^\d+$', r.stdout, re.M))

    assert clock_messages(5.0) > 10
    assert 'Transitioning successful' in lifecycle('set', '/world_sim', 'deactivate')
    assert lifecycle('get', '/world_sim').startswith('inactive')
    assert clock_messages(5.0) == 0
    assert 'Transitioning successful' in lifecycle('set', '/world_sim', 'activate')
    assert clock_messages(5.0) > 10
    beat = sh.run('ros2', 'topic', 'echo', '--once', '/diagnostics',
                  'diagnostic_msgs/msg/DiagnosticArray', timeout=30)
    assert beat.returncode == 0 and 'key: state' in beat.stdout, beat.stdout + beat.stderr


# -- topics ---------------------------------------------------------------------------------------
def test_topic_echo_hoe_and_clock_never_decreases(sh):
    """``ros2 topic echo --once /iot/hoe`` gives I numbers; ``/clock`` read with the CLI over two
    episodes (realtime, no agents: the safe action) never goes back."""
    world(sh, 'mode:=realtime', 'rate:=40.0', 'scenario.n_slots:=3', 'startup_timeout:=0.2')
    hoe = echo_once(sh, '/iot/hoe', '--field', 'data')
    assert len(numbers(hoe)) == load_params(TEST).scenario.n_devices, hoe
    clock = sh.start('ros2', 'topic', 'echo', '/clock', 'rosgraph_msgs/msg/Clock', '--field',
                     'clock.sec', name='clock')
    time.sleep(4.0)  # 40 slots/s, episodes of 3 slots: many episodes
    os.killpg(clock.pid, signal.SIGINT)
    clock.wait(10)
    secs = [int(v) for v in re.findall(r'^(\d+)$', sh.log(clock), re.M)]
    assert len(secs) > 20, sh.log(clock)
    assert all(b >= a for a, b in zip(secs, secs[1:])), secs
    assert secs[-1] > 4 * 7  # past several episodes of 4 states x 7 s


def test_topic_pub_command_is_applied(sh, tmp_path):
    """A command sent by hand with ``ros2 topic pub`` (default QoS) steers UAV 0 in slot 0, and
    neither side warns of incompatible QoS (the world's command reader is volatile)."""
    rec = tmp_path / 'ep.npz'
    w = world(sh, 'scenario.n_slots:=2', 'exit_after_episode:=true', f'record_path:={rec}')
    agent(sh, 1, 'policy:=hover', 'scenario.n_slots:=2')
    tag = numbers(echo_latched(sh, '/uav0/observation', '--field', 'data'))[:3]
    assert tag[1:] == [0.0, 0.0], tag  # episode 0, slot 0: the world waits for UAV 0
    run = int(tag[0])
    r = sh.run('ros2', 'topic', 'pub', '--once', '/uav0/command', 'std_msgs/msg/Float64MultiArray',
               f'{{layout: {{data_offset: 3}}, data: [{run}, 0, 0, 7.5, 0.5, 1.0]}}')
    assert r.returncode == 0, r.stderr
    assert 'incompatible' not in (r.stdout + r.stderr).lower(), r
    assert w.wait(60) == 0, sh.log(w)
    assert 'incompatible' not in sh.log(w).lower(), sh.log(w)
    with np.load(rec.with_suffix('.inputs.npz')) as f:
        np.testing.assert_array_equal(f['action'][0, 0], [7.5, 0.5, 1.0])
        assert f['missing'][0, 0] == 0


WILDCARD_PUB = '{layout: {data_offset: 3}, data: [-1, -1, -1, 7.5, 0.5, 1.0]}'


def test_topic_pub_wildcard_steers_a_uav_of_a_running_realtime_world(sh, tmp_path):
    """``ros2 topic pub --rate`` of a command tagged [-1, -1, -1] (the slot open when it
    arrives) flies UAV 1, which has no agent, in a running realtime world; the same sent to
    UAV 0, which has its agent, is refused as foreign; no incompatible QoS on either side."""
    import json
    rec, stats = tmp_path / 'ep.npz', tmp_path / 'world.json'
    w = world(sh, 'mode:=realtime', 'rate:=10.0', 'scenario.n_slots:=40',
              'startup_timeout:=60.0', 'exit_after_episode:=true', f'record_path:={rec}',
              f'stats_path:={stats}')
    a = agent(sh, 0, 'policy:=hover', 'scenario.n_slots:=40')
    sh.wait_log(a, r'first command \(slot 0\)', 60)  # the world has heard UAV 0's agent
    pubs = [sh.start('ros2', 'topic', 'pub', '--rate', '20', f'/uav{k}/command',
                     'std_msgs/msg/Float64MultiArray', WILDCARD_PUB, name=f'pub{k}')
            for k in (1, 0)]
    assert w.wait(90) == 0, sh.log(w)
    for p in pubs:
        Shell.ctrl_c(p)
        assert 'publishing #' in sh.log(p) and 'incompatible' not in sh.log(p).lower(), \
            sh.log(p)
    assert 'incompatible' not in sh.log(w).lower(), sh.log(w)
    with np.load(rec.with_suffix('.inputs.npz')) as f:
        action, missing = f['action'], f['missing']
    steered = missing[:, 1] == 0
    # the first slot waited for UAV 1's first command; from then on about every slot has one
    assert steered[0] and steered.mean() > 0.8, missing[:, 1]
    np.testing.assert_array_equal(action[steered, 1], np.tile([7.5, 0.5, 1.0], (steered.sum(), 1)))
    # UAV 0 flies its agent's hover, never the foreign wildcard; a slot whose command came late on
    # a loaded machine (realtime does not wait) gets the safe action and is counted missing
    own = missing[:, 0] == 0
    assert own.mean() > 0.8, missing[:, 0]
    np.testing.assert_array_equal(action[own, 0], np.tile([0.0, 0.0, 1.0], (own.sum(), 1)))
    np.testing.assert_array_equal(action[~own, 0], np.tile([0.0, 0.0, -1.0], ((~own).sum(), 1)))
    faults = json.loads(stats.read_text())['faults']
    assert faults['foreign'][0] > 0 and faults['duplicate'] == [0, 0], faults


# -- parameters -----------------------------------------------------------------------------------
def test_param_set_read_only_refused_live_applied(sh):
    """``ros2 param set``: a read-only parameter is refused and keeps its value; an invalid value
    of a live one is refused with the reason; a valid one takes effect (the slot rate)."""
    w = world(sh, 'mode:=realtime', 'rate:=5.0')
    sh.wait_log(w, r'realtime world', 30)
    end = time.monotonic() + 30
    while '/world_sim' not in sh.run('ros2', 'node', 'list').stdout.split():
        assert time.monotonic() < end, 'ros2 node list never showed /world_sim'
        time.sleep(0.5)

    def param(verb: str, *args: str) -> subprocess.CompletedProcess:
        # --timeout: wait for the node up to 10 s (the CLI's default is 1 s of discovery)
        return sh.run('ros2', 'param', verb, '--timeout', '10', *args, timeout=60)

    r = param('set', '/world_sim', 'seed', '5')
    assert 'read-only' in (r.stdout + r.stderr).lower(), r
    assert param('get', '/world_sim', 'seed').stdout.strip().endswith('0')
    r = param('set', '/world_sim', 'scenario.n_uavs', '3')
    assert 'read-only' in (r.stdout + r.stderr).lower(), r
    r = param('set', '/world_sim', 'mode', 'bogus')
    assert 'read-only' in (r.stdout + r.stderr).lower(), r
    r = param('set', '/world_sim', 'rate', '-1.0')
    assert 'out of range Min: 0.01, Max: 1000.0' in r.stdout + r.stderr, r
    r = param('set', '/world_sim', 'rate', '.inf')
    assert 'out of range' in r.stdout + r.stderr, r
    r = param('set', '/world_sim', 'slot_timeout', '2.0')
    assert 'lockstep' in r.stdout + r.stderr, r  # realtime world: refused, says why
    d = param('describe', '/world_sim', 'rate', 'seed').stdout  # two in one call
    rate_d, seed_d = d.split('Parameter name: seed')
    assert 'realtime: slots per second' in rate_d and 'in [0.01, 1000]' in rate_d, d
    assert 'Read only: true' in seed_d and 'Min value: 0' in seed_d, d

    def slots_per_s() -> float:
        clock = sh.start('ros2', 'topic', 'echo', '/clock', 'rosgraph_msgs/msg/Clock',
                         '--field', 'clock.sec', name='c')
        def count() -> int:
            return len(re.findall(r'^\d+$', sh.log(clock), re.M))
        end = time.monotonic() + 20
        while count() < 2 and time.monotonic() < end:  # the CLI is up and matched
            time.sleep(0.1)
        n0 = count()
        time.sleep(2.0)
        n1 = count()
        os.killpg(clock.pid, signal.SIGINT)
        clock.wait(10)
        return (n1 - n0) / 2.0

    slow = slots_per_s()
    r = param('set', '/world_sim', 'rate', '40.0')
    assert 'successful' in r.stdout.lower(), r
    assert float(numbers(param('get', '/world_sim', 'rate').stdout)[-1]) == 40.0
    fast = slots_per_s()
    assert slow < 8 and fast > 20, (slow, fast)


def _launch_and_up(launch: str, arguments: dict[str, str], up: dict) -> dict:
    """The processes of launch file ``launch`` and of ``uav-wet up`` (tests/launch_graph.py, run
    by the interpreter of the ``ros2`` command, which has the launch tools)."""
    import json
    python = Path(shutil.which('ros2')).read_text().splitlines()[0].removeprefix('#!').strip()
    job = {'launch': str(REPO / 'ros2_ws' / 'src' / 'uav_wet_bringup' / 'launch' / launch),
           'arguments': arguments, 'up': up}
    out = subprocess.run([python, str(REPO / 'tests' / 'launch_graph.py')], input=json.dumps(job),
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout)


def _by_node(procs: list[dict]) -> dict[str, dict]:
    return {f'{p["namespace"]}/{p["name"]}': p for p in procs}


def test_launch_files_and_up_start_the_same_graph(tmp_path):
    """Both launch files, evaluated as ros2 launch does, start the processes that uav-wet up
    starts from the same arguments: executables, names, namespaces, effective parameters."""
    rec, exp, stats = str(tmp_path / 'ep.npz'), str(tmp_path / 'x.uwx'), str(tmp_path / 's')
    got = _launch_and_up(
        'system.launch.py',
        {'params_file': TEST, 'policy': 'hover', 'seed': '3', 'record_path': rec,
         'exit_after_episode': 'true', 'episodes': '2', 'experience_path': exp,
         'stats_dir': stats},
        {'params_file': TEST, 'policy': 'hover', 'seed': 3, 'record': rec,
         'exit_after_episode': True, 'episodes': 2, 'experience': exp, 'stats_dir': stats})
    launch, up = _by_node(got['launch']), _by_node(got['up'])
    assert sorted(launch) == ['/central_controller', '/system_manager', '/uav0/uav_agent',
                              '/uav1/uav_agent', '/world_sim']
    assert launch == up
    world = launch['/world_sim']['parameters']
    assert (world['seed'], world['episodes'], world['exit_after_episode'],
            world['wait_for_controller'], world['scenario.n_uavs']) == (3, 2, True, True, 2)
    assert launch['/uav1/uav_agent']['parameters']['stats_path'] == str(Path(stats) / 'uav1.json')

    # fewer agents, no controller
    got = _launch_and_up('system.launch.py', {'params_file': TEST, 'policy': 'greedy',
                                              'n_uavs': '1', 'experience_path': ''},
                         {'params_file': TEST, 'policy': 'greedy', 'n_uavs': 1,
                          'experience': ''})
    assert _by_node(got['launch']) == _by_node(got['up'])
    assert sorted(_by_node(got['launch'])) == ['/system_manager', '/uav0/uav_agent',
                                               '/world_sim']

    # the observers: record:=DIR and view:=true as --bag DIR --view
    bag = str(tmp_path / 'bag')
    got = _launch_and_up('system.launch.py', {'params_file': TEST, 'policy': 'greedy',
                                              'experience_path': '', 'record': bag,
                                              'view': 'true', 'view_port': '9001'},
                         {'params_file': TEST, 'policy': 'greedy', 'experience': '',
                          'bag': bag, 'view': True, 'view_port': 9001})
    launch = _by_node(got['launch'])
    assert launch == _by_node(got['up'])
    assert launch['/recorder']['parameters']['bag_path'] == bag
    assert launch['/world_sim']['parameters']['wait_for_recorder'] is True
    assert (launch['/viz']['parameters']['port'], launch['/viz']['parameters']['page_port']) \
        == (9001, 8766)

    # training: 2 simulators; the run's seed as a train_params_file for the launch file
    train_file = tmp_path / 'train.yaml'
    train_file.write_text('/**:\n  ros__parameters:\n    train.seed: 3\n')
    out = str(tmp_path / 'run')
    got = _launch_and_up('train.launch.py',
                         {'params_file': TEST, 'sims': '2', 'seed': '3', 'out': out,
                          'train_params_file': str(train_file), 'view': 'true'},
                         {'params_file': TEST, 'policy': '', 'train': True, 'sims': 2,
                          'seed': 3, 'out': out, 'view': True})
    launch, up = _by_node(got['launch']), _by_node(got['up'])
    assert sorted(launch) == ['/central_controller', '/sim0/uav0/uav_agent',
                              '/sim0/uav1/uav_agent', '/sim0/viz', '/sim0/world_sim',
                              '/sim1/uav0/uav_agent', '/sim1/uav1/uav_agent', '/sim1/world_sim',
                              '/system_manager']
    assert launch == up
    assert launch['/sim1/world_sim']['parameters']['seed'] == 20_000_003
    assert launch['/sim1/uav0/uav_agent']['parameters']['seed'] == 3001
    assert launch['/central_controller']['parameters']['sims'] == ['/sim0', '/sim1']


# -- launch arguments -----------------------------------------------------------------------------
def show_args(sh: Shell, launch: str) -> dict[str, tuple[str, str | None]]:
    """``ros2 launch uav_wet_bringup LAUNCH --show-args`` as {name: (description, default)}."""
    r = sh.run('ros2', 'launch', 'uav_wet_bringup', launch, '--show-args')
    assert r.returncode == 0, r.stderr
    found = {}
    for block in re.split(r"\n(?=    '\w+':\n)", r.stdout):
        m = re.match(r"\s*'(\w+)':\n((?:        .*\n?)+)", block)
        if m:
            lines = [x.strip() for x in m.group(2).splitlines()]
            default = re.fullmatch(r"\(default: '(.*)'\)", lines[-1])
            text = ' '.join(lines[:-1] if default else lines)
            found[m.group(1)] = (text, default.group(1) if default else None)
    return found


def test_launch_show_args_describes_every_argument(sh):
    """``--show-args`` of both launch files: every argument says what it does; ``policy`` lists
    every baseline, ``mode`` its two modes; every required one says so, and every one whose
    default is empty says what empty means and how to type it."""
    from uav_wet.act.baselines import BASELINES
    system, train = show_args(sh, 'system.launch.py'), show_args(sh, 'train.launch.py')
    observers = {'record', 'view', 'view_port', 'page_port', 'enclave_root'}
    assert observers <= system.keys() and observers <= train.keys()
    assert {'params_file', 'policy', 'n_uavs', 'seed', 'mode', 'record_path',
            'exit_after_episode', 'episodes', 'experience_path', 'stats_dir'} <= system.keys()
    assert {'params_file', 'sims', 'n_uavs', 'seed', 'out', 'stats_dir', 'train_params_file',
            'world_params_file'} <= train.keys()
    policy = system['policy'][0]
    assert all(re.search(rf'\b{b}\b', policy) for b in BASELINES), policy
    assert 'policy folder or file' in policy
    mode = system['mode'][0]
    assert mode.startswith('lockstep or realtime') and 'lockstep:' in mode and \
        'realtime:' in mode and 'Default lockstep' in mode, mode
    assert 'no controller' in system['experience_path'][0]
    for name, (text, default) in [*system.items(), *train.items()]:
        assert len(text.split()) >= 6, (name, text)
        if default is None:
            assert text.endswith('Required'), (name, text)
        elif default == '':
            assert f'''{name}:="''"''' in text and "Default ''" in text, (name, text)


@pytest.mark.parametrize('shell_text', ['''"experience_path:=''"''', '''experience_path:="''"''',
                                        """'experience_path:=""'"""])
def test_launch_empty_arguments_mean_none(cli_env, tmp_path, shell_text):
    """``experience_path:=''`` typed in a shell reaches ros2 launch as ``experience_path:=``,
    which it refuses; quoted (``"experience_path:=''"``, ``experience_path:="''"``,
    ``'experience_path:=""'``) it is two quote characters, which mean "none" as the help says:
    no controller, no recorder, no statistics, no episode file, no enclaves; never a file named
    ``''`` or ``""`` in the working directory."""
    launch = f'ros2 launch uav_wet_bringup system.launch.py params_file:={TEST} policy:=hover'

    def shell(text: str) -> subprocess.CompletedProcess:
        return subprocess.run(['sh', '-c', text], env=cli_env, cwd=tmp_path, capture_output=True,
                              text=True, timeout=120)
    if shell_text.startswith('"'):  # once: what the unquoted form does
        r = shell(f"{launch} experience_path:=''")
        assert r.returncode != 0 and "malformed launch argument 'experience_path:='" in \
            r.stdout + r.stderr, r
    empties = ' '.join(shell_text.replace('experience_path', name) for name in
                       ('experience_path', 'record', 'record_path', 'stats_dir',
                        'enclave_root'))
    r = shell(f'{launch} exit_after_episode:=true {empties}')
    log = r.stdout + r.stderr
    assert r.returncode == 0, log
    started = set(re.findall(r'\[INFO\] \[(\w+)-\d+\]: process started', log))
    assert started == {'system_manager', 'world_sim', 'uav_agent'}, log  # no controller, recorder
    assert 'episode 0 (seed 0) done' in log and 'enclave' not in log, log
    assert sorted(p.name for p in tmp_path.iterdir()) == [], 'files made in the working folder'
