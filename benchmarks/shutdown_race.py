"""Shutdown of a node graph: nodes stopped all together against one at a time (rounds, hangs, stop time).

    .venv/bin/python benchmarks/shutdown_race.py [--rounds 100] [--peers 6] [--hang-after 10]

Why: the Fast DDS 2.14 in the Jazzy wheels can livelock a node while it deletes its DDS participant
(``rcl_node_fini`` -> ``rmw_fastrtps``' ``destroy_participant`` -> ``DomainParticipant::set_listener(nullptr)``,
no timeout) if a discovery callback about a peer that is leaving at that moment is in flight: the callback
waits for the participant's lock, which ``set_listener`` keeps taking while it waits for the callback to
end (eProsima/Fast-DDS#6513). A CI run saw ll_policy stuck there 20 s after the bring-up had sent SIGINT to
every node at once (``procman`` then SIGKILLed it); gdb on a stuck process here shows the main thread in
``set_listener`` and a receive thread in ``onReaderDiscovery`` waiting on its mutex.

What: each round starts ``--peers`` small nodes in one ROS domain (this process's children, own process
groups), each run by ``nodes.common.run_node`` (the nodes' own executor, spin loop and teardown), with the
traffic of a graph: a ring of reliable lockstep-sized topics answered message for message, a metrics
topic, and a transient-local 300 kB topic like the policy weights. Once every peer is up and has been
exchanging for ``--warm`` s, they are stopped

* **together**: SIGINT to every peer at once, as ``ros2 launch`` (and this repository's bring-up before)
  stops a graph;
* **one at a time**: ``ProcessGroup.stop_all`` as the bring-up uses it now (SIGINT one peer, wait for its
  exit, then the next).

A peer still running ``--hang-after`` s after its SIGINT counts as hung and is SIGKILLed. The table gives,
per way of stopping: rounds, rounds with a hung peer, hung peers, and the time from the first SIGINT to
the last exit (median and max over rounds without a hang). The hang is rare and load-dependent (under
one per cent of the rounds stopped together, here on 2 cores); run enough rounds to see it.
"""
from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run from a checkout without installing
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))

from skill_critic_ros.procman import DUMP_WAIT_S, STACK_DUMP_SIGNAL, ProcessGroup, ProcSpec  # noqa: E402

# One peer of the ring: answers each message on /ring<i-1> with one on /ring<i>, publishes metrics and (peer 0)
# a large latched message, and stops through run_node like every node of the package.
PEER = """
import sys
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import UInt8MultiArray
from msgs_py import qos
from skill_critic_ros.nodes.common import run_node

i, n = int(sys.argv[1]), int(sys.argv[2])

def make(argv):
    node = Node(f'peer{i}')
    ring = node.create_publisher(JointState, f'ring{i}', qos.LOCKSTEP)
    metrics = node.create_publisher(JointState, 'metrics', qos.METRICS)
    big = node.create_publisher(UInt8MultiArray, 'weights', qos.POLICY_WEIGHTS)
    msg = JointState(position=[0.0] * 27)
    node.create_subscription(JointState, f'ring{(i - 1) % n}', lambda m: ring.publish(msg), qos.LOCKSTEP)
    node.create_subscription(UInt8MultiArray, 'weights', lambda m: None, qos.POLICY_WEIGHTS)
    node.create_timer(0.05, lambda: ring.publish(msg))  # keeps the ring busy whatever is lost
    node.create_timer(0.5, lambda: metrics.publish(msg))
    if i == 0:
        blob = UInt8MultiArray(data=bytes(300_000))
        node.create_timer(0.2, lambda: big.publish(blob))
    def up():  # once, from the spinning executor
        print('up', flush=True)
        once.cancel()
    once = node.create_timer(0.1, up)
    return node

sys.exit(run_node(make, [], prog=f'peer{i}'))
"""


def start_round(peers: int) -> ProcessGroup:
    group = ProcessGroup(out=None, keep_lines=200)
    for i in range(peers):
        group.start(ProcSpec(f"peer{i}", [sys.executable, "-c", PEER, str(i), str(peers)],
                             dump_signal=STACK_DUMP_SIGNAL, env={"PYTHONPATH": str(ROOT)}))
    for name in group.procs:
        if group.wait_for_line(name, lambda ln: ln == "up", 60) is None:
            raise RuntimeError(f"{name} did not come up:\n{group.output(name)[-2000:]}")
    return group


def _signal(pid: int, sig: int) -> None:
    try:
        os.killpg(pid, sig)  # each peer leads its own process group
    except ProcessLookupError:
        pass


def stop_together(group: ProcessGroup, hang_after: float) -> dict[str, int]:
    """SIGINT to every peer at once, then wait for each; a peer still running at the deadline is killed."""
    for m in group.procs.values():
        _signal(m.popen.pid, signal.SIGINT)
    deadline = time.monotonic() + hang_after
    codes = {}
    for name, m in group.procs.items():
        try:
            codes[name] = m.popen.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:  # its Python stacks into its output first, as procman does
            os.kill(m.popen.pid, STACK_DUMP_SIGNAL)
            try:
                m.popen.wait(DUMP_WAIT_S)
            except subprocess.TimeoutExpired:
                pass
            _signal(m.popen.pid, signal.SIGKILL)
            codes[name] = m.popen.wait(10)
    return codes


def stop_one_at_a_time(group: ProcessGroup, hang_after: float) -> dict[str, int]:
    return group.stop_all(timeout=hang_after)


WAYS = {"together": stop_together, "one at a time": stop_one_at_a_time}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=100, help="rounds per way of stopping")
    ap.add_argument("--peers", type=int, default=6, help="nodes per round")
    ap.add_argument("--warm", type=float, default=1.0, help="s of traffic between the last 'up' and the stop")
    ap.add_argument("--hang-after", type=float, default=10.0, help="s after its SIGINT a peer counts as hung")
    args = ap.parse_args()
    if args.rounds < 1 or args.peers < 2:
        ap.error("--rounds >= 1 and --peers >= 2")
    print(f"shutdown_race: {args.peers} peers, {args.rounds} rounds per way, ROS_DOMAIN_ID="
          f"{os.environ['ROS_DOMAIN_ID']}, {os.cpu_count()} CPUs", flush=True)
    rows = []
    for way, stop in WAYS.items():
        times, hung_rounds, hung_peers, t_start = [], 0, 0, time.monotonic()
        for r in range(1, args.rounds + 1):
            group = start_round(args.peers)
            time.sleep(args.warm)  # traffic in flight when the stop comes (a duration, not a wait on a condition)
            t0 = time.monotonic()
            codes = stop(group, args.hang_after)
            took = time.monotonic() - t0
            hung = [n for n, rc in codes.items() if rc != 0]
            if hung:
                hung_rounds += 1
                hung_peers += len(hung)
                print(f"  {way}: round {r}: {', '.join(hung)} still running {args.hang_after:g} s after SIGINT "
                      f"(exit {', '.join(str(codes[n]) for n in hung)})", flush=True)
                for n in hung:  # where it was: the innermost frames of its main thread's stack dump
                    frames = [ln.strip() for ln in group.output(n).splitlines() if ln.strip().startswith("File ")]
                    print(f"    {n}: " + (" <- ".join(frames[:3]) or "no stack dump in its output"), flush=True)
            else:
                times.append(took)
            if r % 10 == 0 or r == args.rounds:
                rate = r / (time.monotonic() - t_start)
                print(f"  {way}: {r}/{args.rounds} rounds, {hung_rounds} with a hang | {rate:.2f} rounds/s | "
                      f"ETA {(args.rounds - r) / rate:.0f} s", flush=True)
        rows.append((way, args.rounds, hung_rounds, hung_peers,
                     statistics.median(times) if times else float("nan"), max(times) if times else float("nan")))
    print()
    print("| stop | rounds | rounds with a hung peer | hung peers | stop time median (s) | max (s) |")
    print("|---|---|---|---|---|---|")
    for way, n, hr, hp, med, mx in rows:
        print(f"| {way} | {n} | {hr} | {hp} | {med:.2f} | {mx:.2f} |")


if __name__ == "__main__":
    main()
