"""The one clock abstraction: wall-clock real time, or lockstep simulated time.

Control code asks a :class:`Clock` for ``now_us()`` and awaits ``sleep_until(t_us)``; it never reads
``time`` itself, so the same loops run in both modes:

* :class:`LockstepClock` — time is whatever the simulator last said (HIL_SENSOR ``time_usec``);
  ``advance(t_us)`` wakes every sleeper whose deadline has been reached. No time passes unless the
  simulator steps, which makes runs deterministic and as fast as the slower side.
* :class:`WallClock` — ``CLOCK_MONOTONIC``. ``asyncio.sleep``/``call_at`` wake up to ~1 ms late on Linux
  because epoll's timeout has millisecond resolution; a Linux ``timerfd`` armed at the absolute
  deadline and registered with the event loop wakes within tens of µs. :class:`WallClock` uses one
  when the platform has it and falls back to ``call_at`` otherwise (``precise`` tells which).
"""

from __future__ import annotations

import asyncio
import ctypes
import ctypes.util
import heapq
import itertools
import os
import time
from typing import Protocol


class Clock(Protocol):
    """What the control loops need from time."""

    def now_us(self) -> int:
        """Current time [µs] on this clock's timeline."""
        ...

    async def sleep_until(self, deadline_us: int) -> None:
        """Return once ``now_us() >= deadline_us``."""
        ...


class ClockResetError(Exception):
    """Raised in sleepers when a lockstep timeline restarts (the simulator went back in time)."""


class LockstepClock:
    """Simulated time advanced by the simulator's sensor messages."""

    __slots__ = ("_counter", "_now_us", "_sleepers", "started")

    def __init__(self) -> None:
        self._now_us = 0
        self.started = False
        self._sleepers: list[tuple[int, int, asyncio.Future[None]]] = []
        self._counter = itertools.count()

    def now_us(self) -> int:
        """Latest simulated time [µs]."""
        return self._now_us

    def advance(self, t_us: int) -> None:
        """Move time forward to ``t_us`` and wake due sleepers.

        Raises:
            ValueError: ``t_us`` is before the current time (use :meth:`reset` for a new timeline).
        """
        if self.started and t_us < self._now_us:
            raise ValueError(f"lockstep time went backwards: {t_us} < {self._now_us}")
        self._now_us = t_us
        self.started = True
        sleepers = self._sleepers
        while sleepers and sleepers[0][0] <= t_us:
            _, _, fut = heapq.heappop(sleepers)
            if not fut.done():
                fut.set_result(None)

    def reset(self, t_us: int) -> None:
        """Start a new timeline at ``t_us``; every sleeper gets :class:`ClockResetError`."""
        self._now_us = t_us
        self.started = True
        for _, _, fut in self._sleepers:
            if not fut.done():
                fut.set_exception(ClockResetError(f"timeline restarted at {t_us} µs"))
        self._sleepers.clear()

    async def sleep_until(self, deadline_us: int) -> None:
        """Wait until the simulator reaches ``deadline_us``."""
        if self.started and deadline_us <= self._now_us:
            return
        fut: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        heapq.heappush(self._sleepers, (deadline_us, next(self._counter), fut))
        await fut


class _TimerSpec(ctypes.Structure):
    _fields_ = (
        ("interval_sec", ctypes.c_long),
        ("interval_nsec", ctypes.c_long),
        ("value_sec", ctypes.c_long),
        ("value_nsec", ctypes.c_long),
    )


_CLOCK_MONOTONIC = 1
_TFD_NONBLOCK = 0o4000
_TFD_CLOEXEC = 0o2000000
_TFD_TIMER_ABSTIME = 1


def _load_timerfd() -> tuple[object, object] | None:
    """``timerfd_create`` and ``timerfd_settime`` from libc, or None where unavailable."""
    name = ctypes.util.find_library("c")
    if name is None:
        return None
    try:
        libc = ctypes.CDLL(name, use_errno=True)
        create, settime = libc.timerfd_create, libc.timerfd_settime
    except (OSError, AttributeError):
        return None
    create.argtypes = (ctypes.c_int, ctypes.c_int)
    create.restype = ctypes.c_int
    settime.argtypes = (ctypes.c_int, ctypes.c_int, ctypes.POINTER(_TimerSpec), ctypes.c_void_p)
    settime.restype = ctypes.c_int
    return create, settime


class SpinMargin:
    """How early a sleeper should wake so that the timer's wake-up delay is covered, learnt from the
    delays actually seen.

    The margin is the ``quantile`` of the last ``window`` wake-up delays plus ``headroom_us``, held
    within [``min_us``, ``max_us``] and recomputed every ``window // 4`` samples: a burst of late
    wake-ups widens it within a second at 250 Hz, and it narrows again once they have left the window.

    Why adaptive: on the project's 2-vCPU test VM a timerfd wake-up of a halted vCPU is typically late
    by a small fraction of a 250 Hz period, but about one in a hundred is late by milliseconds,
    depending on the host's load (a loop that never sleeps sees no such stalls). A fixed margin is
    either too short there or wastes CPU on a machine that wakes on time. The defaults cover 99.8 % of
    the last 1000 wake-ups (4 s at 250 Hz). Once a full window asks for more than a quarter of
    ``max_us``, the margin goes to ``max_us``: on that VM the sleep left over still stalled now and
    then, the later the longer the margin, while never sleeping kept the ticks on time in all but
    runs of heavy host load (the control loop's exit line prints the lateness it saw).
    With ``max_us`` one period, as the autopilot sets it, the loop then polls for the rest of the run
    (no more wake-ups to learn from): a machine that stalled like that once is not trusted again.
    """

    __slots__ = ("_count", "_delays", "_i", "headroom_us", "margin_us", "max_us", "min_us", "quantile")

    def __init__(
        self,
        min_us: int,
        max_us: int,
        *,
        window: int = 1000,
        quantile: float = 0.998,
        headroom_us: int = 100,
    ) -> None:
        """Args:
        min_us: smallest margin [µs] (also the start value).
        max_us: largest margin [µs]; ``max_us <= min_us`` fixes the margin at ``min_us``.
        window: number of recent wake-up delays the quantile is taken over.
        quantile: fraction of those delays the margin covers, in (0, 1].
        headroom_us: added to the quantile [µs].

        Raises:
            ValueError: a negative bound or headroom, a window under 4, a quantile outside (0, 1].
        """
        if min_us < 0 or max_us < 0 or headroom_us < 0:
            raise ValueError("spin margins and headroom must be >= 0 µs")
        if window < 4:
            raise ValueError(f"window must be at least 4 samples, got {window}")
        if not 0.0 < quantile <= 1.0:
            raise ValueError(f"quantile must be in (0, 1], got {quantile}")
        self.min_us = min_us
        self.max_us = max(min_us, max_us)
        self.quantile = quantile
        self.headroom_us = headroom_us
        self.margin_us = min_us
        self._delays = [0] * window
        self._i = 0
        self._count = 0

    def record(self, delay_us: int) -> None:
        """One wake-up's delay [µs]: when the sleeper ran minus when it asked to be woken."""
        if self.max_us == self.min_us:
            return
        delays = self._delays
        n = len(delays)
        delays[self._i] = delay_us
        self._i = (self._i + 1) % n
        self._count += 1
        if self._count % (n // 4) == 0:
            seen = delays if self._count >= n else delays[: self._count]
            k = len(seen) - 1 - int(self.quantile * (len(seen) - 1))  # rank from the top
            q = heapq.nlargest(k + 1, seen)[-1]
            margin = min(self.max_us, max(self.min_us, q + self.headroom_us))
            if 4 * margin > self.max_us and self._count >= n:
                # wake-ups this late mean a timer that stalls by milliseconds, and the sleep that is
                # left still meets such stalls: stop sleeping (a full window of evidence, not start-up)
                margin = self.max_us
            self.margin_us = margin


class WallClock:
    """``CLOCK_MONOTONIC`` with precise sleeping through a ``timerfd`` (Linux) registered with asyncio."""

    __slots__ = ("_busy", "_fd", "_settime", "precise", "spin")

    def __init__(self, *, use_timerfd: bool = True, spin_us: int = 0, spin_max_us: int = 0) -> None:
        """Args:
        use_timerfd: sleep on a timerfd (Linux); False: plain ``asyncio.sleep``.
        spin_us: wake at least this long before each deadline and wait the rest actively [µs]. A
            virtual CPU that halts when idle takes a noticeable part of a period (and now and then
            milliseconds) to be woken by the host; the last part before a deadline is spent polling
            the clock instead, so the tick starts on time at the cost of that much CPU per tick
            (0: never spin).
        spin_max_us: let the margin grow up to this [µs] to cover the wake-up delays this machine
            shows (:class:`SpinMargin`); at most ``spin_us``: a fixed margin.
        """
        if spin_us < 0 or spin_max_us < 0:
            raise ValueError(f"spin_us and spin_max_us must be >= 0, got {spin_us}, {spin_max_us}")
        self.spin = SpinMargin(spin_us, spin_max_us)
        self._busy = False
        self._fd = -1
        self._settime: object = None
        funcs = _load_timerfd() if use_timerfd else None
        if funcs is not None:
            create, settime = funcs
            fd = create(_CLOCK_MONOTONIC, _TFD_NONBLOCK | _TFD_CLOEXEC)  # type: ignore[operator]
            if fd >= 0:
                self._fd = int(fd)
                self._settime = settime
        self.precise = self._fd >= 0

    def now_us(self) -> int:
        """Monotonic time [µs] (same origin as ``time.monotonic``)."""
        return time.monotonic_ns() // 1000

    def close(self) -> None:
        """Release the timerfd."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1

    async def sleep_until(self, deadline_us: int) -> None:
        """Sleep until the monotonic clock reaches ``deadline_us``.

        One timerfd serves one sleeper: the control loop. Other tasks that only need coarse timing
        (watchdogs, telemetry) use ``asyncio.sleep``.

        Raises:
            RuntimeError: a second task sleeps on the same clock concurrently.
        """
        if deadline_us <= self.now_us():
            return
        loop = asyncio.get_running_loop()
        if self._fd < 0:
            await asyncio.sleep((deadline_us - self.now_us()) / 1e6)
            return
        if self._busy:
            raise RuntimeError("WallClock.sleep_until is already in use by another task")
        spin = self.spin
        wake_us = deadline_us - spin.margin_us
        if wake_us > self.now_us():
            await self._sleep_timerfd(loop, wake_us)
            spin.record(self.now_us() - wake_us)
        if spin.margin_us:
            # poll the clock, but through the event loop, so datagrams that arrive meanwhile are read
            # (a margin of a whole period would otherwise starve every other task)
            now = time.monotonic_ns
            deadline_ns = deadline_us * 1000
            while now() < deadline_ns:
                await asyncio.sleep(0)

    async def _sleep_timerfd(self, loop: asyncio.AbstractEventLoop, deadline_us: int) -> None:
        spec = _TimerSpec(0, 0, deadline_us // 1_000_000, (deadline_us % 1_000_000) * 1000)
        if self._settime(self._fd, _TFD_TIMER_ABSTIME, ctypes.byref(spec), None) != 0:  # type: ignore[operator]
            raise OSError(ctypes.get_errno(), "timerfd_settime failed")
        fut: asyncio.Future[None] = loop.create_future()
        fd = self._fd

        def on_ready() -> None:
            try:
                os.read(fd, 8)
            except BlockingIOError:
                return  # spurious wake-up; keep waiting
            if not fut.done():
                fut.set_result(None)

        self._busy = True
        loop.add_reader(fd, on_ready)
        try:
            await fut
        finally:
            loop.remove_reader(fd)
            self._busy = False
