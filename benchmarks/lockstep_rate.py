"""Lockstep throughput of sim_bridge against a bare rclpy ping-pong between two processes.

    .venv/bin/python benchmarks/lockstep_rate.py [--ticks 3000] [--task diagonal_maze]

Both measurements use the same driver process and executor, the same message type and size
(sensor_msgs/JointState with the maze's 27 labelled values) and the same QoS, so the difference is the
per-tick cost of sim_bridge itself: decode the action, step MuJoCo, encode the state, publish /clock.
The echo process and sim_bridge are measured with both executors (``SKILL_CRITIC_EXECUTOR`` = single /
events); the driver always uses a SingleThreadedExecutor. Prints a Markdown table.
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run from a checkout without installing
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from msgs_py import action as action_msg  # noqa: E402
from msgs_py import qos  # noqa: E402
from msgs_py import state as state_msg  # noqa: E402

ECHO = """
import rclpy
from rclpy.executors import ExternalShutdownException
from sensor_msgs.msg import JointState
from msgs_py import qos
from skill_critic_ros.nodes.common import make_executor, spin
rclpy.init()
n = rclpy.create_node('echo')
pub = n.create_publisher(JointState, 'pong', qos.LOCKSTEP)
n.create_subscription(JointState, 'ping', pub.publish, qos.LOCKSTEP)
ex = make_executor(); ex.add_node(n)
try:
    spin(ex)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
"""


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _spin_until(ex, cond, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            return False
        ex.spin_once(timeout_sec=0.1)
    return True


def bench_pingpong(node, ex, n: int, executor: str) -> float:
    env = dict(os.environ, SKILL_CRITIC_EXECUTOR=executor)
    proc = subprocess.Popen([sys.executable, "-c", ECHO], cwd=ROOT, env=env, start_new_session=True)
    try:
        pub = node.create_publisher(JointState, "ping", qos.LOCKSTEP)
        got = [0]
        node.create_subscription(JointState, "pong", lambda m: got.__setitem__(0, got[0] + 1), qos.LOCKSTEP)
        labels = [f"o{i}" for i in range(20)]
        msg = state_msg.encode(0, 0, 0, np.zeros(20, np.float32), labels)
        deadline = time.monotonic() + 60
        while got[0] == 0:  # warm-up: publish until the echo process answers
            if time.monotonic() > deadline:
                raise RuntimeError("echo process did not answer")
            pub.publish(msg)
            ex.spin_once(timeout_sec=0.1)
        t0 = time.perf_counter()
        for _ in range(n):
            before = got[0]
            pub.publish(msg)
            while got[0] == before:
                ex.spin_once(timeout_sec=1.0)
        return n / (time.perf_counter() - t0)
    finally:
        _stop(proc)


def bench_sim(node, ex, n: int, task: str, executor: str) -> float:
    env = dict(os.environ, SKILL_CRITIC_EXECUTOR=executor)
    proc = subprocess.Popen([sys.executable, "-m", "sim_bridge.node", "--ros-args", "-p", f"task:={task}",
                             "-p", "metrics_period:=0.0", "-p", "action_timeout:=5.0"],
                            cwd=ROOT, env=env, start_new_session=True, stdout=subprocess.DEVNULL)
    pub = node.create_publisher(JointState, "action", qos.ACTION)
    last = [None]

    def on_state(m):
        s = state_msg.decode(m)
        last[0] = s
        if not s.done:
            pub.publish(action_msg.encode(s.tick, s.episode, np.array([0.3, -0.2], np.float32), s.stamp_ns))

    try:
        # subscribe only once our action publisher is matched, so that no action of tick 0 is lost
        if not _spin_until(ex, lambda: pub.get_subscription_count() > 0, 60):
            raise RuntimeError("sim_bridge did not come up")
        sub = node.create_subscription(JointState, "state", on_state, qos.STATE)
        if not _spin_until(ex, lambda: last[0] is not None and last[0].tick >= 100, 60):
            raise RuntimeError("sim_bridge does not step")
        t0_tick, t0 = last[0].tick, time.perf_counter()
        _spin_until(ex, lambda: last[0].tick >= t0_tick + n, 300)
        rate = (last[0].tick - t0_tick) / (time.perf_counter() - t0)
        node.destroy_subscription(sub)
        return rate
    finally:
        node.destroy_publisher(pub)
        _stop(proc)


def bench_in_process(n: int, task: str) -> float:
    """sim_bridge's own per-tick work without transport: decode an action, step, encode the state."""
    from sim_bridge import make_env
    from sim_bridge.stepping import EpisodeRunner, Lockstep

    ls = Lockstep(EpisodeRunner(make_env(task)), action_timeout=60.0, initial_seed=0)
    labels = list(ls.runner.env.spec.obs_labels)
    (rec,) = ls.advance(0.0)
    t0 = time.perf_counter()
    for _ in range(n):
        a = action_msg.decode(action_msg.encode(rec.tick, rec.episode, np.array([0.3, -0.2], np.float32)), 2)
        ls.offer_action(a.tick, a.episode, a.action)
        for rec in ls.advance(0.0):
            state_msg.encode(rec.tick, rec.episode, rec.step, rec.obs, labels, rec.reward, rec.terminated,
                             rec.truncated, rec.seed, rec.tick * 10_000_000)
    return n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ticks", type=int, default=3000)
    ap.add_argument("--task", default="diagonal_maze")
    args = ap.parse_args()
    rclpy.init()
    node = rclpy.create_node("lockstep_bench")
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    rows = [(f"sim_bridge work per tick in-process, no transport ({args.task}; includes the action encode)",
             bench_in_process(args.ticks, args.task))]
    for executor in ("single", "events"):
        rows.append((f"bare rclpy ping-pong (echo process), executor={executor}",
                     bench_pingpong(node, ex, args.ticks, executor)))
        rows.append((f"sim_bridge lockstep ({args.task}), executor={executor}",
                     bench_sim(node, ex, args.ticks, args.task, executor)))
    print(f"\n{args.ticks} ticks each; driver: one rclpy process with a SingleThreadedExecutor; "
          f"{os.cpu_count()} CPUs\n")
    print("| setup | ticks/s | us/tick |")
    print("|---|---:|---:|")
    for name, rate in rows:
        print(f"| {name} | {rate:.0f} | {1e6 / rate:.0f} |")
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
