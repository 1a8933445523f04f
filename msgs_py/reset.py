"""``reset`` topic (anyone -> sim_bridge): request a new episode, optionally seeded.

Wire type std_msgs/Int64: ``data`` = seed (0 .. 2^53), or -1 for an unseeded reset (the env's random
stream continues). A topic, not a service: std_srvs has no request type that carries an integer, and in
lockstep the reset takes effect at a tick boundary anyway; its acknowledgement is the next ``state``
message, which has ``step`` = 0, a new ``episode`` and ``seed`` = the requested seed.
"""
from __future__ import annotations

from dataclasses import dataclass

from std_msgs.msg import Int64

from msgs_py._labelled import MAX_EXACT_INT, DecodeError

KIND = "reset"


@dataclass(frozen=True)
class ResetRequest:
    seed: int | None


def encode(seed: int | None = None) -> Int64:
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_EXACT_INT):
        raise ValueError(f"{KIND}.seed = {seed!r}: allowed None or int in [0, 2^53]")
    return Int64(data=-1 if seed is None else seed)


def decode(msg) -> ResetRequest:
    if not isinstance(msg, Int64):
        raise DecodeError(f"{KIND}: expected std_msgs/msg/Int64, got {type(msg).__name__}")
    if msg.data == -1:
        return ResetRequest(None)
    if not 0 <= msg.data <= MAX_EXACT_INT:
        raise DecodeError(f"{KIND}.data = {msg.data}: allowed -1 (unseeded) or a seed in [0, 2^53]")
    return ResetRequest(int(msg.data))


__all__ = ["ResetRequest", "encode", "decode", "DecodeError"]
