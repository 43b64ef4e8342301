"""The DDS-free parts of world_sim: the slot gate (lockstep/realtime timing rules) and the display
publisher (pose, battery, markers only for topics with a subscriber)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('rclpy')  # the message classes come with the ROS 2 wheels

from uav_wet.params import load_params  # noqa: E402
from uav_wet_ros.display import battery_message, Display, pose_message  # noqa: E402
from uav_wet_ros.slot_gate import SlotGate  # noqa: E402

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
    disp.publish(None, *args)
    assert [len(p.sent) for p in (*poses, *bats, markers)] == [1, 0, 0, 1, 0]
    assert poses[0].sent[0].pose.position.x == 10.0
    assert bats[1].sent[0].location == 'uav1' and bats[1].sent[0].power_supply_health == \
        bats[1].sent[0].POWER_SUPPLY_HEALTH_DEAD  # B_u = 0
    disp.show_markers(True)
    disp.publish(None, *args)
    assert len(markers.sent) == 1
    names = [m.ns for m in markers.sent[0].markers]
    assert names.count('devices') == 3 and names.count('uavs') == 2
    discs = [m for m in markers.sent[0].markers if m.ns == 'charging']
    assert [d.action for d in discs] == [discs[0].ADD, discs[0].DELETE]  # WET on for UAV 0 only


def test_pose_and_battery_messages():
    pose = pose_message(None, np.array([1.0, 2.0]), 5.0, math.pi)
    assert (pose.pose.position.z, pose.header.frame_id) == (5.0, 'world')
    assert pose.pose.orientation.z == pytest.approx(1.0) and abs(pose.pose.orientation.w) < 1e-12
    bat = battery_message(None, 3, 50.0, 200.0)
    assert bat.percentage == pytest.approx(0.25) and math.isnan(bat.voltage)
