"""``/clock`` topic (sim_bridge -> nodes with use_sim_time): simulated time, rosgraph_msgs/Clock.

Simulated time of tick t is exactly ``t * dt_ns`` nanoseconds (integer arithmetic, no drift); the same
value is the ``header.stamp`` of the tick's state message.
"""
from __future__ import annotations

from rosgraph_msgs.msg import Clock

from msgs_py._labelled import DecodeError, stamp_from_ns, stamp_to_ns

KIND = "clock"


def dt_to_ns(dt: float) -> int:
    """Seconds per tick -> integer nanoseconds per tick (ValueError if not positive)."""
    ns = round(float(dt) * 1e9)
    if ns <= 0:
        raise ValueError(f"dt = {dt!r}: must be at least 1 ns")
    return ns


def sim_time_ns(tick: int, dt_ns: int) -> int:
    return int(tick) * int(dt_ns)


def encode(stamp_ns: int) -> Clock:
    return Clock(clock=stamp_from_ns(stamp_ns))


def decode(msg) -> int:
    """Simulated time in nanoseconds."""
    if not isinstance(msg, Clock):
        raise DecodeError(f"{KIND}: expected rosgraph_msgs/msg/Clock, got {type(msg).__name__}")
    return stamp_to_ns(msg.clock)


__all__ = ["encode", "decode", "dt_to_ns", "sim_time_ns", "DecodeError"]
