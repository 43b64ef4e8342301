"""The DDS-free parts of world_sim: the slot gate (lockstep/realtime timing rules) and the display
publisher (pose, battery, markers only for topics with a subscriber)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('rclpy')  # the message classes come with the ROS 2 wheels

from builtin_interfaces.msg import Time  # noqa: E402
from geometry_msgs.msg import PoseStamped  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from sensor_msgs.msg import BatteryState  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

from uav_wet.params import load_params  # noqa: E402
from uav_wet_ros.wire import arrays  # noqa: E402
from uav_wet_ros.wire.cdr_template import CdrTemplate  # noqa: E402
from uav_wet_ros.world.display import (  # noqa: E402
    BATTERY_FIELDS,
    battery_message,
    battery_values,
    Display,
    MarkerBuilder,
    POSE_FIELDS,
    pose_message,
    pose_values,
)
from uav_wet_ros.world.slot_gate import SlotGate  # noqa: E402

pytestmark = pytest.mark.ros
PARAMS = Path(__file__).resolve().parents[1] / 'params' / 'paper_test.yaml'


def test_lockstep_gate_waits_for_answerable_uavs_and_times_slots():
    gate = SlotGate('lockstep', startup_timeout=30.0, slot_timeout=1.0, wait_for_controller=True)
    gate.open(0.0)
    assert gate.limit == 30.0
    no_controller, controller = (lambda: False), (lambda: True)
    # start-up: every UAV and, as asked, a controller
    assert not gate.answered({1}, lambda k: True, controller)
    assert not gate.answered(set(), lambda k: True, no_controller)
    assert gate.answered(set(), lambda k: True, controller)
    assert not gate.timed_out(26.9) and gate.timed_out(27.0)  # 0.9 of the limit
    assert gate.close(5.0) == (5.0, True)
    gate.open(5.0)  # slot 1: the start-up slot is not timed
    assert gate.limit == 1.0 and gate.stats()['slots_timed'] == 0
    assert not gate.answered({0}, lambda k: True, no_controller)  # 0 can still answer
    assert gate.answered({0}, lambda k: False, no_controller)  # a stopped agent: go on
    assert gate.answered(set(), lambda k: True, no_controller)  # the controller mattered once
    assert gate.close(5.25) == (0.25, False)
    gate.open(5.25)
    gate.close(5.75)
    gate.open(5.75)
    st = gate.stats()
    assert st['slots_timed'] == 2 and st['slots_per_s'] == pytest.approx(2 / 0.75)
    with pytest.raises(ValueError, match='allowed'):
        SlotGate('fast', 1.0, 1.0)


def test_durations_ring_keeps_the_latest_in_fixed_memory():
    """Slot and decision times are kept in a ring allocated once (the soak's flat RSS);
    the statistics are those of the latest ``keep`` durations."""
    from uav_wet_ros.node import Durations, percentiles_ms

    d = Durations(5)
    assert len(d) == 0 and percentiles_ms(d)['p50_ms'] is None
    ring = d._ring
    for t in range(1, 4):
        d.append(t / 1e3)
    assert d.values().tolist() == [1e-3, 2e-3, 3e-3]
    for t in range(4, 13):
        d.append(t / 1e3)
    assert len(d) == 5 and d.values().tolist() == [t / 1e3 for t in range(8, 13)]
    assert percentiles_ms(d) == pytest.approx(
        {'p50_ms': 10.0, 'p99_ms': 11.96, 'mean_ms': 10.0, 'max_ms': 12.0})
    assert d._ring is ring and ring.size == 5  # never reallocated


def test_realtime_gate_holds_only_the_start_up_slot():
    gate = SlotGate('realtime', startup_timeout=10.0, slot_timeout=1.0)
    gate.open(0.0)
    assert not gate.tick(0.1, {0}, lambda: False)  # a UAV has not answered slot 0 yet
    assert gate.tick(0.2, set(), lambda: False)  # every UAV has
    assert gate.tick(10.0, {0}, lambda: False)  # or the start-up time is over
    gate.close(0.2)
    gate.open(0.2)
    assert gate.tick(0.3, {0, 1}, lambda: False)  # later slots: whatever has arrived


class FakePub:
    def __init__(self, readers: int):
        self.readers, self.sent = readers, []

    def get_subscription_count(self) -> int:
        return self.readers

    def publish(self, msg) -> None:
        self.sent.append(msg)


def test_display_publishes_only_what_someone_reads():
    params = load_params(PARAMS)
    poses, bats, markers = [FakePub(1), FakePub(0)], [FakePub(0), FakePub(2)], FakePub(1)
    disp = Display(params, poses, bats, markers, show_markers=False)
    xy, dev = np.array([[10.0, 20.0], [30.0, 40.0]]), np.array([[0.0, 0.0], [5, 5], [9, 9]])
    args = (xy, np.array([100.0, 0.0]), np.array([0.0, math.pi / 2]), dev, np.zeros(3),
            np.ones(3), np.array([1.0, 0.0]))
    disp.publish(Time(sec=3, nanosec=5), *args)
    assert [len(p.sent) for p in (*poses, *bats, markers)] == [1, 0, 0, 1, 0]
    pose = deserialize_message(poses[0].sent[0], PoseStamped)  # published serialized
    assert (pose.pose.position.x, pose.header.stamp.sec, pose.header.stamp.nanosec) == (10, 3, 5)
    bat = deserialize_message(bats[1].sent[0], BatteryState)
    assert bat.location == 'uav1' and bat.power_supply_health == \
        bat.POWER_SUPPLY_HEALTH_DEAD  # B_u = 0
    disp.show_markers(True)
    disp.publish(Time(), *args)
    assert len(markers.sent) == 1
    sent = deserialize_message(markers.sent[0], MarkerArray)
    names = [m.ns for m in sent.markers]
    assert names.count('devices') == 3 and names.count('uavs') == 2
    discs = [m for m in sent.markers if m.ns == 'charging']
    assert [d.action for d in discs] == [discs[0].ADD, discs[0].DELETE]  # WET on for UAV 0 only


def _same(bytes_, msg) -> bool:
    """Serialized ``bytes_`` hold ``msg`` (compared as messages: float32 fields rounded as the
    wire rounds them, NaN equal to NaN through repr; serializations differ in padding)."""
    cls = type(msg)
    return repr(deserialize_message(bytes_, cls)) == \
        repr(deserialize_message(serialize_message(msg), cls))


def test_cdr_templates_fill_what_the_messages_hold():
    """The serialized display messages (a template with fields written in place) are the
    messages built field by field, for random states; every field of the template is found."""
    params = load_params(Path(__file__).resolve().parents[1] / 'params' / 'paper_train.yaml')
    u, n = params.scenario.n_uavs, params.scenario.n_devices
    rng = np.random.default_rng(7)
    builder = MarkerBuilder(params)
    disp = Display(params, [FakePub(1)] * u, [FakePub(1)] * u, FakePub(1))
    assert len(builder.template.fields) == 9 * (n + 2 * u)
    for _ in range(20):
        stamp = Time(sec=int(rng.integers(0, 2**31 - 1)), nanosec=int(rng.integers(0, 10**9)))
        state = (stamp, rng.uniform(-500, 500, (u, 2)), rng.uniform(0, 100, (n, 2)),
                 rng.uniform(0, 3, n), rng.uniform(0, 20, n), rng.integers(0, 2, u) * 1.0)
        assert _same(builder.serialized(*state), builder.build(*state))
        xy, heading, energy = rng.uniform(-500, 500, 2), rng.uniform(-4, 4), rng.uniform(-1, 9)
        assert _same(disp.pose.fill(pose_values(stamp, xy, heading)),
                     pose_message(stamp, xy, params.scenario.altitude, heading))
        k = int(rng.integers(u))
        assert _same(disp.battery[k].fill(battery_values(stamp, energy, 8.0)),
                     battery_message(stamp, k, energy, 8.0))
    # A field the template cannot fill in place is refused by name.
    with pytest.raises(ValueError, match=r"header\.frame_id: a field of type 'string'"):
        CdrTemplate(PoseStamped(), ['header.frame_id'])
    with pytest.raises(ValueError, match='bad field path'):
        CdrTemplate(PoseStamped(), ['pose.position[0]'])
    assert POSE_FIELDS[0] == BATTERY_FIELDS[0] == 'header.stamp.sec'


def test_pose_and_battery_messages():
    pose = pose_message(Time(), np.array([1.0, 2.0]), 5.0, math.pi)
    assert (pose.pose.position.z, pose.header.frame_id) == (5.0, 'world')
    assert pose.pose.orientation.z == pytest.approx(1.0) and abs(pose.pose.orientation.w) < 1e-12
    bat = battery_message(Time(), 3, 50.0, 200.0)
    assert bat.percentage == pytest.approx(0.25) and math.isnan(bat.voltage)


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


def test_inbox_bounds_serialized_commands_before_decoding():
    """The world takes commands as bytes; more than MAX_COMMAND_BYTES, or bytes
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
