"""skill_critic_ros.procman: prefixed output, log files, waiting for lines, restart, kill, stop (SIGINT then
SIGKILL)."""
from __future__ import annotations

import io
import sys

from skill_critic_ros.procman import STACK_DUMP_SIGNAL, ProcessGroup, ProcSpec

PY = sys.executable

# prints "ready", then exits 0 on SIGINT (like a node)
POLITE = ("import signal, sys, time\n"
          "signal.signal(signal.SIGINT, lambda *a: (print('bye', flush=True), sys.exit(0)))\n"
          "print('ready', flush=True)\n"
          "while True: time.sleep(0.05)\n")
# ignores SIGINT: must be killed after the stop timeout
STUBBORN = ("import signal, time\n"
            "signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
            "print('ready', flush=True)\n"
            "while True: time.sleep(0.05)\n")


def test_output_is_prefixed_kept_and_logged(tmp_path):
    out = io.StringIO()
    g = ProcessGroup(out=out)
    g.start(ProcSpec("short", [PY, "-c", "print('one'); print('two')"], log_path=tmp_path / "logs" / "short.log"))
    g.start(ProcSpec("a_longer_name", [PY, "-c", "print('x')"]))
    assert g.wait_for_line("short", lambda ln: ln == "two", 30) == "two"
    assert g.wait_for_line("a_longer_name", lambda ln: ln == "x", 30) == "x"
    # both exit on their own (printing the line comes before exiting: a SIGINT now would race the exit)
    assert [g.procs[n].popen.wait(30) for n in ("short", "a_longer_name")] == [0, 0]
    codes = g.stop_all()
    assert codes == {"short": 0, "a_longer_name": 0}
    assert g.output("short") == "one\ntwo"
    assert (tmp_path / "logs" / "short.log").read_text() == "one\ntwo\n"
    assert "[short] one\n" in out.getvalue() or "[short        ] one\n" in out.getvalue()
    assert "[a_longer_name] x\n" in out.getvalue()


def test_wait_for_line_returns_none_when_the_process_exits_without_it():
    g = ProcessGroup(out=None)
    g.start(ProcSpec("p", [PY, "-c", "print('hello')"]))
    assert g.wait_for_line("p", lambda ln: ln == "never", 30) is None
    g.stop_all()


def test_restart_keeps_the_history_and_after_skips_old_lines(tmp_path):
    g = ProcessGroup(out=None)
    g.start(ProcSpec("p", [PY, "-c", "print('run')"], log_path=tmp_path / "p.log"))
    assert g.wait_for_line("p", lambda ln: ln == "run", 30)
    g.procs["p"].popen.wait(30)
    mark = g.line_count("p")
    g.restart("p")
    assert g.wait_for_line("p", lambda ln: ln == "run", 30, after=mark)
    g.stop_all()
    assert g.output("p") == "run\nrun" and g.line_count("p") == 2
    assert (tmp_path / "p.log").read_text() == "run\nrun\n"  # appended


def test_stop_sends_sigint_first_then_sigkill_after_the_deadline():
    g = ProcessGroup(out=None)
    g.start(ProcSpec("polite", [PY, "-c", POLITE]))
    g.start(ProcSpec("stubborn", [PY, "-c", STUBBORN]))
    for n in ("polite", "stubborn"):
        assert g.wait_for_line(n, lambda ln: ln == "ready", 30)
    codes = g.stop_all(timeout=1.0)
    assert codes == {"polite": 0, "stubborn": -9}
    assert g.output("polite").endswith("bye")


# on SIGINT: notes the time it got it, takes a while to shut down (as a node deleting its DDS participant),
# notes the time it exits, exits 0
SLOW_TO_STOP = ("import signal, sys, time\n"
                "log = open(sys.argv[1], 'a')\n"
                "def bye(*a):\n"
                "    log.write(f'{sys.argv[2]} sigint {time.monotonic()}\\n'); log.flush()\n"
                "    time.sleep(0.3)\n"
                "    log.write(f'{sys.argv[2]} exit {time.monotonic()}\\n'); log.flush()\n"
                "    sys.exit(0)\n"
                "signal.signal(signal.SIGINT, bye)\n"
                "print('ready', flush=True)\n"
                "while True: time.sleep(0.05)\n")


def test_stop_all_stops_one_child_at_a_time_in_start_order(tmp_path):
    """No child gets its SIGINT before the previous one has exited (the Fast DDS shutdown livelock needs
    a peer leaving during a node's own teardown), and the first started is the first stopped."""
    events = tmp_path / "events.txt"
    g = ProcessGroup(out=None)
    for name in ("sim", "policy", "trainer"):
        g.start(ProcSpec(name, [PY, "-c", SLOW_TO_STOP, str(events), name]))
    for name in g.procs:
        assert g.wait_for_line(name, lambda ln: ln == "ready", 30)
    assert g.stop_all(timeout=10) == {"sim": 0, "policy": 0, "trainer": 0}
    log = [ln.split() for ln in events.read_text().splitlines()]
    assert [(who, what) for who, what, _ in log] == [
        ("sim", "sigint"), ("sim", "exit"), ("policy", "sigint"), ("policy", "exit"),
        ("trainer", "sigint"), ("trainer", "exit")]
    times = [float(t) for _, _, t in log]
    assert times == sorted(times)
    events.unlink()
    for name in ("a", "b"):
        g.start(ProcSpec(name, [PY, "-c", SLOW_TO_STOP, str(events), name]))
        assert g.wait_for_line(name, lambda ln: ln == "ready", 30)
    g.stop_all(timeout=10, order=["b", "a"])  # an explicit order wins
    assert [ln.split()[:2] for ln in events.read_text().splitlines()] == [
        ["b", "sigint"], ["b", "exit"], ["a", "sigint"], ["a", "exit"]]


def test_kill_and_first_required_exit():
    g = ProcessGroup(out=None)
    g.start(ProcSpec("optional", [PY, "-c", "pass"], required=False))
    g.start(ProcSpec("node", [PY, "-c", POLITE]))
    assert g.wait_for_line("node", lambda ln: ln == "ready", 30)
    g.procs["optional"].popen.wait(30)
    assert g.first_required_exit() is None  # an optional process may end
    assert g.kill("node") == -9 and not g.running("node")
    assert g.first_required_exit() == ("node", -9)


# ignores SIGINT and prints its stacks on the dump signal, as a node that hangs in its shutdown would
HUNG_NODE = ("import faulthandler, signal, time\n"
             "from skill_critic_ros.procman import STACK_DUMP_SIGNAL\n"
             "faulthandler.register(STACK_DUMP_SIGNAL, all_threads=True)\n"
             "signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
             "def stuck_in_teardown():\n"
             "    while True: time.sleep(0.05)\n"
             "print('ready', flush=True)\n"
             "stuck_in_teardown()\n")


def test_a_child_still_running_at_the_deadline_is_asked_for_its_stacks_before_the_sigkill(tmp_path):
    g = ProcessGroup(out=None)
    g.start(ProcSpec("hung", [PY, "-c", HUNG_NODE], dump_signal=STACK_DUMP_SIGNAL, log_path=tmp_path / "hung.log"))
    g.start(ProcSpec("stubborn", [PY, "-c", STUBBORN]))  # no dump_signal: SIGKILL alone
    for n in ("hung", "stubborn"):
        assert g.wait_for_line(n, lambda ln: ln == "ready", 30)
    assert g.stop_all(timeout=1.0) == {"hung": -9, "stubborn": -9}  # the dump signal did not end it
    out = g.output("hung")
    note = "[procman] 'hung' (pid "
    assert f"did not exit within 1 s of SIGINT; {STACK_DUMP_SIGNAL.name} for its stacks, then SIGKILL" in out
    assert out.index(note) < out.index("in stuck_in_teardown")  # the note, then the dump with the hung frame
    assert "Current thread" in out or "Thread 0x" in out
    assert "in stuck_in_teardown" in (tmp_path / "hung.log").read_text()  # the log file has it too
    assert "did not exit within 1 s of SIGINT; SIGKILL" in g.output("stubborn")
    assert "Thread 0x" not in g.output("stubborn")
    g.start(ProcSpec("hung", [PY, "-c", HUNG_NODE], dump_signal=STACK_DUMP_SIGNAL))
    assert g.wait_for_line("hung", lambda ln: ln == "ready", 30, after=g.line_count("hung"))
    assert g.stop("hung", timeout=1.0) == -9  # stop() of one child does the same
    assert g.output("hung").count("in stuck_in_teardown") == 2
