"""trainer node: Stage 2 learning from the node graph's messages -- the runner's loop, fed by topics.

Subscribes to ``state``, ``action`` and (hierarchical algorithms) ``skill``; joins them by tick and
episode into environment steps (:mod:`skill_critic_ros.nodes.tick_join`: a missing piece drops that
transition and is counted, nothing is ever joined across ticks or episodes); feeds the core's
``TransitionAssembler`` (the runner's, ``strict=False``) and ``Learner.add``; runs ``Learner.update`` on
the core's schedule (``Learner.updates_due``); publishes the acting policies' weights on
``policy_weights/hl`` and ``policy_weights/ll`` at the core's sync points (``Learner.next_policy_sync``);
evaluates with the core's ``evaluate`` on its own environment instance; writes ``metrics.csv``,
TensorBoard and ``checkpoint.pt`` into ``run_dir`` (``resume: true`` continues from it); publishes
counters and the latest losses on ``metrics``. It exits (0) after ``total_steps`` env steps, with a
final evaluation and checkpoint. No update logic lives here: every computation is a core call.

Why a run through the graph follows the runner's learning curve exactly, whatever the machine's speed:

- Clock gate. sim_bridge runs with ``step_gate: true``; this node grants ``step_permit`` ticks only as
  far as it has processed (at most PERMIT_WINDOW ahead, so its KEEP_LAST 16 queues never overflow) and
  never past its next *barrier* (sync point, evaluation, checkpoint, end): it grants the barrier's state
  only after processing everything before it. Long work (evaluation, checkpoint) therefore happens while
  sim_bridge is held by the gate, where no action timeout is counted.
- Acting weights. The acting policies change only at sync points, in the runner as here. At a sync
  point n the node publishes both policies' ``Agent.hl_state_dict`` / ``ll_state_dict`` (the path the
  runner's acting Agent loads from) with ``valid_until`` = the env-step index of the next sync point;
  the policy nodes act on a state only with weights valid for it and wait for newer ones otherwise.
- Episodes. sim_bridge with ``episode_seeds: derived`` and the trainer's ``seed`` resets episode e with
  ``sim_bridge.env_api.episode_seed(seed, e)``, as the runner does; a state with another seed is
  counted (``train/foreign_episode_seeds``) and logged once.

Env steps: the env-step index of a state is n = tick - episode (``msgs_py.weights.env_step_index``), so
the schedule follows the simulation's env steps even when a transition is dropped.

Restart (``resume: true``) while the rest of the graph runs on: the node resumes from its checkpoint and
anchors the checkpoint's env steps at the first state it sees (``_anchor_at``). Its weights carry a new
``session`` (this process's start time), so the policy nodes adopt them at once although their versions
continue from the checkpoint, below what the dead trainer published after it. With the gate, sim_bridge is
held at the dead trainer's last permit and its held state was published before this node subscribed; the
latched ``step_request`` says which tick it waits for, and the first permits are granted from there.
Until the first state has anchored it, the resumed node's weights carry no ``valid_until`` (the first state
it is sent can be lost while its subscription is still being matched); the anchor re-publishes them with one.
"""
from __future__ import annotations

import math
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Sequence

import numpy as np
import rclpy.logging
import torch
from rclpy.clock import Clock, ClockType
from sensor_msgs.msg import JointState
from std_msgs.msg import String, UInt8MultiArray, UInt64

from msgs_py import action as action_msg
from msgs_py import env_spec as env_spec_msg
from msgs_py import metrics as metrics_msg
from msgs_py import qos, topics
from msgs_py import skill as skill_msg
from msgs_py import state as state_msg
from msgs_py import step_permit as permit_msg
from msgs_py import step_request as request_msg
from msgs_py import weights as weights_msg
from sim_bridge.env_api import episode_seed
from skill_critic_ros.config import ParamError
from skill_critic_ros.core.algo import TRAINER_SCHEMA, AlgoConfig, Learner
from skill_critic_ros.core.io import CheckpointError, atomic_torch_save, safe_torch_load
from skill_critic_ros.core.logger import MetricLogger
from skill_critic_ros.core.runner import (
    CHECKPOINT_NAME,
    RUN_FORMAT,
    WARMUP_CHECKPOINT_NAME,
    EpisodeStats,
    Progress,
    RateMeter,
    check_resumable,
    evaluate,
    load_demos,
    load_skill_model,
    make_task_env,
)
from skill_critic_ros.nodes.common import DropCounter, ParamNode, format_help, log_startup, run_node
from skill_critic_ros.nodes.tick_join import OK, NewEpisode, Start, Step, TickJoiner

NODE_NAME = "trainer"
NODE_FORMAT = "skill_critic_ros.trainer_node/1"
PERMIT_WINDOW = qos.LOCKSTEP_DEPTH // 2  # ticks granted beyond the last processed one
IDLE_LOG_S = 10.0  # no state this long after the last state or permit: say what the node has (at this period)


def crossed(prev: int, now: int, interval: int) -> bool:
    """Did the env-step count pass a multiple of ``interval`` in (prev, now]? (0 = never)"""
    return interval > 0 and now // interval > prev // interval


class Trainer(ParamNode):
    def __init__(self, argv: Sequence[str]) -> None:
        super().__init__(NODE_NAME, TRAINER_SCHEMA, argv)
        try:
            cfg = AlgoConfig.from_params(self.params)
        except ValueError as e:
            raise ParamError(str(e)) from e
        self.cfg = cfg
        torch.set_num_threads(cfg.num_threads)
        self._build_learner()
        self.run_dir = Path(cfg.path("run_dir"))
        self.ckpt_path = self.run_dir / CHECKPOINT_NAME
        self.env_steps = 0
        self.version = -1  # of the last published weights
        self.session = time.time_ns() // 1000  # weights session: this process's start time (us since the epoch)
        resumed = self._maybe_resume()
        self.metrics_log = MetricLogger(self.run_dir, tensorboard=cfg.tensorboard)
        if resumed:
            self.metrics_log.truncate_after(self.env_steps)
        if not self.learner.bc_done:
            self.get_logger().info(f"behaviour cloning for {cfg.bc_steps} steps")
            self.metrics_log.log(self.env_steps, self.learner.pretrain(self._demos))
        self._demos = None

        a = self.learner.agent
        self.joiner = TickJoiner(a.H, a.hierarchical, cfg.join_timeout)
        self.drops = DropCounter(self.get_logger())
        self.counts: Counter[str] = Counter({k: 0 for k in ("episodes_abandoned", "foreign_episode_seeds",
                                                             "env_spec_mismatch")})
        self._no_z = np.zeros(0, np.float32)
        # (env-step index of a state, trainer env steps at it): a new run presumes a fresh simulation (its
        # first weights are exact, valid until the first sync point); a resumed one cannot know where the
        # simulation stands until it sees a state, so its first weights carry no limit (_publish_weights)
        self._anchor: tuple[int, int] | None = None if resumed else (0, 0)
        self._anchored = False
        self._spec_ok = False
        self._done = False
        self._permit = -1
        self._sim_next: int | None = None  # the tick sim_bridge's gate holds back (step_request)
        self._idle_since = time.monotonic()  # the last state or new permit (a state is due since then)
        self._stats: EpisodeStats | None = None
        self.last_metrics: dict[str, float] = {}
        self.last_eval: dict[str, float] = {}
        self._update_s = 0.0
        self._updates_timed = 0
        self._last_log: dict[str, float] = {}
        self._t_start = time.perf_counter()
        self.progress = Progress(cfg, self.env_steps, self._total_updates(), self.get_logger().info)
        self.log_rates = RateMeter(self.env_steps, self._total_updates())

        # publishers first: the initial weights are latched before anyone can act
        self._weights_pub = {p: self.create_publisher(UInt8MultiArray, topics.policy_weights(p), qos.POLICY_WEIGHTS)
                             for p in (("hl", "ll") if a.hierarchical else ("ll",))}
        self._permit_pub = self.create_publisher(UInt64, topics.STEP_PERMIT, qos.STEP_PERMIT)
        self._metrics_pub = self.create_publisher(JointState, topics.METRICS, qos.METRICS)
        self._publish_weights()
        # subscriptions
        spec = self.spec
        self._topics = {}
        for name, decode, handler, msg_type in (
            (topics.STATE, lambda m: state_msg.decode(m, spec.obs_labels), self._on_state, JointState),
            (topics.ACTION, lambda m: action_msg.decode(m, spec.act_dim), self._on_action, JointState),
            *(((topics.SKILL, lambda m: skill_msg.decode(m, a.nz), self._on_skill, JointState),)
              if a.hierarchical else ()),
        ):
            resolved = self.resolve_topic_name(name)
            self._topics[name] = resolved
            self.create_subscription(msg_type, name, self.drops.guard(resolved, decode, handler), qos.LOCKSTEP)
            self.drops.declare(resolved, ("malformed", "stale", "duplicate", "mismatched"))
        spec_topic = self.resolve_topic_name(topics.ENV_SPEC)
        self.create_subscription(String, topics.ENV_SPEC, self.drops.guard(spec_topic, env_spec_msg.decode,
                                                                          self._on_env_spec), qos.ENV_SPEC)
        self.drops.declare(spec_topic, ("malformed",))
        request_topic = self.resolve_topic_name(topics.STEP_REQUEST)
        self.create_subscription(UInt64, topics.STEP_REQUEST, self.drops.guard(
            request_topic, request_msg.decode, self._on_step_request), qos.STEP_REQUEST)
        self.drops.declare(request_topic, ("malformed",))
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(max(cfg.join_timeout / 4.0, 0.005), self._watchdog, clock=steady)
        if cfg.metrics_period > 0:
            self.create_timer(cfg.metrics_period, self._publish_metrics, clock=steady)
        log_startup(self, f"{cfg.algo}, {'resumed at env step ' + str(self.env_steps) if resumed else 'new run'}, "
                          f"run dir {self.run_dir}", self.params)

    # ------------------------------------------------------------------------------ set-up ---
    def _build_learner(self) -> None:
        """The runner's pieces: eval env (whose spec the learner uses), Stage 1 model, demos, learner."""
        cfg = self.cfg
        try:
            self.eval_env = make_task_env(cfg)
        except (KeyError, FileNotFoundError, TypeError, ValueError) as e:
            raise ParamError(f"parameter '{NODE_NAME}.task' = {cfg.task!r}: {e}") from e
        self.spec = self.eval_env.spec
        try:
            skill_model = load_skill_model(cfg, self.spec)
        except CheckpointError as e:
            raise ParamError(f"parameter '{NODE_NAME}.skill_checkpoint' = {cfg.skill_checkpoint!r}: {e}") from e
        try:
            self._demos = load_demos(cfg)
        except (OSError, ValueError, KeyError) as e:
            raise ParamError(f"parameter '{NODE_NAME}.dataset' = {cfg.dataset!r}: {e}") from e
        try:
            self.learner = Learner(cfg, self.spec, skill_model)
        except (CheckpointError, ValueError) as e:
            raise ParamError(f"trainer parameters do not fit task '{cfg.task}': {e}") from e
        self.assembler = self.learner.make_assembler(strict=False)

    def _maybe_resume(self) -> bool:
        if not (self.cfg.resume and self.ckpt_path.is_file()):
            return False
        try:
            state = safe_torch_load(self.ckpt_path)
            if state.get("format") not in (NODE_FORMAT, RUN_FORMAT):
                raise CheckpointError(f"{self.ckpt_path}: not a Stage 2 checkpoint (format {state.get('format')!r})")
            check_resumable(state["config"], self.cfg)
            self.learner.load_state_dict(state["learner"])
            self.assembler.load_state_dict(state["assembler"])
        except CheckpointError as e:
            raise ParamError(f"parameter '{NODE_NAME}.resume' = true: {e}") from e
        # the simulation starts a new episode: the skill in progress of the checkpoint's episode is gone
        self.assembler.reset()
        self.env_steps = int(state["env_steps"])
        self.version = int(state.get("weights_version", -1))
        return True

    # ------------------------------------------------------------------------------ inputs ---
    def _on_env_spec(self, info: env_spec_msg.EnvInfo) -> None:
        mine, theirs = self.spec.to_dict(), info.spec.to_dict()
        if mine != theirs:
            diff = sorted(k for k in mine if mine[k] != theirs.get(k))
            self.counts["env_spec_mismatch"] += 1
            self._log_every("spec", 10.0, f"env_spec of the simulation differs from task '{self.cfg.task}' "
                            f"(fields {diff}): not permitting any tick", error=True)
            return
        if not self._spec_ok:
            self._spec_ok = True
            self.get_logger().info(f"simulation '{info.spec.name}' v{info.spec.version} matches the task")
            self._grant()

    def _on_step_request(self, r: request_msg.StepRequest) -> None:
        self._sim_next = r.next_tick
        self._grant()

    def _offer(self, topic: str, verdict: str, what: str) -> None:
        if verdict != OK:
            self.drops.drop(self._topics[topic], verdict, what)
        self._process()

    def _on_state(self, s: state_msg.State) -> None:
        self._idle_since = time.monotonic()
        self._offer(topics.STATE, self.joiner.add_state(s), f"state of tick {s.tick} (episode {s.episode})")

    def _on_action(self, a: action_msg.Action) -> None:
        self._offer(topics.ACTION, self.joiner.add_action(a), f"action of tick {a.tick} (episode {a.episode})")

    def _on_skill(self, sk: skill_msg.Skill) -> None:
        self._offer(topics.SKILL, self.joiner.add_skill(sk), f"skill of tick {sk.tick} (episode {sk.episode}, "
                    f"horizon {sk.horizon})")

    def _watchdog(self) -> None:
        self._process()
        waiting = self.joiner.waiting
        # a piece still in flight (the next state can overtake the action that caused it) is normal; report
        # only a head that has waited half its join_timeout
        if waiting is not None and not self._done and time.monotonic() - waiting[1] >= self.cfg.join_timeout / 2:
            self._log_every("wait", 5.0, f"waiting for a missing piece of tick {waiting[0]} (dropped after "
                            f"join_timeout = {self.cfg.join_timeout} s; permit {self._permit})")
        idle = time.monotonic() - self._idle_since
        if idle >= IDLE_LOG_S and not self._done:  # nothing comes: say what this node has and waits for
            spec = "matches the task" if self._spec_ok else (
                "differs from the task" if self.counts["env_spec_mismatch"] else "not received")
            held = "none latched" if self._sim_next is None else f"tick {self._sim_next} held"
            self._log_every("idle", IDLE_LOG_S, f"no state for {idle:.0f} s: env_spec {spec}, step_request {held}, "
                            f"permit {self._permit}, env step {self.env_steps}")

    # ---------------------------------------------------------------------------- the loop ---
    def _process(self) -> None:
        """Handle every decided event in tick order, then grant the next ticks."""
        while not self._done:
            events = self.joiner.pop(time.monotonic(), limit=1)
            if not events:
                break
            self._handle(events[0])
        self._grant()

    def _env_steps_of(self, s) -> int:
        s0, n0 = self._anchor  # set by the first state (_anchor_at)
        return n0 + weights_msg.env_step_index(s.tick, s.episode) - s0

    def _handle(self, ev) -> None:
        s = ev.state
        if isinstance(ev, Start):
            if not self._anchored:
                self._anchor_at(s)
            else:
                self.get_logger().warning(f"{ev.lost} state(s) before tick {s.tick} never arrived: their "
                                          "transitions are lost")
                self._advance(self._env_steps_of(s), None)
            if s.step == 0:
                self._new_episode(s)
            else:
                self._stats = None  # joined mid-episode: no episode statistics for this one
        elif isinstance(ev, NewEpisode):
            self.assembler.reset()  # no-op unless a skill was in progress (abandoned or its end lost)
            if ev.abandoned:
                self.counts["episodes_abandoned"] += 1
            self._new_episode(s)
        elif isinstance(ev, Step):
            if ev.missing is None:
                p = ev.prev
                z = ev.skill.z if ev.skill is not None else self._no_z
                self.learner.add(self.assembler.add_tick(p.obs, z, ev.k, ev.action.action, s.reward, s.obs,
                                                         s.terminated, s.truncated))
            if self._stats is not None:
                self._stats.record(s.reward, {})
            self._advance(self._env_steps_of(s), self._stats if s.done else None)

    def _anchor_at(self, s) -> None:
        """The first state fixes how its env-step index maps to this trainer's env steps; the weights are
        re-published with the ``valid_until`` that follows from it unless the presumed anchor was right."""
        self._anchored = True
        index = weights_msg.env_step_index(s.tick, s.episode)
        if (index, self.env_steps) != self._anchor:
            presumed, self._anchor = self._anchor, (index, self.env_steps)
            if presumed is not None:
                self.get_logger().warning(f"first state is tick {s.tick} (env-step index {index}), not a fresh "
                                          "simulation: re-publishing the weights for it")
            else:
                self.get_logger().info(f"resuming at tick {s.tick} (env-step index {index}): re-publishing the "
                                       "weights with the limit of the next sync point")
            self._publish_weights()

    def _new_episode(self, s) -> None:
        self._stats = EpisodeStats()
        if s.seed != episode_seed(self.cfg.seed, s.episode):
            self.counts["foreign_episode_seeds"] += 1
            if self.counts["foreign_episode_seeds"] == 1:
                self.get_logger().warning(
                    f"episode {s.episode} was reset with seed {s.seed}, the runner would use "
                    f"{episode_seed(self.cfg.seed, s.episode)}: run sim_bridge with episode_seeds: derived and "
                    f"seed: {self.cfg.seed} to reproduce the in-process runner")

    def _advance(self, n: int, finished: EpisodeStats | None) -> None:
        """Everything the runner does after env step n: updates, sync, logs, evaluation, checkpoint."""
        cfg, learner = self.cfg, self.learner
        prev, self.env_steps = self.env_steps, n
        n_hl, n_ll = learner.updates_due(n)
        if n_hl or n_ll:
            t0 = time.perf_counter()
            self.last_metrics.update(learner.update(n_hl, n_ll))
            self._update_s += time.perf_counter() - t0
            self._updates_timed += n_hl + n_ll
        if learner.next_policy_sync(prev) <= n:
            self._publish_weights()
        if finished is not None:
            self.metrics_log.log(n, {"episode/return": finished.ret, "episode/length": finished.length,
                                     "episode/success": float(finished.success),
                                     "episode/time_to_goal": finished.time_to_goal})
            self.progress.last_return = finished.ret
        if crossed(prev, n, cfg.log_interval):
            sps, ups = self.log_rates.rates(n, self._total_updates())
            self.metrics_log.log(n, {**self.last_metrics, "rate/env_steps_per_s": sps, "rate/updates_per_s": ups,
                                     "schedule/warmup": float(learner.in_warmup(n))})
        if crossed(prev, n, cfg.eval_interval):
            self._evaluate()
        if crossed(prev, n, cfg.checkpoint_interval):
            self._save_checkpoint()
        if cfg.warmup_checkpoint_step is not None and prev < cfg.warmup_checkpoint_step <= n:
            self._save_checkpoint(self.run_dir / WARMUP_CHECKPOINT_NAME)  # the fork point (runner.fork_state)
        self.progress.maybe_report(n, self._total_updates())
        if n >= cfg.total_steps:
            self._finish()

    # ----------------------------------------------------------------------------- outputs ---
    def _sim_index(self, n: int) -> int | None:
        """The simulation's env-step index of this trainer's env-step count n (None before the anchor)."""
        if self._anchor is None:
            return None
        s0, n0 = self._anchor
        return s0 + n - n0

    def _publish_weights(self) -> None:
        """Both policies' weights, valid up to the next sync point (in the simulation's env-step index).

        Before a resumed trainer has seen a state: with no limit. A limit computed from a guessed anchor
        could lie below the state the simulation holds back, and the policies would wait for weights that
        come only once this node sees a state -- never, if that state was published before this node's
        subscription matched (the simulation then times out). The gate lets the simulation move at most
        PERMIT_WINDOW ticks on these weights before the first state re-anchors them (_anchor_at)."""
        self.version += 1
        until = self._sim_index(self.learner.next_policy_sync(self.env_steps))
        agent = self.learner.agent
        for policy, pub in self._weights_pub.items():
            sd = agent.hl_state_dict() if policy == "hl" else agent.ll_state_dict()
            pub.publish(weights_msg.encode(policy, self.version, weights_msg.state_dict_to_bytes(sd), until,
                                           self.session))

    def _next_barrier(self, n: int) -> int:
        """The next env-step count (> n) at which this node must have processed everything before it."""
        cfg = self.cfg
        out = [self.learner.next_policy_sync(n), cfg.total_steps]
        out += [(n // i + 1) * i for i in (cfg.eval_interval, cfg.checkpoint_interval) if i > 0]
        return min(x for x in out if x > n)

    def _grant(self) -> None:
        """step_permit: up to PERMIT_WINDOW ticks past the last processed state, never past a barrier.
        Before the first state: past the tick before the one sim_bridge holds back (step_request; -1 for a
        fresh simulation), so a restarted trainer releases a simulation its predecessor left held."""
        if not self._spec_ok or self._done:
            return
        cur = self.joiner.cursor
        if cur is not None:
            last = cur.tick
        else:
            last = -1 if self._sim_next is None else self._sim_next - 1
        ahead = max(1, min(PERMIT_WINDOW, self._next_barrier(self.env_steps) - self.env_steps - 1))
        permit = last + ahead
        if permit > self._permit:
            self._permit = permit
            self._permit_pub.publish(permit_msg.encode(permit))
            self._idle_since = time.monotonic()  # (its own work before it, e.g. an evaluation, is no idling)

    def _evaluate(self) -> None:
        if self.cfg.eval_episodes == 0:
            return
        self.last_eval = evaluate(self.learner.agent, self.eval_env, self.cfg.eval_episodes, self.cfg.seed)
        self.progress.last_eval = self.last_eval["eval/success"]
        self.metrics_log.log(self.env_steps, self.last_eval)

    def _save_checkpoint(self, path: Path | None = None) -> None:
        atomic_torch_save({
            "format": NODE_FORMAT,
            "config": self.cfg.to_dict(),
            "env_steps": self.env_steps,
            "weights_version": self.version,
            "learner": self.learner.state_dict(include_replay=self.cfg.checkpoint_replay),
            "assembler": self.assembler.state_dict(),
        }, self.ckpt_path if path is None else path)

    def _finish(self) -> None:
        """total_steps reached: final evaluation and checkpoint, then the node exits (0)."""
        cfg = self.cfg
        self._done = True
        if not (cfg.eval_interval and self.env_steps % cfg.eval_interval == 0):
            self._evaluate()
        self._save_checkpoint()
        self.progress.maybe_report(self.env_steps, self._total_updates(), force=True)
        self.metrics_log.close()
        self._publish_metrics()
        self.get_logger().info(
            f"done: {self.env_steps} env steps, {self._total_updates()} updates, "
            f"{time.perf_counter() - self._t_start:.1f} s; checkpoint {self.ckpt_path}")
        self.context.try_shutdown()

    # ----------------------------------------------------------------------------- metrics ---
    def _total_updates(self) -> int:
        return sum(p.updates for p in (self.learner.hl, self.learner.ll) if p is not None)

    def counters(self) -> dict[str, float]:
        a = self.assembler
        out = {
            "train/env_steps": float(self.env_steps),
            "train/permit": float(self._permit),
            "train/weights_version": float(self.version),
            "train/updates": float(self._total_updates()),
            "train/update_ms": 1e3 * self._update_s / self._updates_timed if self._updates_timed else math.nan,
            "train/transitions/ll": float(a.ll_emitted),
            "train/transitions/hl": float(a.hl_emitted),
            "train/transitions/hl_dropped": float(a.hl_dropped),
        }
        out.update({f"train/join/{k}": float(v) for k, v in sorted(self.joiner.counts.items())})
        out.update({f"train/{k}": float(v) for k, v in sorted(self.counts.items())})
        out.update(self.drops.as_metrics("train/"))
        out.update({f"train/{k}": v for k, v in self.last_metrics.items()})
        out.update(self.last_eval)
        return out

    def _publish_metrics(self) -> None:
        if self.context.ok():
            self._metrics_pub.publish(metrics_msg.encode(self.counters(), time.time_ns()))

    def _log_every(self, key: str, period: float, text: str, error: bool = False) -> None:
        now = time.monotonic()
        if now - self._last_log.get(key, -period) >= period:
            self._last_log[key] = now
            if error:
                self.get_logger().error(text)
            else:
                self.get_logger().info(text)

    def destroy_node(self) -> None:
        summary = "shutting down: " + ", ".join(f"{k}={v:g}" for k, v in self.counters().items()
                                                if not k.startswith(("train/hl/", "train/ll/", "eval/")))
        (self.get_logger() if self.context.ok() else rclpy.logging.get_logger(self.get_name() + ".exit")).info(summary)
        if not self._done:
            self.metrics_log.close()
        self.eval_env.close()
        super().destroy_node()


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``trainer`` executable."""
    return run_node(Trainer, argv, prog=NODE_NAME,
                    help_text=lambda: format_help(NODE_NAME, NODE_NAME, TRAINER_SCHEMA, __doc__))


if __name__ == "__main__":
    sys.exit(main())
