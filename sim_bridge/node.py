"""sim_bridge node: runs one environment and serves it on the topic contract (docs/TOPICS.md).

Modes (parameter ``mode``):
- ``lockstep`` (training): publish the state of tick t, wait for the action of tick t, step, publish
  tick t+1. The wait is bounded: after ``action_timeout`` seconds the safe action (zeros, clipped to the
  action bounds) is applied and counted (``sim/action_timeouts``). With ``step_gate: true`` the node
  also never publishes a tick above the latest ``step_permit`` (the trainer's clock gate), and announces
  each tick the gate holds back on the latched ``step_request``.
- ``free_run``: one step every 1/``free_run_rate`` wall seconds with the latest action held.

Episodes reset on termination and on the time limit (reported separately: ``terminated`` /
``truncated``), and on request (``reset`` topic, optionally seeded). /clock carries tick * dt. Actions for
another tick or episode are dropped and counted, malformed messages are logged, counted and dropped;
counters go to the ``metrics`` topic every ``metrics_period`` seconds and to the log at shutdown. The
stepping protocol itself is ROS-free (sim_bridge.stepping); this node only wires it to topics and timers.
"""
from __future__ import annotations

import sys
import time
from typing import Callable, Sequence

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
from sim_bridge.env_api import Env, episode_seed
from sim_bridge.stepping import APPLIED, DUPLICATE, MISMATCHED, STALE, EpisodeRunner, FreeRun, Lockstep, TickRecord
from skill_critic_ros.config import Param, ParamError
from skill_critic_ros.nodes.common import DropCounter, ParamNode, format_help, log_startup, run_node

NODE_NAME = "sim_bridge"
LOCKSTEP, FREE_RUN = "lockstep", "free_run"

SCHEMA: tuple[Param, ...] = (
    Param("task", str, "environment: a registered task name (sim_bridge.list_tasks()) or a layout file path"),
    Param("mode", str, "lockstep: wait for the action of every tick; free_run: fixed rate, latest action held",
          choices=(LOCKSTEP, FREE_RUN)),
    Param("dt", float, "simulated seconds per tick (/clock = tick * dt); must equal the env's dt if it has one",
          1e-6, 10.0),
    Param("max_episode_steps", int, "time limit per episode (truncation); 0 = the env's own limit", 0, 10**9),
    Param("seed", int, "seed of the first reset; -1 = unseeded (episode_seeds: derived: the base seed)", -1, 2**53),
    Param("episode_seeds", str, "first: only the first reset uses 'seed', later ones continue the env's "
          "random stream; derived: every reset without an explicit seed uses episode_seed(seed, episode), "
          "as the in-process trainer does", choices=("first", "derived")),
    Param("action_timeout", float, "lockstep: seconds to wait for an action before applying zeros", 0.01, 3600.0),
    Param("free_run_rate", float, "free_run: ticks per wall-clock second", 0.1, 100000.0),
    Param("step_gate", bool, "clock gate: publish no tick above the latest step_permit (off: run freely)"),
    Param("wait_for_subscribers", int, "number of subscribers on 'state' before tick 0 is published", 0, 1000),
    Param("metrics_period", float, "seconds between counter messages on 'metrics'; 0 = none", 0.0, 3600.0),
    Param("publish_clock", bool, "publish /clock (rosgraph_msgs/Clock) with every tick"),
)

EnvFactory = Callable[..., Env]


def _default_env_factory(task: str, **overrides) -> Env:
    from sim_bridge.registry import make_env  # imports MuJoCo: only when the node actually starts

    return make_env(task, **overrides)


class SimBridge(ParamNode):
    def __init__(self, argv: Sequence[str], env_factory: EnvFactory | None = None) -> None:
        super().__init__(NODE_NAME, SCHEMA, argv)
        p = self.params
        self.env = self._make_env(env_factory or _default_env_factory)
        self.spec = self.env.spec
        self._obs_labels = list(self.spec.obs_labels)
        self._dt_ns = clock_msg.dt_to_ns(p["dt"])
        self._lockstep = p["mode"] == LOCKSTEP
        seed = None if p["seed"] < 0 else p["seed"]
        if p["episode_seeds"] == "derived" and seed is None:
            raise ParamError(f"parameter '{NODE_NAME}.seed' = -1: episode_seeds: derived needs a base seed >= 0")
        seeds = (lambda e: episode_seed(seed, e)) if p["episode_seeds"] == "derived" else None
        runner = EpisodeRunner(self.env)
        self.schedule = (Lockstep(runner, p["action_timeout"], seed, p["step_gate"], seeds) if self._lockstep
                         else FreeRun(runner, seed, p["step_gate"], seeds))
        self.drops = DropCounter(self.get_logger())
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)  # never sim time: this node makes it
        self._started = False
        self._logged_timeouts = 0
        self._last_warn: dict[str, float] = {}
        self._rate_mark = (time.monotonic(), 0)

        # publishers
        self._state_pub = self.create_publisher(JointState, topics.STATE, qos.STATE)
        self._clock_pub = self.create_publisher(ClockMsg, topics.CLOCK, qos.CLOCK) if p["publish_clock"] else None
        self._spec_pub = self.create_publisher(String, topics.ENV_SPEC, qos.ENV_SPEC)
        self._metrics_pub = self.create_publisher(JointState, topics.METRICS, qos.METRICS)
        self._request_pub = (self.create_publisher(UInt64, topics.STEP_REQUEST, qos.STEP_REQUEST)
                             if p["step_gate"] else None)
        # subscriptions
        act_dim = self.spec.act_dim
        self._action_topic = self.resolve_topic_name(topics.ACTION)
        self.create_subscription(JointState, topics.ACTION, self.drops.guard(
            self._action_topic, lambda m: action_msg.decode(m, act_dim), self._on_action), qos.ACTION)
        reset_topic = self.resolve_topic_name(topics.RESET)
        self.create_subscription(Int64, topics.RESET, self.drops.guard(reset_topic, reset_msg.decode, self._on_reset),
                                 qos.RESET)
        self.drops.declare(self._action_topic, ("malformed", STALE, MISMATCHED, DUPLICATE))
        self.drops.declare(reset_topic, ("malformed",))
        if p["step_gate"]:
            permit_topic = self.resolve_topic_name(topics.STEP_PERMIT)
            self.create_subscription(UInt64, topics.STEP_PERMIT, self.drops.guard(
                permit_topic, permit_msg.decode, self._on_permit), qos.STEP_PERMIT)
            self.drops.declare(permit_topic, ("malformed",))
        # timers (steady clock)
        self._start_timer = self.create_timer(0.02, self._try_start, clock=self._steady)
        if self._lockstep:  # watchdog of the action timeout, resolution action_timeout / 4 (>= 2.5 ms)
            self.create_timer(p["action_timeout"] / 4.0, self._advance, clock=self._steady)
        else:
            self.create_timer(1.0 / p["free_run_rate"], self._free_run_tick, clock=self._steady)
        if p["metrics_period"] > 0:
            self.create_timer(p["metrics_period"], self._publish_metrics, clock=self._steady)

        self._spec_pub.publish(env_spec_msg.encode(self.spec, p["dt"]))
        log_startup(self, p["mode"] + (" (step gate on)" if p["step_gate"] else ""), p)

    def _make_env(self, factory: EnvFactory) -> Env:
        p = self.params
        overrides = {"max_episode_steps": p["max_episode_steps"]} if p["max_episode_steps"] > 0 else {}
        try:
            env = factory(p["task"], **overrides)
        except (KeyError, FileNotFoundError, TypeError, ValueError) as e:
            reason = e.args[0] if isinstance(e, KeyError) and e.args else e  # KeyError's str() adds quotes
            raise ParamError(f"parameter '{NODE_NAME}.task' = {p['task']!r}: {reason}") from e
        env_dt = getattr(env, "dt", None)
        if env_dt is not None and abs(float(env_dt) - p["dt"]) > 1e-9 * max(1.0, p["dt"]):
            raise ParamError(f"parameter '{NODE_NAME}.dt' = {p['dt']!r}: the env '{env.spec.name}' steps "
                             f"{float(env_dt)!r} s per tick")
        return env

    # ----------------------------------------------------------------------------------- events ---
    def _try_start(self) -> None:
        if self._started:  # a timer event may already be queued when the timer is destroyed
            return
        need = self.params["wait_for_subscribers"]
        have = self._state_pub.get_subscription_count()
        if have < need:
            self._warn_every("start", 30.0, f"waiting for {need} subscriber(s) on '{self._state_pub.topic_name}' "
                                   f"(have {have})", info=True)
            return
        self._started = True
        self.destroy_timer(self._start_timer)
        self.get_logger().info(f"starting: {have} subscriber(s) on '{self._state_pub.topic_name}'")
        if self._lockstep:
            self._advance()

    def _on_action(self, a: action_msg.Action) -> None:
        verdict = self.schedule.offer_action(a.tick, a.episode, a.action)
        if verdict != APPLIED:
            cur = self.schedule.runner.current
            where = "before the first state" if cur is None else f"awaiting tick {cur.tick} of episode {cur.episode}"
            self.drops.drop(self._action_topic, verdict, f"action for tick {a.tick} of episode {a.episode}, {where}")
        elif self._lockstep:
            self._advance()

    def _on_reset(self, r: reset_msg.ResetRequest) -> None:
        self.schedule.request_reset(r.seed)
        self.get_logger().info(f"reset requested (seed {r.seed}); effective at tick {self.schedule.runner.next_tick}")
        if self._lockstep:
            self._advance()

    def _on_permit(self, g: permit_msg.StepPermit) -> None:
        self.schedule.grant(g.up_to_tick)
        if self._lockstep:
            self._advance()

    def _advance(self) -> None:
        """Lockstep: publish whatever the protocol allows now (also the watchdog timer's callback)."""
        sched: Lockstep = self.schedule  # type: ignore[assignment]
        self._publish(sched.advance(time.monotonic(), may_start=self._started))
        timeouts = sched.counts["action_timeouts"]
        if timeouts != self._logged_timeouts:
            self._warn_every("timeout", 5.0, f"no action within {sched.action_timeout} s for tick(s) before "
                                  f"{sched.runner.next_tick}: applied the safe action ({timeouts} timeouts so far)")
            self._logged_timeouts = timeouts
        self._announce_hold()
        if self._started and not sched.gate_open():
            # normal while training (the trainer paces the simulation): info, at most every 10 s
            self._warn_every("gate", 10.0, f"step gate: waiting for a step_permit >= {sched.runner.next_tick} "
                                   f"(have {sched.permit})", info=True)

    def _free_run_tick(self) -> None:
        if self._started:
            self._publish(self.schedule.tick())  # type: ignore[union-attr]
            self._announce_hold()

    def _announce_hold(self) -> None:
        """step_gate: latch the tick the gate now holds back on ``step_request`` (once per tick)."""
        held = self.schedule.newly_held() if self._request_pub is not None and self._started else None
        if held is not None:
            self._request_pub.publish(request_msg.encode(held))

    # -------------------------------------------------------------------------------- publishing ---
    def _publish(self, records: list[TickRecord]) -> None:
        for r in records:
            stamp = clock_msg.sim_time_ns(r.tick, self._dt_ns)
            if self._clock_pub is not None:
                self._clock_pub.publish(clock_msg.encode(stamp))
            self._state_pub.publish(state_msg.encode(
                r.tick, r.episode, r.step, r.obs, self._obs_labels, r.reward, r.terminated, r.truncated,
                r.seed, stamp, r.action_tick))

    def counters(self) -> dict[str, float]:
        """Every counter of the node as ``sim/...`` metrics."""
        cur = self.schedule.runner.current
        now, ticks = time.monotonic(), self.schedule.runner.next_tick
        t0, n0 = self._rate_mark
        self._rate_mark = (now, ticks)
        out = {"sim/tick": float(cur.tick if cur else -1), "sim/episode": float(cur.episode if cur else -1),
               "sim/ticks_per_s": (ticks - n0) / max(now - t0, 1e-9)}
        out.update({f"sim/{k}": float(v) for k, v in sorted(self.schedule.counts.items())})
        out.update(self.drops.as_metrics("sim/"))
        return out

    def _publish_metrics(self) -> None:
        self._metrics_pub.publish(metrics_msg.encode(self.counters(), time.time_ns()))

    def _warn_every(self, key: str, period: float, text: str, info: bool = False) -> None:
        """Log ``text`` at most once per ``period`` seconds per ``key`` (no log floods from timers)."""
        now = time.monotonic()
        if now - self._last_warn.get(key, -period) >= period:
            self._last_warn[key] = now
            if info:  # separate call sites: rclpy refuses two severities from one line
                self.get_logger().info(text)
            else:
                self.get_logger().warning(text)

    def destroy_node(self) -> None:
        summary = "shutting down: " + ", ".join(f"{k}={v:g}" for k, v in self.counters().items())
        # after SIGINT the context is already shut down and the node logger's /rosout publisher with it
        (self.get_logger() if self.context.ok() else rclpy.logging.get_logger(self.get_name() + ".exit")).info(summary)
        self.env.close()
        super().destroy_node()


def main(argv: Sequence[str] | None = None, env_factory: EnvFactory | None = None) -> int:
    """Entry point of the ``sim_bridge`` executable; ``env_factory`` replaces make_env (tests, embedding)."""
    return run_node(lambda args: SimBridge(args, env_factory), argv, prog=NODE_NAME,
                    help_text=lambda: format_help(NODE_NAME, NODE_NAME, SCHEMA, __doc__))


if __name__ == "__main__":
    sys.exit(main())
