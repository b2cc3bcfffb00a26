"""The shared process supervisor, on real child processes."""

from __future__ import annotations

import signal
import sys
import time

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
