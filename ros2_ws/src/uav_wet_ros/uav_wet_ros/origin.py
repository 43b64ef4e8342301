"""Trust by origin (issue 12, part 2): a topic that one node of the graph owns (a UAV's
command: its agent; the observations and records: the world; the actor weights: the
controller) is taken only from one publisher, the first this node heard from, and from another
one only once that publisher has left the graph. What a message says cannot make it trusted; where
it came from does.

The identity is the DDS writer's GUID (``publisher_gid``), which rclpy 9 (ROS 2 Kilted) gives in
the message info of every sample, compared with the publishers the graph shows
(``get_publishers_info_by_topic``). rclpy 7 (Jazzy) leaves it out of the info it builds, though
rcl's take fills it: there :class:`InfoSubscription` takes each sample through rcl's public C
function ``rcl_take_serialized_message`` itself (``ctypes``, :class:`_RclTake`), whose
``rmw_message_info_t`` carries the gid. :data:`AVAILABLE` is false only where neither works
(then every publisher is taken, said once in each node's log, and only the content checks hold).
This is no authentication: a process that joins before the real publisher is pinned instead;
SROS2 access control (docs/interfaces.md, "Untrusted input") is that.

Every node spins rclpy's events executor for its low cost per callback. On rclpy 9 it hands a
subscription whose callback takes message info the ``(message, info)`` pair as one argument
(the Python executors pass two), so :func:`with_info` makes a callback that rclpy takes for a
two-argument one and that accepts either form: such a subscription costs ~55-65 us of CPU per
sample, against ~80-100 us for an :class:`InfoSubscription` (a ``Waitable``, the rclpy extension
point every executor runs, which takes each sample with its info itself), measured by one
reader of 10,000 samples at 2,000/s. rclpy 7 uses InfoSubscription (its own take drops the gid).
"""
from __future__ import annotations

from collections.abc import Callable
import inspect
import time
from typing import Any

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.serialization import deserialize_message
from rclpy.type_support import check_is_valid_msg_type
from rclpy.waitable import NumberOfEntities, Waitable
from std_msgs.msg import Float64MultiArray

from uav_wet_ros.arrays import Unpacker

try:
    from rclpy.subscription import MessageInfo
    NATIVE = 'publisher_gid' in MessageInfo.__annotations__  # rclpy 9: in rclpy's own info
except ImportError:  # an rclpy without the MessageInfo type
    NATIVE = False
NOT_AVAILABLE = ('this rclpy gives no publisher gid in the message info and rcl could not be '
                 'called for it: messages are taken from every publisher (issue 12, part 2)')


class _RclTake:
    """``take(subscription) -> (bytes, info) | None`` through rcl's C API (rclpy 7, Jazzy,
    whose own take drops the publisher gid that rcl returns): ``rcl_take_serialized_message``
    into a buffer rcutils allocates and grows, with the ``rmw_message_info_t`` of rmw 7 and
    later (``RMW_GID_STORAGE_SIZE`` 16). ``info`` has the keys of rclpy 9's message info."""

    def __init__(self):
        import ctypes as c

        class Allocator(c.Structure):
            _fields_ = [(n, c.c_void_p) for n in
                        ('allocate', 'deallocate', 'reallocate', 'zero_allocate', 'state')]

        class Bytes(c.Structure):  # rcutils_uint8_array_t (rcl_serialized_message_t)
            _fields_ = [('buffer', c.POINTER(c.c_char)), ('buffer_length', c.c_size_t),
                        ('buffer_capacity', c.c_size_t), ('allocator', Allocator)]

        class Gid(c.Structure):
            _fields_ = [('implementation_identifier', c.c_char_p), ('data', c.c_uint8 * 16)]

        class Info(c.Structure):  # rmw_message_info_t
            _fields_ = [('source_timestamp', c.c_int64), ('received_timestamp', c.c_int64),
                        ('publication_sequence_number', c.c_uint64),
                        ('reception_sequence_number', c.c_uint64), ('publisher_gid', Gid),
                        ('from_intra_process', c.c_bool)]

        rcl, rcutils = c.CDLL('librcl.so'), c.CDLL('librcutils.so')  # those rclpy has loaded
        rcutils.rcutils_get_default_allocator.restype = Allocator
        init, fini = rcutils.rcutils_uint8_array_init, rcutils.rcutils_uint8_array_fini
        init.argtypes, init.restype = [c.POINTER(Bytes), c.c_size_t, c.POINTER(Allocator)], c.c_int
        fini.argtypes, fini.restype = [c.POINTER(Bytes)], c.c_int
        take = rcl.rcl_take_serialized_message
        take.argtypes = [c.c_void_p, c.POINTER(Bytes), c.POINTER(Info), c.c_void_p]
        take.restype = c.c_int
        self._allocator = rcutils.rcutils_get_default_allocator()
        self._bytes, self._info = Bytes(), Info()
        self._init = lambda: init(c.byref(self._bytes), 4096, c.byref(self._allocator))
        if self._init() != 0:
            raise OSError('rcutils_uint8_array_init failed')
        self._fini, self._take, self._c = fini, take, c
        self._refs = c.byref(self._bytes), c.byref(self._info)

    def __call__(self, subscription: Any) -> tuple[bytes, dict] | None:
        with subscription:
            if self._take(subscription.pointer, *self._refs, None) != 0:
                return None  # nothing to take (RCL_RET_SUBSCRIPTION_TAKE_FAILED) or an error
        b, i = self._bytes, self._info
        data = self._c.string_at(b.buffer, b.buffer_length)
        if b.buffer_capacity > SHRINK_ABOVE:  # a large sample (weights, a forger's) not kept
            self._fini(self._refs[0])
            self._init()
        return data, {
            'source_timestamp': i.source_timestamp, 'received_timestamp': i.received_timestamp,
            'publication_sequence_number': i.publication_sequence_number,
            'reception_sequence_number': i.reception_sequence_number,
            'publisher_gid': {'implementation_identifier':
                              (i.publisher_gid.implementation_identifier or b'').decode(),
                              'data': bytes(i.publisher_gid.data)}}


SHRINK_ABOVE = 1 << 20  # bytes: _RclTake's buffer grows to a sample's size, and back above this
_RCL_TAKE: _RclTake | None = None
if not NATIVE:
    try:
        _RCL_TAKE = _RclTake()
    except (OSError, AttributeError):  # no rcl to call: AVAILABLE stays false
        pass
AVAILABLE = NATIVE or _RCL_TAKE is not None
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
        args = node.handle, msg_type, topic, qos.get_c_qos_profile()
        with node.handle:
            try:  # rclpy 9: and the content-filter options (none)
                self.handle = _rclpy.Subscription(*args, None)
            except TypeError:  # rclpy 7
                self.handle = _rclpy.Subscription(*args)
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
        if NATIVE:
            while (taken := self.handle.take_message(self.msg_type, self.raw)) is not None:
                self.callback(*taken)
            return
        while (taken := _RCL_TAKE(self.handle)) is not None:
            data, info = taken
            self.callback(data if self.raw else deserialize_message(data, self.msg_type), info)

    async def execute(self, taken_data: None) -> None:
        return None


_TWO = inspect.Signature([inspect.Parameter(name, inspect.Parameter.POSITIONAL_ONLY)
                          for name in ('msg', 'info')])


def with_info(callback: Callable[[Any, dict], None]) -> Callable[..., None]:
    """``callback(msg, info)`` as a subscription callback that rclpy sees as taking message info
    (its signature has two parameters) and that takes ``(msg, info)`` or the pair as one
    argument, as rclpy 9's events executor passes it."""
    def call(*args: Any) -> None:
        callback(*(args[0] if len(args) == 1 else args))
    call.__signature__ = _TWO
    return call


def info_subscription(node: Any, msg_type: Any, topic: str, callback: Callable[[Any, dict], None],
                      qos: Any, raw: bool = False) -> Any:
    """``callback(msg, info)`` with the publisher gid in ``info`` where it can be had, under any
    executor: rclpy's own subscription with message info on rclpy 9 (:func:`with_info`), an
    :class:`InfoSubscription` (rcl's take) on rclpy 7; where neither gives a gid, rclpy's
    subscription with its info (no gid)."""
    if NATIVE or not AVAILABLE:
        return node.create_subscription(msg_type, topic, with_info(callback), qos, raw=raw)
    return InfoSubscription(node, msg_type, topic, callback, qos, raw)


def tagged_bound(values: int) -> int:
    """A size bound (bytes, serialized) of a tagged Float64MultiArray of ``values`` numbers:
    the numbers and the tag, plus 1 KiB for the layout (a few short labelled dimensions)."""
    return 8 * (values + 3) + 1024


_UNPACK = Unpacker()  # this process's Float64MultiArray layouts (arrays.py)


def decode_bounded(data: bytes, msg_type: Any, max_bytes: int) -> tuple[Any, str | None]:
    """``(message, None)`` from serialized ``data`` of at most ``max_bytes`` (checked before it
    is deserialized), else ``(None, 'oversized' | 'undecodable')``; never raises. A
    Float64MultiArray of a layout met before comes as an :class:`~uav_wet_ros.arrays.Unpacked`
    (its ``layout.data_offset`` and ``data``), without rclpy's deserializer."""
    if len(data) > max_bytes:
        return None, 'oversized'
    try:
        if msg_type is Float64MultiArray:
            return _UNPACK(data), None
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
    no publisher gid (then every publisher is taken, within the size bound).

    The reader is :func:`info_subscription` (rclpy's own subscription on rclpy 9). The
    controller's readers of the world's experience topics were InfoSubscriptions for a while:
    with rclpy's own subscription a controller restarted under ``up --train`` was still
    thousands of slots behind when the down test stopped the world, whose 2 s wait for
    acknowledgements at exit then lost the last ones (9 of 10 runs). The world waits up to 8 s
    now (world_sim.STOP_FLUSH_S): 4 of 4 runs complete with rclpy's subscription, and the
    controller uses ~0.08 ms less CPU per slot than with the InfoSubscription (no task per
    sample under the events executor)."""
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
