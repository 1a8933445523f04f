"""``step_request`` topic (sim_bridge -> trainer): the tick the clock gate holds back.

Wire type std_msgs/UInt64: ``data`` = the tick sim_bridge would publish next and waits a ``step_permit``
for. Published only with ``step_gate: true``, each time the gate stops the simulation at a new tick (once
per tick). TRANSIENT_LOCAL, depth 1: the latched value is where the simulation stands, so a permit giver
that starts late -- a trainer restarted while sim_bridge is held at its dead predecessor's permit, whose
held state it never saw (``state`` is VOLATILE) -- learns which ticks to permit, instead of granting ticks
below the one sim_bridge already holds (``step_permit`` is a high-water mark, so those would change
nothing and the graph would never move).
"""
from __future__ import annotations

from dataclasses import dataclass

from std_msgs.msg import UInt64

from msgs_py._labelled import DecodeError
from msgs_py._uint64 import decode_tick, encode_tick

KIND = "step_request"


@dataclass(frozen=True)
class StepRequest:
    next_tick: int


def encode(next_tick: int) -> UInt64:
    return encode_tick(KIND, "next_tick", next_tick)


def decode(msg) -> StepRequest:
    return StepRequest(decode_tick(KIND, msg))


__all__ = ["StepRequest", "encode", "decode", "DecodeError"]
