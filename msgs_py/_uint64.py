"""The codec shared by the std_msgs/UInt64 topics that carry one tick (``step_permit``, ``step_request``)."""
from __future__ import annotations

from std_msgs.msg import UInt64

from msgs_py._labelled import DecodeError


def encode_tick(kind: str, field: str, tick: int) -> UInt64:
    """``UInt64(data=tick)``; ValueError naming ``kind.field`` unless ``tick`` is an int in [0, 2^64)."""
    if isinstance(tick, bool) or not isinstance(tick, int) or not 0 <= tick < 2**64:
        raise ValueError(f"{kind}.{field} = {tick!r}: allowed int in [0, 2^64)")
    return UInt64(data=tick)


def decode_tick(kind: str, msg) -> int:
    """The tick of a UInt64 message; DecodeError naming ``kind`` for any other message type."""
    if not isinstance(msg, UInt64):
        raise DecodeError(f"{kind}: expected std_msgs/msg/UInt64, got {type(msg).__name__}")
    return int(msg.data)
