"""The world's commands: the readers of the UAVs' ``uav<k>/command`` topics
(:class:`CommandReaders`) and the inbox that checks each command (:class:`CommandInbox`: one
slot's commands of every UAV, their checks and fault counters; it touches no DDS, the world
node hands it what the readers receive, so that each rule is unit-tested alone).

A command is ``[run, episode, slot, speed, heading, wet_raw]`` (a tagged array, see
:mod:`uav_wet_ros.wire.topics`). For the slot that is open: the first valid command of a UAV is
kept; finite values outside the action box are *clamped* (speed to [0, V_max], heading wrapped
into [-pi, pi], wet_raw to [-1, 1]); non-finite ones are *refused* and replaced by the safe
action (hover, WET off). A command of an earlier slot is *late*, a second one for the slot a
*duplicate*, one without a valid tag or for a slot not open yet *malformed*; one from a
publisher other than the UAV's agent (:class:`uav_wet_ros.wire.trust.Origin`) *foreign*; a UAV
without a command when the slot closes is *missing* and flies the safe action. Every fault is
counted per UAV and logged through ``warn``, the first time and then once per ``log_every_s``
per (fault, UAV), with how many were held back. A sample delivered by two readers counts once.

**Hand commands.** The tag :data:`WILDCARD` ``[-1, -1, -1]`` means "the slot that is open when
it arrives", for a person steering a UAV that has no agent, e.g. in a realtime world::

    ros2 topic pub --rate 10 /uav1/command std_msgs/msg/Float64MultiArray \
        "{layout: {data_offset: 3}, data: [-1, -1, -1, 7.5, 0.5, 1.0]}"

Every other check holds (bounds, NaN, trust by origin: a UAV whose agent is pinned refuses
the hand publisher as *foreign*). One command per slot: the slot's first command is applied; a
further wildcard in the same slot is dropped without a fault (a hand publisher faster than the
slots is no fault), a further tagged command is a *duplicate*. Publish faster than the slot rate
so that every slot has one; a slot without one is *missing* (hover, WET off).

**Readers.** Each command topic has a volatile reader, always: every publisher matches it, an
agent's latched writer and a default-QoS one (``ros2 topic pub``) alike, so a hand publisher
meets no incompatible QoS (a latched reader, which it cannot match, makes both sides warn:
"offering / requesting incompatible QoS ... No messages will be ..."). A volatile reader
misses what a writer wrote before it matched that reader (an agent's first command can come
before its writer matched the world); so while a latched publisher is on the topic that this
reader has not yet heard from, a latched reader is added, which gets that writer's last
command, and removed once the volatile reader has heard from every latched publisher (looked
at every ``WATCH_S`` s). An agent's commands thus come through two readers only in its first
slots, not twice per slot for the world's whole life. ``can_answer(k)``: UAV k's command topic
has a publisher, asked of the graph once per slot (``new_slot``), not once per command.
"""
from __future__ import annotations

from collections.abc import Callable
from functools import partial
import math
import time
from typing import Any

import numpy as np
from rclpy.expand_topic_name import expand_topic_name
from rclpy.qos import DurabilityPolicy
from std_msgs.msg import Float64MultiArray

from uav_wet_ros.node import Deliveries, Throttle
from uav_wet_ros.wire import topics as itf
from uav_wet_ros.wire.arrays import untag
from uav_wet_ros.wire.decode import decode_bounded
from uav_wet_ros.wire.subscriptions import AVAILABLE, drop_reader, info_subscription
from uav_wet_ros.wire.topics import SAFE_ACTION
from uav_wet_ros.wire.trust import publisher_gid

FAULTS = ('missing', 'refused', 'clamped', 'late', 'duplicate', 'malformed', 'foreign')
WILDCARD = (-1, -1, -1)  # a command tag meaning "the slot open when it arrives" (hand commands)
MAX_COMMAND_BYTES = 8 * 6 + 1024  # [run, episode, slot, speed, heading, wet_raw] and a layout


def enforce_bounds(action: np.ndarray, max_speed: float) -> tuple[np.ndarray, bool]:
    """Clamp one finite command [speed, heading, wet_raw] into the action box; returns the
    command and whether anything changed. Values already inside are returned bit for bit."""
    speed, heading, wet = (float(v) for v in action)
    out = [min(max(speed, 0.0), max_speed), heading, min(max(wet, -1.0), 1.0)]
    if not -math.pi <= heading <= math.pi:
        out[1] = math.remainder(heading, 2.0 * math.pi)
    clean = np.asarray(out)
    return clean, bool((clean != action).any())


class CommandInbox:
    """See the module docstring. ``run`` is the world's run id; ``open_slot`` starts a slot,
    ``receive`` takes one message, ``close_slot`` gives the actions to apply."""

    def __init__(self, n_uavs: int, max_speed: float, run: int,
                 warn: Callable[[str], None], log_every_s: float = 5.0,
                 origins: list | None = None, clock: Callable[[], float] = time.monotonic):
        self.n_uavs, self.max_speed, self.run = n_uavs, max_speed, run
        self.origins = origins  # per UAV: .allows(publisher gid) (None: every publisher)
        self.warn, self.clock = warn, clock
        self.faults = {f: [0] * n_uavs for f in FAULTS}
        self.throttle = Throttle(log_every_s)
        self.delivered = [Deliveries() for _ in range(n_uavs)]
        self.slot: tuple[int, int] | None = None  # (episode, slot) open, None between
        self.cmds: dict[int, np.ndarray] = {}
        self.flags = self._no_flags()

    def _no_flags(self) -> dict[str, np.ndarray]:
        return {f: np.zeros(self.n_uavs, dtype=np.int8) for f in ('refused', 'clamped')}

    def open_slot(self, episode: int, slot: int) -> None:
        self.slot = (episode, slot)
        self.cmds = {}
        self.flags = self._no_flags()

    def shut(self) -> None:
        """No slot open any more (the world's last episode ended)."""
        self.slot = None

    def waiting(self) -> list[int]:
        """The UAVs without a command for the open slot."""
        return [k for k in range(self.n_uavs) if k not in self.cmds]

    def receive(self, k: int, msg, info: dict | None = None) -> bool:
        """Take UAV ``k``'s message (a Float64MultiArray, or its serialized bytes: at most
        ``MAX_COMMAND_BYTES``, checked before they are deserialized); true when it is the
        slot's command."""
        if not self.delivered[k].first(info):
            return False  # the same sample through the other reader
        if self.origins is not None and not self.origins[k].allows(publisher_gid(info)):
            self.count('foreign', k, 'a command from a publisher other than the agent this '
                       'UAV takes commands from; ignored')
            return False
        if isinstance(msg, bytes):
            msg = self._decode(k, msg)
            if msg is None:
                return False
        parsed = untag(msg, 3)
        if parsed is None:
            self.count('malformed', k, 'a command that is not [run, episode, slot, speed, '
                       'heading, wet_raw] with data_offset 3; ignored')
            return False
        tag, a = parsed
        if tag == WILDCARD:  # a hand command: for the slot open now, if any
            if self.slot is None or k in self.cmds:
                return False  # no slot open, or this slot has its command: no fault
            slot = self.slot[1]
        else:
            run, episode, slot = tag
            if run != self.run:
                return False  # an earlier world process's latched command
            if self.slot is None or (episode, slot) != self.slot:
                if self.slot is not None and (episode, slot) < self.slot:
                    self.count('late', k, f'command for episode {episode} slot {slot} arrived '
                               f'in slot {self.slot[1]}; dropped')
                else:
                    self.count('malformed', k, f'command for episode {episode} slot {slot}, '
                               'which has not started; ignored')
                return False
            if k in self.cmds:
                self.count('duplicate', k, f'second command for slot {slot}; ignored')
                return False
        if not np.isfinite(a).all():
            self.count('refused', k, f'non-finite command {a.tolist()} for slot {slot}; '
                       'applied the safe action (hover, WET off)')
            self.flags['refused'][k] = 1
            self.cmds[k] = np.asarray(SAFE_ACTION)
        else:
            clean, changed = enforce_bounds(a, self.max_speed)
            if changed:
                self.count('clamped', k, f'command {a.tolist()} for slot {slot} outside the '
                           f'action box; applied {clean.tolist()}')
                self.flags['clamped'][k] = 1
            self.cmds[k] = clean
        return True

    def _decode(self, k: int, data: bytes):
        msg, why = decode_bounded(data, Float64MultiArray, MAX_COMMAND_BYTES)
        if why == 'oversized':
            self.count('malformed', k, f'a command message of {len(data)} bytes (at most '
                       f'{MAX_COMMAND_BYTES}); ignored')
        elif why is not None:
            self.count('malformed', k, 'a command message that does not deserialize; ignored')
        return msg

    def close_slot(self, wait_s: float) -> tuple[np.ndarray, np.ndarray]:
        """``(action (U, 3), missing (U,) 0/1)`` of the open slot: each UAV's command, or the
        safe action for a missing one (counted)."""
        action = np.empty((self.n_uavs, 3))
        missing = np.zeros(self.n_uavs, dtype=np.int8)
        for k in range(self.n_uavs):
            if k in self.cmds:
                action[k] = self.cmds[k]
            else:
                action[k] = SAFE_ACTION
                missing[k] = 1
                self.count('missing', k, f'no command for slot {self.slot[1]} within '
                           f'{wait_s:.3f} s; applied the safe action (hover, WET off)')
        return action, missing

    def count(self, fault: str, k: int, text: str) -> None:
        self.faults[fault][k] += 1
        unlogged = self.throttle.allow((fault, k), self.clock())
        if unlogged is not None:
            more = f', {unlogged} more since the last message' if unlogged else ''
            self.warn(f'uav{k}: {text} ({fault} #{self.faults[fault][k]}{more})')


WATCH_S = 0.25  # s between two looks at the latched publishers of the command topics


class CommandReaders:
    """The readers of every UAV's command topic (see the module docstring): ``on_command(k,
    data, info)`` gets each sample of UAV k's topic, serialized, with its message info."""

    def __init__(self, node: Any, n_uavs: int, on_command: Callable[[int, bytes, dict], None],
                 clock: Any):
        self.node, self.on_command = node, on_command
        self.topics = [expand_topic_name(itf.uav_topic(k, itf.COMMAND), node.get_name(),
                                         node.get_namespace()) for k in range(n_uavs)]
        self.heard: list[set[bytes]] = [set() for _ in range(n_uavs)]  # via the volatile one
        for k, topic in enumerate(self.topics):
            info_subscription(node, Float64MultiArray, topic, partial(self._on_volatile, k),
                              itf.qos_stream(itf.READER_DEPTH), raw=True)
        self.latched: list = [None] * n_uavs
        self.answers: dict[int, bool] = {}  # can_answer of the slot in progress
        self.timer = node.create_timer(WATCH_S, self.watch, clock=clock)

    def _on_volatile(self, k: int, data: bytes, info: dict) -> None:
        gid = publisher_gid(info)
        if gid is not None:
            self.heard[k].add(gid)
        self.on_command(k, data, info)

    def new_slot(self) -> None:
        self.answers = {}

    def can_answer(self, k: int) -> bool:
        known = self.answers.get(k)
        if known is None:  # the C call: rclpy's count_publishers expands the name each time
            with self.node.handle:
                known = self.node.handle.get_count_publishers(self.topics[k]) > 0
            self.answers[k] = known
        return known

    def watch(self) -> None:
        """A latched reader on each topic with a latched publisher not heard from yet through
        the volatile reader; none on the others."""
        for k, topic in enumerate(self.topics):
            infos = self.node.get_publishers_info_by_topic(topic)
            self.heard[k] &= {bytes(i.endpoint_gid) for i in infos}  # forget those gone
            unheard = any(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                          and (not AVAILABLE or bytes(i.endpoint_gid) not in self.heard[k])
                          for i in infos)
            if unheard and self.latched[k] is None:
                self.latched[k] = info_subscription(
                    self.node, Float64MultiArray, topic, partial(self.on_command, k),
                    itf.qos_latched(itf.READER_DEPTH), raw=True)
            elif not unheard and self.latched[k] is not None:
                self._drop(self.latched[k])
                self.latched[k] = None

    def _drop(self, reader: Any) -> None:
        drop_reader(self.node, reader)
