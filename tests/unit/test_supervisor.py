"""The shared process supervisor, on real child processes."""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

import pytest

from sitl.supervisor import Child, ChildError, Mark, children, python_command

_PRINT_AND_WAIT = (
    "import sys, time\n"
    "print('ready on stdout', flush=True)\n"
    "print('note on stderr', file=sys.stderr, flush=True)\n"
    "for line in sys.stdin:\n"
    "    print('echo ' + line.strip(), flush=True)\n"
)


def test_lines_are_awaited_by_pattern_and_stream() -> None:
    with children() as kids:
        kid = Child("echo", [sys.executable, "-c", _PRINT_AND_WAIT], stdin_pipe=True)
        kids.append(kid)
        t, text = kid.wait_line(r"^ready", 30.0, stream="out")
        assert text == "ready on stdout"
        assert t <= time.monotonic()
        assert kid.wait_line("note", 30.0, stream="err")[1] == "note on stderr"
        with pytest.raises(ChildError, match="no line matching"):
            kid.wait_line("note", 0.2, stream="out")  # it went to stderr
        assert kid.send_line("abc")
        assert kid.wait_line("^echo abc$", 30.0)[1] == "echo abc"
        kid.close_stdin()  # EOF ends the child's loop
        assert kid.exit_code(30.0) == 0
        assert kid.rusage_cpu_s is not None
        assert kid.rusage_cpu_s >= 0.0
    assert "[out] echo abc" in kid.text()


def test_a_missing_line_is_reported_once_the_child_has_exited() -> None:
    kid = Child("short", [sys.executable, "-c", "print('bye')"])
    try:
        start = time.monotonic()
        with pytest.raises(ChildError, match=r"(?s)exited.*bye"):
            kid.wait_line("never", 60.0)
        assert time.monotonic() - start < 30.0  # did not sit out the whole timeout
        assert kid.returncode == 0
    finally:
        kid.stop()


def test_mark_stamps_its_line_and_takes_the_sample_then() -> None:
    mark = Mark("second", sample=lambda: "sampled")
    with children() as kids:
        kid = Child("marks", [sys.executable, "-c", "print('first'); print('second')"], marks=[mark])
        kids.append(kid)
        kid.wait_mark(mark, 30.0)
        assert mark.seen.is_set()
        assert mark.line == "second"
        assert mark.sampled == "sampled"
        assert mark.t_s > 0.0


def test_stop_ends_a_child_that_ignores_sigterm() -> None:
    ignore = "import signal, time\nsignal.signal(signal.SIGTERM, signal.SIG_IGN)\nprint('up', flush=True)\n"
    ignore += "time.sleep(300)\n"
    kid = Child("stubborn", [sys.executable, "-c", ignore])
    kid.wait_line("up", 30.0)
    kid.stop(timeout_s=0.5)
    assert not kid.running
    assert kid.returncode == -signal.SIGKILL
    kid.signal(signal.SIGTERM)  # reaped: a no-op, never another process


def test_exit_code_times_out_on_a_running_child() -> None:
    kid = Child("sleeper", python_command("sitl.supervisor"))  # imports and exits 0
    assert kid.exit_code(60.0) == 0
    sleeper = Child("sleeper", [sys.executable, "-c", "import time; time.sleep(300)"])
    try:
        with pytest.raises(ChildError, match="still running"):
            sleeper.exit_code(0.2)
    finally:
        sleeper.stop()


# a child that starts a grandchild in its own process group and says its pid; the grandchild reports a
# SIGINT (Ctrl-C) and goes on sleeping, so only SIGKILL ends it
_GRANDCHILD = (
    "import signal, sys, time\n"
    "signal.signal(signal.SIGINT, lambda *_: print('grandchild: SIGINT', flush=True))\n"
    "print('grandchild up', flush=True)\n"
    "for _ in range(3000):\n"
    "    time.sleep(0.1)\n"
)
_PARENT = (
    "import subprocess, sys, time\n"
    "kid = subprocess.Popen([sys.executable, '-c', sys.argv[1]])\n"
    "print('grandchild', kid.pid, flush=True)\n"
    "if sys.argv[2] == 'stay':\n"
    "    time.sleep(300)\n"
)


def _alive(pid: int) -> bool:
    """The process exists and is not a zombie (an orphan's zombie waits for init, which may be slow)."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            return f.read().rsplit(b")", 1)[1].split()[0] not in (b"Z", b"X")
    except OSError:
        return False


def _grandchild(kid: Child) -> int:
    pid = int(kid.wait_line(r"^grandchild \d+$", 30.0)[1].split()[1])
    kid.wait_line("^grandchild up$", 30.0)
    return pid


def test_stop_of_a_new_session_ends_the_grandchild_too() -> None:
    kid = Child("parent", [sys.executable, "-c", _PARENT, _GRANDCHILD, "stay"], new_session=True)
    try:
        grandchild = _grandchild(kid)
        assert os.getpgid(grandchild) == kid.pid  # the child leads a group, the grandchild is in it
        assert os.getpgid(kid.pid) != os.getpgid(0)  # not ours
        kid.stop(timeout_s=0.5, sig=signal.SIGINT)  # the grandchild shrugs SIGINT off: SIGKILL
    finally:
        kid.kill()
    assert kid.returncode == -signal.SIGINT  # the child went at the first signal
    assert not kid.group_running
    assert not _alive(grandchild)
    assert "grandchild: SIGINT" in kid.output()  # it had the SIGINT, sent to the group
    kid.kill()  # an empty group: a no-op


def test_a_new_session_child_that_exits_leaves_its_group_to_stop() -> None:
    # the child exits by itself; what it started runs on in its group, holding the output pipe
    kid = Child("parent", [sys.executable, "-c", _PARENT, _GRANDCHILD, "go"], new_session=True)
    try:
        grandchild = _grandchild(kid)
        assert kid.exit_code(30.0) == 0
        assert kid.group_running
        assert not kid.wait_group(0.2)
        assert not kid.wait_eof(0.2)  # the grandchild still has the pipe
        kid.signal_group(signal.SIGINT)
        kid.wait_line("^grandchild: SIGINT$", 30.0)
        kid.signal_group(signal.SIGKILL)
        assert kid.wait_group(30.0)
        assert kid.wait_eof(30.0)
        assert not _alive(grandchild)
    finally:
        kid.stop()


def test_signal_group_needs_a_group_of_its_own() -> None:
    with children() as kids:
        kid = Child("plain", [sys.executable, "-c", "import time; time.sleep(300)"])
        kids.append(kid)
        with pytest.raises(ValueError, match="new_session"):
            kid.signal_group(signal.SIGTERM)  # it would be this process's own group
        assert kid.group_running  # not a group: the same as running


def test_merged_stderr_in_order_and_a_log_as_printed(tmp_path: Path) -> None:
    script = "import sys\nfor i in range(3):\n    print('out', i, flush=True)\n"
    script += "    print('err', i, file=sys.stderr, flush=True)\n"
    log_path = tmp_path / "child.log"
    with log_path.open("w", encoding="utf-8") as log, children() as kids:
        kid = Child("merged", [sys.executable, "-c", script], merge_stderr=True, log=log)
        kids.append(kid)
        assert kid.exit_code(30.0) == 0
        assert kid.wait_eof(30.0)
    expected = "out 0\nerr 0\nout 1\nerr 1\nout 2\nerr 2\n"
    assert kid.output() == kid.output("out") == expected
    assert kid.output("err") == ""
    assert log_path.read_text(encoding="utf-8") == expected
