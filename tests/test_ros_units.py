"""Pieces of the ROS 2 nodes that need no running graph: the experience file, the world's command
bounds, the tagged array layout, the agent's UAV index, the model-parameter declaration and the
``uav-wet up`` command lines."""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest

from uav_wet.errors import UserError
from uav_wet.params import load_params, Params
from uav_wet.records.experience import ExperienceWriter, make_header, read_experience
from uav_wet_ros.system.up import commands, Config
from uav_wet_ros.wire import arrays

REPO = Path(__file__).resolve().parents[1]
TEST_PARAMS = str(REPO / 'params' / 'paper_test.yaml')
P = Params()


def record(params: Params, slot: int, run: int = 7, episode: int = 0) -> dict:
    u, m = params.scenario.n_uavs, params.obs_dim
    rng = np.random.default_rng(slot)
    return {'run': run, 'episode': episode, 'slot': slot, 'obs': rng.normal(size=(u, m)),
            'action': rng.normal(size=(u, 3)), 'reward': rng.normal(size=u),
            'next_obs': rng.normal(size=(u, m)), 'z': rng.random((u, u)),
            'next_z': rng.random((u, u)), 'terminated': 0.0, 'truncated': float(slot == 99),
            'substituted': np.zeros(u),
            'device_xy': rng.uniform(0, 200, (params.scenario.n_devices, 2))}


def test_experience_round_trip_and_torn_tail(tmp_path):
    path = tmp_path / 'x.uwx'
    w = ExperienceWriter(path, P)
    recs = [record(P, t) for t in range(5)]
    for r in recs:
        assert w.append(r)
    w.close()
    header, got = read_experience(path)
    assert header == dict(make_header(P), first_record=0)
    assert got['obs'].shape == (5, 2, 9) and got['z'].shape == (5, 2, 2)
    for name in ('obs', 'action', 'reward', 'next_obs', 'z', 'next_z', 'substituted',
                 'device_xy'):
        np.testing.assert_array_equal(got[name], np.stack([r[name] for r in recs]))
    np.testing.assert_array_equal(got['slot'], np.arange(5))

    with open(path, 'ab') as f:  # a crash in the middle of a record
        f.write(b'\0' * 100)
    assert read_experience(path)[1]['slot'].size == 5  # readers skip the torn tail
    w = ExperienceWriter(path, P)  # the writer cuts it off, knows what is there ...
    assert not w.append(recs[2])  # ... so a slot is never written twice
    assert w.append(record(P, 5))
    w.close()
    np.testing.assert_array_equal(read_experience(path)[1]['slot'], np.arange(6))


def test_experience_rotates_with_retention_and_reads_as_one(tmp_path):
    """#12, part 5: past ``segment_bytes`` the file becomes PATH.000001, ... and a new one
    begins; only the newest ``keep_segments`` stay, so the storage is bounded; readers read the
    segments and PATH as one sequence, with the global index of its first record; a reopened
    writer continues the numbering and still refuses a recent slot of a segment."""
    from uav_wet.records.experience import segments

    probe = ExperienceWriter(tmp_path / 'probe.uwx', P)
    empty, width = probe.size, probe.width
    probe.close()
    path = tmp_path / 'x.uwx'
    w = ExperienceWriter(path, P, segment_bytes=empty + 4 * width, keep_segments=2)
    for t in range(22):
        assert w.append(record(P, t))
    w.close()
    assert w.rotations == 5  # 4 records a file: 5 full ones, 2 records in PATH
    assert [p.name for p in segments(path)] == ['x.uwx.000004', 'x.uwx.000005']
    total = sum(p.stat().st_size for p in [*segments(path), path])
    assert total <= 3 * (empty + 4 * width)
    header, got = read_experience(path)
    assert header['first_record'] == 12
    np.testing.assert_array_equal(got['slot'], np.arange(12, 22))
    np.testing.assert_array_equal(got['obs'][0], record(P, 12)['obs'])

    w = ExperienceWriter(path, P, segment_bytes=empty + 4 * width, keep_segments=2)
    assert not w.append(record(P, 21)) and not w.append(record(P, 13))  # PATH's, a segment's
    for t in range(22, 25):
        assert w.append(record(P, t))
    w.close()
    assert [p.name for p in segments(path)] == ['x.uwx.000005', 'x.uwx.000006']
    header, got = read_experience(path)
    np.testing.assert_array_equal(got['slot'], np.arange(16, 25))
    assert header['first_record'] == 16
    (tmp_path / 'x.uwx.000006').unlink()  # a hole in the sequence is named
    with pytest.raises(UserError, match='a segment missing'):
        read_experience(path)
    with pytest.raises(UserError, match='must be >= 0'):
        ExperienceWriter(path, P, segment_bytes=-1)


def test_experience_refuses_another_scenario(tmp_path):
    path = tmp_path / 'x.uwx'
    ExperienceWriter(path, P).close()
    other = P.replace(scenario={'n_uavs': 3})
    with pytest.raises(UserError, match='another scenario'):
        ExperienceWriter(path, other)
    path.write_bytes(b'not an experience file')
    with pytest.raises(UserError, match='bad magic'):
        read_experience(path)


def test_experience_writer_memory_is_bounded(tmp_path, monkeypatch):
    """#12: the writer remembers only the latest KEYS_KEPT slots (flat memory over a long run;
    a recent duplicate is still refused), also when it reopens a longer file."""
    from uav_wet.records import experience

    monkeypatch.setattr(experience, 'KEYS_KEPT', 4)
    path = tmp_path / 'x.uwx'
    w = ExperienceWriter(path, P)
    for t in range(10):
        assert w.append(record(P, t))
    assert len(w.recent) == 4 and not w.append(record(P, 8))
    w.close()
    w = ExperienceWriter(path, P)
    assert w.existing == 10 and w.recent.keys() == {(7, 0, t) for t in range(6, 10)}
    assert not w.append(record(P, 9)) and w.append(record(P, 10))
    w.close()
    assert read_experience(path)[1]['slot'].size == 11


def test_recent_keys_equal_a_set_of_the_latest_keys():
    """#12: the writer's fixed-size key memory answers exactly as a set of the latest
    ``capacity`` keys, through collisions, wrap-around and deletions (random keys, seed 0),
    and allocates nothing after construction."""
    from collections import deque

    from uav_wet.records.experience import RecentKeys

    rng = np.random.default_rng(0)
    for capacity in (1, 3, 8, 50):
        recent, order = RecentKeys(capacity), deque()
        tables = recent.table.__array_interface__['data'][0], recent.ring.nbytes
        for _ in range(3000):
            key = tuple(int(v) for v in rng.integers(0, [3, 4, 3 * capacity]))
            assert (key in recent) == (key in order)
            assert recent.add(key) == (key not in order)
            if key not in order:
                order.append(key)
                if len(order) > capacity:
                    order.popleft()
            assert len(recent) == len(order)
        assert recent.keys() == set(order)
        assert (recent.table.__array_interface__['data'][0], recent.ring.nbytes) == tables


@pytest.mark.parametrize('case', ['huge header length', 'zero record size', 'not an object',
                                  'fields of the wrong kind'])
def test_malformed_experience_headers_are_one_line_errors(tmp_path, case):
    """#12: each ends in a UserError naming the file, for readers and the writer."""
    import json
    import struct

    from uav_wet.records.experience import MAGIC

    path = tmp_path / 'x.uwx'
    header = make_header(P)
    if case == 'huge header length':
        path.write_bytes(MAGIC + struct.pack('<Q', 1 << 40) + b'{}')
    else:
        header = {'zero record size': {**header, 'record_values': 0},
                  'not an object': [1, 2], 'fields of the wrong kind': {
                      **header, 'fields': [['run', 'x']]}}[case]
        text = json.dumps(header).encode()
        path.write_bytes(MAGIC + struct.pack('<Q', len(text)) + text)
    for read in (read_experience, lambda p: ExperienceWriter(p, P)):
        with pytest.raises(UserError, match=r"x\.uwx'") as exc:
            read(path)
        assert '\n' not in str(exc.value)


def test_enforce_bounds():
    from uav_wet_ros.world.commands import enforce_bounds
    inside = np.array([12.5, -math.pi, 0.0])
    clean, changed = enforce_bounds(inside, 20.0)
    assert not changed and clean.tobytes() == inside.tobytes()  # bit for bit
    for bad, want in (([-1.0, 0.5, 0.2], [0.0, 0.5, 0.2]), ([25.0, 0.5, 0.2], [20.0, 0.5, 0.2]),
                      ([5.0, 3 * math.pi / 2, 0.2], [5.0, -math.pi / 2, 0.2]),
                      ([5.0, 0.5, -7.0], [5.0, 0.5, -1.0]), ([1e300, -1e3, 1e300],
                                                             [20.0, math.remainder(-1e3,
                                                                                   2 * math.pi),
                                                              1.0])):
        clean, changed = enforce_bounds(np.array(bad), 20.0)
        assert changed
        np.testing.assert_allclose(clean, want, rtol=0, atol=1e-12)
        assert -math.pi <= clean[1] <= math.pi


def test_tagged_array_layout():
    from uav_wet_ros.wire import arrays
    values = np.arange(12.0).reshape(4, 3)
    msg = arrays.tagged_array((5, 2, 9), values, ('uav', 'action'))
    assert msg.layout.data_offset == 3
    assert [(d.label, d.size, d.stride) for d in msg.layout.dim] == [('uav', 4, 12),
                                                                      ('action', 3, 3)]
    tag, data = arrays.untag(msg, 12)
    assert tag == (5, 2, 9) and np.array_equal(data.reshape(4, 3), values)
    assert arrays.untag(msg, 11) is None  # wrong length
    msg.data[1] = 0.5
    assert arrays.untag(msg, 12) is None  # a tag that is not an integer
    assert list(arrays.plain_array(np.array([1.0, 2.0]), 'device').data) == [1.0, 2.0]
    for bad in (math.nan, math.inf):
        msg.data[1] = bad
        assert arrays.untag(msg, 12) is None


@pytest.mark.parametrize('shape,labels,tag', [
    ((4, 43), ('uav', 'state'), (1_234_567, 8, 99)), ((43,), ('state',), (5, 0, 0)),
    ((3,), ('action',), (2**31 - 1, 10**6, 7)), ((1,), ('device',), None),
    ((20,), ('device',), None), ((2, 4), ('uav', 'xy_battery_and_more'), (1, 2, 3))])
def test_packed_arrays_are_what_rclpy_serializes_and_read_back_the_same(shape, labels, tag):
    """The serialized fast path (arrays.py) against rclpy's serializer and deserializer."""
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import Float64MultiArray

    from uav_wet_ros.wire import arrays
    rng = np.random.default_rng(len(labels[-1]))
    values = rng.normal(size=shape) * 1e3
    msg = (arrays.tagged_array(tag, values, labels) if tag is not None
           else arrays.plain_array(values, labels[0]))
    data = arrays.packed(values, labels, tag)
    assert deserialize_message(data, Float64MultiArray) == msg
    assert len(data) == len(serialize_message(msg))
    assert arrays.packed(values, labels, tag) == data  # no stray padding bytes: reproducible
    unpack = arrays.Unpacker()
    first, second = unpack(data), unpack(data)
    assert (unpack.slow, unpack.fast) == (1, 1)
    assert isinstance(first, Float64MultiArray) and isinstance(second, arrays.Unpacked)
    assert second.layout.data_offset == first.layout.data_offset
    assert second.data.dtype == np.float64 and second.data.flags.writeable
    assert second.data.tobytes() == np.asarray(first.data).tobytes()
    if tag is not None:
        (got_tag, got), (want_tag, want) = arrays.untag(second, values.size), \
            arrays.untag(first, values.size)
        assert got_tag == want_tag == tag and np.array_equal(got, want)
    # Another message of the layout, other numbers: fast; from rclpy's serializer (alignment
    # padding as it found the buffer, so maybe another prefix): right either way.
    assert np.array_equal(unpack(arrays.packed(values + 1, labels, tag)).data[-values.size:],
                          (values + 1).ravel())
    assert unpack.fast == 2
    other = serialize_message(msg)
    assert np.asarray(unpack(other).data).tobytes() == np.asarray(msg.data).tobytes()


def test_unpacker_takes_only_known_prefixes_and_forgets_the_oldest():
    from std_msgs.msg import Float64MultiArray

    from uav_wet_ros.wire import arrays
    from uav_wet_ros.wire.decode import decode_bounded
    unpack = arrays.Unpacker(keep=2)
    v = np.arange(6.0)
    layouts = [arrays.packed(v, (lab,), (1, 2, 3)) for lab in ('a', 'b', 'c')]
    for data in layouts:
        unpack(data)
    assert unpack.slow == 3 and len(unpack.known) == 2
    assert isinstance(unpack(layouts[2]), arrays.Unpacked)
    assert isinstance(unpack(layouts[0]), Float64MultiArray)  # forgotten, the slow way again
    # Same length, one byte of the prefix changed (data_offset 3 -> 0): not the known layout.
    forged = bytearray(layouts[2])
    at = bytes(forged).index(np.array([3, 9], '<u4').tobytes())  # data_offset, len(data)
    forged[at] = 0
    got = unpack(bytes(forged))
    assert isinstance(got, Float64MultiArray) and got.layout.data_offset == 0
    assert arrays.untag(got, 6) is None
    # Cut short or garbage: refused by the deserializer, never taken as a layout.
    assert decode_bounded(layouts[1][:-5], Float64MultiArray, 10_000) == (None, 'undecodable')
    assert decode_bounded(b'\x00\x01\x00\x00' + b'\xff' * 60, Float64MultiArray, 10_000) \
        == (None, 'undecodable')
    assert decode_bounded(layouts[1], Float64MultiArray, 50) == (None, 'oversized')


@pytest.mark.parametrize('ns,given,want', [('/uav0', -1, 0), ('/uav1', -1, 1),
                                           ('/sim3/uav1', -1, 1), ('/', 1, 1)])
def test_uav_index(ns, given, want):
    from uav_wet_ros.uav_agent import uav_index
    assert uav_index(ns, given, 2) == want


@pytest.mark.parametrize('ns,given,match', [('/', -1, 'namespace'), ('/uav2', -1, 'out of range'),
                                            ('/uavx', -1, 'namespace'), ('/', 5, 'out of range')])
def test_uav_index_refused(ns, given, match):
    from uav_wet_ros.uav_agent import uav_index
    with pytest.raises(UserError, match=match):
        uav_index(ns, given, 2)


@pytest.mark.ros
def test_declared_model_params_match_the_file(monkeypatch):
    """``--params-file`` overrides arrive as dotted parameters; the node rebuilds the very
    Params the core reads from the same file (every key declared, nothing else needed)."""
    import os

    import rclpy
    from rclpy.node import Node

    from uav_wet.params import ParamError
    from uav_wet_ros.parameters import declare_model_params, NODE_OPTIONS
    path = REPO / 'params' / 'paper_train.yaml'
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    for extra, error in ((['-p', 'scenario.n_slots:=7'], None),
                         (['-p', 'scenario.n_slotz:=7'], 'n_slotz'),
                         (['-p', 'senario.n_slots:=7'], 'senario')):
        ctx = rclpy.Context()
        rclpy.init(args=['x', '--ros-args', '--params-file', str(path), *extra], context=ctx,
                   domain_id=os.getpid() % 100 + 1)
        try:
            node = Node('probe', context=ctx, **NODE_OPTIONS)
            if error is not None:  # a misspelt key or group is named, not ignored
                with pytest.raises(ParamError, match=error):
                    declare_model_params(node)
                continue
            got = declare_model_params(node)
            want = load_params(path).replace(scenario={'n_slots': 7})
            assert got == want
            names = {p for p in node.list_parameters([], 0).names if '.' in p}
            assert len(names) == sum(len(v) for v in P.to_dict().values())
            assert node.describe_parameter('scenario.n_slots').read_only
            node.destroy_node()
        finally:
            rclpy.shutdown(context=ctx)


def test_up_commands_start_the_graph(tmp_path):
    cfg = Config(params_file=str(REPO / 'params' / 'paper_test.yaml'), policy='hover', seed=3,
                 record=str(tmp_path / 'ep.npz'), experience=str(tmp_path / 'x.uwx'))
    cmds = commands(cfg)
    assert list(cmds) == ['world', 'uav0', 'uav1', 'controller']
    assert cmds['uav1'][1:6] == ['--ros-args', '-r', '__node:=uav_agent', '-r', '__ns:=/uav1']
    assert 'policy:="hover"' in cmds['uav0'] and 'seed:=3' in cmds['world']
    assert all(Path(c[0]).name in ('world_sim', 'uav_agent', 'central_controller')
               for c in cmds.values())
    with pytest.raises(UserError, match='--n-uavs 3'):
        commands(Config(params_file=cfg.params_file, policy='hover', n_uavs=3))
    assert list(commands(Config(params_file=cfg.params_file, policy='hover',
                                experience=''))) == ['world', 'uav0', 'uav1']


def _ros_distro() -> str:
    from importlib import metadata
    return 'kilted' if int(metadata.version('ros-rclpy').split('.')[0]) >= 9 else 'jazzy'


def test_fastdds_profiles_announce_often_and_are_the_nodes_defaults(monkeypatch):
    """The nodes' Fast DDS profiles (a joining node is discovered in < 1 s, not up to 3 s; a
    killed one leaves the graph in 3 s), set by ``run_node`` unless the user named a profile
    file of their own: with discovery on this host (LOCALHOST, the default) the loopback-only
    one, with range SYSTEM_DEFAULT so that the rmw keeps its transports (#12, part 6)."""
    import xml.etree.ElementTree as ET

    from uav_wet_ros.node import run_node
    from uav_wet_ros.wire import dds as itf
    ns = {'d': 'http://www.eprosima.com'}
    for path in (itf.FASTDDS_PROFILES, itf.FASTDDS_LOOPBACK):
        part = ET.parse(path).getroot().find('d:profiles/d:participant', ns)
        assert part is not None and part.get('is_default_profile') == 'true'
        disc = part.find('d:rtps/d:builtin/d:discovery_config', ns)
        period = disc.find('d:leaseAnnouncement', ns)
        assert (int(period.find('d:sec', ns).text), int(period.find('d:nanosec', ns).text)) == (
            0, 250_000_000)
        assert int(disc.find('d:leaseDuration/d:sec', ns).text) == 3
    loop = ET.parse(itf.FASTDDS_LOOPBACK).getroot()
    assert [a.text for a in loop.iter('{http://www.eprosima.com}address')] == ['127.0.0.1'] * 3
    assert loop.find('.//d:useBuiltinTransports', ns).text == 'false'

    R, F = itf.RANGE_ENV, itf.profile_var({})
    assert F == itf.PROFILE_VARS[0 if _ros_distro() == 'kilted' else 1]  # Fast DDS 3 or 2
    assert itf.profile_var({'ROS_DISTRO': 'jazzy'}) == itf.PROFILE_VARS[1]
    here = {R: 'SYSTEM_DEFAULT', F: str(itf.FASTDDS_LOOPBACK)}
    assert itf.dds_environment({}) == here
    assert itf.dds_environment({R: 'LOCALHOST'}) == here
    assert itf.dds_environment({R: 'SUBNET'}) == {F: str(itf.FASTDDS_PROFILES)}
    assert itf.dds_environment({R: 'LOCALHOST', F: '/mine.xml'}) == {}
    for var in itf.PROFILE_VARS:  # a profile of the user's, under either name, is theirs
        assert itf.dds_environment({var: '/mine.xml'}) == {}
    assert itf.dds_environment({'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}) == {
        F: str(itf.FASTDDS_PROFILES)}

    def no_init(*args, **kwargs):
        raise RuntimeError('stop before rclpy.init')

    import rclpy
    monkeypatch.setattr(rclpy, 'init', no_init)
    for rng, given, want in (('SUBNET', None, str(itf.FASTDDS_PROFILES)),
                             ('LOCALHOST', None, str(itf.FASTDDS_LOOPBACK)),
                             ('LOCALHOST', '/mine.xml', '/mine.xml')):
        monkeypatch.setenv(R, rng)
        for var in itf.PROFILE_VARS:
            # set first: monkeypatch records (and undoes) no delenv of an absent variable, and
            # run_node sets it in os.environ (it leaked into the later tests' `uav-wet up`)
            monkeypatch.setenv(var, '')
            monkeypatch.delenv(var)
        if given is not None:
            monkeypatch.setenv(F, given)
        assert run_node('test', lambda: None, ['x']) == 2  # the RuntimeError
        assert os.environ[F] == want


def _broadcast(params, version: int, run: int = 1, explore: str = 'actor', seed: int = 0):
    import torch

    from uav_wet.act.weights import encode_weights
    from uav_wet.marl.export import actor_arrays, policy_config
    from uav_wet.marl.networks import Actor, ObsConfig

    torch.manual_seed(seed)
    obs = ObsConfig.from_params(params)
    actor = Actor(params.scenario.n_uavs, obs.dim, (8, 8), params.scenario.max_speed)
    config = policy_config(actor, obs, {'params_digest': params.digest()})
    return encode_weights(config, actor_arrays(actor), version, run, explore)


def test_agent_decider_explores_in_training_and_switches_versions():
    from uav_wet.sim import VecEnv
    from uav_wet_ros.uav_agent import ActorDecider

    params = load_params(REPO / 'params' / 'paper_test.yaml')
    env = VecEnv(params, 1, seed=0)
    obs, dev = env.reset()[0, 1], env.device_xy[0]
    train = ActorDecider('', params, 1, explore=True, seed=3)
    assert not train.ready
    assert train.set_weights(_broadcast(params, 1, explore='uniform')) == 1
    uniform = np.stack([train(obs, dev, 0, None) for _ in range(200)])
    assert uniform[:, 0].min() < 2.0 and uniform[:, 0].max() > 18.0  # speeds over [0, V_max]
    assert train.set_weights(_broadcast(params, 2)) == 2
    sampled = np.stack([train(obs, dev, 0, None) for _ in range(50)])
    assert np.unique(sampled[:, 0]).size == 50  # a stochastic actor
    assert train.set_weights(_broadcast(params, 1)) == 2  # an older version of the run: ignored
    assert train.set_weights(_broadcast(params, 1, run=2)) == 1  # a new training run
    evaluation = ActorDecider('', params, 1, explore=False)
    evaluation.set_weights(_broadcast(params, 5))
    a, b = evaluation(obs, dev, 0, None), evaluation(obs, dev, 0, None)
    np.testing.assert_array_equal(a, b)  # deterministic
    np.testing.assert_array_equal(a, evaluation.actor.act_one(1, obs, dev))
    other = params.replace(scenario={'n_devices': 4})
    with pytest.raises(UserError, match='another scenario'):
        evaluation.set_weights(_broadcast(other, 6))
    assert evaluation.version == 5


def _forged(params, version: int = 1, run: int = 1, config=None, arrays=None):
    """A broadcast with the given config and/or arrays in place of the real ones."""
    from safetensors.numpy import load

    from uav_wet.act.weights import decode_weights, encode_weights

    real = decode_weights(_broadcast(params, version, run))
    return encode_weights(real.config if config is None else config,
                          dict(load(_broadcast(params, version, run))) if arrays is None
                          else arrays, version, run)


def test_agent_refuses_forged_broadcasts_and_never_raises():
    """Forged /training/actor messages (#12): each is refused with a UserError naming what is
    wrong, the actor in use stays; the node's callback counts it and never raises."""
    import copy
    from types import SimpleNamespace

    from safetensors.numpy import load
    from std_msgs.msg import UInt8MultiArray

    from uav_wet.act.weights import decode_weights, MAX_BYTES
    from uav_wet_ros.uav_agent import ActorDecider, UavAgent

    params = load_params(REPO / 'params' / 'paper_test.yaml')
    agent = ActorDecider('', params, 0, explore=True, max_step=10)
    assert agent.set_weights(_broadcast(params, 1)) == 1
    config = decode_weights(_broadcast(params, 1)).config
    arrays = dict(load(_broadcast(params, 1)))
    two = copy.deepcopy(config)
    two['scenario']['n_uavs'] = 'two'
    nan = {k: v.copy() for k, v in arrays.items()}
    next(iter(nan.values())).flat[0] = np.nan
    cases = {
        'empty config': (_forged(params, 2, config={}), 'bad scenario'),
        'n_uavs "two"': (_forged(params, 2, config=two), 'bad scenario'),
        'NaN weights': (_forged(params, 2, arrays=nan), 'non-finite'),
        'a far version': (_broadcast(params, 10**15), 'max_version_step'),
        'missing layer': (_forged(params, 2, arrays={'x': np.zeros(3, np.float32)}),
                          'do not match'),
        'no safetensors': (b'\x07' * 64, 'not an actor-weights message'),
    }
    for name, (data, why) in cases.items():
        with pytest.raises(UserError, match=why):
            agent.set_weights(data)
        assert (agent.version, agent.run) == (1, 1), name
    with pytest.raises(UserError, match='bytes refused'):
        agent.set_weights(b'\x00' * (MAX_BYTES + 1))
    # the node's callback: counted and logged, no exception whatever the bytes
    logged = []
    node = SimpleNamespace(decide=agent, weights_refused=0, get_logger=lambda: SimpleNamespace(
        error=lambda m, **kw: logged.append(m)))
    for data, _ in cases.values():
        UavAgent._on_weights(node, UInt8MultiArray(data=data))
    assert node.weights_refused == len(cases) == len(logged) and agent.version == 1
    assert agent.set_weights(_broadcast(params, 11)) == 11  # within max_step: taken
    agent.set_weights = lambda data: 1 / 0  # a bug or a case not foreseen: still no raise
    UavAgent._on_weights(node, UInt8MultiArray(data=b'x'))
    assert node.weights_refused == len(cases) + 1 and 'ZeroDivisionError' in logged[-1]


def test_up_train_commands(tmp_path):
    from uav_wet_ros.system.graph import ros_literal
    from uav_wet_ros.system.up import parse_train_params

    cmds = commands(Config(params_file=str(REPO / 'params' / 'paper_test.yaml'), policy='',
                           train=True, sims=2, out=str(tmp_path / 'r'),
                           train_params=['width:=64', 'train-xi2:=1e-6', 'method:=magrl-hoe']))
    assert sorted(cmds) == ['controller', 'sim0_uav0', 'sim0_uav1', 'sim1_uav0', 'sim1_uav1',
                            'world0', 'world1']
    assert '__ns:=/sim1/uav0' in cmds['sim1_uav0'] and 'mode:="train"' in cmds['sim1_uav0']
    w1 = cmds['world1']
    # The worlds run the scenario file's reward; the controller learns from its training one.
    assert not any(a.startswith('reward.') for a in w1)
    assert '__ns:=/sim1' in w1
    ctrl = ' '.join(cmds['controller'])
    assert "sims:=['/sim0', '/sim1']" in ctrl.replace('"', "'")
    assert 'train.width:=64' in ctrl and 'train.method:="magrl-hoe"' in ctrl
    assert ros_literal(1e-6) == '1.0e-06' and ros_literal(2.0) == '2.0' and ros_literal(3) == '3'
    seeded = commands(Config(params_file=str(REPO / 'params' / 'paper_test.yaml'), policy='',
                             train=True, sims=1, seed=3))
    assert 'seed:=10000003' in seeded['world0'] and 'seed:=3000' in seeded['sim0_uav1']
    assert 'train.seed:=3' in seeded['controller']  # one seed for the whole run
    recipe = commands(Config(params_file=str(REPO / 'params' / 'paper_test.yaml'), policy='',
                             train=True, sims=1, recipe='smoke', train_params=['width:=24']))
    ctrl = ' '.join(recipe['controller'])
    assert 'train.actor:="choice"' in ctrl and 'train.choice_hidden:=16' in ctrl
    assert 'train.width:=24' in ctrl and 'train.recipe:="smoke"' in ctrl
    with pytest.raises(UserError, match="unknown setting 'widht' .did you mean width"):
        parse_train_params(['widht:=3'])
    with pytest.raises(UserError, match='NAME:=VALUE'):
        parse_train_params(['width=3'])
    with pytest.raises(UserError, match='width must be int'):
        parse_train_params(['width:=wide'])
    with pytest.raises(UserError, match='set by the controller'):
        parse_train_params(['out:=elsewhere'])
    with pytest.raises(UserError, match='at least 1'):
        commands(Config(params_file=str(REPO / 'params' / 'paper_test.yaml'), policy='',
                        train=True, sims=0))


def test_launch_files_compile_and_build_their_nodes_from_the_graph():
    """Without the launch tools (not on PyPI; test_ros_cli compares the evaluated launch files
    with uav-wet up): each launch file compiles and takes its nodes from
    uav_wet_ros.system.graph."""
    launch = REPO / 'ros2_ws' / 'src' / 'uav_wet_bringup' / 'launch'
    for name, fn in (('system.launch.py', 'system_nodes'), ('train.launch.py', 'training_nodes')):
        text = (launch / name).read_text()
        compile(text, name, 'exec')
        assert f'graph.launch_nodes(graph.{fn}(' in text, name


def test_graph_describes_the_system_and_training_nodes(tmp_path):
    from uav_wet_ros.system import graph
    specs = graph.system_nodes(TEST_PARAMS, 'hover', seed=4, experience_path='x.uwx')
    assert [(s.key, s.executable, s.namespace) for s in specs] == [
        ('world', 'world_sim', ''), ('uav0', 'uav_agent', 'uav0'), ('uav1', 'uav_agent', 'uav1'),
        ('controller', 'central_controller', '')]
    assert [s.key for s in specs if s.ends_system] == ['world']
    assert specs[0].parameters['wait_for_controller'] is True
    assert specs[2].parameters == {'policy': 'hover', 'seed': 4}
    with pytest.raises(UserError, match='--n-uavs 0'):
        graph.system_nodes(TEST_PARAMS, 'hover', n_agents=0)
    train = graph.training_nodes(TEST_PARAMS, sims=2, seed=5, world_parameters={'x': 1})
    assert [s.key for s in train if s.ends_system] == ['controller']
    assert [s.parameters['seed'] for s in train if s.executable == 'world_sim'] == [
        graph.world_seed(0, 5), graph.world_seed(1, 5)] == [10_000_005, 20_000_005]
    assert train[-1].parameters['sims'] == ['/sim0', '/sim1'] and train[1].namespace == 'sim0/uav0'
    assert all(s.parameters['x'] == 1 for s in train if s.executable == 'world_sim')
    with pytest.raises(UserError, match='every|each'):
        graph.training_nodes(TEST_PARAMS, n_uavs=1)
    assert graph.parse_assignment('slot_timeout:=0.5', '--world-param') == ('slot_timeout', 0.5)
    assert graph.parse_assignment("sims:=['/a']", '-p') == ('sims', ['/a'])
    for bad in ('slot_timeout', 'x:={a: 1}', 'x:=[1, [2]]', ':=3'):
        with pytest.raises(UserError, match='--world-param'):
            graph.parse_assignment(bad, '--world-param')
    assert graph.launch_bool('True', 'x') is True and graph.launch_int('', 'n') is None
    with pytest.raises(UserError, match='n_uavs'):
        graph.launch_int('two', 'n_uavs')


def test_throttle_logs_first_then_once_per_period_with_the_count():
    from uav_wet_ros.node import Throttle
    th = Throttle(5.0)
    assert th.allow('a', 0.0) == 0  # the first: logged, nothing held back
    assert th.allow('a', 1.0) is None and th.allow('a', 4.9) is None
    assert th.allow('b', 2.0) == 0  # keys are apart
    assert th.allow('a', 5.0) == 2  # logged, with the two held back
    assert th.allow('a', 6.0) is None
    assert Throttle(0.0).allow('a', 0.0) == 0 and Throttle(0.0).allow('a', 0.0) == 0


def test_deliveries_count_a_sample_once_across_readers():
    from uav_wet_ros.node import Deliveries
    d = Deliveries(keep=2)

    def info(gid: bytes | None, stamp: int, seq):  # rclpy 9 gives the gid, rclpy 7 does not
        out = {'source_timestamp': stamp, 'publication_sequence_number': seq}
        return out if gid is None else {**out, 'publisher_gid': {'data': gid}}
    assert d.first(info(b'p1', 10, 1)) and not d.first(info(b'p1', 10, 1))
    assert d.first(info(b'p2', 10, 1)) and d.first(info(b'p1', 11, 2))  # another one
    assert d.first(info(b'p1', 10, 1))  # forgotten after `keep` newer ones
    assert d.first(info(None, 12, 3)) and not d.first(info(None, 12, 3))  # Jazzy's info
    assert d.first(info(None, 13, 3))  # another write of another publisher
    assert d.first(None) and d.first(None)  # no message info: nothing to compare, all taken
    assert d.first(info(b'p1', 14, None)) and d.first(info(b'p1', 14, None))


def test_live_parameters_validate_then_apply():
    """``declare(..., apply=...)``: live, checked at start and on every set (all or nothing);
    without ``apply``: read-only. A fake node stands in for rclpy's."""
    from types import SimpleNamespace

    from uav_wet_ros import parameters as prm


    class FakeNode:
        def __init__(self, overrides):
            self.overrides, self.declared, self.callbacks = overrides, {}, []

        def has_parameter(self, name):
            return name in self.declared

        def declare_parameter(self, name, default, desc):
            self.declared[name] = desc
            return SimpleNamespace(value=self.overrides.get(name, default))

        def add_on_set_parameters_callback(self, cb):
            self.callbacks.append(cb)

    applied = []
    node = FakeNode({'rate': 4.0})
    assert prm.declare(node, 'seed', 0, 'the seed', bounds=(0, prm.INT_MAX)) == 0
    assert node.declared['seed'].read_only and not node.callbacks
    r, = node.declared['seed'].integer_range
    assert (r.from_value, r.to_value, r.step) == (0, 2**63 - 1, 1)
    assert prm.declare(node, 'wait', 5.0, 's', bounds=(0.0, math.inf)) == 5.0
    r, = node.declared['wait'].floating_point_range
    assert (r.from_value, r.to_value) == (0.0, math.inf)
    assert prm.declare(node, 'rate', 10.0, 'slots/s', constraints='> 0',
                       check=prm.positive('slots/s'), apply=applied.append) == 4.0
    assert not node.declared['rate'].read_only
    assert node.declared['rate'].additional_constraints == '> 0'
    cb, = node.callbacks
    p = lambda name, value: SimpleNamespace(name=name, value=value)  # noqa: E731
    res = cb([p('rate', 20.0), p('rate', -1.0)])
    assert not res.successful and 'must be > 0 slots/s' in res.reason and applied == []
    assert cb([p('rate', 20.0), p('other', 1)]).successful and applied == [20.0]
    with pytest.raises(UserError, match=r'parameter rate: value -2.0 is not allowed; must be > 0'):
        prm.declare(FakeNode({'rate': -2.0}), 'rate', 10.0, 'slots/s',
                    check=prm.positive('slots/s'), apply=applied.append)


def test_command_inbox_checks_counts_and_throttles_without_dds():
    """Every rule of the world's command inbox, fed plain messages (no DDS): the first valid
    command wins, clamped/refused/late/duplicate/malformed/missing counted per UAV, echoes of one
    sample through two readers taken once, warnings throttled per (fault, UAV)."""
    from std_msgs.msg import Float64MultiArray

    from uav_wet_ros.world.commands import CommandInbox
    now = [0.0]
    warned = []
    box = CommandInbox(2, 20.0, run=7, warn=warned.append, log_every_s=5.0,
                       clock=lambda: now[0])

    def cmd(ep, slot, *a, run=7):
        return arrays.tagged_array((run, ep, slot), np.array(a, dtype=float), ('action',))
    box.open_slot(0, 3)
    assert box.waiting() == [0, 1]
    info = {'source_timestamp': 1, 'publication_sequence_number': 1}
    assert box.receive(0, cmd(0, 3, 5.0, 0.5, 1.0), info)
    assert not box.receive(0, cmd(0, 3, 5.0, 0.5, 1.0), info)  # the other reader's copy
    assert not box.receive(0, cmd(0, 3, 6.0, 0.5, 1.0))  # duplicate: the first wins
    assert not box.receive(1, cmd(0, 2, 1.0, 0.0, 0.0))  # late
    assert not box.receive(1, cmd(0, 4, 1.0, 0.0, 0.0))  # not started: malformed
    assert not box.receive(1, Float64MultiArray(data=[1.0, 2.0]))  # malformed
    assert not box.receive(1, cmd(0, 3, 1.0, 0.0, 0.0, run=6))  # an earlier world: silent
    assert box.receive(1, cmd(0, 3, 99.0, 7.0, -3.0))  # clamped
    action, missing = box.close_slot(0.01)
    np.testing.assert_array_equal(action, [[5.0, 0.5, 1.0],
                                           [20.0, math.remainder(7.0, 2 * math.pi), -1.0]])
    assert missing.tolist() == [0, 0] and box.flags['clamped'].tolist() == [0, 1]
    assert {f: c for f, c in box.faults.items() if any(c)} == {
        'clamped': [0, 1], 'late': [0, 1], 'duplicate': [1, 0], 'malformed': [0, 2]}

    box.open_slot(0, 4)
    assert box.receive(0, cmd(0, 4, math.nan, 0.0, 1.0))  # refused: the safe action
    for t in range(5, 9):  # UAV 1 missing every slot, 1 s apart
        action, missing = box.close_slot(0.5)
        now[0] += 1.0
        box.open_slot(0, t)
    assert box.flags['refused'].tolist() == [0, 0]  # a new slot, new flags
    assert box.faults['missing'] == [3, 4] and box.faults['refused'] == [1, 0]
    missing_lines = [w for w in warned if 'uav1: no command' in w]
    assert len(missing_lines) == 1  # the first; the next three within 5 s held back
    now[0] += 5.0
    box.close_slot(0.5)
    assert 'more since the last message' in [w for w in warned if 'uav1: no command' in w][-1]
    box.shut()
    assert not box.receive(1, cmd(0, 8, 1.0, 0.0, 0.0))  # nothing open: malformed, counted


def test_executor_choice(monkeypatch):
    """Nodes that ask for it (every node of the graph, the world included) spin rclpy's C++
    events executor (in rclpy 9 and 7.1); any node with UAV_WET_EXECUTOR=single gets the Python
    single-threaded one."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from uav_wet_ros.node import _executor
    from uav_wet_ros.uav_agent import UavAgent
    from uav_wet_ros.world_sim import WorldSim

    assert UavAgent.EVENTS_EXECUTOR and WorldSim.EVENTS_EXECUTOR

    class Asks:
        EVENTS_EXECUTOR = True

    rclpy.init()
    try:
        monkeypatch.delenv('UAV_WET_EXECUTOR', raising=False)
        assert not isinstance(_executor(Asks(), SingleThreadedExecutor), SingleThreadedExecutor)
        assert isinstance(_executor(object(), SingleThreadedExecutor), SingleThreadedExecutor)
        monkeypatch.setenv('UAV_WET_EXECUTOR', 'single')
        assert isinstance(_executor(Asks(), SingleThreadedExecutor), SingleThreadedExecutor)
    finally:
        rclpy.shutdown()


def test_origin_pins_the_first_publisher_heard_until_it_leaves():
    """Trust by origin (#12, part 2) without DDS: the first sender is pinned; another
    publisher's samples are refused and counted, with one graph look for a new one and at most
    one per LOOK_PERIOD for one already refused; once the pinned one has left the graph, the
    next sender is pinned. No gid (rclpy 7): every sample is taken."""
    from types import SimpleNamespace

    from uav_wet_ros.wire.trust import LOOK_PERIOD, Origin, publisher_gid

    graph = [b'agent']
    looks = []
    now = [0.0]

    def info(gid):
        return {'publisher_gid': {'data': gid, 'implementation_identifier': 'x'}}

    def publishers(topic):
        looks.append(topic)
        return [SimpleNamespace(endpoint_gid=list(g)) for g in graph]
    node = SimpleNamespace(get_publishers_info_by_topic=publishers,
                           resolve_topic_name=lambda t: '/' + t)
    o = Origin(node, 'uav1/command', clock=lambda: now[0])
    assert o.topic == '/uav1/command'
    assert publisher_gid({'source_timestamp': 1}) is None and o.allows(None)
    assert o.allows(publisher_gid(info(b'agent'))) and looks == []  # first heard: pinned
    graph.append(b'forger')
    assert not o.allows(b'forger') and len(looks) == 1
    for _ in range(100):  # a flood: no graph look per sample
        assert not o.allows(b'forger')
    assert len(looks) == 1 and o.foreign == 101
    assert o.allows(b'agent')
    now[0] += LOOK_PERIOD
    assert not o.allows(b'forger') and len(looks) == 2  # still there: still refused
    graph[:] = [b'forger', b'restarted']  # the agent crashed; a new one and the forger
    now[0] += LOOK_PERIOD
    assert o.allows(b'restarted') and o.pinned == b'restarted'  # the next one heard from
    assert not o.allows(b'forger') and o.foreign == 103


def test_inbox_bounds_serialized_commands_before_decoding():
    """#12, part 1: the world takes commands as bytes; more than MAX_COMMAND_BYTES, or bytes
    that do not deserialize, are malformed (counted), never raised; true ones are taken."""
    from rclpy.serialization import serialize_message

    from uav_wet_ros.world.commands import CommandInbox, MAX_COMMAND_BYTES

    box = CommandInbox(1, 20.0, run=7, warn=lambda text: None)
    box.open_slot(0, 0)
    big = arrays.tagged_array((7, 0, 0), np.zeros(10_000), ('action',))
    assert len(serialize_message(big)) > MAX_COMMAND_BYTES
    assert not box.receive(0, serialize_message(big))
    assert not box.receive(0, b'\x00\x01\x02')
    assert box.faults['malformed'] == [2]
    good = arrays.tagged_array((7, 0, 0), np.array([3.0, 0.5, 1.0]), ('action',))
    assert len(serialize_message(good)) <= MAX_COMMAND_BYTES
    assert box.receive(0, serialize_message(good))
    assert box.close_slot(0.01)[0].tolist() == [[3.0, 0.5, 1.0]]


def test_inbox_counts_commands_from_another_publisher_as_foreign():
    from std_msgs.msg import Float64MultiArray  # noqa: F401 (the inbox takes its messages)

    from uav_wet_ros.world.commands import CommandInbox

    class Only:
        def __init__(self, gid):
            self.gid = gid

        def allows(self, gid):
            return gid is None or gid == self.gid

    box = CommandInbox(2, 20.0, run=7, warn=lambda text: None,
                       origins=[Only(b'a0'), Only(b'a1')])
    box.open_slot(0, 0)

    def cmd(v):
        return arrays.tagged_array((7, 0, 0), np.array([v, 0.0, 1.0]), ('action',))

    def info(gid, seq):
        return {'publisher_gid': {'data': gid}, 'source_timestamp': seq,
                'publication_sequence_number': seq}
    assert not box.receive(1, cmd(20.0), info(b'forger', 1))  # first, but not UAV 1's agent
    assert box.receive(1, cmd(3.0), info(b'a1', 2))
    assert box.receive(0, cmd(4.0), info(b'a0', 3))
    action, missing = box.close_slot(0.01)
    assert action[:, 0].tolist() == [4.0, 3.0] and missing.tolist() == [0, 0]
    assert box.faults['foreign'] == [0, 1]


def test_up_picks_a_free_domain_unless_given():
    """``uav-wet up`` without ROS_DOMAIN_ID or --domain-id takes a random domain of 1..101 that
    no participant of this host holds (#12, part 6); a given one is checked."""
    import socket

    from uav_wet.errors import UserError
    from uav_wet_ros.system.supervisor import domain_in_use, pick_domain

    assert pick_domain('7') == (7, False) and pick_domain('0') == (0, False)
    for bad in ('x', '233', '-1', '1.5'):
        with pytest.raises(UserError, match='0..232'):
            pick_domain(bad)
    held = []
    for d in range(1, 102):  # every domain but one held, as a participant 0 would hold it
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.bind(('127.0.0.1', 7410 + 250 * d))
        except OSError:
            s.close()
            continue
        held.append((d, s))
    try:
        assert held and all(domain_in_use(d) for d, _ in held)
        with pytest.raises(UserError, match='every domain id 1..101 is in use'):
            pick_domain(None)
        d, sock = held.pop()  # the only free one now: picked
        sock.close()
        assert not domain_in_use(d) and pick_domain(None) == (d, True)
        assert pick_domain('') == (d, True)
    finally:
        for _, s in held:
            s.close()


@pytest.mark.parametrize('name, args', [
    ('policy_test.xml', ['--policy', 'hover']),
    ('policy_train_2sims.xml', ['--train', '--sims', '2'])])
def test_shipped_sros2_policies_are_the_generated_ones(tmp_path, name, args):
    """docs/sros2/*.xml are what ``uav-wet up ... --sros2-policy`` writes for their graphs (the
    test scenario's evaluation graph; training with two simulators), so they stay current."""
    from uav_wet.cli import main

    out = tmp_path / name
    assert main(['up', *args, '--sros2-policy', str(out)]) == 0
    assert out.read_text() == (REPO / 'docs' / 'sros2' / name).read_text()
