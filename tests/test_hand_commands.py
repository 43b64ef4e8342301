"""Hand commands: the wildcard tag ``[-1, -1, -1]`` of the world's command inbox (the slot open
when it arrives), fed plain messages (no DDS), and how it meets every other rule."""
from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip('rclpy')  # the message classes come with the ROS 2 wheels

from uav_wet_ros.wire import arrays  # noqa: E402
from uav_wet_ros.world.commands import CommandInbox, WILDCARD  # noqa: E402


def cmd(tag, *a):
    return arrays.tagged_array(tag, np.array(a, dtype=float), ('action',))


def info(gid: bytes, seq: int) -> dict:
    return {'publisher_gid': {'data': gid}, 'source_timestamp': seq,
            'publication_sequence_number': seq}


class Only:
    """An origin that allows one publisher (or, with None, any)."""

    def __init__(self, gid):
        self.gid = gid

    def allows(self, gid):
        return self.gid is None or gid is None or gid == self.gid


def faults(box: CommandInbox) -> dict:
    return {f: c for f, c in box.faults.items() if any(c)}


def test_a_wildcard_applies_to_the_open_slot_once():
    assert WILDCARD == (-1, -1, -1)
    warned = []
    box = CommandInbox(2, 20.0, run=7, warn=warned.append)
    box.open_slot(4, 12)
    assert box.receive(1, cmd(WILDCARD, 7.5, 0.5, 1.0), info(b'h', 1))
    assert box.waiting() == [0]
    # more wildcards in the slot (a publisher faster than the slots): dropped, no fault
    assert not box.receive(1, cmd(WILDCARD, 3.0, 0.0, -1.0), info(b'h', 2))
    # a tagged one for a slot that has its command: a duplicate, as ever
    assert not box.receive(1, cmd((7, 4, 12), 3.0, 0.0, -1.0), info(b'h', 3))
    action, missing = box.close_slot(0.1)
    np.testing.assert_array_equal(action[1], [7.5, 0.5, 1.0])
    assert missing.tolist() == [1, 0]
    assert faults(box) == {'duplicate': [0, 1], 'missing': [1, 0]}

    box.open_slot(4, 13)  # the next slot takes the next wildcard
    assert box.receive(1, cmd(WILDCARD, 6.0, -0.5, 1.0), info(b'h', 4))
    assert box.close_slot(0.1)[0][1].tolist() == [6.0, -0.5, 1.0]
    box.open_slot(5, 0)  # also across episodes: no run, episode or slot to know
    assert box.receive(1, cmd(WILDCARD, 6.0, -0.5, 1.0), info(b'h', 5))


def test_a_tagged_command_first_then_a_wildcard_is_dropped_quietly():
    box = CommandInbox(1, 20.0, run=7, warn=lambda text: None)
    box.open_slot(0, 3)
    assert box.receive(0, cmd((7, 0, 3), 2.0, 0.0, 1.0), info(b'a', 1))
    assert not box.receive(0, cmd(WILDCARD, 9.0, 0.0, 1.0), info(b'a', 2))
    assert box.close_slot(0.1)[0].tolist() == [[2.0, 0.0, 1.0]]
    assert faults(box) == {}


def test_a_wildcard_is_checked_like_any_command():
    box = CommandInbox(3, 20.0, run=7, warn=lambda text: None,
                       origins=[Only(b'agent0'), Only(None), Only(None)])
    box.open_slot(0, 0)
    box.receive(0, cmd((7, 0, 0), 1.0, 0.0, 1.0), info(b'agent0', 1))  # UAV 0's agent pinned
    # UAV 0 has an agent: a hand command is foreign, wildcard or not
    assert not box.receive(0, cmd(WILDCARD, 20.0, 0.0, 1.0), info(b'hand', 2))
    assert box.receive(1, cmd(WILDCARD, math.nan, 0.0, 1.0), info(b'hand', 3))  # refused
    assert box.receive(2, cmd(WILDCARD, 99.0, 7.0, -3.0), info(b'hand', 4))  # clamped
    action, missing = box.close_slot(0.1)
    np.testing.assert_array_equal(action[1], [0.0, 0.0, -1.0])  # the safe action
    np.testing.assert_allclose(action[2], [20.0, math.remainder(7.0, 2 * math.pi), -1.0])
    assert box.flags['refused'].tolist() == [0, 1, 0]
    assert box.flags['clamped'].tolist() == [0, 0, 1]
    assert faults(box) == {'foreign': [1, 0, 0], 'refused': [0, 1, 0], 'clamped': [0, 0, 1]}


def test_a_wildcard_with_no_slot_open_or_half_a_wildcard():
    box = CommandInbox(1, 20.0, run=7, warn=lambda text: None)
    assert not box.receive(0, cmd(WILDCARD, 1.0, 0.0, 1.0))  # before the first slot
    box.open_slot(0, 2)
    assert not box.receive(0, cmd((-1, 0, 2), 1.0, 0.0, 1.0))  # run -1: no world of ours
    assert not box.receive(0, cmd((7, -1, -1), 1.0, 0.0, 1.0))  # an earlier slot: late
    assert faults(box) == {'late': [1]}
    box.shut()
    assert not box.receive(0, cmd(WILDCARD, 1.0, 0.0, 1.0))  # the world has ended
    assert faults(box) == {'late': [1]}
