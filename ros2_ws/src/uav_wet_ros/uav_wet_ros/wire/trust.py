"""Trust by origin: a topic that one node of the graph owns (a UAV's command: its agent; the
observations and records: the world; the actor weights: the controller) is taken only from one
publisher, the first this node heard from, and from another one only once that publisher has
left the graph. What a message says cannot make it trusted; where it came from does.

The identity is the DDS writer's GUID (``publisher_gid`` in a sample's message info, from
:mod:`uav_wet_ros.wire.subscriptions`), compared with the publishers the graph shows
(``get_publishers_info_by_topic``). Where rclpy gives no gid (:data:`AVAILABLE` false) every
publisher is taken, said once in each node's log, and only the content checks hold. This is no
authentication: a process that joins before the real publisher is pinned instead; SROS2 access
control (docs/ros2.md, "Security") is that.
"""
from __future__ import annotations

from collections.abc import Callable
import time
from typing import Any

from uav_wet_ros.wire.decode import decode_bounded
from uav_wet_ros.wire.subscriptions import AVAILABLE, info_subscription, NOT_AVAILABLE  # noqa: F401

LOOK_PERIOD = 1.0  # s: at most one graph look per second for a publisher already refused
# A publisher refused at FLOOD_PER_S samples a second or faster, measured over FLOOD_WINDOW_S
# (FLOOD_COUNT refusals within one window), is a flooder, whose process (DDS participant) this
# node then ignores (wire.ignore). The rate is far above what a real node sends on a per-slot
# topic (a second agent in lockstep: ~500 per second; a latched history: 16 samples at once);
# the short window keeps what the node pays before it ignores the flooder to 200 refusals
# (on Jazzy, ~90 us each: docs/performance.md, "Floods").
FLOOD_PER_S = 2000
FLOOD_WINDOW_S = 0.1
FLOOD_COUNT = round(FLOOD_PER_S * FLOOD_WINDOW_S)


def publisher_gid(info: Any) -> bytes | None:
    """The writer GUID of a sample from its message info, or None where there is none."""
    try:
        data = info['publisher_gid']['data']
    except (KeyError, TypeError):
        return None
    return bytes(data) if data else None


class Origin:
    """The publisher one topic is taken from (see the module docstring): the first one heard
    from, until it has left the graph, then the next one heard from. ``allows(gid)`` is the
    check per sample (one comparison while the pinned publisher sends); it looks at the graph
    only for a publisher not seen before, or once per ``LOOK_PERIOD`` s for one already refused
    (so a flood costs no graph query per sample). ``foreign`` counts the samples refused. A
    publisher refused :data:`FLOOD_COUNT` times within :data:`FLOOD_WINDOW_S` (a rate of
    :data:`FLOOD_PER_S` a second) is a flooder: the node's DDS participant ignores its
    participant from then on (:mod:`uav_wet_ros.wire.ignore`), said once in the log; ``ignored``
    counts those."""

    def __init__(self, node: Any, topic: str, clock: Callable[[], float] = time.monotonic):
        self.node, self.clock = node, clock
        self.topic = topic if topic.startswith('/') else node.resolve_topic_name(topic)
        self.seen: set[bytes] = set()  # the publishers the graph showed at the last look
        self.pinned: bytes | None = None
        self.foreign = 0
        self.last_look = -float('inf')
        self.burst_start, self.burst = -float('inf'), {}  # refused per publisher this window
        self.ignored = 0
        self.shunned: set[bytes] = set()

    def look(self) -> None:
        self.seen = {bytes(i.endpoint_gid)
                     for i in self.node.get_publishers_info_by_topic(self.topic)}
        if self.pinned not in self.seen:
            self.pinned = None  # gone: the next one heard from is pinned
        self.last_look = self.clock()

    def allows(self, gid: bytes | None) -> bool:
        if gid is None or gid == self.pinned:
            return True
        if self.pinned is not None and (
                gid not in self.seen or self.clock() - self.last_look >= LOOK_PERIOD):
            self.look()
        if self.pinned is None:
            self.pinned = gid
            return True
        self.foreign += 1
        now = self.clock()
        if now - self.burst_start >= FLOOD_WINDOW_S:
            self.burst_start, self.burst = now, {}
        n = self.burst[gid] = self.burst.get(gid, 0) + 1
        if n == FLOOD_COUNT and gid not in self.shunned:
            self.shunned.add(gid)  # once: what was on its way when it was ignored is no news
            self.shun(gid)
        return False

    def shun(self, gid: bytes) -> None:
        """Ignore the participant of publisher ``gid`` in this node's DDS participant."""
        ignorer = getattr(self.node, '_uav_wet_ignorer', None)
        if ignorer is None:  # one per node, shared by its readers; why it failed, if it did
            from uav_wet_ros.wire.ignore import Ignorer
            try:
                ignorer = Ignorer(self.node)
            except (OSError, AttributeError) as exc:
                ignorer = False
                self.node._uav_wet_ignorer_why = str(exc)
            self.node._uav_wet_ignorer = ignorer
        why = getattr(self.node, '_uav_wet_ignorer_why', '')
        done = bool(ignorer) and ignorer(gid)
        self.ignored += done
        text = (f'{self.topic}: {FLOOD_COUNT} samples within {FLOOD_WINDOW_S:g} s from a '
                f'publisher other than the one this node takes the topic from (GUID {gid.hex()})')
        log = getattr(self.node, 'get_logger', None)
        if log is None:
            return
        if done:
            log().warning(f'{text}: its process is ignored from now on (DDS ignore_participant)')
        else:
            log().warning(f'{text}: could not ignore its process ({why or "DDS refused"}); its '
                          'samples are refused one by one')


def subscribe_trusted(node: Any, msg_type: Any, topic: str, callback: Callable[[Any], None],
                      qos: Any, on_refused: Callable[[str, str], None],
                      max_bytes: int) -> Origin | None:
    """Subscribe ``callback(msg)`` to ``topic``, taking samples only from the topic's
    :class:`Origin` and only of at most ``max_bytes`` serialized (checked before they are
    deserialized); ``on_refused(topic, why)`` is told of each sample refused, ``why`` one of
    ``foreign``, ``oversized``, ``undecodable``. Returns the Origin, or None where rclpy gives
    no publisher gid (then every publisher is taken, within the size bound).

    The reader is :func:`info_subscription` (rclpy's own subscription on rclpy 9)."""
    name = topic

    def plain(data: bytes) -> None:
        msg, why = decode_bounded(data, msg_type, max_bytes)
        if why is None:
            callback(msg)
        else:
            on_refused(name, why)

    if not AVAILABLE:
        name = node.resolve_topic_name(topic)
        node.create_subscription(msg_type, topic, plain, qos, raw=True)
        return None
    origin: Origin | None = None

    def take(data: bytes, info: dict) -> None:
        if not origin.allows(publisher_gid(info)):
            on_refused(name, 'foreign')
            return
        plain(data)

    sub = info_subscription(node, msg_type, topic, take, qos, raw=True)
    origin = Origin(node, sub.topic_name)
    name = origin.topic
    return origin
