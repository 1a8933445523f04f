"""``policy_weights/<policy>`` topics (trainer -> skill_selector / ll_policy): versioned policy weights.

Wire type std_msgs/UInt8MultiArray::

    layout.dim[0].label = "layout=skill_critic_ros.weights/1 policy=hl version=12"
    layout.dim[0].size = layout.dim[0].stride = number of payload bytes; layout.data_offset = 0
    data = the bytes of ``torch.save(state_dict)`` (see :func:`state_dict_to_bytes`)

One topic per policy (``policy_weights/hl``, ``policy_weights/ll``) with TRANSIENT_LOCAL durability and
depth 1, so a policy node that (re)starts late receives exactly the newest weights of its own policy and
never the other policy's. ``policy`` in the label guards against miswired remaps; ``version`` increases
with every publication, receivers ignore versions not newer than the one they hold.
"""
from __future__ import annotations

import io
from dataclasses import dataclass

from std_msgs.msg import MultiArrayDimension, UInt8MultiArray

from msgs_py._labelled import MAX_EXACT_INT, DecodeError

KIND = "weights"
LAYOUT = "skill_critic_ros.weights/1"
POLICIES = ("hl", "ll")
MAX_BYTES = 2**32 - 1  # MultiArrayDimension.size is a uint32


@dataclass(frozen=True)
class Weights:
    policy: str     # "hl" or "ll"
    version: int
    payload: bytes  # torch.save'd state dict


def encode(policy: str, version: int, payload: bytes) -> UInt8MultiArray:
    if policy not in POLICIES:
        raise ValueError(f"{KIND}.policy = {policy!r}: allowed {POLICIES}")
    if isinstance(version, bool) or not isinstance(version, int) or not 0 <= version <= MAX_EXACT_INT:
        raise ValueError(f"{KIND}.version = {version!r}: allowed int in [0, 2^53]")
    payload = bytes(payload)
    if not 0 < len(payload) <= MAX_BYTES:
        raise ValueError(f"{KIND}.data: {len(payload)} bytes, allowed 1 .. {MAX_BYTES}")
    msg = UInt8MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=f"layout={LAYOUT} policy={policy} version={version}",
                                          size=len(payload), stride=len(payload))]
    msg.layout.data_offset = 0
    msg.data = payload
    return msg


def decode(msg, policy: str | None = None) -> Weights:
    """Validate and decode; with ``policy`` the message must carry that policy's weights."""
    if not isinstance(msg, UInt8MultiArray):
        raise DecodeError(f"{KIND}: expected std_msgs/msg/UInt8MultiArray, got {type(msg).__name__}")
    dims = msg.layout.dim
    if len(dims) != 1:
        raise DecodeError(f"{KIND}.layout.dim: expected 1 dimension, got {len(dims)}")
    fields = {}
    for token in dims[0].label.split():
        key, sep, val = token.partition("=")
        if not sep or key in fields:
            raise DecodeError(f"{KIND}.layout.dim[0].label: malformed token {token!r} in {dims[0].label!r}")
        fields[key] = val
    if set(fields) != {"layout", "policy", "version"}:
        raise DecodeError(f"{KIND}.layout.dim[0].label: expected keys layout, policy, version; "
                          f"got {sorted(fields)}")
    if fields["layout"] != LAYOUT:
        raise DecodeError(f"{KIND}.layout.dim[0].label: expected layout {LAYOUT!r}, got {fields['layout']!r}")
    pol = fields["policy"]
    if pol not in POLICIES or (policy is not None and pol != policy):
        want = POLICIES if policy is None else (policy,)
        raise DecodeError(f"{KIND}.policy = {pol!r}: expected one of {want}")
    ver = fields["version"]
    if not ver.isdigit() or int(ver) > MAX_EXACT_INT:
        raise DecodeError(f"{KIND}.version = {ver!r}: expected an int in [0, 2^53]")
    n = len(msg.data)
    if msg.layout.data_offset != 0 or dims[0].size != n or dims[0].stride != n or n == 0:
        raise DecodeError(f"{KIND}.layout.dim[0].size: {dims[0].size} (stride {dims[0].stride}, offset "
                          f"{msg.layout.data_offset}) does not describe the {n} bytes of data")
    return Weights(pol, int(ver), bytes(msg.data))


def state_dict_to_bytes(state_dict: dict) -> bytes:
    """Serialise a state dict (tensors moved to CPU) with torch.save."""
    import torch

    buf = io.BytesIO()
    torch.save({k: (v.detach().cpu() if isinstance(v, torch.Tensor) else v) for k, v in state_dict.items()}, buf)
    return buf.getvalue()


def bytes_to_state_dict(payload: bytes) -> dict:
    """Load a state dict safely (torch.load(weights_only=True)); DecodeError if it is not one."""
    import torch

    try:
        sd = torch.load(io.BytesIO(payload), map_location="cpu", weights_only=True)
    except Exception as e:  # any unpickling failure means the payload is not a safe state dict
        raise DecodeError(f"{KIND}.data: not a loadable state dict: {type(e).__name__}: {e}") from None
    if not isinstance(sd, dict):
        raise DecodeError(f"{KIND}.data: expected a dict, got {type(sd).__name__}")
    return sd


__all__ = ["Weights", "encode", "decode", "state_dict_to_bytes", "bytes_to_state_dict", "POLICIES",
           "DecodeError"]
