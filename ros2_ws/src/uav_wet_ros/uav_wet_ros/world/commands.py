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

Each command topic has a latched reader (the agents' commands, also one sent before the world
matched the agent). A volatile reader, which a default-QoS publisher (``ros2 topic pub``)
matches and a latched one cannot, is added once such a publisher is on the topic (looked for
every ``WATCH_S`` s; it stays), not before: an agent's command would otherwise come through both
readers, twice the world's work per command. ``can_answer(k)``: UAV k's command topic has a
publisher, asked of the graph once per slot (``new_slot``), not once per command.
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
from uav_wet_ros.wire.subscriptions import info_subscription
from uav_wet_ros.wire.topics import SAFE_ACTION
from uav_wet_ros.wire.trust import publisher_gid

FAULTS = ('missing', 'refused', 'clamped', 'late', 'duplicate', 'malformed', 'foreign')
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
        (run, episode, slot), a = parsed
        if run != self.run:
            return False  # an earlier world process's latched command
        if self.slot is None or (episode, slot) != self.slot:
            if self.slot is not None and (episode, slot) < self.slot:
                self.count('late', k, f'command for episode {episode} slot {slot} arrived in '
                           f'slot {self.slot[1]}; dropped')
            else:
                self.count('malformed', k, f'command for episode {episode} slot {slot}, which '
                           'has not started; ignored')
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


WATCH_S = 0.25  # s between two looks for a volatile command publisher


class CommandReaders:
    def __init__(self, node: Any, n_uavs: int, on_command: Callable[[int, bytes, dict], None],
                 clock: Any):
        self.node, self.on_command = node, on_command
        self.topics = [expand_topic_name(itf.uav_topic(k, itf.COMMAND), node.get_name(),
                                         node.get_namespace()) for k in range(n_uavs)]
        for k, topic in enumerate(self.topics):
            info_subscription(node, Float64MultiArray, topic, partial(on_command, k),
                              itf.qos_latched(itf.READER_DEPTH), raw=True)
        self.volatile: list = [None] * n_uavs
        self.answers: dict[int, bool] = {}  # can_answer of the slot in progress
        self.timer = node.create_timer(WATCH_S, self.watch, clock=clock)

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
        for k, reader in enumerate(self.volatile):
            topic = self.topics[k]
            if reader is None and any(
                    i.qos_profile.durability == DurabilityPolicy.VOLATILE
                    for i in self.node.get_publishers_info_by_topic(topic)):
                self.volatile[k] = info_subscription(
                    self.node, Float64MultiArray, topic, partial(self.on_command, k),
                    itf.qos_stream(itf.READER_DEPTH), raw=True)
                self.node.get_logger().info(f'{topic}: a volatile publisher (default QoS, as '
                                            '`ros2 topic pub`): reading it too')
