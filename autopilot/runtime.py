"""Process runtime choices shared by the ``autopilot`` and ``sitl`` programs: event loop and CPU.

* Event loop: ``uvloop`` (libuv, a drop-in asyncio loop) by default, plain ``asyncio`` on request. The
  code is asyncio either way; on this project's lockstep ping-pong, where every step is a wake-up,
  uvloop cuts the loop's own cost per wake-up several-fold (``tools/bench_sitl.py`` measures both).
* CPU: a lockstep exchange is strictly sequential (the plant waits for the controller and vice versa),
  so nothing runs in parallel, and on a virtual machine each cross-core wake-up costs tens of µs: on
  the project's 2-vCPU test VM a UDP round trip across the two CPUs takes several times as long as
  on one, unless the receiver busy-polls. On one CPU the two Python processes evict each other's
  caches at every switch; across CPUs each sleeping process pays the wake-up. Measured with
  ``tools/bench_sitl.py`` on a quiet machine, one CPU beats leaving the placement to the scheduler,
  and one CPU each with busy polling beats both (the host's load moves every figure from one hour to
  the next). Busy polling keeps both CPUs 100 % busy and slows everything else on the machine (a
  third busy process took it below the unpinned case), so ``sitl run`` busy-polls on two CPUs only
  when both were idle over a short sample at start (:func:`idle_busy_pair`), and otherwise pins both
  processes to one CPU; ``--busy-poll`` forces the first, ``--cpu N`` the second. ``--cpu`` and
  ``--busy-poll-us`` do the same for processes started by hand.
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
from dataclasses import dataclass
from pathlib import Path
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


def lockstep_cpu() -> int:
    """The CPU a lockstep pair shares: the last allowed one (CPU 0 takes most interrupts)."""
    return allowed_cpus()[-1]


def pin_to_cpu(cpu: int) -> None:
    """Restrict this process to ``cpu``.

    Raises:
        ValueError: ``cpu`` is not one this process may use.
    """
    cpus = allowed_cpus()
    if cpu not in cpus:
        raise ValueError(f"CPU {cpu} is not available (allowed: {', '.join(map(str, cpus))})")
    os.sched_setaffinity(0, {cpu})


BUSY_POLL_US = 2000  # the busy-poll budget ``sitl run --busy-poll`` gives both processes [µs]


def busy_pair_cpus() -> tuple[int, int] | None:
    """(plant CPU, autopilot CPU) for a busy-polling pair: the last two allowed CPUs (None if only one)."""
    cpus = allowed_cpus()
    return (cpus[-2], cpus[-1]) if len(cpus) >= 2 else None


IDLE_SAMPLE_S = 0.25  # how long the CPUs are watched before a pair is placed [s]
IDLE_MAX_BUSY = 0.10  # a CPU busier than this fraction of the sample is not idle


def _cpu_fields() -> dict[int, list[int]]:
    """The first eight ``/proc/stat`` counters per CPU (user nice system idle iowait irq softirq steal),
    in jiffies; empty where there is no ``/proc/stat``."""
    out: dict[int, list[int]] = {}
    try:
        lines = Path("/proc/stat").read_text(encoding="ascii").splitlines()
    except OSError:
        return out
    for line in lines:
        name, *fields = line.split()
        if name.startswith("cpu") and name[3:].isdigit():
            out[int(name[3:])] = [int(v) for v in fields[:8]] + [0] * (8 - len(fields[:8]))
    return out


def _cpu_times() -> dict[int, tuple[int, int]]:
    """(idle + iowait, total) jiffies per CPU."""
    return {cpu: (f[3] + f[4], sum(f)) for cpu, f in _cpu_fields().items()}


def host_steal_s() -> float:
    """CPU seconds, summed over this machine's CPUs, that the hypervisor gave to others while this
    guest wanted to run (``steal`` in ``/proc/stat``; 0 on bare metal). Benchmarks report its rate."""
    return sum(f[7] for f in _cpu_fields().values()) / os.sysconf("SC_CLK_TCK")


def idle_busy_pair(
    sample_s: float = IDLE_SAMPLE_S, max_busy: float = IDLE_MAX_BUSY
) -> tuple[int, int] | None:
    """The busy-poll pair (:func:`busy_pair_cpus`) if both CPUs stay idle over ``sample_s``, else None.

    Busy polling only pays when the two CPUs are free: with another busy process on one of them the
    pair falls to a third of the one-CPU speed (see the module docstring).
    """
    pair = busy_pair_cpus()
    if pair is None:
        return None
    before = _cpu_times()
    time.sleep(sample_s)
    after = _cpu_times()
    for cpu in pair:
        if cpu not in before or cpu not in after:
            return None
        idle = after[cpu][0] - before[cpu][0]
        total = after[cpu][1] - before[cpu][1]
        if total <= 0 or 1.0 - idle / total > max_busy:
            return None
    return pair


def pair_cpu(choice: str, *, lockstep: bool) -> int | None:
    """The CPU for a plant + autopilot pair from a ``--cpu`` choice.

    Args:
        choice: ``"auto"`` (one shared CPU in lockstep, none in real time), ``"none"``, or a CPU number.
        lockstep: whether the pair runs in lockstep (plant speed factor 0).

    Raises:
        ValueError: not ``auto``/``none``/an allowed CPU number.
    """
    if choice == "auto":
        return lockstep_cpu() if lockstep else None
    if choice == "none":
        return None
    try:
        cpu = int(choice)
    except ValueError:
        raise ValueError(f"expected auto, none or a CPU number, got {choice!r}") from None
    if cpu not in allowed_cpus():
        raise ValueError(f"CPU {cpu} is not available (allowed: {', '.join(map(str, allowed_cpus()))})")
    return cpu


@dataclass(frozen=True, slots=True)
class PairPlacement:
    """Where a plant + autopilot pair runs.

    Attributes:
        cpu: the one CPU both processes share (None: not pinned together).
        busy: (plant CPU, autopilot CPU) when each has its own CPU and both busy-poll, else None.
    """

    cpu: int | None
    busy: tuple[int, int] | None

    def describe(self, *, lockstep: bool) -> str | None:
        """One line for the user about a lockstep placement (None when there is nothing to say)."""
        if self.busy is not None:
            return (
                f"lockstep: plant on CPU {self.busy[0]}, autopilot on CPU {self.busy[1]}, both busy-polling"
            )
        if lockstep and self.cpu is not None:
            return f"lockstep: plant and autopilot share CPU {self.cpu}"
        return None


def place_pair(
    choice: str, *, lockstep: bool, busy_poll: bool = False, auto_busy: bool = True
) -> PairPlacement:
    """The placement of a pair from the ``--cpu`` choice and ``--busy-poll``.

    ``auto`` in lockstep busy-polls on two CPUs when both are idle (:func:`idle_busy_pair`) and
    ``auto_busy`` allows it (``sitl demo`` leaves the second CPU to MAVSDK), else shares one CPU;
    ``busy_poll`` forces the busy pair.

    Raises:
        ValueError: a bad ``--cpu`` choice, or ``busy_poll`` in real time or on one CPU (the message
            names the option).
    """
    try:
        cpu = pair_cpu(choice, lockstep=lockstep)
    except ValueError as exc:
        raise ValueError(f"--cpu: {exc}") from None
    if busy_poll:
        if not lockstep:
            raise ValueError("--busy-poll is for lockstep (speed factor 0)")
        busy = busy_pair_cpus()
        if busy is None:
            raise ValueError("--busy-poll needs two CPUs")
        return PairPlacement(None, busy)
    if choice == "auto" and lockstep and auto_busy:
        busy = idle_busy_pair()
        if busy is not None:
            return PairPlacement(None, busy)
    return PairPlacement(cpu, None)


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
    ap.add_argument("--cpu", type=int, help="pin the process to this CPU (see autopilot.runtime)")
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
