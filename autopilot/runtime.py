"""Process runtime choices of the ``autopilot`` and ``sitl`` programs: event loop, CPU, priority, GC.

* Event loop: ``uvloop`` (libuv, a drop-in asyncio loop) by default, plain ``asyncio`` on request. The
  code is asyncio either way; on this project's lockstep ping-pong, where every step is a wake-up,
  uvloop cuts the loop's own cost per wake-up several-fold (``tools/bench_sitl.py`` measures both).
* CPU: ``--cpu N`` pins a process, ``--busy-poll-us`` makes it poll its socket (:func:`busy_poll`)
  instead of sleeping. Where a plant + autopilot pair is best placed, and why, is
  :mod:`sitl.placement`'s (``sitl run`` chooses for both).
* Priority (:func:`raise_priority`) and garbage collection (:func:`tune_gc`) for a fixed-rate loop.
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import importlib.util
import os
import socket
import time
from collections.abc import Callable, Coroutine
from typing import Any, TypeVar

T = TypeVar("T")
EVENT_LOOPS = ("uvloop", "asyncio")
DEFAULT_EVENT_LOOP = "uvloop" if importlib.util.find_spec("uvloop") is not None else "asyncio"


def run(main: Coroutine[Any, Any, T], event_loop: str = DEFAULT_EVENT_LOOP) -> T:
    """Run ``main`` to completion on the chosen event loop (``"uvloop"`` or ``"asyncio"``)."""
    if event_loop == "uvloop":
        import uvloop  # noqa: PLC0415 - only when chosen

        return uvloop.run(main)
    if event_loop == "asyncio":
        return asyncio.run(main)
    main.close()
    raise ValueError(f"unknown event loop {event_loop!r}; choose one of {', '.join(EVENT_LOOPS)}")


def allowed_cpus() -> list[int]:
    """The CPUs this process may run on, ascending."""
    return sorted(os.sched_getaffinity(0))


def pin_to_cpu(cpu: int) -> None:
    """Restrict this process to ``cpu``.

    Raises:
        ValueError: ``cpu`` is not one this process may use.
    """
    cpus = allowed_cpus()
    if cpu not in cpus:
        raise ValueError(f"CPU {cpu} is not available (allowed: {', '.join(map(str, cpus))})")
    os.sched_setaffinity(0, {cpu})


NICE_MIN, NICE_MAX = -20, 19
WALL_CLOCK_NICE = -10  # the autopilot's default niceness in wall-clock mode (``autopilot --nice``)


def check_nice(value: int) -> None:
    """Raises ValueError unless ``value`` is a Linux niceness (−20 … 19)."""
    if not NICE_MIN <= value <= NICE_MAX:
        raise ValueError(f"--nice must be in {NICE_MIN}..{NICE_MAX}")


def raise_priority(nice: int) -> bool:
    """Set this process's niceness to ``nice``; False (and unchanged) where not permitted.

    Why: in real time the control loop shares the CPUs with the plant and the ground clients. Measured
    with ``tools/bench_telemetry.py`` on the 2-vCPU test VM, a client that woke on the loop's CPU took
    its scheduler share there and made ticks late by up to most of a millisecond (MAVSDK + MAVProxy);
    at niceness −10 the same cases stayed several times closer to on time. PX4 on Linux boards runs its
    control work queues at SCHED_FIFO priorities for the same reason; a niceness keeps the loop
    preemptible, so a spinning loop cannot starve the rest of the machine. Lowering the niceness needs
    root or CAP_SYS_NICE.
    """
    check_nice(nice)
    try:
        os.setpriority(os.PRIO_PROCESS, 0, nice)
    except OSError:
        return False
    return os.getpriority(os.PRIO_PROCESS, 0) == nice


def tune_gc() -> None:
    """Garbage-collector settings for a process with a fixed-rate loop.

    The loops allocate many small, short-lived objects that reference counting frees at once; what
    costs milliseconds are the cyclic collector's full passes over the long-lived import-time objects
    (numba, scipy, pymavlink's generated classes). Those are frozen out of collection, and the young
    generation is collected less often.
    """
    gc.collect()
    gc.freeze()
    gc.set_threshold(50_000, 50, 100)


BUSY_POLL_MAX_US = 100_000


def busy_poll(
    sock: socket.socket,
    on_datagram: Callable[[bytes, tuple[str, int]], None],
    done: Callable[[], bool],
    budget_us: int,
) -> None:
    """Read the non-blocking ``sock`` directly, handing each datagram to ``on_datagram``, until
    ``done()`` or ``budget_us`` [µs] of spinning without data (0: read what is there and return).

    A sleeping process is woken by the kernel, on a virtual machine tens of µs after the datagram; a
    polling one sees it at once (see the module docstring for when that pays). Both lockstep sides,
    the autopilot's simulator link and the plant, poll this way.
    """
    deadline = time.perf_counter() + budget_us * 1e-6
    recv = sock.recvfrom
    while not done():
        try:
            data, addr = recv(65536)
        except BlockingIOError:
            if time.perf_counter() > deadline:
                return
            continue
        except OSError:
            return
        on_datagram(data, addr)


def add_process_arguments(ap: argparse.ArgumentParser, *, busy_poll_help: str) -> None:
    """``--busy-poll-us``, ``--cpu`` and ``--event-loop``: the options both programs share."""
    ap.add_argument("--busy-poll-us", type=int, default=0, help=f"{busy_poll_help} (default 0)")
    ap.add_argument("--cpu", type=int, help="pin the process to this CPU (see sitl.placement)")
    ap.add_argument(
        "--event-loop",
        choices=EVENT_LOOPS,
        default=DEFAULT_EVENT_LOOP,
        help=f"(default {DEFAULT_EVENT_LOOP})",
    )


def check_busy_poll_us(value: int) -> None:
    """Raises ValueError unless ``value`` is a busy-poll budget the programs accept [µs]."""
    if not 0 <= value <= BUSY_POLL_MAX_US:
        raise ValueError(f"--busy-poll-us must be in 0..{BUSY_POLL_MAX_US}")
