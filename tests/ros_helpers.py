"""Helpers for tests that run ROS nodes as child processes: start in their own process group, stop by PID
(SIGINT, then SIGKILL after a deadline), wait on conditions with deadlines (never fixed sleeps)."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator, Sequence

import rclpy

ROOT = Path(__file__).resolve().parents[1]


class Child:
    """A child process whose stdout+stderr go to a log file (a pipe could fill up and block it)."""

    def __init__(self, cmd: Sequence[str], log_path: Path, env: dict | None = None, cwd: Path = ROOT) -> None:
        self.log_path = Path(log_path)
        self._log = open(self.log_path, "wb")
        full_env = dict(os.environ if env is None else env)
        full_env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        full_env["PYTHONUNBUFFERED"] = "1"
        self.proc = subprocess.Popen(list(cmd), cwd=cwd, env=full_env, stdout=self._log, stderr=subprocess.STDOUT,
                                     start_new_session=True)

    @property
    def log(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def wait_for_output(self, text: str, timeout: float) -> None:
        """Wait until ``text`` appears in the child's output (fail if it exits or the deadline passes)."""
        deadline = time.monotonic() + timeout
        while text not in self.log:
            if self.proc.poll() is not None:
                raise AssertionError(f"child exited with {self.proc.returncode} before printing {text!r}:\n{self.log}")
            if time.monotonic() > deadline:
                raise AssertionError(f"child did not print {text!r} within {timeout} s:\n{self.log[-4000:]}")
            time.sleep(0.02)  # polling a log file; the deadline above bounds the wait

    def wait(self, timeout: float) -> int:
        """Wait for the child to exit by itself (raises subprocess.TimeoutExpired after ``timeout`` s)."""
        rc = self.proc.wait(timeout=timeout)
        self._log.close()
        return rc

    def stop(self, timeout: float = 15.0) -> int:
        """SIGINT by PID, wait; SIGKILL after the deadline. Returns the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=timeout)
        self._log.close()
        return self.proc.returncode


def sim_bridge_cmd(*params: str) -> list[str]:
    """Command line of the sim_bridge node from this checkout with ``-p`` overrides."""
    cmd = [sys.executable, "-m", "sim_bridge.node", "--ros-args"]
    for p in params:
        cmd += ["-p", p]
    return cmd


def spin_until(executor, cond: Callable[[], bool], timeout: float, what: str, child: Child | None = None) -> None:
    """Spin until ``cond()`` holds; fail the test with ``what`` (and the child's log) after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            extra = f"\n--- child log ---\n{child.log[-4000:]}" if child is not None else ""
            raise AssertionError(f"timed out after {timeout} s waiting for {what}{extra}")
        if child is not None and child.proc.poll() is not None:
            raise AssertionError(f"child exited with {child.proc.returncode} while waiting for {what}\n{child.log[-4000:]}")
        executor.spin_once(timeout_sec=0.05)


@contextmanager
def ros_session() -> Iterator[rclpy.Context]:
    """A fresh rclpy context for one test. Create it once the child nodes it talks to are up (their
    start-up log line): a new DDS participant announces itself to the running ones at once and is
    matched in about a second, while a participant that was created before a child was up is often found
    only at its next periodic announcement (measured: up to ~3.5 s more per test)."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)
