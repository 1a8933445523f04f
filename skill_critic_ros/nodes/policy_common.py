"""What the two policy nodes (skill_selector, ll_policy) share: building the Agent, holding versioned
weights, waiting for what a state needs, counters.

Both nodes are thin adapters over ``core.algo.Agent``: decode a ``state``, call ``Agent.select_skill`` /
``Agent.act``, encode the result. Each process builds an Agent with the same ``seed`` as the trainer and
uses only its own sampling stream (``hl_gen`` in the selector, ``ll_gen`` in ll_policy), so the graph
draws the same random numbers as the in-process runner's single Agent.

Start-up order (docs/TOPICS.md, lockstep protocol): the node reads the EnvSpec from the latched
``env_spec`` topic (blocking in the constructor: a checkpoint that does not fit the simulation is a bad
parameter, exit 2), builds its Agent, creates its output publisher and subscribes to ``state`` only once
that publisher has ``wait_for_subscribers`` matched subscriptions, so sim_bridge (which waits for its
``state`` subscribers) cannot publish tick 0 before this node's answer can reach everyone.

Weights (``policy_weights/<hl|ll>``, latched, versioned): versions not newer than the held one of the
same publisher session are dropped as stale; another session's weights (a restarted trainer) are adopted
at once. A message with ``valid_until`` may act only on states whose env-step index
n = tick - episode is below it (``msgs_py.weights``); in ``mode: lockstep`` a state that needs newer
weights (or, in ll_policy, a skill that has not arrived yet) is kept as the one pending state and
answered when they arrive; a newer state makes it stale. In ``mode: free_run`` the node answers at once
with what it holds and counts it.
"""
from __future__ import annotations

import time
from collections import Counter
from typing import Any, Callable, Mapping, Sequence

import rclpy.logging
import torch
from rclpy.clock import Clock, ClockType
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from std_msgs.msg import String, UInt8MultiArray

from msgs_py import DecodeError
from msgs_py import env_spec as env_spec_msg
from msgs_py import metrics as metrics_msg
from msgs_py import qos, topics
from msgs_py import state as state_msg
from msgs_py import weights as weights_msg
from skill_critic_ros.config import Param, ParamError
from skill_critic_ros.core.algo import ALGOS, HL_POLICY_OBS, LL_POLICY_OBS, AlgoConfig, Agent
from skill_critic_ros.core.io import CheckpointError, CheckpointMismatchError, safe_torch_load
from skill_critic_ros.nodes.common import DropCounter, ParamNode, log_startup

LOCKSTEP, FREE_RUN = "lockstep", "free_run"
APPLIED, STALE, MISMATCHED = "applied", "stale", "mismatched"
SKILLS_FORMAT = "skill_critic_ros.skills/1"  # Stage 1 checkpoint (core.skills.CHECKPOINT_FORMAT)

# Parameters every policy node has. algo / seed / skill_checkpoint must equal the trainer's (same names,
# same defaults: tests/test_graph_nodes.py checks the YAML files against params/trainer.yaml).
COMMON_SCHEMA: tuple[Param, ...] = (
    Param("algo", str, "algorithm (must be the trainer's)", choices=ALGOS),
    Param("seed", int, "seed of this node's sampling stream (must be the trainer's seed)", 0, 2**31 - 1),
    Param("skill_checkpoint", str, "Stage 1 checkpoint (skills.pt): the initial policies and their "
          "architecture (unused by sac/bc_sac)"),
    Param("checkpoint", str, "'' = start from the Stage 1 prior; else a trainer/runner checkpoint.pt whose "
          "newest weights are loaded, or a Stage 1 skills.pt (= its prior); needs wait_for_weights: false"),
    Param("wait_for_weights", bool, "act only with weights received on the policy_weights topic (training: "
          "the trainer's); false: act with the initial/checkpoint weights until newer ones arrive"),
    Param("deterministic", bool, "act with the policy mean (evaluation) instead of sampling"),
    Param("mode", str, "lockstep: a state that needs newer weights or its skill waits for them (exact); "
          "free_run: answer at once with the held weights/skill and count it", choices=(LOCKSTEP, FREE_RUN)),
    Param("wait_for_subscribers", int, "matched subscribers on the output topic before subscribing to "
          "'state' (the trainer and the consumer of the output)", 0, 1000),
    Param("metrics_period", float, "seconds between counter messages on 'metrics'; 0 = none", 0.0, 3600.0),
    Param("hl_policy_obs", str, "what the HL policy reads (must be the trainer's): all observations, or only "
          "the skill prior's own inputs (prior)", choices=HL_POLICY_OBS),
    Param("ll_policy_obs", str, "what the skill_critic LL policy reads (must be the trainer's): all observations, "
          "or only the decoder's own inputs (decoder)", choices=LL_POLICY_OBS),
)


# ------------------------------------------------------------------------------------------- weights ---
def check_fits(current: Mapping[str, torch.Tensor], new: Mapping[str, Any], what: str) -> None:
    """Refuse (CheckpointMismatchError) a state dict whose keys, shapes or dtypes differ from ``current``:
    checked before loading so that a bad message can never leave a half-loaded network."""
    if set(new) != set(current):
        missing, extra = sorted(set(current) - set(new)), sorted(set(new) - set(current))
        raise CheckpointMismatchError(f"{what}: keys differ (missing {missing[:4]}, unexpected {extra[:4]})")
    for k, v in current.items():
        n = new[k]
        if not isinstance(n, torch.Tensor) or n.shape != v.shape or n.dtype != v.dtype:
            got = f"{tuple(n.shape)} {n.dtype}" if isinstance(n, torch.Tensor) else type(n).__name__
            raise CheckpointMismatchError(f"{what}: '{k}' is {got}, this network has {tuple(v.shape)} {v.dtype}")


class HeldWeights:
    """The weights a policy node acts with: their version, validity and whether the topic sent them.

    ``current()`` returns the state dict now loaded (for the fit check); ``load(sd)`` loads one.
    """

    def __init__(self, policy: str, current: Callable[[], dict], load: Callable[[dict], None]) -> None:
        self.policy = policy
        self._current, self._load = current, load
        self.version: int | None = None  # None: the initial / checkpoint weights
        self.session: int | None = None  # publisher session of the held weights (msgs_py.weights)
        self.valid_until: int | None = None
        self.received = False

    def offer(self, w: weights_msg.Weights) -> tuple[str, str]:
        """Adopt newer weights, or any from another publisher session (a restarted trainer:
        ``weights_msg.supersedes``); (verdict, detail): APPLIED, STALE (not newer) or MISMATCHED (do not
        fit). Raises DecodeError if the payload is not a loadable state dict."""
        if not weights_msg.supersedes(w, self.version, self.session):
            return STALE, (f"version {w.version} is not newer than the held version {self.version} of "
                           f"session {w.session}")
        sd = weights_msg.bytes_to_state_dict(w.payload)
        try:
            check_fits(self._current(), sd, f"{self.policy} weights version {w.version}")
            self._load(sd)
        except CheckpointMismatchError as e:
            return MISMATCHED, str(e)
        self.version, self.session, self.valid_until, self.received = w.version, w.session, w.valid_until, True
        return APPLIED, ""

    def ready_for(self, env_step: int, wait_for_weights: bool) -> bool:
        """May the held weights act on a state with env-step index ``env_step``?"""
        if wait_for_weights and not self.received:
            return False
        return self.valid_until is None or env_step < self.valid_until


# --------------------------------------------------------------------------------------- the Agent ---
SHAPING = ("algo", "seed", "skill_checkpoint", "log_sigma_a", "actor_hidden", "reskill_residual_weight", "hl_policy_obs",
           "ll_policy_obs")


def policy_config(node: str, params: Mapping[str, Any]) -> AlgoConfig:
    """The trainer's AlgoConfig (params/trainer.yaml) with this node's values of the fields that shape the
    policies (the only ones Agent.build reads). ParamError names this node's parameter."""
    try:
        return AlgoConfig.resolve(overrides={k: params[k] for k in SHAPING if k in params})
    except (ParamError, ValueError) as e:
        raise ParamError(str(e).replace("'trainer.", f"'{node}.")) from e


def load_checkpoint_param(node: str, params: Mapping[str, Any]) -> dict | None:
    """The payload of the ``checkpoint`` parameter (None if ''), checked for its format and algorithm."""
    path = params["checkpoint"]
    if not path:
        return None
    if params["wait_for_weights"]:
        raise ParamError(f"parameter '{node}.checkpoint' = {path!r}: acting from a checkpoint needs "
                         f"'{node}.wait_for_weights' = false")
    try:
        payload = safe_torch_load(path)
    except CheckpointError as e:
        raise ParamError(f"parameter '{node}.checkpoint' = {path!r}: {e}") from e
    fmt = payload.get("format") if isinstance(payload, dict) else None
    if fmt == SKILLS_FORMAT:
        return payload
    learner = payload.get("learner") if isinstance(payload, dict) else None
    if not isinstance(learner, dict) or "agent" not in learner:
        raise ParamError(f"parameter '{node}.checkpoint' = {path!r}: neither a Stage 1 skills checkpoint nor a "
                         f"Stage 2 run checkpoint (format {fmt!r})")
    if learner.get("algo") != params["algo"]:
        raise ParamError(f"parameter '{node}.checkpoint' = {path!r}: trained with algo {learner.get('algo')!r}, "
                         f"'{node}.algo' is {params['algo']!r}")
    saved = AlgoConfig.saved_config(learner.get("config") or {})
    for name in ("hl_policy_obs", "ll_policy_obs"):  # they shape the policies: another value cannot load
        if saved.get(name) != params[name]:
            raise ParamError(f"parameter '{node}.{name}' = {params[name]!r}: the checkpoint {path!r} "
                             f"was trained with {name} {saved.get(name)!r}")
    return payload


def build_agent(node: str, params: Mapping[str, Any], spec, payload: dict | None) -> Agent:
    """The Agent of a policy node for env ``spec``: initial policies from the Stage 1 model (or the
    checkpoint's Stage 1 model), then the checkpoint's newest learner weights if it is a Stage 2 one.
    Raises ParamError naming the parameter whose file does not fit ``spec``."""
    from skill_critic_ros.core.skills import load_skill_checkpoint

    cfg = policy_config(node, params)
    skill_model = None
    is_skills = payload is not None and payload.get("format") == SKILLS_FORMAT
    if cfg.hierarchical:
        name = "checkpoint" if is_skills else "skill_checkpoint"
        try:
            skill_model = load_skill_checkpoint(params[name], spec)[0]
        except CheckpointError as e:
            raise ParamError(f"parameter '{node}.{name}' = {params[name]!r}: {e}") from e
    try:
        agent = Agent.build(cfg, spec, skill_model, cfg.seed)
        if payload is not None and not is_skills:
            agent.load_hl_state_dict(payload["learner"]["agent"]["hl"])
            agent.load_ll_state_dict(payload["learner"]["agent"]["ll"])
    except (CheckpointMismatchError, ValueError) as e:
        raise ParamError(f"parameter '{node}.checkpoint' = {params['checkpoint']!r} / env "
                         f"'{spec.name}': {e}") from e
    return agent


# ------------------------------------------------------------------------------------------ the node ---
class PolicyNode(ParamNode):
    """Base of skill_selector and ll_policy: start-up, weights, the pending state, counters.

    Subclasses set POLICY ('hl' or 'll'), OUTPUT (topic name) and implement ``answer(state)``, which
    returns True when the state is dealt with (answered, or nothing to do) and False when it must wait.
    """

    POLICY = "hl"
    OUTPUT = topics.SKILL
    COUNTERS: tuple[str, ...] = ()

    def __init__(self, node_name: str, schema: Sequence[Param], argv: Sequence[str]) -> None:
        super().__init__(node_name, schema, argv)
        policy_config(node_name, self.params)  # e.g. actor_hidden: [] is refused here, before any waiting
        self.check_params()
        torch.set_num_threads(1)  # tiny per-tick inference; the learner owns the other core
        p = self.params
        self.lockstep = p["mode"] == LOCKSTEP
        self.prefix = node_name + "/"
        self.drops = DropCounter(self.get_logger())
        self.counts: Counter[str] = Counter(
            {k: 0 for k in ("waits/weights", "stale_weights", "no_weights", *self.COUNTERS)})
        payload = load_checkpoint_param(node_name, p)  # bad file: ParamError before any waiting
        self.env_info = self._wait_for_env_spec()
        self.spec = self.env_info.spec
        self.agent = build_agent(node_name, p, self.spec, payload)
        self.H = self.agent.H
        load = self.agent.load_hl_state_dict if self.POLICY == "hl" else self.agent.load_ll_state_dict
        current = self.agent.hl_state_dict if self.POLICY == "hl" else self.agent.ll_state_dict
        self.weights = HeldWeights(self.POLICY, current, load)
        self._last_tick: int | None = None
        self._pending: state_msg.State | None = None
        self._pending_reason = ""
        self._wait_counted: tuple[int, str] | None = None  # (tick, what) of the last counted wait
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)

        self._out_pub = self.create_publisher(JointState, self.OUTPUT, qos.LOCKSTEP)
        self._metrics_pub = self.create_publisher(JointState, topics.METRICS, qos.METRICS)
        wtopic = self.resolve_topic_name(topics.policy_weights(self.POLICY))
        self.create_subscription(UInt8MultiArray, topics.policy_weights(self.POLICY), self.drops.guard(
            wtopic, lambda m: weights_msg.decode(m, self.POLICY), self._on_weights), qos.POLICY_WEIGHTS)
        self.drops.declare(wtopic, ("malformed", STALE, MISMATCHED))
        self._weights_topic = wtopic
        self.state_topic = self.resolve_topic_name(topics.STATE)
        self.drops.declare(self.state_topic, ("malformed", STALE))
        self.create_inputs()
        if p["metrics_period"] > 0:
            self.create_timer(p["metrics_period"], self._publish_metrics, clock=self._steady)
        self._ready_timer = self.create_timer(0.02, self._try_ready, clock=self._steady)
        self._last_wait_log = -1e9

    # ----------------------------------------------------------------------------- hooks ---
    def check_params(self) -> None:
        """Raise ParamError for parameter combinations the node cannot run with (before any waiting)."""

    def create_inputs(self) -> None:
        """Subscriptions besides state and weights (ll_policy: skill)."""

    def answer(self, s: state_msg.State) -> bool:
        raise NotImplementedError

    # --------------------------------------------------------------------------- start-up ---
    def _wait_for_env_spec(self) -> env_spec_msg.EnvInfo:
        """Block until the latched env_spec arrives (SIGINT still ends the node)."""
        got: list[env_spec_msg.EnvInfo] = []
        topic = self.resolve_topic_name(topics.ENV_SPEC)
        self.drops.declare(topic, ("malformed",))
        sub = self.create_subscription(String, topics.ENV_SPEC, self.drops.guard(topic, env_spec_msg.decode, got.append),
                                       qos.ENV_SPEC)
        ex = SingleThreadedExecutor(context=self.context)  # before the log line: a SIGINT sent on seeing it
        ex.add_node(self)  # then finds the executor made (run_node exits 0 either way)
        self.get_logger().info(f"waiting for the environment description on '{topic}'")
        try:
            while not got:
                ex.spin_once(timeout_sec=0.5)
        finally:
            ex.remove_node(self)
            ex.shutdown(timeout_sec=0.0)
        self.destroy_subscription(sub)
        info = got[0]
        self.get_logger().info(f"environment '{info.spec.name}' v{info.spec.version}: obs {info.spec.obs_dim}, "
                               f"act {info.spec.act_dim}, dt {info.dt} s")
        return info

    def _try_ready(self) -> None:
        if self._ready_timer is None:
            return
        need, have = self.params["wait_for_subscribers"], self._out_pub.get_subscription_count()
        if have < need:
            self._log_wait(f"waiting for {need} subscriber(s) on '{self._out_pub.topic_name}' (have {have})")
            return
        self.destroy_timer(self._ready_timer)
        self._ready_timer = None
        labels = self.spec.obs_labels
        self.create_subscription(JointState, topics.STATE, self.drops.guard(
            self.state_topic, lambda m: state_msg.decode(m, labels), self._on_state), qos.STATE)
        mode = f"{self.params['mode']}, {self.agent.algo}, H={self.H}" + (", deterministic" if self.params["deterministic"] else "")
        log_startup(self, mode, self.params)

    def _log_wait(self, text: str) -> None:
        now = time.monotonic()
        if now - self._last_wait_log >= 10.0:
            self._last_wait_log = now
            self.get_logger().info(text)

    # ----------------------------------------------------------------------------- events ---
    def _on_weights(self, w: weights_msg.Weights) -> None:
        try:
            verdict, detail = self.weights.offer(w)
        except DecodeError as e:
            self.drops.drop(self._weights_topic, "malformed", str(e))
            return
        if verdict != APPLIED:
            self.drops.drop(self._weights_topic, verdict, detail)
            return
        self.get_logger().debug(f"{self.POLICY} weights version {w.version} (valid until {w.valid_until})")
        self.retry_pending()

    def _on_state(self, s: state_msg.State) -> None:
        if self._last_tick is not None and s.tick <= self._last_tick:
            self.drops.drop(self.state_topic, STALE, f"tick {s.tick} after tick {self._last_tick}")
            return
        self._last_tick = s.tick
        if self._pending is not None:  # overtaken (e.g. the episode was reset): never answered
            self.drops.drop(self.state_topic, STALE, f"tick {self._pending.tick} was still waiting for "
                            f"{self._pending_reason} when tick {s.tick} arrived")
            self._pending = None
        self._handle(s)

    def retry_pending(self) -> None:
        """Try the pending state again (new weights or a new skill arrived)."""
        if self._pending is not None:
            s, self._pending = self._pending, None
            self._handle(s)

    def _handle(self, s: state_msg.State) -> None:
        if not self.answer(s):
            self._pending = s

    def weights_ready(self, s: state_msg.State) -> bool | None:
        """True: act; False: wait (lockstep); None: cannot act at all (free_run without any weights)."""
        n = weights_msg.env_step_index(s.tick, s.episode)
        if self.weights.ready_for(n, self.params["wait_for_weights"]):
            return True
        if self.lockstep:
            self.wait_on(s, "weights")
            return False
        if self.params["wait_for_weights"] and not self.weights.received:
            self.counts["no_weights"] += 1
            return None
        self.counts["stale_weights"] += 1
        return True

    def wait_on(self, s: state_msg.State, what: str) -> None:
        """Record (and count once per state and reason) that ``s`` waits for ``what``."""
        if self._wait_counted != (s.tick, what):
            self._wait_counted = (s.tick, what)
            self.counts[f"waits/{what}"] += 1
        self._pending_reason = what

    def publish(self, msg) -> None:
        self._out_pub.publish(msg)

    # ---------------------------------------------------------------------------- metrics ---
    def counters(self) -> dict[str, float]:
        out = {f"{self.prefix}{k}": float(v) for k, v in sorted(self.counts.items())}
        out[f"{self.prefix}weights_version"] = float(-1 if self.weights.version is None else self.weights.version)
        out.update(self.drops.as_metrics(self.prefix))
        return out

    def _publish_metrics(self) -> None:
        self._metrics_pub.publish(metrics_msg.encode(self.counters(), time.time_ns()))

    def destroy_node(self) -> None:
        summary = "shutting down: " + ", ".join(f"{k}={v:g}" for k, v in self.counters().items())
        (self.get_logger() if self.context.ok() else rclpy.logging.get_logger(self.get_name() + ".exit")).info(summary)
        super().destroy_node()
