"""The wire (uav_wet_ros.wire): the tagged array layout and its serialized fast path, the Fast DDS
profiles every node runs, trust by origin and the delivery of one sample through two readers."""
from __future__ import annotations

import math
import os

import numpy as np
import pytest

from uav_wet_ros.wire import arrays


def test_tagged_array_layout():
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


def _ros_distro() -> str:
    from importlib import metadata
    return 'kilted' if int(metadata.version('ros-rclpy').split('.')[0]) >= 9 else 'jazzy'


def test_fastdds_profiles_announce_often_and_are_the_nodes_defaults(monkeypatch):
    """The nodes' Fast DDS profiles (announcements every 1 s, not 3 s: a joining node is
    discovered within about a second; a killed one leaves the graph in 3 s), set by
    ``run_node`` unless the user named a profile file of their own: with discovery on this
    host (LOCALHOST, the default) the loopback-only one, with range SYSTEM_DEFAULT so that the
    rmw keeps its transports."""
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
            1, 0)
        assert int(disc.find('d:leaseDuration/d:sec', ns).text) == 3
    loop = ET.parse(itf.FASTDDS_LOOPBACK).getroot()
    assert [a.text for a in loop.iter('{http://www.eprosima.com}address')] == ['127.0.0.1'] * 3
    assert loop.find('.//d:useBuiltinTransports', ns).text == 'false'

    R, F = itf.RANGE_ENV, itf.profile_var({})
    assert F == itf.PROFILE_VARS[0 if _ros_distro() == 'kilted' else 1]  # Fast DDS 3 or 2
    assert itf.profile_var({'ROS_DISTRO': 'jazzy'}) == itf.PROFILE_VARS[1]
    Q = itf.QOS_FROM_XML_ENV  # the shipped profiles' reader memory policy holds
    here = {R: 'SYSTEM_DEFAULT', F: str(itf.FASTDDS_LOOPBACK), Q: '1'}
    assert itf.dds_environment({}) == here
    assert itf.dds_environment({R: 'LOCALHOST'}) == here
    assert itf.dds_environment({R: 'SUBNET'}) == {F: str(itf.FASTDDS_PROFILES), Q: '1'}
    assert itf.dds_environment({Q: '0'}) == {R: 'SYSTEM_DEFAULT', F: str(itf.FASTDDS_LOOPBACK)}
    for path in (itf.FASTDDS_PROFILES, itf.FASTDDS_LOOPBACK):
        root = ET.parse(path).getroot()
        policy = root.find('d:profiles/d:data_reader/d:historyMemoryPolicy', ns)
        assert policy is not None and policy.text == 'DYNAMIC'
        assert root.find('d:profiles/d:data_reader', ns).get('is_default_profile') == 'true'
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


def test_origin_pins_the_first_publisher_heard_until_it_leaves():
    """Trust by origin without DDS: the first sender is pinned; another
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


def test_origin_shuns_a_flooder_once_it_is_refused_at_the_flood_rate():
    """FLOOD_COUNT refusals of one publisher within FLOOD_WINDOW_S (FLOOD_PER_S a second) make
    it a flooder: its participant is ignored (here through a stand-in ignorer, once) and the log
    says so; a publisher refused more slowly, however long, or the pinned one however fast, is
    no flooder."""
    from types import SimpleNamespace

    from uav_wet_ros.wire.trust import FLOOD_COUNT, FLOOD_PER_S, FLOOD_WINDOW_S, Origin

    assert FLOOD_COUNT == round(FLOOD_PER_S * FLOOD_WINDOW_S) and FLOOD_COUNT >= 100
    now, calls, lines = [0.0], [], []
    node = SimpleNamespace(
        get_publishers_info_by_topic=lambda t: [SimpleNamespace(endpoint_gid=list(g))
                                                for g in (b'agent', b'forger', b'slow')],
        resolve_topic_name=lambda t: '/' + t,
        get_logger=lambda: SimpleNamespace(warning=lines.append),
        _uav_wet_ignorer=lambda gid: calls.append(gid) or True)
    o = Origin(node, 'uav0/observation', clock=lambda: now[0])
    assert o.allows(b'agent')
    for _ in range(3 * FLOOD_PER_S):
        assert o.allows(b'agent')  # the pinned publisher: never a flooder
    for i in range(10 * FLOOD_PER_S):  # 10 s at two thirds of the flood rate: no flood
        now[0] = i * 1.5 / FLOOD_PER_S
        assert not o.allows(b'slow')
    assert calls == [] and o.ignored == 0
    now[0] = 100.0
    for i in range(FLOOD_COUNT - 1):  # just under the count within one window
        now[0] = 100.0 + i * 0.99 * FLOOD_WINDOW_S / FLOOD_COUNT
        assert not o.allows(b'forger')
    assert calls == []
    assert not o.allows(b'forger')  # the FLOOD_COUNT-th within the window
    assert calls == [b'forger'] and o.ignored == 1 and len(lines) == 1
    assert 'ignored from now on' in lines[0] and b'forger'.hex() in lines[0]
    for i in range(3 * FLOOD_COUNT):  # what was on its way: refused, not ignored again
        now[0] = 101.0 + i * 0.1 * FLOOD_WINDOW_S / FLOOD_COUNT
        assert not o.allows(b'forger')
    assert calls == [b'forger'] and o.ignored == 1 and len(lines) == 1
    # without a usable ignorer (another RMW): said once, and the samples refused one by one
    node._uav_wet_ignorer = False
    for i in range(10 * FLOOD_COUNT):
        now[0] = 200.0 + i * 0.1 * FLOOD_WINDOW_S / FLOOD_COUNT
        assert not o.allows(b'other forger')
    assert o.ignored == 1 and len(lines) == 2 and 'could not ignore' in lines[-1]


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
