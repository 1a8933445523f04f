"""Topic contract (msgs_py): round trips through real ROS serialization, and every malformed case raises
DecodeError naming the field."""
from __future__ import annotations

import array
import io
import json
import math

import numpy as np
import pytest
import torch
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Int64, MultiArrayDimension, String, UInt8MultiArray, UInt64

from msgs_py import MAX_EXACT_INT, DecodeError
from msgs_py import action, clock, env_spec, metrics, reset, skill, state, step_permit, step_request, topics, weights
from sim_bridge.env_api import EnvSpec

LABELS = ("pos_x", "pos_y", "vel_x")


def wire(msg):
    """Serialize and deserialize like a DDS transport does."""
    return deserialize_message(serialize_message(msg), type(msg))


def a_state(**kw):
    args = dict(tick=12, episode=3, step=4, obs=np.array([0.5, -1.25, 3.0], np.float32), obs_labels=LABELS,
                reward=1.0, terminated=False, truncated=True, seed=42, stamp_ns=120_000_000, action_tick=11)
    args.update(kw)
    return state.encode(**args)


def set_pos(msg, i, value):
    msg.position[i] = value
    return msg


# ------------------------------------------------------------------------------------------ round trips ---
@pytest.mark.parametrize("tick", [0, 1, 2**24 + 1, 2**40 + 3, MAX_EXACT_INT - 1, MAX_EXACT_INT])
def test_state_round_trip_keeps_exact_integers(tick):
    s = state.decode(wire(a_state(tick=tick, episode=tick, step=tick, seed=tick, truncated=False,
                                  action_tick=tick - 1 if tick else -1)), LABELS)
    assert (s.tick, s.episode, s.step, s.seed, s.action_tick) == (tick, tick, tick, tick, tick - 1 if tick else -1)


def test_state_round_trip_all_fields():
    obs = np.array([0.1, -2.5, 1e-7], np.float32)
    s = state.decode(wire(a_state(obs=obs, reward=-0.75, terminated=True, truncated=False, seed=None)))
    assert s.obs.dtype == np.float32 and np.array_equal(s.obs, obs)  # float32 -> float64 -> float32 is exact
    assert (s.tick, s.episode, s.step, s.seed, s.reward) == (12, 3, 4, None, -0.75)
    assert s.terminated and not s.truncated and s.done
    assert s.obs_labels == LABELS and s.stamp_ns == 120_000_000 and s.action_tick == 11
    # the safe action (or step 0): -1; an older held action (free-running): an earlier tick
    assert state.decode(wire(a_state(action_tick=-1))).action_tick == -1
    assert state.decode(wire(a_state(action_tick=9))).action_tick == 9
    assert state.decode(wire(a_state(step=0, truncated=False, action_tick=-1))).action_tick == -1


def test_state_is_readable_in_echo():
    msg = a_state()
    assert msg.header.frame_id == "skill_critic_ros.state/2"
    assert list(msg.name) == ["tick", "episode", "step", "seed", "reward", "terminated", "truncated", "action_tick",
                              *LABELS]
    assert list(msg.position)[:8] == [12.0, 3.0, 4.0, 42.0, 1.0, 0.0, 1.0, 11.0]


def test_action_round_trip():
    a = action.decode(wire(action.encode(2**30 + 7, 5, [0.25, -1.0], stamp_ns=7)), act_dim=2)
    assert (a.tick, a.episode, a.stamp_ns) == (2**30 + 7, 5, 7)
    assert a.action.dtype == np.float32 and a.action.tolist() == [0.25, -1.0]
    assert list(action.encode(1, 0, [0.0, 0.0]).name) == ["tick", "episode", "a_0", "a_1"]


def test_skill_round_trip_and_k():
    z = np.linspace(-2, 2, 10).astype(np.float32)
    msg = skill.encode(100, 2, 10, z)
    assert list(msg.name)[3:] == [f"z_{i}" for i in range(10)]  # `ros2 topic echo /skill` shows z_0..z_9
    sk = skill.decode(wire(msg), nz=10)
    assert (sk.tick, sk.episode, sk.horizon) == (100, 2, 10) and np.array_equal(sk.z, z)
    assert sk.k_at(100) == 0 and sk.k_at(109) == 9
    with pytest.raises(ValueError):
        sk.k_at(110)
    flat = skill.decode(wire(skill.encode(5, 0, 1, [])), nz=0)  # flat algorithms: nz = 0
    assert flat.z.shape == (0,)


def test_weights_round_trip_with_state_dict():
    sd = {"w": torch.arange(6, dtype=torch.float32).reshape(2, 3), "b": torch.zeros(3)}
    msg = weights.encode("hl", 2**40, weights.state_dict_to_bytes(sd))
    w = weights.decode(wire(msg), policy="hl")
    assert (w.policy, w.version) == ("hl", 2**40)
    back = weights.bytes_to_state_dict(w.payload)
    assert set(back) == {"w", "b"} and torch.equal(back["w"], sd["w"])
    assert topics.policy_weights("hl") == "policy_weights/hl"


def test_metrics_round_trip_keeps_nan():
    m = metrics.decode(wire(metrics.encode({"train/loss": float("nan"), "sim/ticks": 2.0**40}, 5)))
    assert math.isnan(m.values["train/loss"]) and m.values["sim/ticks"] == 2.0**40 and m.stamp_ns == 5


def test_reset_permit_clock_round_trip():
    assert reset.decode(wire(reset.encode(None))).seed is None
    assert reset.decode(wire(reset.encode(2**50))).seed == 2**50
    assert step_permit.decode(wire(step_permit.encode(2**60))).up_to_tick == 2**60
    assert step_request.decode(wire(step_request.encode(2**60 + 1))).next_tick == 2**60 + 1
    with pytest.raises(ValueError, match="step_request.next_tick"):
        step_request.encode(-1)
    dt_ns = clock.dt_to_ns(0.01)
    assert dt_ns == 10_000_000
    t = clock.sim_time_ns(2**30 + 1, dt_ns)
    assert clock.decode(wire(clock.encode(t))) == (2**30 + 1) * 10_000_000  # exact, no float drift
    with pytest.raises(ValueError, match="builtin_interfaces/Time"):  # Time.sec is an int32
        clock.encode(clock.sim_time_ns(2**40, dt_ns))


def test_env_spec_round_trip():
    spec = EnvSpec("line", "v1", ("x", "v"), np.array([-1, -2]), np.array([1, 2]), np.array([-1]), np.array([1]),
                   50, ("v",))
    info = env_spec.decode(wire(env_spec.encode(spec, 0.01)))
    assert info.dt == 0.01 and info.spec.to_dict() == spec.to_dict()


def test_topic_names_are_relative_except_clock():
    names = [topics.STATE, topics.ACTION, topics.SKILL, topics.POLICY_WEIGHTS, topics.METRICS, topics.RESET,
             topics.STEP_PERMIT, topics.STEP_REQUEST, topics.ENV_SPEC]
    assert all(not n.startswith("/") for n in names) and topics.CLOCK == "/clock"


# ------------------------------------------------------------------------------------- encoder guards ---
@pytest.mark.parametrize("kw", [dict(tick=-1), dict(tick=MAX_EXACT_INT + 1), dict(tick=1.0), dict(episode=True),
                                dict(obs=np.array([0, np.nan, 0])), dict(obs=np.zeros(2)), dict(reward=np.inf),
                                dict(action_tick=12), dict(action_tick=-2), dict(action_tick=True),
                                dict(step=0, truncated=False, action_tick=3)])
def test_state_encoder_refuses_what_the_wire_cannot_carry(kw):
    with pytest.raises(ValueError):
        a_state(**kw)


# ---------------------------------------------------------------------------------- malformed: state ---
STATE_CASES = {
    "wrong layout tag": (lambda m: setattr(m.header, "frame_id", "base_link") or m, r"state\.header\.frame_id"),
    "wrong header label": (lambda m: m.name.__setitem__(0, "tock") or m, r"state\.name\[0\]"),
    "swapped flags": (lambda m: m.name.__setitem__(5, "truncated") or m, r"state\.name\[5\]"),
    "too few values": (lambda m: setattr(m, "position", m.position[:-1]) or m, r"state\.position"),
    "labels missing": (lambda m: setattr(m, "name", ["tick"]) or setattr(m, "position", [1.0]) or m, r"state\.name"),
    "velocity filled": (lambda m: setattr(m, "velocity", [0.0] * len(m.name)) or m, r"state\.velocity"),
    "negative tick": (lambda m: set_pos(m, 0, -1.0), r"state\.tick"),
    "fractional tick": (lambda m: set_pos(m, 0, 1.5), r"state\.tick"),
    "tick beyond 2^53": (lambda m: set_pos(m, 0, 2.0**54), r"state\.tick"),
    "NaN episode": (lambda m: set_pos(m, 1, math.nan), r"state\.episode"),
    "negative step": (lambda m: set_pos(m, 2, -3.0), r"state\.step"),
    "seed below -1": (lambda m: set_pos(m, 3, -2.0), r"state\.seed"),
    "inf reward": (lambda m: set_pos(m, 4, math.inf), r"state\.reward"),
    "flag not 0/1": (lambda m: set_pos(m, 5, 0.5), r"state\.terminated"),
    "truncated 2": (lambda m: set_pos(m, 6, 2.0), r"state\.truncated"),
    "NaN observation": (lambda m: set_pos(m, 9, math.nan), r"state\.position\[9\] \(pos_y\)"),
    "inf observation": (lambda m: set_pos(m, 10, -math.inf), r"state\.position\[10\] \(vel_x\)"),
    "observation beyond float32": (lambda m: set_pos(m, 8, 1e39), r"state\.position\[8\] \(pos_x\)"),
    "terminal at step 0": (lambda m: set_pos(m, 2, 0.0), r"state\.step"),
    "duplicate obs label": (lambda m: m.name.__setitem__(9, "pos_x") or m, r"state\.name\[9\].*duplicate"),
    "action_tick not earlier": (lambda m: set_pos(m, 7, 12.0), r"state\.action_tick = 12: must name an earlier"),
    "action_tick below -1": (lambda m: set_pos(m, 7, -2.0), r"state\.action_tick"),
    "fractional action_tick": (lambda m: set_pos(m, 7, 10.5), r"state\.action_tick"),
    "action into step 0": (lambda m: set_pos(set_pos(set_pos(m, 2, 0.0), 6, 0.0), 7, 5.0),
                           r"state\.action_tick = 5 at step 0"),
}


@pytest.mark.parametrize("case", sorted(STATE_CASES))
def test_state_malformed_raises_decode_error_naming_the_field(case):
    mutate, field = STATE_CASES[case]
    msg = mutate(a_state())
    with pytest.raises(DecodeError, match=field):
        state.decode(wire(msg))


def test_state_observation_layout_checked_against_expected_labels():
    msg = a_state()
    with pytest.raises(DecodeError, match=r"state\.name\[10\]: expected 'vel_y', got 'vel_x'"):
        state.decode(msg, ("pos_x", "pos_y", "vel_y"))
    with pytest.raises(DecodeError, match=r"state\.name: expected 4 payload values"):
        state.decode(msg, LABELS + ("extra",))


def test_wrong_message_type_raises_decode_error():
    for decode in (state.decode, action.decode, skill.decode, metrics.decode):
        with pytest.raises(DecodeError, match="expected sensor_msgs/msg/JointState"):
            decode(Int64(data=1))
    with pytest.raises(DecodeError, match="weights: expected std_msgs/msg/UInt8MultiArray"):
        weights.decode(Int64())
    with pytest.raises(DecodeError, match="reset: expected std_msgs/msg/Int64"):
        reset.decode(UInt64())
    with pytest.raises(DecodeError, match="step_permit: expected std_msgs/msg/UInt64"):
        step_permit.decode(Int64())
    with pytest.raises(DecodeError, match="clock: expected rosgraph_msgs/msg/Clock"):
        clock.decode(Int64())


# ------------------------------------------------------------------------------ malformed: action/skill ---
def test_action_malformed():
    good = action.encode(3, 1, [0.1, 0.2])
    with pytest.raises(DecodeError, match=r"action\.name: expected 3 payload values"):
        action.decode(wire(good), act_dim=3)
    m = wire(good)
    m.name[3] = "b"
    with pytest.raises(DecodeError, match=r"action\.name\[3\]: expected 'a_1'"):
        action.decode(m)
    with pytest.raises(DecodeError, match=r"action\.position\[2\] \(a_0\)"):
        action.decode(set_pos(wire(good), 2, math.nan))
    with pytest.raises(DecodeError, match=r"action\.episode"):
        action.decode(set_pos(wire(good), 1, -1.0))
    with pytest.raises(DecodeError, match=r"action\.header\.frame_id"):
        action.decode(a_state())  # a state is not an action


def test_skill_malformed():
    good = skill.encode(10, 0, 10, np.zeros(4))
    with pytest.raises(DecodeError, match=r"skill\.horizon"):
        skill.decode(set_pos(wire(good), 2, 0.0))
    with pytest.raises(DecodeError, match=r"skill\.position\[5\] \(z_2\)"):
        skill.decode(set_pos(wire(good), 5, math.inf))
    with pytest.raises(DecodeError, match=r"skill\.name: expected 10 payload values"):
        skill.decode(wire(good), nz=10)


# ---------------------------------------------------------------------------------- malformed: others ---
def _weights_msg(label="layout=skill_critic_ros.weights/1 policy=ll version=3", data=b"abc", size=None):
    m = UInt8MultiArray()
    n = len(data) if size is None else size
    m.layout.dim = [MultiArrayDimension(label=label, size=n, stride=n)]
    m.data = data
    return m


@pytest.mark.parametrize("msg,field", [
    (_weights_msg(label="layout=skill_critic_ros.weights/2 policy=ll version=3"), "expected layout"),
    (_weights_msg(label="layout=skill_critic_ros.weights/1 policy=xx version=3"), r"weights\.policy"),
    (_weights_msg(label="layout=skill_critic_ros.weights/1 policy=ll version=-3"), r"weights\.version"),
    (_weights_msg(label="layout=skill_critic_ros.weights/1 policy=ll"), "expected keys"),
    (_weights_msg(label="layout=skill_critic_ros.weights/1 policy=ll version=3 version=4"), "malformed token"),
    (_weights_msg(label="layout=skill_critic_ros.weights/1 policy=ll version=3 valid_until=x"), r"weights\.valid_until"),
    (_weights_msg(label="layout=skill_critic_ros.weights/1 policy=ll version=3 until=4"), "expected keys"),
    (_weights_msg(label="layout=skill_critic_ros.weights/1 policy=ll session=-1 version=3"), r"weights\.session"),
    (_weights_msg(size=4), r"weights\.layout\.dim\[0\]\.size"),
    (_weights_msg(data=b""), r"weights\.layout\.dim\[0\]\.size"),
])
def test_weights_malformed(msg, field):
    with pytest.raises(DecodeError, match=field):
        weights.decode(wire(msg))


def test_weights_validity_range():
    """valid_until (env-step index n = tick - episode) is optional and round-trips exactly."""
    w = weights.decode(wire(weights.encode("ll", 7, b"abc", valid_until=2**53)))
    assert (w.version, w.valid_until) == (7, 2**53)
    assert w.covers(2**53 - 1) and not w.covers(2**53)
    w = weights.decode(wire(weights.encode("hl", 7, b"abc")))
    assert w.valid_until is None and w.covers(10**15)
    assert weights.env_step_index(tick=2005, episode=2) == 2003
    with pytest.raises(ValueError, match=r"weights\.valid_until"):
        weights.encode("hl", 1, b"abc", valid_until=-1)


def test_weights_policy_mismatch_and_unsafe_payload():
    good = _weights_msg()
    assert weights.decode(good).version == 3
    with pytest.raises(DecodeError, match=r"weights\.policy = 'll'"):
        weights.decode(good, policy="hl")  # a miswired remap is detected
    with pytest.raises(DecodeError, match=r"weights\.data"):
        weights.bytes_to_state_dict(b"not a torch file")

    class Evil:
        def __reduce__(self):
            return (print, ("executed",))

    buf = io.BytesIO()
    torch.save({"x": Evil()}, buf)
    with pytest.raises(DecodeError, match=r"weights\.data"):  # weights_only=True refuses arbitrary objects
        weights.bytes_to_state_dict(buf.getvalue())


def test_metrics_malformed():
    m = metrics.encode({"a": 1.0, "b": 2.0})
    m.name[1] = "a"
    with pytest.raises(DecodeError, match=r"metrics\.name\[1\] = 'a': duplicate"):
        metrics.decode(m)
    m.name[1] = ""
    with pytest.raises(DecodeError, match=r"metrics\.name\[1\]"):
        metrics.decode(m)


def test_reset_malformed():
    with pytest.raises(DecodeError, match=r"reset\.data = -2"):
        reset.decode(Int64(data=-2))
    with pytest.raises(DecodeError, match=r"reset\.data"):
        reset.decode(Int64(data=MAX_EXACT_INT + 1))


@pytest.mark.parametrize("data,field", [
    ("{not json", r"env_spec\.data: not JSON"),
    (json.dumps({"layout": "other"}), r"env_spec\.data\.layout"),
    (json.dumps({"layout": "skill_critic_ros.env_spec/1", "dt": -1, "spec": {}}), r"env_spec\.data\.dt"),
    (json.dumps({"layout": "skill_critic_ros.env_spec/1", "dt": 0.1, "spec": {"name": "x"}}), r"env_spec\.data\.spec"),
])
def test_env_spec_malformed(data, field):
    with pytest.raises(DecodeError, match=field):
        env_spec.decode(String(data=data))


def test_payload_is_exactly_float64_on_the_wire():
    """Integers are exact because the wire type is float64 (array typecode 'd'), not float32."""
    msg = wire(a_state(tick=2**24 + 1))
    assert isinstance(msg.position, array.array) and msg.position.typecode == "d"
    assert msg.position[0] == 2**24 + 1 and int(np.float32(2**24 + 1)) != 2**24 + 1


def test_weights_session_round_trip_and_acceptance_rule():
    """Versions are ordered within a publisher session; another session's weights (a restarted trainer,
    whose versions continue from its checkpoint) supersede the held ones whatever their version."""
    msg = weights.encode("hl", 4, b"abc", valid_until=90, session=2**52)
    assert "session=4503599627370496 version=4 valid_until=90" in msg.layout.dim[0].label
    w = weights.decode(wire(msg))
    assert (w.version, w.valid_until, w.session) == (4, 90, 2**52)
    assert weights.decode(wire(weights.encode("hl", 4, b"abc"))).session is None
    assert weights.supersedes(w, None, None)  # nothing held yet
    assert weights.supersedes(w, 3, 2**52) and not weights.supersedes(w, 4, 2**52)  # same session: newer only
    assert weights.supersedes(w, 12, 7) and weights.supersedes(w, 12, None)  # another session: at once
    with pytest.raises(ValueError, match="weights.session"):
        weights.encode("hl", 4, b"abc", session=-1)
