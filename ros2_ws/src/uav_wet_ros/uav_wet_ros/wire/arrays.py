"""std_msgs/Float64MultiArray <-> numpy arrays: the messages of every per-slot topic.

:func:`tagged_array` and :func:`plain_array` build the message objects, :func:`untag` reads one.
Building a Float64MultiArray in Python and publishing it costs ~45 us (rclpy converts the object
field by field to C, then serializes), deserializing one and reading it ~50 us: ~1.5 ms of a
slot summed over the world, the agents and the controller. :func:`packed` and
:class:`Unpacker` do the same on the serialized bytes in ~2 and ~6 us:

* a layout (labels, shape, tagged or not) is serialized once by rclpy, with its numbers last
  (``data`` is the message's last field): the bytes before them are that layout's *prefix*, and
  a message of it is the prefix plus its numbers' bytes;
* a received message whose bytes, all but its last 8 n, equal a prefix already seen (learned
  from a message rclpy deserialized, whose numbers were exactly those last bytes) is that
  layout with those numbers; any other message goes through rclpy's deserializer.

Nothing here encodes CDR by hand, and a message's meaning never depends on the fast path: the
tests compare both paths on the same bytes.
"""
from __future__ import annotations

import array
import contextlib
import os
import struct
import sys
from typing import Any

import numpy as np

TAG = 3  # [run, episode, slot] in front of every tagged array


def plain_array(values: np.ndarray, label: str):
    """An untagged 1-D Float64MultiArray (``iot/hoe``, ``iot/battery``)."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    v = np.ascontiguousarray(values, dtype=np.float64).ravel()
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=v.size, stride=v.size)]
    msg.data = array.array('d', v.tobytes())
    return msg


def tagged_array(tag: tuple[int, int, int], values: np.ndarray, labels: tuple[str, ...]):
    """A Float64MultiArray ``[run, episode, slot, values...]`` with ``data_offset = 3`` and one
    ``layout.dim`` per axis of ``values`` (row-major), labelled ``labels``."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    v = np.ascontiguousarray(values, dtype=np.float64)
    msg = Float64MultiArray()
    strides = [int(np.prod(v.shape[j:])) for j in range(v.ndim)]
    msg.layout.dim = [MultiArrayDimension(label=lab, size=n, stride=s)
                      for lab, n, s in zip(labels, v.shape, strides)]
    msg.layout.data_offset = TAG
    data = np.empty(TAG + v.size)
    data[:TAG] = tag
    data[TAG:] = v.ravel()
    msg.data = array.array('d', data.tobytes())
    return msg


def untag(msg, size: int) -> tuple[tuple[int, int, int], np.ndarray] | None:
    """``(tag, payload (size,))`` of a tagged array (a message or an :class:`Unpacked`), or
    ``None`` when it is malformed (wrong offset or length, or a tag that is not three finite
    integers)."""
    data = msg.data if type(msg.data) is np.ndarray else np.asarray(msg.data, dtype=np.float64)
    if msg.layout.data_offset != TAG or data.size != TAG + size:
        return None
    head = data[:TAG].tolist()
    if not all(x.is_integer() for x in head):  # False for inf and NaN too
        return None
    return (int(head[0]), int(head[1]), int(head[2])), data[TAG:]


# -- the serialized fast path -------------------------------------------------------------------
_PREFIX: dict[tuple, tuple[bytes, str]] = {}  # layout -> (prefix, numpy byte order of data)
_TAG = {'<': struct.Struct('<3d'), '>': struct.Struct('>3d')}


def byte_order(data: bytes) -> str | None:
    """The numpy/struct byte order of serialized CDR ``data`` from its encapsulation header
    (CDR_BE = 0x0000, CDR_LE = 0x0001), or None for any other encapsulation."""
    return {b'\x00\x00': '>', b'\x00\x01': '<'}.get(bytes(data[:2]))


def _layout_prefix(key: tuple) -> tuple[bytes, str]:
    """The serialized bytes of layout ``key`` before its numbers, from rclpy's serializer."""
    from rclpy.serialization import serialize_message
    labels, shape, tagged = key
    values = np.arange(1, 1 + int(np.prod(shape)), dtype=np.float64).reshape(shape)
    msg = tagged_array((7, 8, 9), values, labels) if tagged else plain_array(values, labels[0])
    data = serialize_message(msg)
    order = byte_order(data)
    if order is None or not data.endswith(np.asarray(msg.data, dtype=order + 'f8').tobytes()):
        raise ValueError(f'a Float64MultiArray of layout {key} does not serialize with its '
                         'numbers last')
    return _zero_padding(data[:len(data) - 8 * len(msg.data)], data, msg), order


def _zero_padding(prefix: bytes, data: bytes, msg) -> bytes:
    """``prefix`` (of serialized ``data`` of ``msg``) with the bytes that do not change what
    ``data`` deserializes to set to 0: the serializer leaves alignment padding as it finds the
    buffer, and a layout's bytes should not depend on that."""
    from rclpy.serialization import deserialize_message
    out = bytearray(prefix)
    with _quiet_stderr():  # the type support prints each refusal (a length changed, say)
        for i in range(4, len(prefix)):  # after the encapsulation header
            if out[i] == 0:
                continue
            trial = bytearray(data)
            trial[i] = 0
            try:
                same = deserialize_message(bytes(trial), type(msg)) == msg
            except Exception:  # noqa: BLE001 (the byte matters)
                same = False
            if same:
                out[i] = 0
    return bytes(out)


@contextlib.contextmanager
def _quiet_stderr():
    """File descriptor 2 to /dev/null meanwhile (what C code prints, not Python's)."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, 'wb') as null:
            os.dup2(null.fileno(), 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def packed(values: np.ndarray, labels: tuple[str, ...],
           tag: tuple[int, int, int] | None = None) -> bytes:
    """The serialized :func:`tagged_array` (``tag`` given) or :func:`plain_array` (one label) of
    ``values``, for ``Publisher.publish``; what rclpy's serializer gives for that message."""
    v = np.asarray(values)
    key = (tuple(labels), v.shape, tag is not None)
    got = _PREFIX.get(key)
    if got is None:
        got = _PREFIX[key] = _layout_prefix(key)
    prefix, order = got
    head = b'' if tag is None else _TAG[order].pack(*tag)
    return b''.join((prefix, head, np.ascontiguousarray(v, dtype=order + 'f8').tobytes()))


class _Layout:
    __slots__ = ('data_offset',)

    def __init__(self, data_offset: int):
        self.data_offset = data_offset


class Unpacked:
    """What an :class:`Unpacker` gives: ``layout.data_offset`` and ``data`` (a float64 array) of a
    Float64MultiArray, which is all :func:`untag` and this package's readers use."""
    __slots__ = ('layout', 'data')

    def __init__(self, data_offset: int, data: np.ndarray):
        self.layout, self.data = _Layout(data_offset), data


class Unpacker:
    """Reads serialized Float64MultiArrays, learning the prefixes of the layouts it meets (at most
    ``keep``, the oldest forgotten first: a flood of layouts only sends messages the slow way)."""

    def __init__(self, keep: int = 32):
        self.keep = keep
        self.known: dict[bytes, tuple[int, int, str]] = {}  # prefix -> (numbers, offset, order)
        self.cuts: dict[int, tuple[int, ...]] = {}  # message length -> its known prefix lengths
        self.fast = self.slow = 0

    def __call__(self, data: bytes) -> Any:
        """The message of ``data`` (an :class:`Unpacked`, or what ``deserialize_message`` gives
        where no prefix is known); raises what the deserializer raises on bytes it refuses."""
        for cut in self.cuts.get(len(data), ()):
            got = self.known.get(data[:cut])
            if got is not None:
                self.fast += 1
                n, offset, order = got
                return Unpacked(offset, np.frombuffer(data, order + 'f8', n, cut).astype(
                    np.float64))
        return self._learn(data)

    def _learn(self, data: bytes):
        from rclpy.serialization import deserialize_message
        from std_msgs.msg import Float64MultiArray
        msg = deserialize_message(data, Float64MultiArray)
        self.slow += 1
        order = byte_order(data)
        if order is not None and data.endswith(
                numbers := np.asarray(msg.data, dtype=order + 'f8').tobytes()):
            cut = len(data) - len(numbers)
            prefix = data[:cut]
            if prefix not in self.known:
                while len(self.known) >= self.keep:
                    del self.known[next(iter(self.known))]
                self.known[prefix] = (len(msg.data), int(msg.layout.data_offset), order)
                self.cuts.clear()
                for p, (n, _, _) in self.known.items():
                    total = len(p) + 8 * n
                    self.cuts[total] = (*self.cuts.get(total, ()), len(p))
        return msg
