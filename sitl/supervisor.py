"""Child processes of the SITL programs, tools, benchmarks and tests: start, watch, stop.

One :class:`Child` serves every caller that runs the plant, the autopilot or a ground client as a
process (``sitl run``/``sitl demo``, ``tools/bench_*.py``, ``tools/check_flights.py``, ``tests/sitl``):

* both output pipes are drained by threads; every line is kept with the ``time.monotonic()`` of its
  arrival, and callers wait for a line matching a pattern with a timeout (never a fixed sleep);
* a :class:`Mark` stamps one awaited line and can take a sample (CPU times, say) in the reader thread
  at that very moment, so the sample belongs to the same instant as the time stamp;
* the process is reaped by ``os.wait4`` in a thread, which also yields its whole-life CPU time;
  ``Popen.wait``/``poll`` are never called (they would race the reaper for the exit status), and
  signals go through a pidfd where there is one, so a reaped pid can never be hit by mistake;
* :meth:`Child.stop` closes stdin, then sends SIGTERM, then SIGKILL, each after a bounded wait;
* a child started with ``new_session=True`` leads a process group of its own: :meth:`Child.signal_group`
  signals the whole group, and ``stop``/``terminate``/``kill`` then act on the group (what the child
  spawned and left in it, a server say, goes with it) and wait until no process of it is left.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from signal import Signals
from typing import IO, Any, TextIO

STOP_TIMEOUT_S = 10.0  # each step of stopping a child (SIGTERM → exit, SIGKILL → exit)


class ChildError(RuntimeError):
    """A child did not do what was awaited (a line, an exit) in time; the message shows its output."""


def python_command(module: str, *args: str) -> list[str]:
    """``python -m module args…`` with this interpreter."""
    return [sys.executable, "-m", module, *args]


@dataclass(slots=True)
class Mark:
    """An output line to watch for: when it arrived, the line, and a sample taken at that moment.

    Attributes:
        pattern: regular expression searched in each line (stdout and stderr).
        sample: called in the reader thread when the line arrives; its result goes to ``sampled``.
    """

    pattern: str
    sample: Callable[[], Any] | None = None
    seen: threading.Event = field(default_factory=threading.Event)
    t_s: float = 0.0
    line: str = ""
    sampled: Any = None


class Child:
    """One child process (see the module docstring).

    Args:
        name: label used in messages and echoed lines.
        cmd: the command.
        cwd: working directory (``python -m`` imports the packages found there first).
        env: environment (None: inherited), with ``PYTHONUNBUFFERED=1`` added so lines arrive at once.
        stdin_pipe: give the child a stdin pipe (:meth:`send_line`); otherwise /dev/null.
        marks: lines to stamp (:class:`Mark`).
        echo: a stream every line is copied to as ``[name] line`` (None: not echoed).
        new_session: start the child in a session, hence a process group, of its own (its id is the
            child's pid): ``stop``, ``terminate`` and ``kill`` then signal the whole group.
        merge_stderr: the child's stderr goes into its stdout pipe (one stream, in the order written;
            every line is labelled ``"out"``).
        log: a stream every line is written to as it arrives, as is (a log file, closed by the caller).
    """

    def __init__(
        self,
        name: str,
        cmd: Sequence[str],
        *,
        cwd: Path | None = None,
        env: dict[str, str] | None = None,
        stdin_pipe: bool = False,
        marks: Sequence[Mark] = (),
        echo: TextIO | None = None,
        new_session: bool = False,
        merge_stderr: bool = False,
        log: TextIO | None = None,
    ) -> None:
        self.name = name
        self.cmd = list(cmd)
        self.marks = list(marks)
        self.new_session = new_session
        self._echo = echo
        self._log = log
        self._log_lock = threading.Lock()
        self.lines: list[tuple[float, str, str]] = []  # (arrival time, "out" or "err", text)
        self._cond = threading.Condition()
        self._stdin_lock = threading.Lock()
        self._exited = threading.Event()
        self.returncode: int | None = None
        self.rusage_cpu_s: float | None = None
        self.t_spawn_s = time.monotonic()
        self.t_exit_s: float | None = None
        self.popen = subprocess.Popen(
            self.cmd,
            cwd=cwd,
            env=dict(os.environ if env is None else env, PYTHONUNBUFFERED="1"),
            stdin=subprocess.PIPE if stdin_pipe else subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT if merge_stderr else subprocess.PIPE,
            text=True,
            encoding="utf-8",
            errors="replace",
            start_new_session=new_session,
        )
        self.pid = self.popen.pid
        self._pidfd: int | None = None
        with contextlib.suppress(AttributeError, OSError):
            self._pidfd = os.pidfd_open(self.pid)
        assert self.popen.stdout is not None
        assert merge_stderr or self.popen.stderr is not None
        self._readers = [
            threading.Thread(target=self._read, args=(stream, label), daemon=True)
            for stream, label in ((self.popen.stdout, "out"), (self.popen.stderr, "err"))
            if stream is not None
        ]
        for t in (*self._readers, threading.Thread(target=self._reap, daemon=True)):
            t.start()

    # --- the threads ---------------------------------------------------------------------------

    def _read(self, stream: IO[str], label: str) -> None:
        for raw in stream:
            now = time.monotonic()
            line = raw.rstrip("\n")
            for mark in self.marks:
                if not mark.seen.is_set() and re.search(mark.pattern, line):
                    mark.t_s, mark.line = now, line
                    if mark.sample is not None:
                        mark.sampled = mark.sample()
                    mark.seen.set()
            with self._cond:
                self.lines.append((now, label, line))
                self._cond.notify_all()
            if self._log is not None:
                with self._log_lock, contextlib.suppress(OSError, ValueError):
                    self._log.write(line + "\n")
                    self._log.flush()
            if self._echo is not None:
                with contextlib.suppress(OSError, ValueError):
                    self._echo.write(f"[{self.name}] {line}\n")
                    self._echo.flush()
        with self._cond:
            self._cond.notify_all()

    def _reap(self) -> None:
        _, status, usage = os.wait4(self.pid, 0)
        self.t_exit_s = time.monotonic()
        self.rusage_cpu_s = usage.ru_utime + usage.ru_stime
        code = os.waitstatus_to_exitcode(status)
        self.popen.returncode = code  # Popen must not try to reap it again
        self.returncode = code
        self._exited.set()
        with self._cond:
            self._cond.notify_all()

    # --- waiting -------------------------------------------------------------------------------

    @property
    def running(self) -> bool:
        """True until the process has exited and been reaped."""
        return not self._exited.is_set()

    def wait(self, timeout_s: float) -> bool:
        """True once the process has exited (and was reaped) within ``timeout_s``."""
        return self._exited.wait(timeout_s)

    @property
    def group_running(self) -> bool:
        """With ``new_session``: True while a process of the child's group is left that is not a zombie
        (the child itself until it is reaped). Otherwise the same as :attr:`running`."""
        if self.running:
            return True
        return self.new_session and _group_has_live_member(self.pid)

    def wait_group(self, timeout_s: float) -> bool:
        """True once the process has exited and (``new_session``) its group is empty, in ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        if not self.wait(timeout_s):
            return False
        while self.group_running:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            time.sleep(min(remaining, 0.05))
        return True

    def wait_eof(self, timeout_s: float) -> bool:
        """True once every output pipe has reached its end within ``timeout_s``: every line is read
        (the child, and whatever inherited its pipes, has closed them)."""
        deadline = time.monotonic() + timeout_s
        for t in self._readers:
            t.join(max(0.0, deadline - time.monotonic()))
        return not any(t.is_alive() for t in self._readers)

    def exit_code(self, timeout_s: float) -> int:
        """The exit status, waiting at most ``timeout_s``.

        Raises:
            ChildError: still running after ``timeout_s``.
        """
        if not self.wait(timeout_s):
            raise ChildError(f"{self.name}: still running after {timeout_s:g} s\n{self.tail()}")
        assert self.returncode is not None
        return self.returncode

    @property
    def line_count(self) -> int:
        """Lines received so far (an index for :meth:`wait_match`'s ``since``)."""
        with self._cond:
            return len(self.lines)

    def wait_match(
        self,
        pattern: str,
        timeout_s: float,
        *,
        stream: str | None = None,
        since: int = 0,
        accept: Callable[[re.Match[str]], bool] | None = None,
    ) -> tuple[float, re.Match[str], int]:
        """The first line from index ``since`` on, so far or to come, that matches ``pattern`` (and
        ``accept``): its arrival time, the match, and the index after it.

        Args:
            pattern: regular expression.
            timeout_s: longest wait [s, wall].
            stream: ``"out"``, ``"err"`` or None for both.
            since: the first line index to look at.
            accept: a further test of the match.

        Raises:
            ChildError: no such line within ``timeout_s``, or the process ended without one.
        """
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        seen = since
        with self._cond:
            while True:
                for i in range(seen, len(self.lines)):
                    t, label, text = self.lines[i]
                    m = regex.search(text) if stream is None or label == stream else None
                    if m is not None and (accept is None or accept(m)):
                        return t, m, i + 1
                seen = max(seen, len(self.lines))
                remaining = deadline - time.monotonic()
                readers_done = not any(r.is_alive() for r in self._readers)
                if remaining <= 0 or (self._exited.is_set() and readers_done):
                    state = "exited" if self._exited.is_set() else "still running"
                    raise ChildError(
                        f"{self.name} ({state}): no line matching {pattern!r} after line {since} within "
                        f"{timeout_s:g} s; output:\n{self.text()}"
                    )
                self._cond.wait(min(remaining, 0.5))

    def wait_line(self, pattern: str, timeout_s: float, stream: str | None = None) -> tuple[float, str]:
        """The first line so far or to come that matches ``pattern`` (regex), with its arrival time
        (:meth:`wait_match` from the first line).

        Raises:
            ChildError: no such line within ``timeout_s``, or the process ended without one.
        """
        t, m, _ = self.wait_match(pattern, timeout_s, stream=stream)
        return t, m.string

    def wait_mark(self, mark: Mark, timeout_s: float) -> None:
        """Wait for ``mark`` (one of this child's marks) to be seen.

        Raises:
            ChildError: not seen within ``timeout_s``, or the process ended without it.
        """
        self.wait_line(mark.pattern, timeout_s)
        mark.seen.wait(1.0)  # the reader stamps the mark before it stores the line

    # --- input and signals ---------------------------------------------------------------------

    def send_line(self, text: str) -> bool:
        """Write one line to the child's stdin (False if it has none, or it is closed or gone)."""
        stdin = self.popen.stdin
        if stdin is None:
            return False
        with self._stdin_lock, contextlib.suppress(OSError, ValueError):
            stdin.write(text + "\n")
            stdin.flush()
            return True
        return False

    def close_stdin(self) -> None:
        """Close the child's stdin (EOF)."""
        stdin = self.popen.stdin
        if stdin is not None:
            with self._stdin_lock, contextlib.suppress(OSError, ValueError):
                stdin.close()

    def signal(self, sig: signal.Signals) -> None:
        """Send ``sig`` unless the process has already been reaped."""
        if self._exited.is_set():
            return
        with contextlib.suppress(ProcessLookupError, OSError):
            if self._pidfd is not None:
                signal.pidfd_send_signal(self._pidfd, sig)
            else:
                os.kill(self.pid, sig)

    def signal_group(self, sig: Signals) -> None:
        """Send ``sig`` to every process of the child's group (``new_session``), unless none is left
        (its id, the child's pid, stays taken while the group has a member).

        Raises:
            ValueError: the child was not started with ``new_session`` (its group is this process's).
        """
        if not self.new_session:
            raise ValueError(f"{self.name}: not started with new_session=True; it has no group of its own")
        if not self.group_running:
            return
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.pid, sig)

    def _send(self, sig: Signals) -> None:
        (self.signal_group if self.new_session else self.signal)(sig)

    def terminate(self) -> None:
        """SIGTERM (the programs write their logs and exit); to the whole group with ``new_session``."""
        self._send(signal.SIGTERM)

    def kill(self) -> None:
        """SIGKILL and reap; to the whole group with ``new_session``, and wait until it is empty."""
        self._send(signal.SIGKILL)
        self.wait_group(STOP_TIMEOUT_S)

    def stop(self, timeout_s: float = STOP_TIMEOUT_S, *, sig: Signals = Signals.SIGTERM) -> None:
        """Close stdin, send ``sig`` (SIGTERM; SIGINT is Ctrl-C), then SIGKILL, each after a bounded
        wait; returns with the process reaped, its output read and its pipes closed. With
        ``new_session`` the signals go to the whole group, and each wait is for the group to be empty."""
        had_stdin = self.popen.stdin is not None
        self.close_stdin()
        if not self.wait_group(1.0 if had_stdin else 0.0):
            self._send(sig)
            if not self.wait_group(timeout_s):
                self.kill()
        for t in self._readers:
            t.join(1.0)
        for stream in (self.popen.stdout, self.popen.stderr):
            if stream is not None:
                with contextlib.suppress(OSError):
                    stream.close()
        if self._pidfd is not None:
            os.close(self._pidfd)
            self._pidfd = None

    # --- output --------------------------------------------------------------------------------

    def output(self, stream: str | None = None) -> str:
        """What the child printed so far, as printed: each line with its newline (``stream``: ``"out"``,
        ``"err"`` or None for both, in the order they arrived)."""
        with self._cond:
            return "".join(text + "\n" for _, label, text in self.lines if stream in (None, label))

    def text(self) -> str:
        """Everything the child printed so far, one ``[out]``/``[err]`` line each."""
        with self._cond:
            return "\n".join(f"[{label}] {text}" for _, label, text in self.lines)

    def tail(self, n: int = 40) -> str:
        """The last ``n`` lines, indented and labelled, for error messages."""
        with self._cond:
            last = self.lines[-n:]
        return "\n".join(f"    [{self.name}] {text}" for _, _, text in last)


def _group_has_live_member(pgid: int) -> bool:
    """True while process group ``pgid`` has a member that is not a zombie. A zombie has ended already:
    it only waits for its parent to reap it (an orphan's is init, which may take its time)."""
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # a member exists that we may not signal
    try:
        pids = [entry for entry in os.listdir("/proc") if entry.isdigit()]
    except OSError:
        return True  # no /proc: every member counts
    for pid in pids:
        try:
            with open(f"/proc/{pid}/stat", "rb") as f:
                stat = f.read()
        except OSError:
            continue  # gone meanwhile
        # after the command name in parentheses (which may hold anything): state, ppid, pgrp, …
        fields = stat.rsplit(b")", 1)[-1].split()
        if len(fields) > 2 and int(fields[2]) == pgid and fields[0] not in (b"Z", b"X"):
            return True
    return False


@contextlib.contextmanager
def children() -> Iterator[list[Child]]:
    """A list to put children in; every one of them is stopped on the way out, whatever happens."""
    kids: list[Child] = []
    try:
        yield kids
    finally:
        for kid in reversed(kids):
            kid.stop()
