"""``recorder``: writes every topic of the graph to a rosbag2 directory (``metadata.yaml`` + one
MCAP file), the messages as DDS carried them (serialized CDR, ``ros2msg`` schemas, each topic's
offered QoS), stamped in sim time.

What ``ros2 bag record -a -s mcap`` does, for a ROS 2 install from PyPI (rosbag2 is not on PyPI):
the node discovers topics as they appear (every ``discovery_period`` s), subscribes to each
with raw (serialized) delivery and a QoS matched to its publishers (transient-local with their
depth for latched topics, so that what was latched before the recorder joined is recorded too)
and streams the bytes to disk through ``rosbags`` (1 MiB chunks: memory stays flat however long
the run). The readers belong to a second node, ``recorder_reader``, that no executor spins:
every ``poll_period`` s the recorder takes what they hold (an executor's dispatch per message
cost more than the take and the write together), writes it in the order it was published
(the publishers' source timestamps) and stamps each message with the sim time of the last
``/clock`` published before it, never decreasing (0 before the first). Ctrl-C or SIGTERM
close the bag (the MCAP summary and ``metadata.yaml``); a bag cut short by SIGKILL keeps its
complete chunks, which MCAP readers recover (``uav-wet bag info`` says so).

Parameters: ``bag_path`` (the directory to create; it must not exist), ``topics`` (regular
expressions, a topic is recorded if one matches in full; default every topic), ``exclude``
(regular expressions of topics not to record), ``discovery_period`` (s), ``poll_period`` (s;
a volatile topic's reader keeps 1000 messages, so the recorder may fall behind by that much).
"""
from __future__ import annotations

from functools import partial
import importlib
from operator import itemgetter
from pathlib import Path
import re
import struct
import time

from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from uav_wet.act.weights import MAX_BYTES
from uav_wet.errors import UserError
from uav_wet_ros import node
from uav_wet_ros import parameters as prm
from uav_wet_ros.wire import topics as itf

# The node's names: a world waits for RECORDER_READER to read each of its topics.
from uav_wet_ros.wire.topics import RECORDER, RECORDER_READER

# The largest message of this graph is an actor broadcast (weights.MAX_BYTES and its config);
# a larger one (a forger's) is counted, not written to the bag.
MAX_MESSAGE_BYTES = MAX_BYTES + 4096
STREAM_DEPTH = 1000  # reader queue of a volatile topic: a burst waits here, it is not lost


def message_class(msgtype: str):
    """The rclpy message class of ``pkg/msg/Name``."""
    pkg, _, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.msg'), name)


def clock_ns(data: bytes) -> int | None:
    """The time of a serialized rosgraph_msgs/Clock (CDR: 4-byte header, int32 sec, uint32
    nanosec), or None when it is no such message."""
    if len(data) < 12:
        return None
    little = data[1] == 1  # encapsulation kind: CDR_LE = 0x0001
    sec, nsec = struct.unpack_from('<iI' if little else '>iI', data, 4)
    return max(sec, 0) * 1_000_000_000 + nsec


def reader_qos(infos) -> QoSProfile:
    """A reader that matches every publisher in ``infos`` (``get_publishers_info_by_topic``):
    transient-local if all of them are, reliable if all are."""
    profiles = [i.qos_profile for i in infos]
    latched = bool(profiles) and all(
        p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
    reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
    # Discovery does not carry the writers' history depth (it reads 0): a deep reader queue
    # takes all that a latched writer keeps (the world's global/* keep 256 slots).
    depth = max([p.depth for p in profiles] + [STREAM_DEPTH])
    return QoSProfile(
        depth=depth, history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def offered_qos(infos) -> list:
    """The publishers' QoS as rosbag2's ``offered_qos_profiles`` (rosbags ``Qos``)."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    def when(d) -> QosTime:
        ns = d.nanoseconds
        return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)

    out = []
    for info in infos:
        p = info.qos_profile
        out.append(Qos(
            QosHistory[HistoryPolicy(p.history).name], p.depth,
            QosReliability[ReliabilityPolicy(p.reliability).name],
            QosDurability[DurabilityPolicy(p.durability).name], when(p.deadline),
            when(p.lifespan), QosLiveliness[LivelinessPolicy(p.liveliness).name],
            when(p.liveliness_lease_duration), bool(p.avoid_ros_namespace_conventions)))
    return out




def own_publishers(node) -> list:
    """``node``'s publishers but the ones every node has (/rosout, /parameter_events)."""
    return [p for p in node.publishers if p.topic_name not in ('/rosout', '/parameter_events')]


def reads_every_topic(node, reader: str) -> bool:
    """A node named ``reader`` reads each topic ``node`` publishes, and each publisher has
    matched every reader the graph shows (the graph can run ahead of DDS matching, and a
    volatile sample published before the match is lost to that reader)."""
    for pub in own_publishers(node):
        readers = node.get_subscriptions_info_by_topic(pub.topic_name)
        if not any(i.node_name == reader for i in readers) or \
                pub.get_subscription_count() < len(readers):
            return False
    return True


def _unused(_msg) -> None:
    """The readers' callback: never called (their node is not spun; they are polled)."""


class BagRecorder(Node):
    EVENTS_EXECUTOR = True  # its timers (discovery, polling); the readers are polled

    def __init__(self) -> None:
        super().__init__(RECORDER, **prm.NODE_OPTIONS)
        d = partial(prm.declare, self)
        path = d('bag_path', '', 'rosbag2 directory to write (must not exist yet)')
        topics = d('topics', [''], 'regular expressions of the topics to record (a full '
                   'match); empty: every topic')
        exclude = d('exclude', [''], 'regular expressions of topics not to record')
        period = d('discovery_period', 0.25, 'seconds between two looks for new topics',
                   bounds=(0.01, 60.0))
        poll = d('poll_period', 0.02, 'seconds between two takes of what the readers hold',
                 bounds=(0.001, 1.0))
        self.max_bytes = int(d('max_message_bytes', MAX_MESSAGE_BYTES, 'a message larger than '
                               'this (serialized) is not recorded, only counted',
                               bounds=(1, 1 << 31)))
        if not path:
            raise UserError('recorder: parameter bag_path is required (the rosbag2 directory '
                            'to write)')
        self.path = Path(path)
        if self.path.exists():
            raise UserError(f'recorder: {self.path} exists; a bag is written into a new '
                            'directory')
        if not self.path.parent.is_dir():
            raise UserError(f'recorder: the folder of bag_path {self.path} does not exist')
        try:
            self.include = [re.compile(p) for p in topics if p]
            self.exclude = [re.compile(p) for p in exclude if p]
        except re.error as exc:
            raise UserError(f'recorder: a topics/exclude pattern is no regular expression: '
                            f'{exc}') from None
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import get_typestore, Stores
        self.typestore = get_typestore(Stores.ROS2_KILTED)
        self.writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self.connections: dict[str, object] = {}
        # Polled, never spun; not renamed by the process's --ros-args (-r __node:=...).
        self.reader = Node(RECORDER_READER, context=self.context, use_global_arguments=False,
                           start_parameter_services=False)
        self.readers: list[tuple] = []  # (subscription, connection, topic)
        self.skipped: dict[str, str] = {}
        self.counts: dict[str, int] = {}
        self.oversized: dict[str, int] = {}  # per topic: messages not recorded for their size
        self.stamp_ns = 0
        self.closed = False
        self.timer = self.create_timer(float(period), self._discover)
        self.poll_period = float(poll)
        self.poller = self.create_timer(self.poll_period, self._poll)
        self._discover()
        self.get_logger().info(f'recording to {self.path}')

    def _wanted(self, topic: str) -> bool:
        if self.include and not any(p.fullmatch(topic) for p in self.include):
            return False
        return not any(p.fullmatch(topic) for p in self.exclude)

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self.connections or topic in self.skipped or not self._wanted(topic):
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue  # only readers so far: wait for a publisher to learn the QoS
            msgtype = types[0]
            try:
                cls = message_class(msgtype)
                conn = self.writer.add_connection(topic, msgtype, typestore=self.typestore,
                                                  offered_qos_profiles=offered_qos(infos))
            except Exception as exc:  # a type this install or the type store does not know
                self.skipped[topic] = f'{msgtype}: {exc}'
                self.get_logger().warning(f'not recording {topic} ({msgtype}): {exc}')
                continue
            self.connections[topic] = conn
            self.counts[topic] = 0
            sub = self.reader.create_subscription(cls, topic, _unused, reader_qos(infos),
                                                  raw=True)
            self.readers.append((sub, conn, topic))

    def _poll(self) -> int:
        """Take every message the readers hold and write them in publication order; the
        number taken."""
        if self.closed:
            return 0
        batch = []
        for sub, conn, topic in self.readers:
            handle = sub.handle
            with handle:
                while (got := handle.take_message(sub.msg_type, True)) is not None:
                    if len(got[0]) > self.max_bytes:
                        self._refuse(topic, len(got[0]))
                        continue
                    batch.append((got[1]['source_timestamp'], conn, topic, got[0]))
        batch.sort(key=itemgetter(0))  # stable: a topic's messages keep their order
        for _, conn, topic, data in batch:
            if topic == itf.CLOCK:
                ns = clock_ns(data)
                if ns is not None and ns > self.stamp_ns:
                    self.stamp_ns = ns
            self.writer.write(conn, self.stamp_ns, data)
            self.counts[topic] += 1
        return len(batch)

    def _refuse(self, topic: str, size: int) -> None:
        self.oversized[topic] = self.oversized.get(topic, 0) + 1
        self.get_logger().warning(
            f'{topic}: a message of {size} bytes not recorded (max_message_bytes '
            f'{self.max_bytes}; {sum(self.oversized.values())} so far)', throttle_duration_sec=5.0)

    def _drain(self, quiet_s: float = 0.2, limit_s: float = 3.0) -> None:
        """Take what the readers hold before closing: DDS acknowledges a sample when it reaches
        the reader's queue, so the world's last slots (it waits for their acknowledgement
        before exiting) may still sit there when the stop signal arrives, and samples in
        flight arrive for a moment after it."""
        end = time.monotonic() + limit_s
        quiet_since = time.monotonic()
        while time.monotonic() < end:
            if self._poll():
                quiet_since = time.monotonic()
            elif time.monotonic() - quiet_since >= quiet_s:
                break  # nothing arrived for quiet_s
            time.sleep(min(self.poll_period, quiet_s))

    def close(self) -> None:
        """Close the bag (MCAP summary, metadata.yaml); called once the spin has ended."""
        if self.closed:
            return
        self._drain()
        self.closed = True
        self.writer.close()
        self.reader.destroy_node()
        total = sum(self.counts.values())
        skipped = f'; not recorded for their size: {self.oversized}' if self.oversized else ''
        self.get_logger().info(f'{self.path}: {total} messages on {len(self.counts)} topics'
                               f'{skipped}')


def main(args: list[str] | None = None) -> int:
    return node.run_node('recorder', BagRecorder, args)


if __name__ == '__main__':
    raise SystemExit(main())
