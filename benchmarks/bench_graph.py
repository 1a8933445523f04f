"""Speed of the node graph: lockstep ticks/s, LL action latency, trainer updates/s (one run, one table).

    .venv/bin/python benchmarks/bench_graph.py [--ticks 3000] [--train-steps 8000] [--skills runs/pretrain/skills.pt]

1. **Lockstep ticks/s, training off.** The four-process graph of ``skill_critic_bringup train``
   (sim_bridge with the step gate, skill_selector, ll_policy, trainer; diagonal_maze, skill_critic,
   Stage 1 sizes) with ``learning_starts`` beyond the run, so the trainer joins, assembles and stores
   every transition and grants permits but never updates. Against it, in the same run: a bare rclpy
   ping-pong loop of three processes with the same topology, message types, sizes and QoS -- a "sim"
   that answers each ``action`` with the next ``state``, a "policy" that answers each ``state`` with an
   ``action``, and a "listener" subscribed to both (the trainer's place) -- and no work besides
   (target: graph >= 0.8 of it). Both are observed the same way: this process subscribes to ``state``
   and ``action`` and times ``--ticks`` ticks after a warm-up.
   The same graph once more with **trivial policies** (``Agent.act`` / ``select_skill`` return zeros;
   nodes, topics and codecs unchanged) gives the floor of the ROS path itself. For each of the three,
   **CPU time per tick** of every process (user + system, from /proc) says where a tick's time goes:
   the machine has few cores, so the sum over processes bounds the rate.
2. **LL action latency per tick** (p50 / p99): arrival of ``action(t)`` minus arrival of ``state(t)`` at
   this observer: sim -> ll_policy (decode, the decoder/LL policy forward pass, encode) -> observer,
   compared with the bare loop's policy echo. Fairness: the bare loop's processes use the nodes' own
   executor and spin loop (``nodes.common.make_executor`` / ``spin``), the same message type, codecs
   (``msgs_py``), sizes and QoS; what it lacks is the work of a node (the policies' forward passes, the
   trainer's joining, MuJoCo), the skill_selector's process and the step gate's permits.
3. **Trainer updates/s**: the same short skill_critic training (Stage 1 sizes, 256x256 critics, batch
   256, the default schedule; HL warm-up then joint updates) in the trainer node of the graph and in the
   in-process runner (``core.runner.run_training``), one after the other: (a) updates per wall second over
   the whole run after ``learning_starts`` (collection, joining and updates together; target node >= 0.9
   of the runner), (b) milliseconds per gradient update (``Learner.update`` alone: the node's
   ``train/update_ms``, the runner timed around the same call).

All processes are children of this one (own process groups, stopped by PID); ROS_DOMAIN_ID is private
to the run. The machine's other load shows in the numbers: run it on an idle machine.
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import math
import os
import signal
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run from a checkout without installing
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from msgs_py import metrics as metrics_msg  # noqa: E402
from msgs_py import qos, topics  # noqa: E402
from skill_critic_ros import bringup  # noqa: E402
from skill_critic_ros.procman import ProcessGroup, ProcSpec  # noqa: E402

TASK, ALGO = "diagonal_maze", "skill_critic"

# --- the bare three-process loop: same types (JointState), sizes (maze state 27 values, action 4), QoS ---
BARE_SIM = """
import sys, numpy as np, rclpy
from rclpy.executors import ExternalShutdownException
from sensor_msgs.msg import JointState
from msgs_py import qos, state as state_msg, action as action_msg
from skill_critic_ros.nodes.common import make_executor, spin
rclpy.init()
n = rclpy.create_node('bare_sim')
labels = [f'o{i}' for i in range(20)]
obs = np.zeros(20, np.float32)
pub = n.create_publisher(JointState, 'state', qos.STATE)
tick = [0]
def on_action(m):
    a = action_msg.decode(m, 2)
    if a.tick == tick[0]:
        tick[0] += 1
        pub.publish(state_msg.encode(tick[0], 0, tick[0], obs, labels))
n.create_subscription(JointState, 'action', on_action, qos.ACTION)
need = int(sys.argv[1])
def start():
    if pub.get_subscription_count() >= need:
        n.destroy_timer(t)
        pub.publish(state_msg.encode(0, 0, 0, obs, labels))
t = n.create_timer(0.05, start)
ex = make_executor(); ex.add_node(n)
try:
    spin(ex)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
"""
BARE_POLICY = """
import numpy as np, rclpy
from rclpy.executors import ExternalShutdownException
from sensor_msgs.msg import JointState
from msgs_py import qos, state as state_msg, action as action_msg
from skill_critic_ros.nodes.common import make_executor, spin
rclpy.init()
n = rclpy.create_node('bare_policy')
pub = n.create_publisher(JointState, 'action', qos.ACTION)
a = np.array([0.3, -0.2], np.float32)
def on_state(m):
    s = state_msg.decode(m)
    pub.publish(action_msg.encode(s.tick, s.episode, a, s.stamp_ns))
n.create_subscription(JointState, 'state', on_state, qos.STATE)
ex = make_executor(); ex.add_node(n)
try:
    spin(ex)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
"""
BARE_LISTENER = """
import rclpy
from rclpy.executors import ExternalShutdownException
from sensor_msgs.msg import JointState
from msgs_py import qos, state as state_msg, action as action_msg
from skill_critic_ros.nodes.common import make_executor, spin
rclpy.init()
n = rclpy.create_node('bare_listener')
n.create_subscription(JointState, 'state', lambda m: state_msg.decode(m), qos.STATE)
n.create_subscription(JointState, 'action', lambda m: action_msg.decode(m, 2), qos.ACTION)
ex = make_executor(); ex.add_node(n)
try:
    spin(ex)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
"""


# --- the graph with trivial policies: the node processes unchanged except for the forward passes -----
TRIVIAL_POLICY = """
import runpy, sys
import numpy as np
from skill_critic_ros.core.algo import Agent
Agent.act = lambda self, obs, z, k, deterministic=False: np.zeros(self.act_dim, np.float32)
Agent.select_skill = lambda self, obs, deterministic=False: np.zeros(self.nz, np.float32)
sys.argv = sys.argv[1:]
runpy.run_module(sys.argv[0], run_name="__main__", alter_sys=True)
"""


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process and its descendants still alive (Linux /proc)."""
    total = 0.0
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        total = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        with open(f"/proc/{pid}/task/{pid}/children") as f:
            total += sum(cpu_seconds(int(c)) for c in f.read().split())
    except (FileNotFoundError, ProcessLookupError):
        pass
    return total


class Observer:
    """This process's view: arrival times of state(t) and action(t); raw tick numbers from position[0]."""

    def __init__(self, ctx: rclpy.Context) -> None:
        self.node = rclpy.create_node("bench_observer", context=ctx)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.node)
        self.state_t: dict[int, float] = {}
        self.action_t: dict[int, float] = {}
        self.last_tick = -1
        self.metrics: list[dict] = []
        self.node.create_subscription(JointState, topics.STATE, self._on_state, qos.STATE)
        self.node.create_subscription(JointState, topics.ACTION, self._on_action, qos.ACTION)
        self.node.create_subscription(JointState, topics.METRICS,
                                      lambda m: self.metrics.append(metrics_msg.decode(m).values), qos.METRICS)

    def _on_state(self, m) -> None:
        tick = int(m.position[0])  # the tick label is name[0] of the state layout
        self.state_t[tick] = time.perf_counter()
        self.last_tick = tick

    def _on_action(self, m) -> None:
        self.action_t.setdefault(int(m.position[0]), time.perf_counter())

    def spin_until(self, cond, timeout: float, what: str, group: ProcessGroup | None = None) -> None:
        deadline = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > deadline:
                raise RuntimeError(f"timed out waiting for {what}")
            if group is not None and group.first_required_exit():
                name, rc = group.first_required_exit()
                raise RuntimeError(f"{name} exited with {rc} while waiting for {what}:\n{group.output(name)[-3000:]}")
            self.ex.spin_once(timeout_sec=0.05)

    def measure(self, ticks: int, group: ProcessGroup, warmup: int = 200) -> tuple[float, list[float], dict]:
        """(ticks/s over ``ticks`` ticks after ``warmup``, action latencies in s of those ticks, CPU us per
        tick of every process, this observer included)."""
        self.spin_until(lambda: self.last_tick >= warmup, 120, f"{warmup} ticks", group)
        t0_tick = self.last_tick
        t0 = self.state_t[t0_tick]
        cpu0 = {n: cpu_seconds(m.popen.pid) for n, m in group.procs.items()}
        me0 = time.process_time()
        self.spin_until(lambda: self.last_tick >= t0_tick + ticks, 600, f"{ticks} more ticks", group)
        t1_tick = self.last_tick
        n = t1_tick - t0_tick
        cpu = {name: 1e6 * (cpu_seconds(group.procs[name].popen.pid) - c) / n for name, c in cpu0.items()}
        cpu["observer"] = 1e6 * (time.process_time() - me0) / n
        rate = n / (self.state_t[t1_tick] - t0)
        lat = [self.action_t[t] - self.state_t[t] for t in range(t0_tick, t1_tick) if t in self.action_t
               and t in self.state_t]
        return rate, lat, cpu

    def close(self) -> None:
        self.ex.shutdown(timeout_sec=0.0)
        self.node.destroy_node()


def _session() -> rclpy.Context:
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    return ctx


def bench_bare(ticks: int) -> tuple[float, list[float], dict]:
    group = ProcessGroup(out=None)
    ctx = _session()
    obs = Observer(ctx)
    try:
        group.start(ProcSpec("bare_listener", [sys.executable, "-c", BARE_LISTENER]))
        group.start(ProcSpec("bare_policy", [sys.executable, "-c", BARE_POLICY]))
        # state readers: policy, listener and this observer
        group.start(ProcSpec("bare_sim", [sys.executable, "-c", BARE_SIM, "3"]))
        return obs.measure(ticks, group)
    finally:
        group.stop_all()
        obs.close()
        rclpy.try_shutdown(context=ctx)


def graph_plan(skills: str, run_dir: Path, log_dir: Path, overrides: list[str]):
    argv = ["train", "--task", TASK, "--algo", ALGO, "--log-dir", str(log_dir), "-p", f"skill_checkpoint:={skills}",
            "-p", f"run_dir:={run_dir}", "-p", "tensorboard:=false", "-p", "eval_interval:=0",
            "-p", "eval_episodes:=0", "-p", "checkpoint_interval:=0", "-p", "progress_interval_s:=0.0"]
    for o in overrides:
        argv += ["-p", o]
    args = bringup.parse_args(argv)
    plan = bringup.make_plan(args)
    plan.node("sim_bridge").params["wait_for_subscribers"] += 1  # + this observer
    return plan


POLICY_NODES = ("skill_selector", "ll_policy")


def start_graph(plan, trivial_policies: bool = False) -> ProcessGroup:
    group = ProcessGroup(out=None)
    for n in plan.nodes:
        spec = plan.proc_spec(n)
        if trivial_policies and n.name in POLICY_NODES:
            argv = spec.argv
            if argv[1] != "-m":
                raise RuntimeError(f"expected '{n.name}' to start as 'python -m <module>', got {argv[:3]}")
            spec = dataclasses.replace(spec, argv=[argv[0], "-c", TRIVIAL_POLICY, *argv[2:]])  # the same node
        group.start(spec)
    return group


def bench_graph_lockstep(ticks: int, skills: str, tmp: Path, trivial_policies: bool = False):
    """(ticks/s, action latencies, CPU us per tick per process, sim_bridge's last metrics)."""
    name = "trivial" if trivial_policies else "lockstep"
    plan = graph_plan(skills, tmp / f"{name}_run", tmp / f"{name}_logs",
                      ["total_steps:=10000000", "learning_starts:=1000000000", "hl_warmup_steps:=0"])
    group = start_graph(plan, trivial_policies)
    ctx = _session()
    obs = Observer(ctx)
    try:
        rate, lat, cpu = obs.measure(ticks, group)
        obs.spin_until(lambda: any("sim/action_timeouts" in m for m in obs.metrics), 30, "sim metrics", group)
        sim = next(m for m in reversed(obs.metrics) if "sim/action_timeouts" in m)
        return rate, lat, cpu, sim
    finally:
        group.stop_all()
        obs.close()
        rclpy.try_shutdown(context=ctx)


def _rate_rows(csv_path: Path, after_step: int) -> list[dict]:
    with open(csv_path, newline="") as f:
        return [r for r in csv.DictReader(f) if r.get("rate/updates_per_s") and int(float(r["step"])) > after_step]


def _updates_per_s(rows: list[dict]) -> float:
    """Updates per wall second over the rows: total updates / total time (log rows every log_interval)."""
    ups = [float(r["rate/updates_per_s"]) for r in rows]
    sps = [float(r["rate/env_steps_per_s"]) for r in rows]
    seconds = sum(1.0 / s for s in sps)  # each row covers the same number of env steps: time = n / rate
    return sum(u / s for u, s in zip(ups, sps)) / seconds


TRAIN_OVERRIDES = ("learning_starts:=1000", "hl_warmup_steps:=3000", "log_interval:=500")


def bench_train_node(steps: int, skills: str, tmp: Path) -> tuple[float, float]:
    run_dir = tmp / "node_run"
    plan = graph_plan(skills, run_dir, tmp / "node_logs", [f"total_steps:={steps}", *TRAIN_OVERRIDES])
    plan.node("sim_bridge").params["wait_for_subscribers"] -= 1  # no observer here
    group = start_graph(plan)
    try:
        deadline = time.monotonic() + 1200
        while group.procs["trainer"].popen.poll() is None:
            bad = [(n, rc) for n, rc in group.poll().items() if rc is not None and n != "trainer"]
            if bad or time.monotonic() > deadline:
                raise RuntimeError(f"graph training failed: {bad or 'timeout'}\n{group.output('trainer')[-3000:]}")
            time.sleep(0.2)
        if group.procs["trainer"].popen.returncode != 0:
            raise RuntimeError(f"trainer failed:\n{group.output('trainer')[-3000:]}")
    finally:
        group.stop_all()
    out = group.output("trainer")
    ms = [float(tok.split("=")[1]) for tok in out.replace(",", " ").split() if tok.startswith("train/update_ms=")]
    return _updates_per_s(_rate_rows(run_dir / "metrics.csv", 1000)), (ms[-1] if ms else math.nan)


def bench_train_runner(steps: int, skills: str, tmp: Path) -> tuple[float, float]:
    from skill_critic_ros import config
    from skill_critic_ros.core import algo
    from skill_critic_ros.core.runner import run_training

    overrides = dict(o.split(":=") for o in TRAIN_OVERRIDES)
    overrides = {k: config.parse_value(v) for k, v in overrides.items()}
    files = [str(config.task_params_file(TASK))]
    cfg = algo.AlgoConfig.resolve(files, {**overrides, "task": TASK, "algo": ALGO, "skill_checkpoint": skills,
                                          "total_steps": steps, "run_dir": str(tmp / "runner_run"),
                                          "tensorboard": False, "eval_interval": 0, "eval_episodes": 0,
                                          "checkpoint_interval": 0, "progress_interval_s": 0.0})
    timed = {"s": 0.0, "n": 0}
    original = algo.Learner.update

    def update(self, n_hl=1, n_ll=1):
        t0 = time.perf_counter()
        out = original(self, n_hl, n_ll)
        timed["s"] += time.perf_counter() - t0
        timed["n"] += n_hl + n_ll
        return out

    algo.Learner.update = update
    try:
        run_training(cfg, write=lambda line: None)
    finally:
        algo.Learner.update = original
    return _updates_per_s(_rate_rows(tmp / "runner_run" / "metrics.csv", 1000)), 1e3 * timed["s"] / max(timed["n"], 1)


def default_skills(tmp: Path) -> str:
    """A Stage 1 checkpoint with the default sizes (params/pretrain.yaml), randomly initialised."""
    import torch

    from sim_bridge import make_env
    from skill_critic_ros import config
    from skill_critic_ros.core.pretrain import NODE_NAME, SCHEMA, model_config_from_params
    from skill_critic_ros.core.skills import SkillModel, save_skill_checkpoint

    spec = make_env(TASK).spec
    torch.manual_seed(0)
    cfg = model_config_from_params(config.defaults(NODE_NAME, SCHEMA), spec)
    path = tmp / "skills_default_sizes.pt"
    save_skill_checkpoint(path, SkillModel(cfg).eval(), {"env_spec": spec.to_dict()})
    return str(path)


def pct(xs: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(xs) * 1e6, q)) if xs else math.nan


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ticks", type=int, default=3000, help="ticks timed per lockstep measurement")
    ap.add_argument("--train-steps", type=int, default=8000, help="env steps of each training comparison")
    ap.add_argument("--skills", default="", help="Stage 1 checkpoint (default: random weights, default sizes)")
    ap.add_argument("--skip-train", action="store_true", help="only the lockstep measurements")
    args = ap.parse_args()
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # run the finally blocks: stop the children
    tmp = Path(tempfile.mkdtemp(prefix="bench_graph_"))
    skills = args.skills or default_skills(tmp)
    print(f"bench_graph: {os.cpu_count()} CPUs, ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}, outputs in {tmp}",
          flush=True)

    bare_rate, bare_lat, bare_cpu = bench_bare(args.ticks)
    print(f"  bare loop: {bare_rate:.0f} ticks/s", flush=True)
    graph_rate, graph_lat, graph_cpu, sim = bench_graph_lockstep(args.ticks, skills, tmp)
    print(f"  graph: {graph_rate:.0f} ticks/s (sim action timeouts {sim['sim/action_timeouts']:.0f})", flush=True)
    triv_rate, triv_lat, triv_cpu, _ = bench_graph_lockstep(args.ticks, skills, tmp, trivial_policies=True)
    print(f"  graph, trivial policies: {triv_rate:.0f} ticks/s", flush=True)

    def cpu_row(cpu: dict) -> str:
        return ", ".join(f"{n} {us:.0f}" for n, us in cpu.items()) + f"; sum {sum(cpu.values()):.0f}"

    rows = [
        ("lockstep ticks/s: bare rclpy 3-process loop (sim echo, policy echo, listener)", f"{bare_rate:.0f}", ""),
        ("lockstep ticks/s: 4-process graph, training off (gate on)", f"{graph_rate:.0f}",
         f"{graph_rate / bare_rate:.2f} of bare (target >= 0.8)"),
        ("lockstep ticks/s: the same graph with trivial policies (zeros)", f"{triv_rate:.0f}",
         f"{triv_rate / bare_rate:.2f} of bare (the ROS path's floor)"),
        ("action latency p50 / p99 (us): bare policy echo", f"{pct(bare_lat, 50):.0f} / {pct(bare_lat, 99):.0f}", ""),
        ("action latency p50 / p99 (us): ll_policy", f"{pct(graph_lat, 50):.0f} / {pct(graph_lat, 99):.0f}", ""),
        ("action latency p50 / p99 (us): ll_policy, trivial policies",
         f"{pct(triv_lat, 50):.0f} / {pct(triv_lat, 99):.0f}", ""),
        ("CPU us per tick: bare loop", cpu_row(bare_cpu), ""),
        ("CPU us per tick: graph", cpu_row(graph_cpu), ""),
        ("CPU us per tick: graph, trivial policies", cpu_row(triv_cpu), ""),
    ]
    if not args.skip_train:
        runner_ups, runner_ms = bench_train_runner(args.train_steps, skills, tmp)
        print(f"  runner: {runner_ups:.1f} updates/s, {runner_ms:.2f} ms/update", flush=True)
        node_ups, node_ms = bench_train_node(args.train_steps, skills, tmp)
        print(f"  node: {node_ups:.1f} updates/s, {node_ms:.2f} ms/update", flush=True)
        rows += [
            ("trainer updates/s (wall, after learning_starts): in-process runner", f"{runner_ups:.1f}", ""),
            ("trainer updates/s (wall, after learning_starts): trainer node in the graph", f"{node_ups:.1f}",
             f"{node_ups / runner_ups:.2f} of runner (target >= 0.9)"),
            ("ms per gradient update (Learner.update): runner / node", f"{runner_ms:.2f} / {node_ms:.2f}", ""),
        ]
    print(f"\n{args.ticks} ticks per lockstep measurement (after 200 warm-up ticks), {TASK}, {ALGO}, "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} at the end; "
          f"training: {args.train_steps} env steps, {', '.join(TRAIN_OVERRIDES)}\n")
    print("| measurement | value | ratio |")
    print("|---|---:|---|")
    for name, value, ratio in rows:
        print(f"| {name} | {value} | {ratio} |")


if __name__ == "__main__":
    main()
