"""Serialized messages whose fixed-size fields are rewritten in place: publishing a MarkerArray
built in Python costs ~370 us (rclpy converts every field of every marker to C, then
serializes), writing its stamps, positions and colours into its serialized bytes ~20 us.

A :class:`CdrTemplate` is made from a message and the paths of the fields that change
(``'markers[3].pose.position.x'``). It serializes the message with rclpy and finds where each
field lies by serializing it twice more with two other values in that field: the field is the
one place (aligned as CDR aligns it) that holds each value in its serialization.
Nothing here encodes CDR by hand; a template only holds for messages whose variable-size parts
(strings, sequences) stay as they were, which :meth:`CdrTemplate.fill` cannot change. The
tests compare every filled template, deserialized, with the message it stands for (bytes
cannot be compared: the serializer leaves alignment padding as it finds it).
"""
from __future__ import annotations

import re
import struct

from rclpy.serialization import deserialize_message, serialize_message

from uav_wet_ros.wire.arrays import byte_order

# ROS field type -> struct code; fields of one byte are found like the others (their value
# changed to one that differs in that byte).
_CODES = {'double': 'd', 'float': 'f', 'int64': 'q', 'uint64': 'Q', 'int32': 'i',
          'uint32': 'I', 'int16': 'h', 'uint16': 'H', 'int8': 'b', 'uint8': 'B',
          'octet': 'B', 'byte': 'B', 'boolean': '?'}
_STEP = re.compile(r'([A-Za-z_]\w*)(?:\[(\d+)\])?$')


def _parent(msg, path: str) -> tuple[object, str]:
    """The object holding the last field of ``path``, and that field's name."""
    *steps, last = path.split('.')
    obj = msg
    for step in steps:
        m = _STEP.match(step)
        if m is None:
            raise ValueError(f'bad field path {path!r}')
        obj = getattr(obj, m.group(1))
        if m.group(2) is not None:
            obj = obj[int(m.group(2))]
    if _STEP.match(last) is None or '[' in last:
        raise ValueError(f'bad field path {path!r}: it must end at a scalar field')
    return obj, last


def _code(parent, name: str, path: str) -> str:
    kind = parent.get_fields_and_field_types().get(name)
    if kind not in _CODES:
        raise ValueError(f'{path}: a field of type {kind!r}; only fixed-size scalars '
                         f'({", ".join(sorted(_CODES))}) can be filled in')
    return _CODES[kind]


def _others(code: str, value) -> list:
    """Two values of the type of ``value``, unlike it and each other, to tell its bytes by."""
    if code == '?':
        return [not value, not value]
    if code in 'df':
        return [v for v in (1.2345678901234567e-7, -3.3e5, 7.0) if v != value][:2]
    size = struct.calcsize(code)
    raw = int.from_bytes(struct.pack('<' + code, value), 'little')
    out = []
    for mask in (0xff, 0x5a):  # every bit flipped, then every other one
        bits = raw ^ int.from_bytes(bytes([mask]) * size, 'little')
        out.append(struct.unpack('<' + code, bits.to_bytes(size, 'little'))[0])
    return out


def _places(base: bytes, changed: bytes, fmt: struct.Struct, value, other) -> set[int]:
    """Where ``fmt`` (aligned as CDR aligns it) holds ``value`` in ``base`` and ``other`` in
    ``changed``. Padding bytes are not zeroed by the serializer, so that two serializations of
    one message may differ there too: the field is where both probes agree."""
    if len(changed) != len(base):
        return set()
    size, p0, p1 = fmt.size, fmt.pack(value), fmt.pack(other)
    align = min(size, 8)
    return {o for o in range(4, len(base) - size + 1, align)
            if base[o:o + size] == p0 and changed[o:o + size] == p1}


def set_fields(msg, paths, values):
    """``msg`` with each field of ``paths`` set to its value in ``values`` (the slow way, on the
    message object: what :meth:`CdrTemplate.fill` must agree with)."""
    for path, value in zip(paths, values, strict=True):
        parent, name = _parent(msg, path)
        setattr(parent, name, value)
    return msg


class CdrTemplate:
    """The serialized ``msg``, with the fields ``paths`` written by :meth:`fill`. ``msg`` is
    left as it was given."""

    def __init__(self, msg, paths: list[str]):
        self.msg_type = type(msg)
        self.paths = list(paths)
        base = serialize_message(msg)
        order = byte_order(base)
        if order is None:
            raise ValueError(f'unknown CDR encapsulation {base[:2]!r}')
        self.buffer = bytearray(base)
        self.fields: list[tuple[struct.Struct, int]] = []
        for path in paths:
            parent, name = _parent(msg, path)
            code = _code(parent, name, path)
            value = getattr(parent, name)
            fmt = struct.Struct(order + code)
            places = None
            for other in _others(code, value):
                setattr(parent, name, other)
                try:
                    changed = serialize_message(msg)
                finally:
                    setattr(parent, name, value)
                found = _places(base, changed, fmt, value, other)
                places = found if places is None else places & found
            if places is None or len(places) != 1:
                raise ValueError(f'{path}: not found in the serialized {self.msg_type.__name__}')
            offset = places.pop()
            self.fields.append((fmt, offset))

    def fill(self, values) -> bytes:
        """The serialized message with ``values`` (one per path, in order) in its fields:
        what ``serialize_message`` gives for the message holding them."""
        buf = self.buffer
        for (fmt, offset), value in zip(self.fields, values, strict=True):
            fmt.pack_into(buf, offset, value)
        return bytes(buf)

    def message(self, values):
        """The message :meth:`fill` stands for, as an object: the template's message with
        ``values`` set field by field."""
        msg = deserialize_message(bytes(self.buffer), self.msg_type)
        return set_fields(msg, self.paths, values)
