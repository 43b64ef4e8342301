"""Trust by origin (issue 12, part 2): a topic that one node of the graph owns (a UAV's
command: its agent; the observations and records: the world; the actor weights: the
controller) is taken only from one publisher, the first this node heard from, and from another
one only once that publisher has left the graph. What a message says cannot make it trusted; where
it came from does.

The identity is the DDS writer's GUID (``publisher_gid``), which rclpy 9 (ROS 2 Kilted) gives in
the message info of every sample, compared with the publishers the graph shows
(``get_publishers_info_by_topic``). rclpy 7 (Jazzy) gives no publisher gid: there every publisher
is taken (:data:`AVAILABLE` false, said once in each node's log), and only the content checks
hold. This is no authentication: a process that joins before the real publisher is pinned
instead; SROS2 access control (docs/interfaces.md, "Untrusted input") is that.

rclpy's events executor, which the agents and the controller use for its low cost per callback,
gives no message info to subscription callbacks; :class:`InfoSubscription` is a ``Waitable`` (an
rclpy extension point that executor runs) that takes each sample with its info itself.
"""
from __future__ import annotations

from collections.abc import Callable
import time
from typing import Any

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.type_support import check_is_valid_msg_type
from rclpy.waitable import NumberOfEntities, Waitable

try:
    from rclpy.subscription import MessageInfo
    AVAILABLE = 'publisher_gid' in MessageInfo.__annotations__
except ImportError:  # an rclpy without the MessageInfo type
    AVAILABLE = False
NOT_AVAILABLE = ('this rclpy gives no publisher gid in the message info (it came with rclpy 9, '
                 'ROS 2 Kilted): messages are taken from every publisher (issue 12, part 2)')
LOOK_PERIOD = 1.0  # s: at most one graph look per second for a publisher already refused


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
    (so a flood costs no graph query per sample). ``foreign`` counts the samples refused."""

    def __init__(self, node: Any, topic: str, clock: Callable[[], float] = time.monotonic):
        self.node, self.clock = node, clock
        self.topic = topic if topic.startswith('/') else node.resolve_topic_name(topic)
        self.seen: set[bytes] = set()  # the publishers the graph showed at the last look
        self.pinned: bytes | None = None
        self.foreign = 0
        self.last_look = -float('inf')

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
        return False


class InfoSubscription(Waitable):
    """A subscription whose callback gets ``(msg, info)`` (``msg`` the serialized bytes with
    ``raw``) under any rclpy executor (the events executor included): a ``Waitable`` that holds
    an rcl subscription and takes its samples."""

    def __init__(self, node: Any, msg_type: Any, topic: str,
                 callback: Callable[[Any, dict], None], qos: Any, raw: bool = False):
        super().__init__(node.default_callback_group)
        check_is_valid_msg_type(msg_type)  # loads the type support
        with node.handle:
            self.handle = _rclpy.Subscription(node.handle, msg_type, topic,
                                              qos.get_c_qos_profile(), None)
        self.msg_type, self.callback, self.raw = msg_type, callback, raw
        self.topic_name = self.handle.get_topic_name()
        self.index: int | None = None
        node.add_waitable(self)

    def __enter__(self) -> None:
        self.handle.__enter__()

    def __exit__(self, *exc: Any) -> None:
        self.handle.__exit__(*exc)

    def get_num_entities(self) -> NumberOfEntities:
        return NumberOfEntities(1)

    def add_to_wait_set(self, wait_set: Any) -> None:
        self.index = wait_set.add_subscription(self.handle)

    def is_ready(self, wait_set: Any) -> bool:
        return self.index is not None and wait_set.is_ready('subscription', self.index)

    def take_data(self) -> None:
        """Every sample waiting, each handed to the callback here (``execute`` has nothing
        left to do: the events executor makes a task of it)."""
        while (taken := self.handle.take_message(self.msg_type, self.raw)) is not None:
            self.callback(*taken)

    async def execute(self, taken_data: None) -> None:
        return None


def tagged_bound(values: int) -> int:
    """A size bound (bytes, serialized) of a tagged Float64MultiArray of ``values`` numbers:
    the numbers and the tag, plus 1 KiB for the layout (a few short labelled dimensions)."""
    return 8 * (values + 3) + 1024


def decode_bounded(data: bytes, msg_type: Any, max_bytes: int) -> tuple[Any, str | None]:
    """``(message, None)`` from serialized ``data`` of at most ``max_bytes`` (checked before it
    is deserialized), else ``(None, 'oversized' | 'undecodable')``; never raises."""
    from rclpy.serialization import deserialize_message
    if len(data) > max_bytes:
        return None, 'oversized'
    try:
        return deserialize_message(data, msg_type), None
    except Exception:  # noqa: BLE001 (bytes a forger made: never raise)
        return None, 'undecodable'


def subscribe_trusted(node: Any, msg_type: Any, topic: str, callback: Callable[[Any], None],
                      qos: Any, on_refused: Callable[[str, str], None],
                      max_bytes: int) -> Origin | None:
    """Subscribe ``callback(msg)`` to ``topic``, taking samples only from the topic's
    :class:`Origin` and only of at most ``max_bytes`` serialized (checked before they are
    deserialized); ``on_refused(topic, why)`` is told of each sample refused, ``why`` one of
    ``foreign``, ``oversized``, ``undecodable``. Returns the Origin, or None where rclpy gives
    no publisher gid (then every publisher is taken, within the size bound)."""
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

    sub = InfoSubscription(node, msg_type, topic, take, qos, raw=True)
    origin = Origin(node, sub.topic_name)
    name = origin.topic
    return origin
