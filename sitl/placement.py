"""Where a plant + autopilot pair runs: one shared CPU, or one CPU each with both busy-polling.

A lockstep exchange is strictly sequential (the plant waits for the controller and vice versa), so
nothing runs in parallel, and on a virtual machine each cross-core wake-up costs tens of µs: on the
project's 2-vCPU test VM a UDP round trip across the two CPUs takes several times as long as on one,
unless the receiver busy-polls. On one CPU the two Python processes evict each other's caches at
every switch; across CPUs each sleeping process pays the wake-up. Measured with ``tools/bench_sitl.py``
on a quiet machine, one CPU beats leaving the placement to the scheduler, and one CPU each with busy
polling beats both (the host's load moves every figure from one hour to the next). Busy polling keeps
both CPUs 100 % busy and slows everything else on the machine (a third busy process took it below the
unpinned case), so ``sitl run`` busy-polls on two CPUs only when both were idle over a short sample at
start (:func:`idle_busy_pair`), and otherwise pins both processes to one CPU; ``--busy-poll`` forces
the first, ``--cpu N`` the second (:func:`place_pair`). The processes pin themselves
(:func:`autopilot.runtime.pin_to_cpu`).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

from autopilot.runtime import allowed_cpus


def lockstep_cpu() -> int:
    """The CPU a lockstep pair shares: the last allowed one (CPU 0 takes most interrupts)."""
    return allowed_cpus()[-1]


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
