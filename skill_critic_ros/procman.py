"""Start several executables as separate processes, prefix their logs, stop them all cleanly (ROS-free).

PyPI has no ``ros2 launch``; this is the pip-only equivalent used by the bring-up command
(skill_critic_ros.bringup), the demo, the benchmarks and the graph tests. Each child runs in its own
process group (so a terminal ^C reaches only the parent, which forwards it); stopping sends SIGINT,
waits, then SIGKILL after a deadline, one child at a time (:meth:`ProcessGroup.stop_all` says why).
A child whose spec names a ``dump_signal`` is sent it just before
the SIGKILL: every skill_critic_ros node prints the Python stack of each of its threads on
:data:`STACK_DUMP_SIGNAL` (faulthandler), so the log of a child that hung in its shutdown shows where.
Output lines are prefixed with the child's name, kept (the last ``keep_lines``) and optionally written
to a per-child log file.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence, TextIO

# The signal on which every skill_critic_ros node prints all its threads' Python stacks to stderr and goes
# on running (nodes.common.run_node registers it with faulthandler): ``kill -USR1 <pid>`` on a stuck node.
STACK_DUMP_SIGNAL = signal.SIGUSR1
DUMP_WAIT_S = 1.0  # between the dump signal and the SIGKILL, for the dump to reach the pipe


@dataclass
class ProcSpec:
    name: str
    argv: list[str]
    env: dict[str, str] | None = None
    required: bool = True  # if it exits, stop everything
    log_path: str | os.PathLike | None = None  # also write the child's output (unprefixed) to this file
    dump_signal: int | None = None  # sent before a SIGKILL after the stop deadline (STACK_DUMP_SIGNAL: our nodes)


@dataclass
class Managed:
    spec: ProcSpec
    popen: subprocess.Popen
    thread: threading.Thread
    lines: list[str] = field(default_factory=list)  # the last keep_lines lines
    total: int = 0  # lines ever read (also across restarts): positions for wait_for_line(after=...)
    log: TextIO | None = None


class ProcessGroup:
    """A set of child processes with prefixed, line-buffered output.

    ``keep_lines`` keeps the last lines of every child (for tests and error messages).
    """

    def __init__(self, out: TextIO | None = sys.stdout, keep_lines: int = 2000,
                 on_line: Callable[[str, str], None] | None = None):
        self.out = out
        self.keep_lines = keep_lines
        self.on_line = on_line
        self.procs: dict[str, Managed] = {}
        self._lock = threading.Lock()
        self._width = 0  # longest name so far, for aligned prefixes

    def start(self, spec: ProcSpec) -> Managed:
        old = self.procs.get(spec.name)
        if old is not None and old.popen.poll() is None:
            raise RuntimeError(f"process '{spec.name}' is still running")
        env = dict(os.environ)
        env.setdefault("PYTHONUNBUFFERED", "1")
        env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        if spec.env:
            env.update(spec.env)
        popen = subprocess.Popen(
            spec.argv,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=env,
            start_new_session=True,  # own process group: a terminal ^C reaches us, we forward it
            text=True,
            bufsize=1,
        )
        self._width = max(self._width, len(spec.name))
        log = None
        if spec.log_path is not None:
            os.makedirs(os.path.dirname(os.path.abspath(spec.log_path)), exist_ok=True)
            log = open(spec.log_path, "a", buffering=1)
        m = Managed(spec, popen, threading.Thread(target=self._pump, args=(spec.name, popen), daemon=True), log=log)
        if old is not None:  # a restart keeps the earlier output (tests read the whole history)
            old.thread.join(timeout=2)
            m.lines, m.total = old.lines, old.total
        self.procs[spec.name] = m
        m.thread.start()
        return m

    def restart(self, name: str) -> Managed:
        """Start ``name`` again with its spec (after it exited or was stopped)."""
        return self.start(self.procs[name].spec)

    def _pump(self, name: str, popen: subprocess.Popen) -> None:
        with self._lock:
            m = self.procs[name]
        assert popen.stdout is not None
        for line in popen.stdout:
            line = line.rstrip("\n")
            with self._lock:
                self._append(name, m, line)
            if self.on_line is not None:
                self.on_line(name, line)
        with self._lock:
            if m.log is not None:
                m.log.close()
                m.log = None

    def output(self, name: str) -> str:
        with self._lock:
            return "\n".join(self.procs[name].lines)

    def line_count(self, name: str) -> int:
        """Lines ``name`` has printed so far (pass as ``after`` to wait only for newer lines)."""
        with self._lock:
            return self.procs[name].total

    def wait_for_line(self, name: str, predicate: Callable[[str], bool], timeout: float,
                      after: int = 0) -> str | None:
        """First output line of ``name`` after its first ``after`` lines that satisfies ``predicate``,
        within ``timeout`` s; None on timeout or if the process exited without printing one."""
        deadline = time.monotonic() + timeout
        seen = after
        while True:
            with self._lock:
                m = self.procs[name]
                first = m.total - len(m.lines)  # absolute index of m.lines[0]
                new = m.lines[max(0, seen - first):]
                seen = m.total
                exited = m.popen.poll() is not None and not m.thread.is_alive()
            for line in new:
                if predicate(line):
                    return line
            if exited or time.monotonic() >= deadline:
                return None
            time.sleep(0.02)

    def running(self, name: str) -> bool:
        return self.procs[name].popen.poll() is None

    def kill(self, name: str) -> int:
        """SIGKILL the child's process group at once (fault tests: a crash, no clean shutdown)."""
        m = self.procs[name]
        _signal_group(m.popen.pid, signal.SIGKILL)
        m.popen.wait(10)
        m.thread.join(timeout=2)
        return m.popen.returncode

    def poll(self) -> dict[str, int | None]:
        return {n: m.popen.poll() for n, m in self.procs.items()}

    def first_required_exit(self) -> tuple[str, int] | None:
        for n, m in self.procs.items():
            rc = m.popen.poll()
            if rc is not None and m.spec.required:
                return n, rc
        return None

    def stop(self, name: str, timeout: float = 10.0) -> int:
        """SIGINT the child's process group, wait up to ``timeout``, then SIGKILL. Returns the exit code."""
        m = self.procs[name]
        if m.popen.poll() is None:
            _signal_group(m.popen.pid, signal.SIGINT)
            try:
                m.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                self._kill_hung(name, timeout)
        m.thread.join(timeout=2)
        return m.popen.returncode

    def stop_all(self, timeout: float = 10.0, order: Sequence[str] | None = None) -> dict[str, int]:
        """:meth:`stop` every child, one after the other, in ``order`` (default: the order they were started
        in, so a graph whose simulation started first stops at the source of its ticks and the other nodes
        stop idle). Returns each child's exit code.

        One at a time, not all signalled at once: the Fast DDS 2.14 of the Jazzy wheels can livelock a node
        that deletes its DDS participant while a discovery callback about a peer that is leaving at the same
        moment is in flight (``rmw_fastrtps``' ``destroy_participant`` calls
        ``DomainParticipant::set_listener(nullptr)`` with no timeout, which spins on the participant's lock
        that the callback waits for, eProsima/Fast-DDS#6513). Nodes that all stop together make that
        overlap possible (rare, but twice in one CI run): a node then hangs in ``rcl_node_fini`` until the
        SIGKILL, as reproduced by ``benchmarks/shutdown_race.py``. A child stopped after the previous one
        has exited sees no peer leave during its own teardown. ``timeout`` is per child."""
        return {n: self.stop(n, timeout) for n in (list(order) if order else list(self.procs))}

    def _kill_hung(self, name: str, timeout: float) -> None:
        """A child still running ``timeout`` s after its SIGINT: note it in its output, ask it for its stacks
        (``spec.dump_signal``, to the child alone), then SIGKILL its process group."""
        m = self.procs[name]
        sig = m.spec.dump_signal
        self._note(name, f"[procman] '{name}' (pid {m.popen.pid}) did not exit within {timeout:g} s of SIGINT; "
                   + (f"{signal.Signals(sig).name} for its stacks, then SIGKILL" if sig else "SIGKILL"))
        if sig is not None:
            try:
                os.kill(m.popen.pid, sig)
                m.popen.wait(DUMP_WAIT_S)  # it is not expected to exit: this bounds the time the dump gets
            except (ProcessLookupError, subprocess.TimeoutExpired):
                pass
        _signal_group(m.popen.pid, signal.SIGKILL)
        m.popen.wait(5)

    def _note(self, name: str, text: str) -> None:
        """A line of the process manager's own in ``name``'s output (kept lines, group output, log file)."""
        with self._lock:
            self._append(name, self.procs[name], text)

    def _append(self, name: str, m: Managed, line: str) -> None:
        """One output line of ``name``: kept, prefixed to the group's output, logged (holding the lock)."""
        m.lines.append(line)
        m.total += 1
        if len(m.lines) > self.keep_lines:
            del m.lines[: len(m.lines) - self.keep_lines]
        if self.out is not None:
            self.out.write(f"[{name:<{self._width}}] {line}\n")
            self.out.flush()
        if m.log is not None:
            m.log.write(line + "\n")


def _signal_group(pid: int, sig: int) -> None:
    try:
        os.killpg(pid, sig)
    except ProcessLookupError:
        pass
