"""Subscriptions whose callback gets each sample with its message info, the publisher's gid
included, under every executor and both supported rclpy versions (what trust by origin,
:mod:`uav_wet_ros.wire.trust`, compares).

rclpy 9 (ROS 2 Kilted) gives the gid in the message info of its own subscriptions. Every node
spins rclpy's events executor for its low cost per callback, which hands a subscription whose
callback takes message info the ``(message, info)`` pair as one argument (the Python executors
pass two): :func:`with_info` makes a callback that takes either form. rclpy 7 (Jazzy) leaves the
gid out of the info it builds, though rcl's take fills it: there :class:`InfoSubscription` (a
``Waitable``, the rclpy extension point every executor runs) takes each sample through rcl's
public C function ``rcl_take_serialized_message`` itself (``ctypes``, :class:`_RclTake`), whose
``rmw_message_info_t`` carries the gid. Measured with one reader of 10,000 samples at 2,000/s:
~55-65 us of CPU per sample for rclpy's subscription, ~80-100 us for an InfoSubscription, hence
rclpy's own where it gives the gid.
"""
from __future__ import annotations

from collections.abc import Callable
import inspect
from typing import Any

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.serialization import deserialize_message
from rclpy.type_support import check_is_valid_msg_type
from rclpy.waitable import NumberOfEntities, Waitable

try:
    from rclpy.subscription import MessageInfo
    NATIVE = 'publisher_gid' in MessageInfo.__annotations__  # rclpy 9: in rclpy's own info
except ImportError:  # an rclpy without the MessageInfo type
    NATIVE = False


NOT_AVAILABLE = ('this rclpy gives no publisher gid in the message info and rcl could not be '
                 'called for it: messages are taken from every publisher')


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


def drop_reader(node: Any, reader: Any) -> None:
    """Destroy a reader of ``node`` made here or by rclpy (an :class:`InfoSubscription` or a
    ``Subscription``) while the node spins."""
    if isinstance(reader, InfoSubscription):
        node.remove_waitable(reader)
        reader.handle.destroy_when_not_in_use()
    else:
        node.destroy_subscription(reader)
