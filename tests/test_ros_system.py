"""The ROS 2 system with real rclpy and Fast DDS on loopback: graph, lockstep equivalence with the
in-process roll-out, faults and bad input.

Every node is its colcon-installed executable, started in its own session with SIGINT-stop;
every test uses its own ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
(docs/ros2_from_pip.md).
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path
import re
import subprocess
import sys
import time

import numpy as np
import pytest
from support import make_actor, make_choice_actor, Puppet, spin_until, TEST, TRAIN

from uav_wet.act.evaluate import episode_record, evaluate, resolve_policy
from uav_wet.params import load_params
from uav_wet.sim.model import initial_condition
from uav_wet.sim.replay import replay
from uav_wet_ros.system.supervisor import ros_env, System
from uav_wet_ros.system.up import commands, Config
from uav_wet_ros.wire import arrays

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[1]


# -- graph, realtime mode, SIGINT --------------------------------------------------------------
EXPECTED_TOPICS = {
    '/iot/hoe': 'std_msgs/msg/Float64MultiArray',
    '/iot/battery': 'std_msgs/msg/Float64MultiArray',
    '/iot/positions': 'std_msgs/msg/Float64MultiArray',
    '/global/observation': 'std_msgs/msg/Float64MultiArray',
    '/global/action': 'std_msgs/msg/Float64MultiArray',
    '/global/reward': 'std_msgs/msg/Float64MultiArray',
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/markers': 'visualization_msgs/msg/MarkerArray',
    '/world/params_digest': 'std_msgs/msg/String',
    **{f'/uav{k}/{name}': typ for k in range(2) for name, typ in (
        ('observation', 'std_msgs/msg/Float64MultiArray'),
        ('command', 'std_msgs/msg/Float64MultiArray'),
        ('device_positions', 'std_msgs/msg/Float64MultiArray'),
        ('pose', 'geometry_msgs/msg/PoseStamped'),
        ('battery', 'sensor_msgs/msg/BatteryState'))},
}


def test_graph_realtime_and_sigint(procs, probe, tmp_path):
    """Names, types, namespaces and endpoints of the running system; realtime pacing; the
    /clock, pose, battery and HoE contents; every node exits 0 on SIGINT."""
    from geometry_msgs.msg import PoseStamped
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import BatteryState
    from std_msgs.msg import Float64MultiArray
    node, ex = probe
    long = ('-p', 'scenario.n_slots:=2000')  # one episode for the whole test (100 s at 20 Hz)
    world = procs.start('world_sim', '--params-file', TEST, *long, '-p', 'mode:=realtime',
                        '-p', 'rate:=20.0', '-p', 'seed:=4')
    agents = [procs.start('uav_agent', '-r', f'__ns:=/uav{k}', '--params-file', TEST, *long,
                          '-p', 'policy:=hover', log=f'uav{k}') for k in range(2)]
    ctl = procs.start('central_controller', '--params-file', TEST, *long,
                      '-p', f'experience_path:={tmp_path / "x.uwx"}')

    def graph_ready() -> bool:
        names = set(node.get_node_names_and_namespaces())
        return {('world_sim', '/'), ('uav_agent', '/uav0'), ('uav_agent', '/uav1'),
                ('central_controller', '/')} <= names and node.count_publishers(
                    '/uav1/command') == 1 and node.count_subscribers('/global/action') == 1 \
            and EXPECTED_TOPICS.keys() <= dict(node.get_topic_names_and_types()).keys()
    spin_until(ex, graph_ready, 20, 'all four nodes')
    topics = dict(node.get_topic_names_and_types())
    for name, typ in EXPECTED_TOPICS.items():
        assert topics.get(name) == [typ], (name, topics.get(name))

    def endpoints() -> list[tuple[int, int, int]]:
        return [(node.count_subscribers(f'/uav{k}/command'),
                 node.count_subscribers(f'/uav{k}/observation'),
                 node.count_subscribers(f'/uav{k}/team_state')) for k in range(2)]
    # Per UAV: the world's volatile reader of the command topic, which the agents and a
    # default-QoS publisher match both (a latched one only while a latched publisher has not been
    # heard on the topic); the agent's reader of its observation; no reader of team_state (hover
    # does not read it). Discovery reports endpoints one by one, so the graph is waited for.
    spin_until(ex, lambda: endpoints() == [(1, 1, 0)] * 2, 20, 'the endpoints to settle')
    # A default-QoS publisher (as `ros2 topic pub`) matches that reader at once: no new one.
    by_hand = node.create_publisher(Float64MultiArray, '/uav1/command', 10)
    spin_until(ex, lambda: by_hand.get_subscription_count() == 1, 5,
               "the world's volatile reader of /uav1/command")
    time.sleep(0.6)  # past the world's look for publishers it has not heard (every 0.25 s)
    assert node.count_subscribers('/uav1/command') == 1
    assert node.count_subscribers('/uav0/command') == 1
    node.destroy_publisher(by_hand)
    assert node.count_subscribers('/global/action') == 1  # the controller

    got = {'hoe': [], 'clock': [], 'pose': [], 'battery': []}
    node.create_subscription(Float64MultiArray, '/iot/hoe', got['hoe'].append, 10)
    node.create_subscription(Clock, '/clock', got['clock'].append, 10)
    node.create_subscription(PoseStamped, '/uav1/pose', got['pose'].append, 10)
    node.create_subscription(BatteryState, '/uav1/battery', got['battery'].append, 10)
    spin_until(ex, lambda: len(got['hoe']) >= 3 and len(got['battery']) >= 1, 10, 'HoE')
    t0, n0 = time.monotonic(), len(got['clock'])
    spin_until(ex, lambda: time.monotonic() - t0 > 1.5, 5, 'time to pass')
    rate = (len(got['clock']) - n0) / (time.monotonic() - t0)
    assert 10 < rate < 30, f'realtime world at {rate:.1f} slots/s, rate is 20'
    assert all(len(m.data) == 3 for m in got['hoe'])  # length I, device order
    secs = [c.clock.sec + 1e-9 * c.clock.nanosec for c in got['clock']]
    assert np.allclose(np.diff(secs), 7.0)  # one slot_length per slot
    params = load_params(TEST).replace(scenario={'n_slots': 2000})
    start = initial_condition(params, 4).uav_xy[1]
    pose = got['pose'][-1]
    assert pose.header.frame_id == 'world'
    assert (pose.pose.position.x, pose.pose.position.y, pose.pose.position.z) == (
        start[0], start[1], 5.0)  # hover keeps UAV 1 where seed 4 put it
    assert 0 < got['battery'][-1].percentage < 1
    # One numbering: namespace /uav1 is UAV index 1 in the data (the paper's UAV-2, plots' label)
    assert got['battery'][-1].location == 'uav1'

    for proc in [*agents, ctl, world]:
        assert procs.stop(proc) == 0, procs.log(proc)


def test_clock_never_decreases_across_episodes(procs, probe):
    """/clock is the world's sim time over its whole life: one slot_length per published state,
    on from one episode into the next (docs/interfaces.md, ROS 2 graph)."""
    from rosgraph_msgs.msg import Clock
    node, ex = probe
    got = []
    node.create_subscription(Clock, '/clock', got.append, 50)
    world = procs.start('world_sim', '--params-file', TEST, '-p', 'scenario.n_slots:=4',
                        '-p', 'exit_after_episode:=true', '-p', 'episodes:=2')
    spin_until(ex, lambda: node.count_publishers('/clock') == 1, 20, 'the world')
    agents = [procs.start('uav_agent', '-r', f'__ns:=/uav{k}', '--params-file', TEST,
                          '-p', 'scenario.n_slots:=4', '-p', 'policy:=hover', log=f'uav{k}')
              for k in range(2)]
    spin_until(ex, lambda: world.poll() is not None, 60, 'two episodes')
    assert world.returncode == 0, procs.log(world)
    # The first state goes out when the world starts, maybe before this reader is matched.
    secs = np.array([c.clock.sec + 1e-9 * c.clock.nanosec for c in got])
    assert len(secs) >= 8, secs
    np.testing.assert_allclose(np.diff(secs), 7.0)
    assert secs[-1] == 7.0 * 9  # 2 episodes x (T + 1) states, the last at 9 slot lengths
    for proc in agents:
        procs.stop(proc)


# -- equivalence with the in-process roll-out ----------------------------------------------------
SHIPPED = REPO / 'policies' / 'paper_test'


def _one_episode(cfg: Config, domain: int, logs: Path) -> dict[str, int]:
    """Run the system of ``cfg`` until its world exits (at most 60 s); every process's code."""
    system = System(commands(cfg), ros_env(domain), logs)
    try:
        deadline = time.monotonic() + 60
        while system.procs['world'].poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        codes = system.stop()
    return codes


@pytest.mark.parametrize('policy', ['random', 'actor', 'shipped', 'choice', 'choice_matching',
                                    'planner'])
def test_lockstep_equals_evaluate(policy, domain, tmp_path):
    """Same seed and policy: the recorded OUT.npz equals ``uav_wet.act.evaluate`` (one episode) bit
    for bit; its inputs file replays to it; the controller's records are the same slots."""
    from uav_wet.records.experience import read_experience
    params = load_params(TEST)
    seed = 11
    if policy == 'shipped' and not SHIPPED.exists():
        pytest.skip(f'{SHIPPED} is not shipped yet')
    spec = {'actor': lambda: make_actor(params, tmp_path / 'actor'),
            'choice': lambda: make_choice_actor(params, tmp_path / 'choice'),
            'choice_matching': lambda: make_choice_actor(params, tmp_path / 'choice', 3,
                                                         'matching'),
            'shipped': lambda: str(SHIPPED)}.get(policy, lambda: policy)()
    cfg = Config(params_file=TEST, policy=spec, seed=seed, exit_after_episode=True,
                 record=str(tmp_path / 'ep.npz'), experience=str(tmp_path / 'x.uwx'),
                 stats_dir=str(tmp_path / 'stats'))
    codes = _one_episode(cfg, domain, tmp_path / 'logs')
    assert codes == {'manager': 0, 'world': 0, 'uav0': 0, 'uav1': 0, 'controller': 0}, \
        (tmp_path / 'logs' / 'world.log').read_text()
    for k in range(2):  # the agent processes ran the numpy actor without loading torch
        assert json.loads((tmp_path / 'stats' / f'uav{k}.json').read_text())[
            'torch_imported'] is False

    ref = episode_record(evaluate(params, resolve_policy(spec, params, seed), 1, seed,
                                  record=True)['record'], 0)
    with np.load(tmp_path / 'ep.npz') as f:
        ros = {k: f[k] for k in f.files}
    for key in ('uav_xy', 'uav_battery', 'device_battery', 'harvested', 'hoe', 'wet',
                'reward', 'penalty'):
        assert ros[key].shape == ref[key].shape
        np.testing.assert_array_equal(ros[key], ref[key], err_msg=key)
    assert (ros['uav_xy'] != ros['uav_xy'][0]).any()  # the UAVs did fly

    with np.load(tmp_path / 'ep.inputs.npz') as f:
        inputs = {k: f[k] for k in f.files}
    assert inputs['missing'].sum() == inputs['refused'].sum() == inputs['clamped'].sum() == 0
    again = replay(params, initial_condition(params, seed), inputs['action'])
    for key, value in again.items():
        np.testing.assert_array_equal(value, ros[key], err_msg=key)

    _, x = read_experience(tmp_path / 'x.uwx')
    order = np.argsort(x['slot'])
    np.testing.assert_array_equal(x['slot'][order], np.arange(params.scenario.n_slots))
    np.testing.assert_array_equal(x['reward'][order], ros['reward'])
    np.testing.assert_array_equal(x['action'][order], inputs['action'])
    np.testing.assert_array_equal(x['obs'][order][:, :, :2], ros['uav_xy'][:-1])
    np.testing.assert_array_equal(x['next_obs'][order][:, :, -1], ros['uav_battery'][1:])
    assert x['truncated'][order][-1] == 1 and x['truncated'].sum() == 1


def test_a_choice_actor_for_any_team_serves_a_team_it_was_not_written_for(domain, tmp_path):
    """A policy file that serves 2-4 UAVs and 3-8 devices (``generalises``), written for 2 UAVs
    and 3 devices, run by three agent processes over 5 devices: each agent decides from what
    it receives (matching decoding from the team's state, its loiter orbit from the team's
    size) and the episode is ``uav-wet evaluate``'s bit for bit."""
    from uav_wet.params import dump_params
    base = load_params(TEST).replace(scenario={'n_slots': 40})
    spec = make_choice_actor(base, tmp_path / 'any', 3, 'matching',
                             {'scenario.n_uavs': [2, 4], 'scenario.n_devices': [3, 8]})
    params = base.replace(scenario={'n_uavs': 3, 'n_devices': 5})
    path = tmp_path / 'team3.yaml'
    path.write_text(dump_params(params))
    seed = 5
    cfg = Config(params_file=str(path), policy=spec, seed=seed, exit_after_episode=True,
                 record=str(tmp_path / 'ep.npz'), stats_dir=str(tmp_path / 'stats'))
    codes = _one_episode(cfg, domain, tmp_path / 'logs')
    assert codes == {'manager': 0, 'world': 0, 'uav0': 0, 'uav1': 0, 'uav2': 0}, \
        (tmp_path / 'logs' / 'world.log').read_text()
    ref = episode_record(evaluate(params, resolve_policy(spec, params, seed), 1, seed,
                                  record=True)['record'], 0)
    with np.load(tmp_path / 'ep.npz') as f:
        ros = {k: f[k] for k in f.files}
    for key in ('uav_xy', 'uav_battery', 'device_battery', 'hoe', 'wet', 'reward'):
        np.testing.assert_array_equal(ros[key], ref[key], err_msg=key)
    assert ros['uav_xy'].shape[1] == 3 and (ros['uav_xy'] != ros['uav_xy'][0]).any()


def test_agents_follow_a_restarted_world(procs, tmp_path):
    """A world that ends and a new one (another run id, episode 0 again): the running agents
    answer the new world from its first slot on, and its episode is the in-process one."""
    params = load_params(TEST).replace(scenario={'n_slots': 30})
    short = ('-p', 'scenario.n_slots:=30')
    for k in range(2):
        procs.start('uav_agent', '-r', f'__ns:=/uav{k}', '--params-file', TEST, *short,
                    '-p', 'policy:=random', '-p', 'seed:=5', log=f'uav{k}')
    for seed in (4, 5):
        world = procs.start('world_sim', '--params-file', TEST, *short, '-p', f'seed:={seed}',
                            '-p', 'exit_after_episode:=true',
                            '-p', f'record_path:={tmp_path / f"ep{seed}.npz"}')
        assert world.wait(60) == 0, procs.log(world)
    with np.load(tmp_path / 'ep5.inputs.npz') as f:
        assert f['missing'].sum() == 0
    ref = episode_record(evaluate(params, 'random', 1, 5, record=True)['record'], 0)
    with np.load(tmp_path / 'ep5.npz') as f:
        for key in ('uav_xy', 'uav_battery', 'device_battery', 'reward'):
            np.testing.assert_array_equal(f[key], ref[key], err_msg=key)


def hover(tag, obs):
    return [arrays.tagged_array(tag, np.array([0.0, 0.0, 1.0]), ('action',))]


@pytest.mark.slow
def test_agent_killed_mid_episode_rejoins(procs, probe, tmp_path):
    """SIGINT to UAV 1 mid-episode: the episode completes, its missing slots are counted (safe
    action applied), and a restarted uav_agent is waited for again."""
    node, ex = probe
    t_end = 220

    def slow_hover(tag, obs):
        time.sleep(0.02)  # paces the lockstep world at about 40 slots/s
        return hover(tag, obs)
    puppet = Puppet(node, 0, slow_hover)
    world = procs.start('world_sim', '--params-file', TEST, '-p', f'scenario.n_slots:={t_end}',
                        '-p', 'slot_timeout:=1.0', '-p', 'exit_after_episode:=true',
                        '-p', f'record_path:={tmp_path / "ep.npz"}',
                        '-p', f'stats_path:={tmp_path / "world.json"}', '-p', 'markers:=false')
    agent_args = ('-r', '__ns:=/uav1', '--params-file', TEST, '-p', 'policy:=hover',
                  '-p', f'scenario.n_slots:={t_end}')
    agent = procs.start('uav_agent', *agent_args, log='uav1')
    spin_until(ex, lambda: len(puppet.slots) > 15, 30, 'slot 15')
    assert procs.stop(agent) == 0, procs.log(agent)
    killed_at = puppet.slots[-1]
    restarted = procs.start('uav_agent', *agent_args, log='uav1-restarted')
    spin_until(ex, lambda: world.poll() is not None, 60, 'the end of the episode')
    assert world.returncode == 0, procs.log(world)
    assert procs.stop(restarted) == 0, procs.log(restarted)

    with np.load(tmp_path / 'ep.inputs.npz') as f:
        missing = f['missing']
    import json
    stats = json.loads((tmp_path / 'world.json').read_text())
    assert missing.shape == (t_end, 2)
    assert missing[:, 0].sum() == 0  # the puppet answered every slot
    gone = np.flatnonzero(missing[:, 1])
    assert gone.size > 0, 'the killed UAV was never missing'
    assert stats['faults']['missing'] == [0, int(gone.size)]
    # One gap, after the kill, and the restarted agent answered until the end.
    assert gone[0] >= killed_at - 1 and np.array_equal(gone, np.arange(gone[0], gone[-1] + 1))
    assert gone[-1] < t_end - 10, f'UAV 1 did not rejoin (missing slots {gone.tolist()})'
    with np.load(tmp_path / 'ep.npz') as f:
        assert f['uav_xy'].shape == (t_end + 1, 2, 2)
        assert not f['wet'][gone, 1].any()  # the safe action: WET off ...
        assert f['wet'][gone[-1] + 1:, 1].all()  # ... and the rejoined hover agent's WET on
    assert 'no command for slot' in procs.log(world)


def test_bad_commands_counted_world_survives(procs, probe, tmp_path):
    """NaN, out-of-range, malformed, duplicate and late commands: each counted and handled,
    the episode completes, and the applied actions replay to the recorded trajectory."""
    from std_msgs.msg import Float64MultiArray

    node, ex = probe
    t_end = 20

    def rogue(tag, obs):
        t = tag[2]
        a = lambda *v: arrays.tagged_array(tag, np.array(v, dtype=float), ('action',))  # noqa: E731
        kind = t % 5
        if kind == 0:
            return [a(math.nan, 0.0, 1.0)]
        if kind == 1:
            return [a(1e6, 10.0, 5.0)]
        if kind == 2:
            bad = Float64MultiArray()
            bad.data = [1.0, 2.0]
            return [bad, a(3.0, 1.0, -0.5)]
        if kind == 3:
            return [a(3.0, 1.0, -0.5), a(4.0, 1.0, -0.5)]
        late = (tag[0], tag[1], t - 1)
        return [arrays.tagged_array(late, np.array([1.0, 0.0, 0.0]), ('action',)),
                a(2.0, -1.0, 0.5)]
    Puppet(node, 1, rogue)
    world = procs.start('world_sim', '--params-file', TEST, '-p', f'scenario.n_slots:={t_end}',
                        '-p', 'exit_after_episode:=true', '-p', 'seed:=2',
                        '-p', f'record_path:={tmp_path / "ep.npz"}',
                        '-p', f'stats_path:={tmp_path / "world.json"}')
    procs.start('uav_agent', '-r', '__ns:=/uav0', '--params-file', TEST, '-p', 'policy:=hover',
                '-p', f'scenario.n_slots:={t_end}', log='uav0')
    spin_until(ex, lambda: world.poll() is not None, 60, 'the end of the episode')
    assert world.returncode == 0, procs.log(world)

    import json
    faults = json.loads((tmp_path / 'world.json').read_text())['faults']
    assert faults['missing'] == [0, 0]
    assert faults['refused'] == [0, 4]
    assert faults['clamped'] == [0, 4]
    assert faults['malformed'] == [0, 4]
    assert faults['late'][1] + faults['duplicate'][1] == 8  # the extra ones, each counted once
    assert faults['late'][1] >= 4
    with np.load(tmp_path / 'ep.inputs.npz') as f:
        inputs = {k: f[k] for k in f.files}
    act = inputs['action'][:, 1]
    np.testing.assert_array_equal(act[0::5], np.tile([0.0, 0.0, -1.0], (4, 1)))  # safe
    np.testing.assert_array_equal(act[1::5], np.tile([20.0, math.remainder(10.0, 2 * math.pi),
                                                      1.0], (4, 1)))  # clamped
    np.testing.assert_array_equal(act[3::5], np.tile([3.0, 1.0, -0.5], (4, 1)))  # first wins
    np.testing.assert_array_equal(inputs['refused'][:, 1], (np.arange(t_end) % 5 == 0))
    np.testing.assert_array_equal(inputs['clamped'][:, 1], (np.arange(t_end) % 5 == 1))
    params = load_params(TEST).replace(scenario={'n_slots': t_end})
    again = replay(params, initial_condition(params, 2), inputs['action'])
    with np.load(tmp_path / 'ep.npz') as f:
        for key, value in again.items():
            np.testing.assert_array_equal(value, f[key], err_msg=key)


# -- refusals at start ---------------------------------------------------------------------------
def test_agent_refuses_policy_of_another_scenario(procs, tmp_path):
    """A policy trained for the training scenario, an agent of the test scenario: exit 2 with
    the scenario difference named; unusable policy names too."""
    folder = make_actor(load_params(TRAIN), tmp_path / 'train_actor')
    cases = {folder: 'different scenario', 'smart': 'neither a baseline',
             str(tmp_path / 'nothing'): 'neither a baseline', '': 'parameter policy is required'}
    started = {spec: procs.start('uav_agent', '-r', '__ns:=/uav0', '--params-file', TEST,
                                 '-p', f'policy:={spec}' if spec else 'policy:=""',
                                 log='agent') for spec in cases}
    for spec, proc in started.items():
        assert proc.wait(60) == 2, procs.log(proc)
        text = procs.log(proc)
        assert cases[spec] in text, text
        assert 'Traceback' not in text
    assert 'n_uavs 4 (policy) vs 2 (parameters)' in procs.log(started[folder])


def test_world_refuses_a_scenario_whose_demand_changes(procs):
    """dynamics.enabled: the world (whose records the controller checks against the static
    model) refuses at start with one line naming the switch and where it runs, exit 2."""
    world = procs.start('world_sim', '--params-file', str(REPO / 'params' / 'on_demand.yaml'))
    assert world.wait(60) == 2, procs.log(world)
    text = procs.log(world)
    assert 'dynamics.enabled is true' in text and 'uav-wet evaluate' in text, text
    assert 'Traceback' not in text


def test_agent_needs_its_index(procs):
    """No /uav<k> namespace, or k beyond the scenario's UAVs: a clear error, exit 2."""
    plain = procs.start('uav_agent', '--params-file', TEST, '-p', 'policy:=hover')
    beyond = procs.start('uav_agent', '-r', '__ns:=/uav7', '--params-file', TEST,
                         '-p', 'policy:=hover')
    assert plain.wait(30) == 2 and 'namespace' in procs.log(plain)
    assert beyond.wait(30) == 2 and 'UAV index 7 is out of range' in procs.log(beyond)


BAD_FILES = {
    'missing': (None, "Couldn't parse params file"),
    'not_yaml': ('/**:\n  ros__parameters:\n    scenario: {n_uavs: [1, 2.0]\n',
                 "Couldn't parse params file"),
    'saturation': ('/**:\n  ros__parameters:\n    harvester: {saturation_dbm: -20.0}\n',
                   'harvester.saturation_dbm'),
    'unknown_key': ('/**:\n  ros__parameters:\n    scenario: {n_uav: 3}\n',
                    'unknown parameter scenario.n_uav'),
    'wrong_type': ("/**:\n  ros__parameters:\n    scenario: {n_uavs: 'two'}\n",
                   'parameter scenario.n_uavs'),
}


@pytest.mark.parametrize('case', sorted(BAD_FILES))
def test_bad_params_file_exits_nonzero(case, procs, tmp_path):
    """Each node refuses a bad parameter file with one line naming the problem, exit 2."""
    text, needle = BAD_FILES[case]
    path = tmp_path / 'bad.yaml'
    if text is not None:
        path.write_text(text)
    exes = ('world_sim', 'uav_agent', 'central_controller') if case == 'unknown_key' else \
        ('world_sim',)
    for exe in exes:
        proc = procs.start(exe, '-r', '__ns:=/uav0', '--params-file', str(path),
                           '-p', 'policy:=hover', '-p', f'experience_path:={tmp_path / "x"}')
        assert proc.wait(30) == 2, procs.log(proc)
        out = procs.log(proc)
        assert needle in out and 'Traceback' not in out, out


def test_up_refuses_bad_params_before_starting(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text(BAD_FILES['saturation'][0])
    proc = subprocess.run([sys.executable, '-m', 'uav_wet.cli', 'up', '--params-file', str(bad),
                           '--policy', 'hover'], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and 'harvester.saturation_dbm' in proc.stderr, proc.stderr


# -- the ROS 2 user's conventions ----------------------------------------------------------------
def test_double_sigint_stops_cleanly_without_traceback(procs, probe):
    """A terminal's Ctrl-C under ``ros2 launch`` reaches each node twice (terminal and launch):
    every node exits 0, says it stops, prints no traceback."""
    node, ex = probe
    world = procs.start('world_sim', '--params-file', TEST, '-p', 'mode:=realtime',
                        '-p', 'rate:=50.0')
    agents = [procs.start('uav_agent', '-r', f'__ns:=/uav{k}', '--params-file', TEST,
                          '-p', 'policy:=greedy', log=f'uav{k}') for k in range(2)]
    spin_until(ex, lambda: node.count_publishers('/uav1/command') == 1
               and node.count_publishers('/iot/hoe') == 1, 20, 'the nodes')
    time.sleep(1.0)
    import signal
    for proc, gap in zip((world, *agents), (0.01, 0.1, 0.3)):  # into the clean-up and the exit
        os.killpg(proc.pid, signal.SIGINT)
        time.sleep(gap)
        try:
            os.killpg(proc.pid, signal.SIGINT)
        except ProcessLookupError:
            pass  # already gone: nothing left to hit
    for proc in (world, *agents):
        assert proc.wait(15) == 0, procs.log(proc)
        log = procs.log(proc)
        assert 'Traceback' not in log and 'SIGINT: stopping' in log, log


def test_use_sim_time_world_runs_on_wall_time(procs, probe, tmp_path):
    """``use_sim_time:=true`` everywhere: the world (the source of /clock) still paces realtime
    slots on the wall clock and says so; agents act and the controller records."""
    from std_msgs.msg import Float64MultiArray
    node, ex = probe
    sim = ('-p', 'use_sim_time:=true')
    world = procs.start('world_sim', '--params-file', TEST, '-p', 'mode:=realtime',
                        '-p', 'rate:=20.0', *sim)
    for k in range(2):
        procs.start('uav_agent', '-r', f'__ns:=/uav{k}', '--params-file', TEST,
                    '-p', 'policy:=greedy', *sim, log=f'uav{k}')
    ctl = procs.start('central_controller', '--params-file', TEST, *sim,
                      '-p', f'experience_path:={tmp_path / "x.uwx"}',
                      '-p', f'stats_path:={tmp_path / "ctl.json"}')
    hoe = []
    node.create_subscription(Float64MultiArray, '/iot/hoe', hoe.append, 10)
    spin_until(ex, lambda: len(hoe) >= 30, 30, '30 slots of /iot/hoe')
    spin_until(ex, lambda: (tmp_path / 'ctl.json').exists() and json.loads(
        (tmp_path / 'ctl.json').read_text())['records'] > 0, 20, 'recorded experience')
    assert 'steady wall clock' in procs.log(world)
    assert procs.stop(ctl) == 0 and procs.stop(world) == 0


def test_missing_agent_warnings_are_throttled(procs, probe, tmp_path):
    """An agent missing for good: the world goes on at once every slot, counts every missing
    command, and logs it once per log_every_s per UAV, not once per slot."""
    node, ex = probe
    world = procs.start('world_sim', '--params-file', TEST, '-p', 'startup_timeout:=0.3',
                        '-p', 'log_every_s:=1.0', '-p', f'stats_path:={tmp_path / "w.json"}')
    procs.start('uav_agent', '-r', '__ns:=/uav0', '--params-file', TEST, '-p', 'policy:=hover',
                log='uav0')
    time.sleep(4.0)
    assert procs.stop(world) == 0
    missing = json.loads((tmp_path / 'w.json').read_text())['faults']['missing'][1]
    lines = [ln for ln in procs.log(world).splitlines() if 'uav1: no command' in ln]
    assert missing > 100, missing
    assert 1 <= len(lines) <= 8, lines  # about 4 s at one per s
    assert re.search(r'more since the last message', '\n'.join(lines))
    assert 'fault totals per UAV' in procs.log(world)
