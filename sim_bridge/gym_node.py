"""gym_bridge node: serves any Gymnasium environment with a continuous action space on the topic contract.

    gym_bridge --ros-args -p env_id:=Pendulum-v1 -p step_gate:=true
    ros2 run skill_critic_ros gym_bridge --ros-args -p env_id:=MountainCarContinuous-v0

A second simulation node, written against docs/TOPICS.md and msgs_py only: it shares no code with the
maze's sim_bridge (sim_bridge/node.py, sim_bridge/stepping.py). The unchanged skill_selector, ll_policy
and trainer nodes train against it (tests/test_gym_bridge.py), which shows the contract is everything a
simulation has to implement.

What it does (the lockstep protocol of docs/TOPICS.md):
- publishes ``env_spec`` (latched) at start-up, then waits for ``wait_for_subscribers`` subscribers on
  ``state`` and, with ``step_gate: true``, for a ``step_permit``; resets with ``seed`` and publishes tick 0;
- on the action of the awaited (tick, episode) steps the env and publishes the next tick; without one
  within ``action_timeout`` s it applies the safe action (zeros, clipped) and counts a timeout;
- publishes a terminal state (terminated / truncated) followed at once by step 0 of the next episode;
- a ``reset`` message abandons the episode at the next tick boundary (seeded or not);
- with the step gate, publishes no state and no /clock above the highest permit (no timeout counted
  while it is held) and latches the tick it holds back on ``step_request`` (a trainer restarted while the
  simulation is held learns where to permit from);
- drops (stale, mismatched, duplicate, malformed actions; malformed resets and permits) are counted,
  logged rate-limited and have no other effect; every counter goes to ``metrics`` as ``sim/...``.

Observation and action spaces: sim_bridge.gym_env.GymEnv (flattened Box observation with labels,
action box served as [-1, 1]^A with ``action_scaling``). Parameters: params/gym_bridge.yaml.
"""
from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import rclpy.logging
from rclpy.clock import Clock, ClockType
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Int64, String, UInt64

from msgs_py import action as action_msg
from msgs_py import clock as clock_msg
from msgs_py import env_spec as env_spec_msg
from msgs_py import metrics as metrics_msg
from msgs_py import qos, topics
from msgs_py import reset as reset_msg
from msgs_py import state as state_msg
from msgs_py import step_permit as permit_msg
from msgs_py import step_request as request_msg
from sim_bridge.env_api import episode_seed
from skill_critic_ros.config import Param, ParamError
from skill_critic_ros.nodes.common import DropCounter, ParamNode, format_help, log_startup, run_node

NODE_NAME = "gym_bridge"

SCHEMA: tuple[Param, ...] = (
    Param("env_id", str, "Gymnasium environment id with a Box action space, e.g. Pendulum-v1"),
    Param("make_kwargs", str, "JSON object of extra keyword arguments for gymnasium.make, e.g. {\"g\": 9.81}"),
    Param("dt", float, "simulated seconds per tick (/clock = tick * dt); 0 = the env's own step time", 0.0, 10.0),
    Param("max_episode_steps", int, "time limit per episode (truncation); 0 = the env's registered limit", 0, 10**9),
    Param("seed", int, "seed of the first reset; -1 = unseeded (episode_seeds: derived: the base seed)", -1, 2**53),
    Param("episode_seeds", str, "first: only the first reset uses 'seed', later ones continue the env's random "
          "stream; derived: every reset without an explicit seed uses episode_seed(seed, episode), as the "
          "trainer's runner does", choices=("first", "derived")),
    Param("action_timeout", float, "seconds to wait for the action of a tick before applying zeros", 0.01, 3600.0),
    Param("step_gate", bool, "clock gate: publish no tick above the latest step_permit"),
    Param("wait_for_subscribers", int, "number of subscribers on 'state' before tick 0 is published", 0, 1000),
    Param("metrics_period", float, "seconds between counter messages on 'metrics'; 0 = none", 0.0, 3600.0),
    Param("publish_clock", bool, "publish /clock (rosgraph_msgs/Clock) with every tick"),
    Param("obs_labels", str, "comma-separated label of every observation element; empty = obs_00, obs_01, ..."),
    Param("agent_centric", str, "comma-separated labels the skill priors read; empty = every observation element"),
    Param("obs_bound", float, "bound used for observation elements whose space is unbounded", 1e-6, 1e9),
    Param("action_scaling", bool, "serve actions in [-1, 1] and map them linearly onto the env's action box"),
)

# verdicts of an offered action (the drop reasons of docs/TOPICS.md)
APPLIED, STALE, MISMATCHED, DUPLICATE = "applied", "stale", "mismatched", "duplicate"


# ---------------------------------------------------------------------------------- the protocol ---
@dataclass(frozen=True)
class Tick:
    """One published state."""

    tick: int
    episode: int
    step: int
    seed: int | None
    obs: np.ndarray
    reward: float = 0.0
    terminated: bool = False
    truncated: bool = False
    action_tick: int = -1  # tick whose action was applied in the step into this state; -1: the safe action

    @property
    def done(self) -> bool:
        return self.terminated or self.truncated


class LockstepServer:
    """The lockstep protocol of docs/TOPICS.md over one env (ROS-free; the node feeds it events).

    ``advance(now)`` returns the states that may be published now, in order; call it after every event
    (action, reset request, permit, watchdog timer). ``episode_seeds`` (optional): episode index -> seed of
    every reset without an explicit seed (the first included); without it only the first reset uses
    ``initial_seed`` and later ones continue the env's random stream.
    """

    def __init__(self, env, action_timeout: float, initial_seed: int | None, gate: bool,
                 episode_seeds: Callable[[int], int] | None = None) -> None:
        self.env = env
        self.action_timeout = float(action_timeout)
        self.gate = gate
        self.permit = -1
        self.last: Tick | None = None       # the last published state
        self.safe_action = np.clip(np.zeros(env.spec.act_dim, np.float32), env.spec.act_low, env.spec.act_high)
        self._initial_seed = initial_seed
        self._episode_seeds = episode_seeds
        self._episode = -1
        self._episode_seed: int | None = None
        self._action: np.ndarray | None = None
        self._reset: tuple[int | None] | None = None  # (seed,) of a pending reset request
        self._published_at = math.inf
        self._announced = -1  # the last held tick returned by newly_held()
        self.counts = {"episodes": 0, "reset_requests": 0, "actions_applied": 0, "action_timeouts": 0}

    @property
    def next_tick(self) -> int:
        return 0 if self.last is None else self.last.tick + 1

    def gate_open(self) -> bool:
        return not self.gate or self.permit >= self.next_tick

    def newly_held(self) -> int | None:
        """The tick the closed gate holds back, the first time it holds that tick; else None (the node
        latches it on ``step_request``, so a permit giver that starts late knows where to permit from)."""
        if self.gate_open() or self.next_tick == self._announced:
            return None
        self._announced = self.next_tick
        return self._announced

    def grant(self, up_to_tick: int) -> None:
        self.permit = max(self.permit, int(up_to_tick))  # a high-water mark: order does not matter

    def request_reset(self, seed: int | None) -> None:
        self._reset = (seed,)
        self.counts["reset_requests"] += 1

    def offer_action(self, tick: int, episode: int, action: np.ndarray) -> str:
        cur = self.last
        if cur is None or episode > cur.episode or (episode == cur.episode and tick > cur.tick):
            return MISMATCHED  # names a state that was never published
        if episode < cur.episode or tick < cur.tick or cur.done:
            return STALE       # an older state, or the terminal one nobody acts on
        if self._action is not None:
            return DUPLICATE
        self._action = np.asarray(action, np.float32)
        return APPLIED

    def _reset_env(self, seed: int | None) -> Tick:
        obs, _info = self.env.reset(seed=seed)
        self._episode += 1
        self._episode_seed = seed
        self._reset = None
        self.counts["episodes"] += 1
        return Tick(self.next_tick, self._episode, 0, seed, np.asarray(obs, np.float32))

    def _next_state(self, now: float) -> Tick | None:
        """The state that follows the last one, if it is due (else None)."""
        cur = self.last
        if self._reset is not None:  # external reset (before tick 0 it seeds the first episode)
            return self._reset_env(self._reset[0])
        if cur is None or cur.done:  # first episode, or the natural end of one
            if self._episode_seeds is not None:
                return self._reset_env(self._episode_seeds(self._episode + 1))
            return self._reset_env(self._initial_seed if cur is None else None)  # None: the stream continues
        if self._action is not None:
            action, action_tick = self._action, cur.tick
            self.counts["actions_applied"] += 1
        elif now - self._published_at >= self.action_timeout:
            action, action_tick = self.safe_action, -1
            self.counts["action_timeouts"] += 1
        else:
            return None
        obs, reward, terminated, truncated, _info = self.env.step(action)
        return Tick(cur.tick + 1, cur.episode, cur.step + 1, self._episode_seed, np.asarray(obs, np.float32),
                    float(reward), bool(terminated), bool(truncated) and not terminated, action_tick)

    def advance(self, now: float) -> list[Tick]:
        out: list[Tick] = []
        while self.gate_open():
            nxt = self._next_state(now)
            if nxt is None:
                break
            self._action = None
            self._published_at = now
            self.last = nxt
            out.append(nxt)
        if not self.gate_open():  # no timeout while the gate holds the step: the wait starts when it opens
            self._published_at = math.inf
        return out

    def note_gate_opened(self, now: float) -> None:
        """The gate opened: the action wait of the held step starts now."""
        if self._published_at == math.inf and self.last is not None:
            self._published_at = now


# ------------------------------------------------------------------------------------------ node ---
def _label_list(text: str) -> tuple[str, ...]:
    return tuple(s.strip() for s in text.split(",") if s.strip())


EnvFactory = Callable[..., object]


def _gym_env_factory(**kwargs):
    from sim_bridge.gym_env import GymEnv  # imports gymnasium: only when the node actually starts

    return GymEnv(**kwargs)


class GymBridge(ParamNode):
    def __init__(self, argv: Sequence[str], env_factory: EnvFactory | None = None) -> None:
        super().__init__(NODE_NAME, SCHEMA, argv)
        p = self.params
        self.env = self._make_env(env_factory or _gym_env_factory)
        self.spec = self.env.spec
        self._labels = list(self.spec.obs_labels)
        self._dt_ns = clock_msg.dt_to_ns(self.env.dt)
        seed = None if p["seed"] < 0 else p["seed"]
        if p["episode_seeds"] == "derived" and seed is None:
            raise ParamError(f"parameter '{NODE_NAME}.seed' = -1: episode_seeds: derived needs a base seed >= 0")
        seeds = (lambda e: episode_seed(seed, e)) if p["episode_seeds"] == "derived" else None
        self.server = LockstepServer(self.env, p["action_timeout"], seed, p["step_gate"], seeds)
        self.drops = DropCounter(self.get_logger())
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._started = False
        self._last_log: dict[str, float] = {}
        self._timeouts_logged = 0
        self._rate_mark = (time.monotonic(), 0)

        self._state_pub = self.create_publisher(JointState, topics.STATE, qos.STATE)
        self._clock_pub = self.create_publisher(ClockMsg, topics.CLOCK, qos.CLOCK) if p["publish_clock"] else None
        self._spec_pub = self.create_publisher(String, topics.ENV_SPEC, qos.ENV_SPEC)
        self._metrics_pub = self.create_publisher(JointState, topics.METRICS, qos.METRICS)
        self._request_pub = (self.create_publisher(UInt64, topics.STEP_REQUEST, qos.STEP_REQUEST)
                             if p["step_gate"] else None)
        act_dim = self.spec.act_dim
        self._action_topic = self.resolve_topic_name(topics.ACTION)
        reset_topic = self.resolve_topic_name(topics.RESET)
        self.create_subscription(JointState, topics.ACTION, self.drops.guard(
            self._action_topic, lambda m: action_msg.decode(m, act_dim), self._on_action), qos.ACTION)
        self.create_subscription(Int64, topics.RESET, self.drops.guard(reset_topic, reset_msg.decode, self._on_reset),
                                 qos.RESET)
        self.drops.declare(self._action_topic, ("malformed", STALE, MISMATCHED, DUPLICATE))
        self.drops.declare(reset_topic, ("malformed",))
        if p["step_gate"]:
            permit_topic = self.resolve_topic_name(topics.STEP_PERMIT)
            self.create_subscription(UInt64, topics.STEP_PERMIT, self.drops.guard(
                permit_topic, permit_msg.decode, self._on_permit), qos.STEP_PERMIT)
            self.drops.declare(permit_topic, ("malformed",))
        self._start_timer = self.create_timer(0.02, self._try_start, clock=self._steady)
        self.create_timer(p["action_timeout"] / 4.0, self._advance, clock=self._steady)  # timeout watchdog
        if p["metrics_period"] > 0:
            self.create_timer(p["metrics_period"], self._publish_metrics, clock=self._steady)
        self._spec_pub.publish(env_spec_msg.encode(self.spec, self.env.dt))
        log_startup(self, f"lockstep{' (step gate on)' if p['step_gate'] else ''}, env {self.spec.name}, "
                          f"dt {self.env.dt:g} s", p)

    def _make_env(self, factory: EnvFactory):
        p = self.params
        try:
            make_kwargs = json.loads(p["make_kwargs"] or "{}")
        except json.JSONDecodeError as e:
            raise ParamError(f"parameter '{NODE_NAME}.make_kwargs' = {p['make_kwargs']!r}: not JSON: {e}") from None
        if not isinstance(make_kwargs, dict):
            raise ParamError(f"parameter '{NODE_NAME}.make_kwargs' = {p['make_kwargs']!r}: must be a JSON object")
        try:
            return factory(env_id=p["env_id"], make_kwargs=make_kwargs, max_episode_steps=p["max_episode_steps"],
                           obs_labels=_label_list(p["obs_labels"]), agent_centric=_label_list(p["agent_centric"]),
                           obs_bound=p["obs_bound"], action_scaling=p["action_scaling"], dt=p["dt"])
        except Exception as e:  # gymnasium raises its own error types for unknown ids and bad kwargs
            raise ParamError(f"parameter '{NODE_NAME}.env_id' = {p['env_id']!r} (make_kwargs "
                             f"{p['make_kwargs']!r}): {type(e).__name__}: {e}") from e

    # ---------------------------------------------------------------------------------- events ---
    def _try_start(self) -> None:
        if self._started:
            return
        need, have = self.params["wait_for_subscribers"], self._state_pub.get_subscription_count()
        if have < need:
            self._log_every("start", 30.0, f"waiting for {need} subscriber(s) on '{self._state_pub.topic_name}' "
                                           f"(have {have})")
            return
        self._started = True
        self.destroy_timer(self._start_timer)
        self.get_logger().info(f"starting: {have} subscriber(s) on '{self._state_pub.topic_name}'")
        self._advance()

    def _on_action(self, a: action_msg.Action) -> None:
        verdict = self.server.offer_action(a.tick, a.episode, a.action)
        if verdict != APPLIED:
            last = self.server.last
            where = "before the first state" if last is None else f"awaiting tick {last.tick} of episode {last.episode}"
            self.drops.drop(self._action_topic, verdict, f"action for tick {a.tick} of episode {a.episode}, {where}")
            return
        self._advance()

    def _on_reset(self, r: reset_msg.ResetRequest) -> None:
        self.server.request_reset(r.seed)
        self.get_logger().info(f"reset requested (seed {r.seed}); effective at tick {self.server.next_tick}")
        self._advance()

    def _on_permit(self, g: permit_msg.StepPermit) -> None:
        was_open = self.server.gate_open()
        self.server.grant(g.up_to_tick)
        if not was_open and self.server.gate_open():
            self.server.note_gate_opened(time.monotonic())
        self._advance()

    def _advance(self) -> None:
        if not self._started:
            return
        for t in self.server.advance(time.monotonic()):
            stamp = clock_msg.sim_time_ns(t.tick, self._dt_ns)
            if self._clock_pub is not None:
                self._clock_pub.publish(clock_msg.encode(stamp))
            self._state_pub.publish(state_msg.encode(t.tick, t.episode, t.step, t.obs, self._labels, t.reward,
                                                     t.terminated, t.truncated, t.seed, stamp, t.action_tick))
        n = self.server.counts["action_timeouts"]
        if n != self._timeouts_logged:
            self._timeouts_logged = n
            self._log_every("timeout", 5.0, f"no action within {self.server.action_timeout} s: applied the safe "
                                             f"action ({n} timeouts so far)", warn=True)
        held = self.server.newly_held() if self._request_pub is not None else None
        if held is not None:
            self._request_pub.publish(request_msg.encode(held))
        if not self.server.gate_open():
            self._log_every("gate", 10.0, f"step gate: waiting for a step_permit >= {self.server.next_tick} "
                                          f"(have {self.server.permit})")

    # ------------------------------------------------------------------------------- reporting ---
    def counters(self) -> dict[str, float]:
        last = self.server.last
        now, ticks = time.monotonic(), self.server.next_tick
        t0, n0 = self._rate_mark
        self._rate_mark = (now, ticks)
        out = {"sim/tick": float(last.tick if last else -1), "sim/episode": float(last.episode if last else -1),
               "sim/ticks_per_s": (ticks - n0) / max(now - t0, 1e-9)}
        out.update({f"sim/{k}": float(v) for k, v in sorted(self.server.counts.items())})
        out.update(self.drops.as_metrics("sim/"))
        return out

    def _publish_metrics(self) -> None:
        self._metrics_pub.publish(metrics_msg.encode(self.counters(), time.time_ns()))

    def _log_every(self, key: str, period: float, text: str, warn: bool = False) -> None:
        now = time.monotonic()
        if now - self._last_log.get(key, -period) >= period:
            self._last_log[key] = now
            if warn:
                self.get_logger().warning(text)
            else:
                self.get_logger().info(text)

    def destroy_node(self) -> None:
        summary = "shutting down: " + ", ".join(f"{k}={v:g}" for k, v in self.counters().items())
        (self.get_logger() if self.context.ok() else rclpy.logging.get_logger(self.get_name() + ".exit")).info(summary)
        self.env.close()
        super().destroy_node()


def main(argv: Sequence[str] | None = None, env_factory: EnvFactory | None = None) -> int:
    """Entry point of the ``gym_bridge`` executable."""
    return run_node(lambda args: GymBridge(args, env_factory), argv, prog=NODE_NAME,
                    help_text=lambda: format_help(NODE_NAME, NODE_NAME, SCHEMA, __doc__))


if __name__ == "__main__":
    sys.exit(main())
