"""``policy_weights/<policy>`` topics (trainer -> skill_selector / ll_policy): versioned policy weights.

Wire type std_msgs/UInt8MultiArray::

    layout.dim[0].label = "layout=skill_critic_ros.weights/1 policy=hl [session=1797124603684745] version=12
                           [valid_until=5100]"
    layout.dim[0].size = layout.dim[0].stride = number of payload bytes; layout.data_offset = 0
    data = the bytes of ``torch.save(state_dict)`` (see :func:`state_dict_to_bytes`)

One topic per policy (``policy_weights/hl``, ``policy_weights/ll``) with TRANSIENT_LOCAL durability and
depth 1, so a policy node that (re)starts late receives exactly the newest weights of its own policy and
never the other policy's. ``policy`` in the label guards against miswired remaps; ``version`` increases
with every publication of one publisher session.

``session`` (optional) identifies one run of the publisher process (the trainer uses its start time in
microseconds since the epoch); versions are ordered only within a session. Receivers adopt weights whose
session differs from the held weights' at once, whatever their version (:func:`supersedes`): a restarted
trainer resumes its version count from its last checkpoint, below the versions its dead predecessor
published after that checkpoint, and its weights must still replace those at once. Within a session,
versions not newer than the held one are ignored.

``valid_until`` (optional) makes acting exact under training: these weights may be used for a state only
while its env-step index n = tick - episode (:func:`env_step_index`, the number of env steps the
simulation took before that state) is below ``valid_until``. For a state with n >= valid_until the
publisher (the trainer) will publish newer weights, and a lockstep receiver waits for them. Without it
the weights hold until newer ones arrive (e.g. a checkpoint published for evaluation).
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


def env_step_index(tick: int, episode: int) -> int:
    """Env steps the simulation took before the state (tick, episode): every state is either the result
    of one env step or step 0 of an episode, and episode e has e episodes before it, so n = tick - episode."""
    return int(tick) - int(episode)


@dataclass(frozen=True)
class Weights:
    policy: str     # "hl" or "ll"
    version: int
    payload: bytes  # torch.save'd state dict
    valid_until: int | None = None  # usable for states with env_step_index < valid_until; None = no limit
    session: int | None = None  # publisher session (one process run); None = not given

    def covers(self, env_step: int) -> bool:
        """May these weights act on a state whose env-step index is ``env_step``?"""
        return self.valid_until is None or env_step < self.valid_until


def _check_uint(what: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_EXACT_INT:
        raise ValueError(f"{KIND}.{what} = {value!r}: allowed int in [0, 2^53]")
    return value


def supersedes(new: Weights, held_version: int | None, held_session: int | None) -> bool:
    """Should a receiver holding (``held_version``, ``held_session``) adopt ``new``? Always when it holds
    none (version None) or ``new`` comes from another session (a restarted publisher); within a session
    only a newer version."""
    return held_version is None or new.session != held_session or new.version > held_version


def encode(policy: str, version: int, payload: bytes, valid_until: int | None = None,
           session: int | None = None) -> UInt8MultiArray:
    if policy not in POLICIES:
        raise ValueError(f"{KIND}.policy = {policy!r}: allowed {POLICIES}")
    _check_uint("version", version)
    label = f"layout={LAYOUT} policy={policy}"
    if session is not None:
        label += f" session={_check_uint('session', session)}"
    label += f" version={version}"
    if valid_until is not None:
        label += f" valid_until={_check_uint('valid_until', valid_until)}"
    payload = bytes(payload)
    if not 0 < len(payload) <= MAX_BYTES:
        raise ValueError(f"{KIND}.data: {len(payload)} bytes, allowed 1 .. {MAX_BYTES}")
    msg = UInt8MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=len(payload), stride=len(payload))]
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
    if not {"layout", "policy", "version"} <= set(fields) <= {"layout", "policy", "session", "version", "valid_until"}:
        raise DecodeError(f"{KIND}.layout.dim[0].label: expected keys layout, policy, version "
                          f"(and optionally session, valid_until); got {sorted(fields)}")
    if fields["layout"] != LAYOUT:
        raise DecodeError(f"{KIND}.layout.dim[0].label: expected layout {LAYOUT!r}, got {fields['layout']!r}")
    pol = fields["policy"]
    if pol not in POLICIES or (policy is not None and pol != policy):
        want = POLICIES if policy is None else (policy,)
        raise DecodeError(f"{KIND}.policy = {pol!r}: expected one of {want}")
    ver = _get_uint("version", fields["version"])
    until = _get_uint("valid_until", fields["valid_until"]) if "valid_until" in fields else None
    session = _get_uint("session", fields["session"]) if "session" in fields else None
    n = len(msg.data)
    if msg.layout.data_offset != 0 or dims[0].size != n or dims[0].stride != n or n == 0:
        raise DecodeError(f"{KIND}.layout.dim[0].size: {dims[0].size} (stride {dims[0].stride}, offset "
                          f"{msg.layout.data_offset}) does not describe the {n} bytes of data")
    return Weights(pol, ver, bytes(msg.data), until, session)


def _get_uint(what: str, text: str) -> int:
    if not text.isdigit() or int(text) > MAX_EXACT_INT:
        raise DecodeError(f"{KIND}.{what} = {text!r}: expected an int in [0, 2^53]")
    return int(text)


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


__all__ = ["Weights", "encode", "decode", "supersedes", "env_step_index", "state_dict_to_bytes", "bytes_to_state_dict",
           "POLICIES", "DecodeError"]
