"""Bounded decoding: a received sample is checked for size before it is deserialized, and
nothing a sender makes of its bytes raises (every node's readers of untrusted topics)."""
from __future__ import annotations

from typing import Any

from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64MultiArray

from uav_wet_ros.wire.arrays import Unpacker


def tagged_bound(values: int) -> int:
    """A size bound (bytes, serialized) of a tagged Float64MultiArray of ``values`` numbers:
    the numbers and the tag, plus 1 KiB for the layout (a few short labelled dimensions)."""
    return 8 * (values + 3) + 1024


_UNPACK = Unpacker()  # this process's Float64MultiArray layouts (arrays.py)


def decode_bounded(data: bytes, msg_type: Any, max_bytes: int) -> tuple[Any, str | None]:
    """``(message, None)`` from serialized ``data`` of at most ``max_bytes`` (checked before it
    is deserialized), else ``(None, 'oversized' | 'undecodable')``; never raises. A
    Float64MultiArray of a layout met before comes as an :class:`~uav_wet_ros.wire.arrays.Unpacked`
    (its ``layout.data_offset`` and ``data``), without rclpy's deserializer."""
    if len(data) > max_bytes:
        return None, 'oversized'
    try:
        if msg_type is Float64MultiArray:
            return _UNPACK(data), None
        return deserialize_message(data, msg_type), None
    except Exception:  # noqa: BLE001 (bytes a forger made: never raise)
        return None, 'undecodable'
