"""``skill_critic_bringup``: start the node graph as separate processes without ``ros2 launch`` (pip-only).

    skill_critic_bringup train --task diagonal_maze --algo skill_critic
    skill_critic_bringup train --params-file my.yaml -p total_steps:=20000 -p sim_bridge.action_timeout:=2.0
    skill_critic_bringup infer --checkpoint runs/diagonal_maze/skill_critic_s0/checkpoint.pt --episodes 3

Modes:
- ``train``: sim_bridge (step gate on), skill_selector (hierarchical algorithms only), ll_policy and
  trainer. Ends when the trainer has trained ``total_steps`` env steps and exits; then the other
  nodes are stopped.
- ``infer``: what a user deploys -- sim_bridge, skill_selector and ll_policy acting from a checkpoint
  (``checkpoint`` parameter, ``wait_for_weights: false``, the policy means unless ``--stochastic``), no
  trainer. This process watches ``state`` and prints return, length and whether the goal was reached
  (any reward > 0: the mazes reward +1 inside the goal radius) for each of ``--episodes`` episodes, then
  stops the graph. ``--record F.npz`` saves every episode's observations (for plots).

A ``gym:<id>`` task (e.g. ``--task gym:Pendulum-v1``) is served by gym_bridge (any Gymnasium environment
with a Box action space) instead of sim_bridge; the other nodes are the same.

Parameters: every node gets the same files, exactly as with ``ros2 launch`` (launch/skill_critic.launch.py):
its defaults (``params/<node>.yaml``, read by the node itself), the task overlay
``params/tasks/<task>.yaml`` if there is one, then each ``--params-file``. ``-p name:=value`` goes to every
node that has a parameter of that name (``-p seed:=3`` seeds them all alike); ``-p node.name:=value``
to that node only. An override no started node knows is an error here, before anything starts.

Process handling (skill_critic_ros.procman): each node runs in its own process group with its output
prefixed by its name and written to ``<log dir>/<node>.log``; SIGINT/SIGTERM to this process stops all
of them one at a time in start order, the simulation first (SIGINT, then SIGKILL after ``--stop-timeout``
s; a node still running then is first asked for its threads' stacks, which land in its log; one at a time
because of a Fast DDS shutdown livelock, see ``ProcessGroup.stop_all``). Children get
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless it is set. Exit status: 0 done; 1 a node exited
before the end (its name and exit status are printed); 2 bad arguments or a node refused its parameters;
130 interrupted.
"""
from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from skill_critic_ros import config
from skill_critic_ros.config import ParamError
from skill_critic_ros.procman import STACK_DUMP_SIGNAL, ProcessGroup, ProcSpec

PROG = "skill_critic_bringup"
TRAIN, INFER = "train", "infer"
EXIT_OK, EXIT_NODE_FAILED, EXIT_BAD_ARGS, EXIT_INTERRUPTED = 0, 1, 2, 130

# node name -> module run with ``python -m`` (the same entry points as setup.py's EXECUTABLES)
NODE_MODULES = {
    "sim_bridge": "sim_bridge.node",
    "gym_bridge": "sim_bridge.gym_node",
    "skill_selector": "skill_critic_ros.nodes.skill_selector",
    "ll_policy": "skill_critic_ros.nodes.ll_policy",
    "trainer": "skill_critic_ros.nodes.trainer",
}
HIERARCHICAL = ("skill_critic", "spirl", "reskill")  # core.algo.HIERARCHICAL (not imported: no torch here)
GYM_PREFIX = "gym:"  # sim_bridge.registry.GYM_PREFIX: such a task is served by gym_bridge


def sim_node(task: str) -> str:
    """The simulation node of a task: gym_bridge for ``gym:<id>``, else sim_bridge."""
    return "gym_bridge" if task.startswith(GYM_PREFIX) else "sim_bridge"


# ------------------------------------------------------------------------------------- the plan ---
@dataclass
class NodePlan:
    name: str
    params: dict[str, Any] = field(default_factory=dict)  # -p overrides for this node

    def argv(self, files: Sequence[str], namespace: str) -> list[str]:
        """``python -m <module> --ros-args [-r __ns:=NS] --params-file F ... -p name:=value ...``"""
        out = [sys.executable, "-m", NODE_MODULES[self.name], "--ros-args"]
        if namespace:
            out += ["-r", f"__ns:={namespace}"]
        for f in files:
            out += ["--params-file", str(f)]
        for k, v in self.params.items():
            out += ["-p", f"{k}:={format_value(v)}"]
        return out


def format_value(v: Any) -> str:
    """A parameter value as ROS's ``-p name:=value`` parser (YAML) reads it back."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(format_value(x) for x in v) + "]"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else str(v)
    if isinstance(v, str):
        text = str(v)
        return text if config.parse_value(text) == text else "'" + text.replace("'", "''") + "'"
    return str(v)


def node_param_names(node: str) -> set[str]:
    """Parameter names of ``node`` (its defaults file is the single source)."""
    return set(config.load_yaml_section(config.params_dir() / f"{node}.yaml", node))


def route_overrides(overrides: dict[str, Any], nodes: Sequence[str]) -> dict[str, dict[str, Any]]:
    """``{node: {param: value}}``: ``node.param`` to that node, a plain name to every node that has it.

    Raises ParamError for an override that no node in ``nodes`` has."""
    known = {n: node_param_names(n) for n in nodes}
    out: dict[str, dict[str, Any]] = {n: {} for n in nodes}
    for key, value in overrides.items():
        head, dot, rest = key.partition(".")
        if dot and head in known:  # node-qualified (parameter names may contain dots too: maze.min_size)
            if rest not in known[head] and not config.is_ros_builtin(rest):
                raise ParamError(f"-p {key}: '{head}' has no parameter '{rest}' (known: {sorted(known[head])})")
            out[head][rest] = value
            continue
        targets = [n for n in nodes if key in known[n] or config.is_ros_builtin(key)]
        if not targets:
            raise ParamError(f"-p {key}: no node of this graph ({', '.join(nodes)}) has a parameter '{key}'")
        for n in targets:
            out[n][key] = value
    return out


@dataclass
class Plan:
    mode: str
    nodes: list[NodePlan]
    files: list[str]
    namespace: str
    log_dir: Path

    def node(self, name: str) -> NodePlan:
        return next(n for n in self.nodes if n.name == name)

    def proc_spec(self, n: NodePlan, env: dict[str, str] | None = None) -> ProcSpec:
        """How procman starts node ``n``: its command line, its log file, and the stack-dump signal that
        every node answers (sent before a SIGKILL after the stop deadline)."""
        return ProcSpec(n.name, n.argv(self.files, self.namespace), env=env,
                        log_path=self.log_dir / f"{n.name}.log", dump_signal=STACK_DUMP_SIGNAL)


def make_plan(args: argparse.Namespace) -> Plan:
    """Nodes, their parameters and files for ``args`` (raises ParamError on bad overrides)."""
    hierarchical = args.algo in HIERARCHICAL
    sim = sim_node(args.task)
    names = [sim, *(["skill_selector"] if hierarchical else []), "ll_policy", *(["trainer"] if args.mode == TRAIN else [])]
    files = [str(f) for f in ([config.task_params_file(args.task)] if config.task_params_file(args.task) else [])]
    files += list(args.params_file)
    for f in files:
        if not Path(f).is_file():
            raise ParamError(f"--params-file {f}: no such file")
    user = route_overrides(dict(args.param), names)
    policies = [n for n in names if n in ("skill_selector", "ll_policy")]

    # what the mode fixes; the user's -p wins where it makes sense (e.g. a seed), never over the mode
    base: dict[str, dict[str, Any]] = {n: {} for n in names}
    if sim == "gym_bridge":
        base[sim]["env_id"] = args.task[len(GYM_PREFIX):]
    else:
        base[sim]["task"] = args.task
    for n in policies + (["trainer"] if args.mode == TRAIN else []):
        base[n]["algo"] = args.algo
    # the simulation starts (tick 0) once everyone who must see tick 0 subscribed to 'state'
    base[sim]["wait_for_subscribers"] = len(policies) + 1  # + the trainer (train) or our monitor (infer)
    if args.mode == TRAIN:
        base["trainer"]["task"] = args.task
        base[sim]["step_gate"] = True
        base[sim]["episode_seeds"] = "derived"  # the runner's episodes (trainer node docstring)
    else:
        base[sim]["step_gate"] = False
        for n in policies:
            base[n].update(checkpoint=str(args.checkpoint), wait_for_weights=False,
                           deterministic=not args.stochastic)
        # no trainer listens: the skill's reader is ll_policy, the action's is sim_bridge
        if "skill_selector" in policies:
            base["skill_selector"]["wait_for_subscribers"] = 1
        base["ll_policy"]["wait_for_subscribers"] = 1
    fixed = {sim: ("step_gate",), "skill_selector": ("algo", "checkpoint", "wait_for_weights"),
             "ll_policy": ("algo", "checkpoint", "wait_for_weights"), "trainer": ("algo",)}
    nodes = []
    for n in names:
        for k in fixed.get(n, ()):
            if k in user[n] and user[n][k] != base[n].get(k):
                raise ParamError(f"-p {k}: {n}.{k} is set by '{args.mode}' mode (use --algo / --checkpoint)")
        nodes.append(NodePlan(n, {**base[n], **user[n]}))
    log_dir = Path(args.log_dir) if args.log_dir else default_log_dir(args, files, user)
    return Plan(args.mode, nodes, files, args.namespace, log_dir)


def default_log_dir(args: argparse.Namespace, files: Sequence[str], user: dict[str, dict]) -> Path:
    """train: ``<trainer run_dir>/logs``; infer: ``<checkpoint dir>/infer_logs``."""
    if args.mode == INFER:
        return Path(args.checkpoint).resolve().parent / "infer_logs"
    values = config.resolve("trainer", _trainer_schema(), files, {**user["trainer"], "task": args.task,
                                                                   "algo": args.algo})
    task = values["task"].rsplit("/", 1)[-1].removesuffix(".txt")
    return Path(values["run_dir"].format(task=task, algo=values["algo"], seed=values["seed"])) / "logs"


def _trainer_schema():
    from skill_critic_ros.core.algo import TRAINER_SCHEMA

    return TRAINER_SCHEMA


# ---------------------------------------------------------------------------------- infer monitor ---
@dataclass
class EpisodeResult:
    episode: int
    ret: float = 0.0
    length: int = 0
    reached_goal: bool = False
    obs: list = field(default_factory=list)


class EpisodeMonitor:
    """Watches ``state`` (rclpy, in this process) and sums each episode's return until ``episodes`` ended.

    An episode counts once its terminal state arrived; one already in progress when the monitor joined,
    or abandoned by an external reset, is not counted.
    """

    def __init__(self, episodes: int, namespace: str = "") -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        from sensor_msgs.msg import JointState

        from msgs_py import qos, topics
        from msgs_py import state as state_msg

        self._decode = state_msg.decode
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, signal_handler_options=SignalHandlerOptions.NO)  # our handler stops
        self.node = rclpy.create_node("bringup_monitor", namespace=namespace or None, context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.want = episodes
        self.done: list[EpisodeResult] = []
        self.current: EpisodeResult | None = None
        self.last_tick: int | None = None
        self.handled = 0
        self.lost = 0  # states that never arrived (gaps in 'tick'); an episode with a gap is not counted
        # outside the lockstep: a deep reader queue, so states are not lost while this process lags behind
        self.node.create_subscription(JointState, topics.STATE, self._on_state, qos.OBSERVER)

    def _on_state(self, msg) -> None:
        from msgs_py import DecodeError

        self.handled += 1
        try:
            s = self._decode(msg)
        except DecodeError as e:
            self.node.get_logger().warning(f"undecodable state ignored: {e}")
            return
        if self.last_tick is not None and s.tick != self.last_tick + 1:
            self.lost += s.tick - self.last_tick - 1
            self.node.get_logger().warning(f"states {self.last_tick + 1}..{s.tick - 1} never arrived: "
                                           "the episode in progress is not counted")
            self.current = None
        self.last_tick = s.tick
        cur = self.current
        if s.step == 0:  # an episode that was reset before its end (not by us) is not counted
            self.current = EpisodeResult(s.episode, obs=[s.obs])
            return
        if cur is None or cur.episode != s.episode:
            return  # joined in the middle of an episode
        cur.ret += s.reward
        cur.length += 1
        cur.reached_goal |= s.reward > 0
        cur.obs.append(s.obs)
        if s.done:
            self._finish(cur)
            self.current = None

    def _finish(self, ep: EpisodeResult) -> None:
        if len(self.done) < self.want:
            self.done.append(ep)
            print(f"{PROG}: episode {len(self.done)}/{self.want} (sim episode {ep.episode}): return {ep.ret:.2f}, "
                  f"{ep.length} steps, reached goal: {'yes' if ep.reached_goal else 'no'}", flush=True)

    @property
    def finished(self) -> bool:
        return len(self.done) >= self.want

    def spin(self, timeout: float) -> None:
        """Handle what arrives within ``timeout`` s and everything queued behind it (the sim runs at
        ~1000 ticks/s: one callback per turn would fall behind the LOCKSTEP queue depth)."""
        self.ex.spin_once(timeout_sec=timeout)
        while not self.finished:
            before = self.handled
            self.ex.spin_once(timeout_sec=0.0)
            if self.handled == before:  # nothing was queued
                return

    def close(self) -> None:
        import rclpy

        self.ex.shutdown(timeout_sec=0.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


# ------------------------------------------------------------------------------------------ run ---
class Stopper:
    """SIGINT/SIGTERM handler: remember the request, let the main loop stop the children."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.signal: int | None = None
        self._previous: dict[int, Any] = {}

    def install(self) -> None:
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._handle)

    def restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()

    def _handle(self, signum, _frame) -> None:
        self.signal = signum
        self.event.set()


def run_graph(plan: Plan, args: argparse.Namespace, out=None,
              on_started: Callable[[ProcessGroup], None] | None = None) -> int:
    """Start the plan's nodes, supervise them until the end of the mode, stop them; the exit status.

    ``on_started(group)`` is called once every node is started (fault tests use it to kill one)."""
    out = sys.stdout if out is None else out
    env = {} if "ROS_AUTOMATIC_DISCOVERY_RANGE" in os.environ else {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    group = ProcessGroup(out=out)
    stopper = Stopper()
    monitor: EpisodeMonitor | None = None
    status, reason, failed = EXIT_OK, "", None
    t0 = time.monotonic()
    stopper.install()
    try:
        if plan.mode == INFER:
            monitor = EpisodeMonitor(args.episodes, plan.namespace)  # subscribed before tick 0 (sim waits for it)
        print(f"{PROG}: {plan.mode} {args.task} {args.algo}: starting {', '.join(n.name for n in plan.nodes)}; "
              f"logs in {plan.log_dir}", file=out, flush=True)
        for n in plan.nodes:
            group.start(plan.proc_spec(n, env=env))
        if on_started is not None:
            on_started(group)
        while True:
            if stopper.event.is_set():
                status, reason = EXIT_INTERRUPTED, f"signal {signal.Signals(stopper.signal).name}"
                break
            exited = {n: rc for n, rc in group.poll().items() if rc is not None}
            if plan.mode == TRAIN and exited.get("trainer") == 0:
                reason = "the trainer finished"
                break
            if exited:
                failed, rc = next(iter(exited.items()))
                status = EXIT_BAD_ARGS if rc == EXIT_BAD_ARGS else EXIT_NODE_FAILED
                reason = f"node '{failed}' exited with status {rc} before the end"
                break
            if monitor is not None:
                monitor.spin(0.1)
                if monitor.finished:
                    reason = f"{args.episodes} episode(s) done"
                    break
            else:
                stopper.event.wait(0.1)
    finally:
        # one node at a time, the simulation (started first) first; a second ^C meanwhile is caught, not fatal
        codes = group.stop_all(timeout=args.stop_timeout)
        if monitor is not None:
            monitor.close()
        stopper.restore()
    print(f"{PROG}: stopped after {time.monotonic() - t0:.1f} s ({reason}); exit status of the nodes: "
          + ", ".join(f"{n}={rc}" for n, rc in codes.items()), file=out, flush=True)
    unclean = [n for n, rc in codes.items() if rc != 0 and n != failed]
    if status == EXIT_OK and unclean:  # killed after the stop timeout, or crashed while stopping
        status, failed = EXIT_NODE_FAILED, unclean[0]
    if failed is not None:
        tail = group.output(failed).splitlines()[-15:]
        print(f"{PROG}: last lines of {failed}:\n  " + "\n  ".join(tail), file=out, flush=True)
    if monitor is not None and monitor.done:
        _summarise(monitor.done, out)
        if args.record:
            _record(monitor.done, args.record)
            print(f"{PROG}: observations of {len(monitor.done)} episode(s) in {args.record}", file=out, flush=True)
    return status


def _summarise(done: list[EpisodeResult], out) -> None:
    n = len(done)
    mean_ret = sum(e.ret for e in done) / n
    success = sum(e.reached_goal for e in done) / n
    print(f"{PROG}: {n} episode(s): mean return {mean_ret:.2f}, reached the goal in {success:.0%}", file=out,
          flush=True)


def _record(done: list[EpisodeResult], path: str) -> None:
    import numpy as np

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    arrays = {f"episode_{i}": np.stack(e.obs).astype(np.float32) for i, e in enumerate(done)}
    tmp = f"{path}.tmp.npz"
    np.savez(tmp, **arrays, returns=np.array([e.ret for e in done], np.float32),
             reached_goal=np.array([e.reached_goal for e in done]))
    os.replace(tmp, path)


# ------------------------------------------------------------------------------------------ CLI ---
def _param(text: str) -> tuple[str, Any]:
    name, sep, value = text.partition(":=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected NAME:=VALUE or NODE.NAME:=VALUE, got {text!r}")
    return name, config.parse_value(value)


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0],
                                 epilog="See the module docstring (python -m skill_critic_ros.bringup) for details.")
    ap.add_argument("mode", choices=(TRAIN, INFER), help="train: four nodes, step gate on; infer: no trainer")
    ap.add_argument("--task", default="diagonal_maze",
                    help="maze task, layout .txt path or gym:<Gymnasium id> (default diagonal_maze)")
    ap.add_argument("--algo", default="skill_critic", choices=("skill_critic", "spirl", "reskill", "sac", "bc_sac"))
    ap.add_argument("--params-file", action="append", default=[], metavar="FILE",
                    help="ROS parameter file for every node (after the task overlay); repeatable")
    ap.add_argument("-p", "--param", action="append", default=[], type=_param, metavar="[NODE.]NAME:=VALUE",
                    help="parameter override; repeatable")
    ap.add_argument("--namespace", default="", help="ROS namespace of the whole graph (e.g. /robot1)")
    ap.add_argument("--log-dir", default="", help="node logs (default: <run_dir>/logs; infer: <checkpoint dir>/infer_logs)")
    ap.add_argument("--stop-timeout", type=float, default=20.0,
                    help="s between SIGINT and SIGKILL for each node when stopping (one node at a time)")
    inf = ap.add_argument_group("infer")
    inf.add_argument("--checkpoint", default="", help="trainer checkpoint.pt (or a Stage 1 skills.pt) to act from")
    inf.add_argument("--episodes", type=int, default=1, help="episodes to run before stopping (default 1)")
    inf.add_argument("--stochastic", action="store_true", help="sample actions and skills instead of the means")
    inf.add_argument("--record", default="", metavar="F.npz", help="save each episode's observations")
    args = ap.parse_args(argv)
    if args.mode == INFER and not args.checkpoint:
        ap.error("infer needs --checkpoint")
    if args.mode == INFER and not Path(args.checkpoint).is_file():
        ap.error(f"--checkpoint {args.checkpoint}: no such file")
    if args.episodes < 1:
        ap.error("--episodes must be >= 1")
    if args.namespace and not args.namespace.startswith("/"):
        args.namespace = "/" + args.namespace
    return args


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = parse_args(argv)
    except SystemExit as e:  # argparse: usage error (2) or --help (0)
        return int(e.code or 0)
    try:
        plan = make_plan(args)
    except (ParamError, FileNotFoundError) as e:
        print(f"{PROG}: {e}", file=sys.stderr)
        return EXIT_BAD_ARGS
    return run_graph(plan, args)


if __name__ == "__main__":
    sys.exit(main())
