"""Start several executables as separate processes, prefix their logs, stop them all cleanly (ROS-free).

PyPI has no ``ros2 launch``; this is the pip-only equivalent used by the bring-up command and the tests.
Each child runs in its own process group; stopping sends SIGINT, waits, then SIGKILL after a deadline.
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


@dataclass
class ProcSpec:
    name: str
    argv: list[str]
    env: dict[str, str] | None = None
    required: bool = True  # if it exits, stop everything


@dataclass
class Managed:
    spec: ProcSpec
    popen: subprocess.Popen
    thread: threading.Thread
    lines: list[str] = field(default_factory=list)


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
        m = Managed(spec, popen, threading.Thread(target=self._pump, args=(spec.name,), daemon=True))
        self.procs[spec.name] = m
        m.thread.start()
        return m

    def _pump(self, name: str) -> None:
        m = self.procs[name]
        assert m.popen.stdout is not None
        for line in m.popen.stdout:
            line = line.rstrip("\n")
            with self._lock:
                m.lines.append(line)
                if len(m.lines) > self.keep_lines:
                    del m.lines[: len(m.lines) - self.keep_lines]
                if self.out is not None:
                    self.out.write(f"[{name:<{self._width}}] {line}\n")
                    self.out.flush()
            if self.on_line is not None:
                self.on_line(name, line)

    def output(self, name: str) -> str:
        with self._lock:
            return "\n".join(self.procs[name].lines)

    def wait_for_line(self, name: str, predicate: Callable[[str], bool], timeout: float) -> str | None:
        """First output line of ``name`` satisfying ``predicate`` within ``timeout`` s, else None."""
        deadline = time.monotonic() + timeout
        seen = 0
        while time.monotonic() < deadline:
            with self._lock:
                lines = self.procs[name].lines[seen:]
                seen += len(lines)
            for line in lines:
                if predicate(line):
                    return line
            if self.procs[name].popen.poll() is not None and not lines:
                return None
            time.sleep(0.02)
        return None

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
                _signal_group(m.popen.pid, signal.SIGKILL)
                m.popen.wait(5)
        m.thread.join(timeout=2)
        return m.popen.returncode

    def stop_all(self, timeout: float = 10.0, order: Sequence[str] | None = None) -> dict[str, int]:
        names = list(order) if order else list(reversed(list(self.procs)))
        for n in names:  # signal all first so they shut down in parallel
            m = self.procs[n]
            if m.popen.poll() is None:
                _signal_group(m.popen.pid, signal.SIGINT)
        deadline = time.monotonic() + timeout
        codes = {}
        for n in names:
            m = self.procs[n]
            try:
                m.popen.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                _signal_group(m.popen.pid, signal.SIGKILL)
                m.popen.wait(5)
            m.thread.join(timeout=2)
            codes[n] = m.popen.returncode
        return codes


def _signal_group(pid: int, sig: int) -> None:
    try:
        os.killpg(pid, sig)
    except ProcessLookupError:
        pass
