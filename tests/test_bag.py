"""Recorded runs: the recorder node (``uav-wet up --bag``), ``uav-wet bag info|to-npz`` and the
readers of other tools (rosbags, mcap-ros2-support).

The ``ros`` tests start real nodes (own ROS_DOMAIN_ID, LOCALHOST discovery); the others write a
bag the way the world publishes (tagged Float64MultiArray CDR through rosbags) from an
in-process episode, so the conversion is checked without DDS too.
"""
from __future__ import annotations

import itertools
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from uav_wet.act.evaluate import episode_record as evaluated
from uav_wet.act.evaluate import evaluate
from uav_wet.cli import main as cli
from uav_wet.errors import UserError
from uav_wet.params import dump_params, load_params
from uav_wet.records.bag import episode_record, info
from uav_wet.sim.model import ObsLayout

REPO = Path(__file__).resolve().parents[1]
TEST = str(REPO / 'params' / 'paper_test.yaml')
POLICY = str(REPO / 'policies' / 'paper_test')
OUT_KEYS = ('uav_xy', 'uav_battery', 'device_battery', 'harvested', 'hoe', 'wet', 'reward',
            'penalty', 'h_total', 'satisfied')
_domains = itertools.count()


def ros_domain() -> dict[str, str]:
    env = dict(os.environ)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=str((os.getpid() + 11 * next(_domains)) % 100 + 1))
    return env


# -- a bag written without DDS, the way the world publishes -------------------------------------
def write_bag(path: Path, params, episodes: list[dict], run: int = 7, ns: str = '',
              with_params: bool = True) -> None:
    """A rosbag2 MCAP bag with the world's topics of ``episodes`` (evaluate records)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores

    ts = get_typestore(Stores.ROS2_KILTED)
    arr = ts.types['std_msgs/msg/Float64MultiArray']
    layout = ts.types['std_msgs/msg/MultiArrayLayout']
    dim = ts.types['std_msgs/msg/MultiArrayDimension']
    string = ts.types['std_msgs/msg/String']

    def tagged(tag, values) -> bytes:
        v = np.asarray(values, dtype=np.float64)
        msg = arr(layout=layout(dim=[dim(label='x', size=v.size, stride=v.size)], data_offset=3),
                  data=np.concatenate([np.asarray(tag, dtype=np.float64), v.ravel()]))
        return bytes(ts.serialize_cdr(msg, 'std_msgs/msg/Float64MultiArray'))

    lay = ObsLayout(params.scenario.n_devices)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {name: w.add_connection(f'{ns}/{name}', 'std_msgs/msg/Float64MultiArray',
                                        typestore=ts)
                 for name in ('global/observation', 'global/action', 'global/reward',
                              'iot/positions')}
        for name, text in (('world/params', dump_params(params)),
                           ('world/params_digest', params.digest())):
            if with_params:
                c = w.add_connection(f'{ns}/{name}', 'std_msgs/msg/String', typestore=ts)
                w.write(c, 0, bytes(ts.serialize_cdr(string(data=text), 'std_msgs/msg/String')))
        now = 0
        for e, rec in enumerate(episodes):
            w.write(conns['iot/positions'], now, tagged((run, e, 0), rec['device_xy']))
            t_max = len(rec['wet'])
            for t in range(t_max + 1):
                obs = lay.build(rec['uav_xy'][t][None], rec['hoe'][t][None],
                                rec['device_battery'][t][None], rec['uav_battery'][t][None])[0]
                w.write(conns['global/observation'], now, tagged((run, e, t), obs))
                if t < t_max:
                    act = np.column_stack([rec['action'][t], np.zeros(len(rec['action'][t]))])
                    w.write(conns['global/action'], now, tagged((run, e, t), act))
                    w.write(conns['global/reward'], now, tagged((run, e, t), rec['reward'][t]))
                now += 1_000_000_000


@pytest.fixture(scope='module')
def random_episodes():
    """Two episodes of random actions rolled out by `uav-wet replay`'s model (float64), with
    their actions and device maps: what a world would publish."""
    from uav_wet.sim.model import initial_condition
    from uav_wet.sim.replay import replay

    params = load_params(TEST)
    s = params.scenario
    rng = np.random.default_rng(0)
    eps = []
    for seed in (5, 6):
        ic = initial_condition(params, seed)
        action = np.stack([rng.uniform(0, s.max_speed, (s.n_slots, s.n_uavs)),
                           rng.uniform(-np.pi, np.pi, (s.n_slots, s.n_uavs)),
                           rng.uniform(-1, 1, (s.n_slots, s.n_uavs))], axis=-1)
        eps.append({**replay(params, ic, action), 'action': action,
                    'device_xy': np.asarray(ic.device_xy)})
    return params, eps


def test_bag_written_like_the_world_converts_to_the_evaluated_episode(tmp_path, random_episodes):
    params, eps = random_episodes
    write_bag(tmp_path / 'bag', params, eps)
    for k in range(2):
        p, out = episode_record(tmp_path / 'bag', k)
        assert p.digest() == params.digest()
        for key in OUT_KEYS:
            assert np.array_equal(out[key], eps[k][key]), key
        assert np.array_equal(out['device_xy'], eps[k]['device_xy'])
    data = info(tmp_path / 'bag')
    assert data['complete_file'] and [e['complete'] for e in data['episodes']] == [True, True]
    # the CLI: OUT.npz in the replay layout (+ device_xy), one line printed
    assert cli(['bag', 'to-npz', str(tmp_path / 'bag'), '--episode', '1', '--out',
                str(tmp_path / 'ep.npz')]) == 0
    with np.load(tmp_path / 'ep.npz') as f:
        assert set(f.files) == {*OUT_KEYS, 'device_xy'}
        assert np.array_equal(f['hoe'], eps[1]['hoe'])


def test_bag_info_names_the_uavs_as_the_plots_do(tmp_path, random_episodes, capsys):
    """`bag info` names every UAV of each recorded world as the plots and the live page do:
    ``UAV-1 (/uav0)``, under a simulator's namespace ``UAV-1 (/sim0/uav0)``."""
    from uav_wet.records.bag import recorded_uavs
    from uav_wet.viz.plots import uav_label
    params, eps = random_episodes
    write_bag(tmp_path / 'bag', params, eps[:1])
    data = info(tmp_path / 'bag')
    assert data['uavs'] == [{'sim': '/', 'uav': k, 'namespace': f'/uav{k}'}
                            for k in range(params.scenario.n_uavs)]
    assert cli(['bag', 'info', str(tmp_path / 'bag')]) == 0
    out = capsys.readouterr().out
    names = ', '.join(uav_label(k) for k in range(params.scenario.n_uavs))
    assert f'  UAVs of sim /: {names}\n' in out and 'UAV-1 (/uav0), UAV-2 (/uav1)' in names
    write_bag(tmp_path / 'sim', params, eps[:1], ns='/sim0')
    assert cli(['bag', 'info', str(tmp_path / 'sim')]) == 0
    assert '  UAVs of sim /sim0: UAV-1 (/sim0/uav0), UAV-2 (/sim0/uav1)\n' in \
        capsys.readouterr().out
    # without the world's parameters: the UAVs its per-UAV topics name
    assert recorded_uavs(['/clock', '/sim1/uav2/pose', '/sim1/uav2/command', '/uav0/battery'],
                         {}) == [{'sim': '/', 'uav': 0, 'namespace': '/uav0'},
                                 {'sim': '/sim1', 'uav': 2, 'namespace': '/sim1/uav2'}]


def test_bad_bags_are_one_line_errors(tmp_path, random_episodes, capsys):
    params, eps = random_episodes
    with pytest.raises(UserError, match='no such directory'):
        episode_record(tmp_path / 'nothing')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(UserError, match='no .mcap file'):
        info(tmp_path / 'empty')
    write_bag(tmp_path / 'bag', params, eps[:1])
    with pytest.raises(UserError, match=r'--episode 3 is not allowed: it has 1 complete'):
        episode_record(tmp_path / 'bag', 3)
    other = params.replace(energy={'device_threshold': 11.0})
    with pytest.raises(UserError, match='not those of the recorded world'):
        episode_record(tmp_path / 'bag', 0, params=other)
    # a bag whose actions do not give its states: named, with the first slot
    tampered = dict(eps[0], action=eps[0]['action'].copy())
    tampered['action'][3, 0, 0] += 1.0
    write_bag(tmp_path / 'tampered', params, [tampered])
    with pytest.raises(UserError, match=r'does not give the recorded uav_xy \(first at slot 4\)'):
        episode_record(tmp_path / 'tampered')
    # no world/params: --params gives them; without, the error says so
    write_bag(tmp_path / 'bare', params, eps[:1], with_params=False)
    with pytest.raises(UserError, match='no world/params'):
        episode_record(tmp_path / 'bare')
    got = episode_record(tmp_path / 'bare', params=params)[1]
    assert np.array_equal(got['hoe'], eps[0]['hoe'])
    assert cli(['bag', 'to-npz', str(tmp_path / 'nothing'), '--out', str(tmp_path / 'x.npz')]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'no such directory' in err[0]
    assert not (tmp_path / 'x.npz').exists()


def test_a_bag_cut_short_is_recovered(tmp_path, random_episodes):
    """A recorder killed by SIGKILL leaves the MCAP without its summary (and no metadata.yaml):
    the complete chunks still read, and bag info says the file ends early."""
    params, eps = random_episodes
    write_bag(tmp_path / 'bag', params, eps)
    mcap = tmp_path / 'bag' / 'bag.mcap'
    data = mcap.read_bytes()
    cut = tmp_path / 'cut'
    cut.mkdir()
    (cut / 'cut.mcap').write_bytes(data[: len(data) - 200])  # summary and footer gone
    got = info(cut)
    assert not got['complete_file'] and got['problem']
    assert got['messages'] == info(tmp_path / 'bag')['messages']
    assert episode_record(cut, 1)[1]['h_total'] == eps[1]['h_total']


# -- the recorder node ----------------------------------------------------------------------------
def up(args: list[str], env: dict, timeout: float = 180) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'uav_wet.cli', 'up', *args], env=env,
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.ros
def test_a_recorded_lockstep_episode_is_evaluate_bit_for_bit(tmp_path):
    """`uav-wet up --bag` with the shipped actor, 2 episodes from seed 3: every topic recorded
    from slot 0 on, `bag to-npz` of each episode equals `uav-wet evaluate` of its seed; rosbags
    and mcap-ros2-support read the bag; metadata.yaml carries each topic's offered QoS."""
    bag = tmp_path / 'bag'
    res = up(['--params-file', TEST, '--policy', POLICY, '--seed', '3', '--exit-after-episode',
              '--episodes', '2', '--experience', '', '--bag', str(bag), '--log-dir',
              str(tmp_path / 'logs')], ros_domain())
    assert res.returncode == 0, res.stderr
    assert f'bag recorded to {bag}' in res.stdout
    params = load_params(TEST)
    expected = evaluate(params, POLICY, 2, 3, record=True)['record']
    for k in range(2):
        out = tmp_path / f'ep{k}.npz'
        assert cli(['bag', 'to-npz', str(bag), '--episode', str(k), '--out', str(out)]) == 0
        want = evaluated(expected, k)
        with np.load(out) as f:
            for key in want:
                assert np.array_equal(f[key], want[key]), (k, key)

    data = info(bag)
    counts = {t['name']: t['count'] for t in data['topics']}
    states = 2 * (params.scenario.n_slots + 1)
    for topic in ('/clock', '/iot/hoe', '/iot/battery', '/global/observation', '/uav0/pose',
                  '/markers'):
        assert counts[topic] == states, topic  # slot 0 and the last state of each episode
    assert counts['/uav1/command'] == 2 * params.scenario.n_slots
    assert counts['/world/params'] == 1 and counts['/iot/positions'] == 2

    from rosbags.rosbag2 import Reader
    from rosbags.typesys import get_typestore, Stores
    ts = get_typestore(Stores.ROS2_KILTED)
    with Reader(bag) as reader:
        assert reader.message_count == data['messages']
        seen = {}
        for conn, _, raw in reader.messages():
            if conn.msgtype not in seen:
                seen[conn.msgtype] = ts.deserialize_cdr(raw, conn.msgtype)
        assert len(seen['visualization_msgs/msg/MarkerArray'].markers) > 0
        assert seen['geometry_msgs/msg/PoseStamped'].header.frame_id == 'world'
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    with open(bag / 'bag.mcap', 'rb') as f:
        poses = [m for *_, m in make_reader(f, decoder_factories=[DecoderFactory()])
                 .iter_decoded_messages(topics=['/uav0/pose'])]
    assert len(poses) == states and poses[0].pose.position.z == params.scenario.altitude
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    qos = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles']
           for t in meta['topics_with_message_count']}
    assert qos['/global/observation'][0]['durability'] == 'transient_local'
    for topic in ('/global/observation', '/iot/positions'):  # the world's outage cover (#12)
        assert qos[topic][0]['durability'] == 'transient_local', topic
        assert qos[topic][0]['reliability'] == 'reliable', topic
    assert qos['/iot/hoe'][0]['durability'] == 'volatile'
    # the recorded episode plots like an evaluated one
    assert cli(['plot', 'episode', '--bag', str(bag), '--episode', '1', '--out',
                str(tmp_path / 'png')]) == 0
    assert (tmp_path / 'png' / 'trajectories.png').exists()


@pytest.mark.ros
def test_sigint_mid_episode_leaves_a_readable_bag(tmp_path):
    """A realtime run stopped by Ctrl-C part-way: the recorder closes the bag (summary and
    metadata.yaml); bag info shows the slots so far and the episode as incomplete."""
    bag = tmp_path / 'bag'
    proc = subprocess.Popen(
        [sys.executable, '-m', 'uav_wet.cli', 'up', '--params-file', TEST, '--policy', 'greedy',
         '--mode', 'realtime', '--world-param', 'rate:=5.0', '--experience', '', '--bag',
         str(bag), '--log-dir', str(tmp_path / 'logs')], env=ros_domain(),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        world = tmp_path / 'logs' / 'world.log'
        while time.monotonic() < deadline and 'realtime world' not in (
                world.read_text() if world.exists() else ''):
            time.sleep(0.2)
        # some 15 slots: the episode (100 slots, 20 s) is far from done when the stop comes,
        # also with the world stopped last by `up` (it runs on while the others stop)
        time.sleep(3.0)
        os.kill(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 0, err
    assert (bag / 'metadata.yaml').exists()
    data = info(bag)
    assert data['complete_file'] and data['metadata']
    counts = {t['name']: t['count'] for t in data['topics']}
    assert counts['/clock'] >= 10
    assert [e['complete'] for e in data['episodes']] == [False]
    from rosbags.rosbag2 import Reader
    with Reader(bag) as reader:
        assert reader.message_count == data['messages']
    assert 'Traceback' not in (tmp_path / 'logs' / 'recorder.log').read_text()


@pytest.mark.ros
def test_up_train_records_every_simulator(tmp_path):
    """`up --train --sims 2 --bag`: the worlds of /sim0 and /sim1 in one bag, each episode of
    each simulator converts (and replays consistently with its recorded parameters)."""
    bag = tmp_path / 'bag'
    res = up(['--train', '--sims', '2', '--recipe', 'smoke', '--params-file', TEST, '--out',
              str(tmp_path / 'run'), '--train-param', 'episodes:=4', '--bag', str(bag),
              '--log-dir', str(tmp_path / 'logs')], ros_domain(), timeout=240)
    assert res.returncode == 0, res.stderr
    data = info(bag)
    sims = {e['sim'] for e in data['episodes'] if e['complete']}
    assert sims == {'/sim0', '/sim1'}
    for sim in ('/sim0', 'sim1'):
        out = tmp_path / f'{sim.strip("/")}.npz'
        assert cli(['bag', 'to-npz', str(bag), '--sim', sim, '--out', str(out)]) == 0
    assert any(t['name'] == '/training/actor' for t in data['topics'])
    assert json.loads(json.dumps(data))  # info is JSON-serializable


@pytest.mark.ros
@pytest.mark.parametrize('args, message', [
    ([], 'parameter bag_path is required'),
    (['-p', 'bag_path:=EXISTS'], 'exists; a bag is written into a new directory'),
    (['-p', 'bag_path:=NOPARENT/bag'], 'the folder of bag_path'),
    (['-p', 'bag_path:=NEW', '-p', "topics:=['(']"], 'no regular expression'),
])
def test_recorder_bad_parameters_are_one_line_errors(tmp_path, args, message):
    from uav_wet_ros.system.supervisor import executable
    args = [a.replace('EXISTS', str(tmp_path)).replace('NOPARENT', str(tmp_path / 'no' / 'pe'))
            .replace('NEW', str(tmp_path / 'new.bag')) for a in args]
    res = subprocess.run([str(executable('recorder')), '--ros-args', *args], env=ros_domain(),
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and 'Traceback' not in res.stderr
    assert not (tmp_path / 'new.bag').exists()


@pytest.mark.ros
def test_recorder_counts_and_skips_an_oversized_message(tmp_path):
    """#12, part 1: a message over the recorder's max_message_bytes (a forger's) is counted and
    logged, not written; the topic's other messages are."""
    import rclpy
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import UInt8MultiArray

    from uav_wet_ros.system.supervisor import executable
    from uav_wet_ros.wire.topics import qos_latched
    env, bag = ros_domain(), tmp_path / 'bag'
    msgs = [UInt8MultiArray(data=bytes(n)) for n in (10, 100_000, 20)]
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(env['ROS_DOMAIN_ID']))
    node = rclpy.create_node('forger', context=ctx)
    log = open(tmp_path / 'recorder.log', 'w')
    proc = subprocess.Popen([str(executable('recorder')), '--ros-args', '-p',
                             f'bag_path:={bag}', '-p', 'max_message_bytes:=2000'], env=env,
                            stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        pub = node.create_publisher(UInt8MultiArray, '/forge', qos_latched(8))
        for m in msgs:
            pub.publish(m)
        end = time.monotonic() + 30
        while 'not recorded' not in (tmp_path / 'recorder.log').read_text():
            assert time.monotonic() < end and proc.poll() is None, 'no oversized message seen'
            time.sleep(0.1)
        time.sleep(0.3)
        os.kill(proc.pid, signal.SIGINT)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    text = (tmp_path / 'recorder.log').read_text()
    assert proc.returncode == 0 and 'Traceback' not in text, text
    assert "not recorded for their size: {'/forge': 1}" in text
    from rosbags.rosbag2 import Reader
    with Reader(bag) as reader:
        got = [raw for conn, _, raw in reader.messages() if conn.topic == '/forge']
    assert [len(deserialize_message(raw, UInt8MultiArray).data) for raw in got] == [10, 20]


def test_up_refuses_an_existing_bag_and_bad_ports(tmp_path, capsys):
    assert cli(['up', '--policy', 'greedy', '--bag', str(tmp_path)]) == 2
    assert 'exists; a bag is written into a new directory' in capsys.readouterr().err
    assert cli(['up', '--policy', 'greedy', '--view', '--view-port', '70000']) == 2
    assert 'a TCP port is 1..65535' in capsys.readouterr().err
