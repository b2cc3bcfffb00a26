"""The runs of ``tools/bench_sitl.py``: its setups and cases, one plant + autopilot pair, the timer floor.

See ``bench_sitl.py`` for what is measured and how; this module starts the programs of one
:class:`benchlib.Tree` (through ``sitl.supervisor``) and returns the figures of one run.
"""

from __future__ import annotations

import gc
import os
import re
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from benchlib import BenchError, Tree, last_truth_alt, proc_cpu_s, read_json

from autopilot import runtime
from sitl import placement
from sitl.supervisor import Child, ChildError, Mark, children, python_command

SCRIPT = "0:0,0,10"
START_MARK = "simulator link"  # autopilot stderr, just before its tasks start
END_MARK = "exit ("  # autopilot stderr: the run ended, before it writes its logs
STARTUP_TIMEOUT_S = 60.0  # interpreter start + imports of one process
STOP_TIMEOUT_S = 10.0  # SIGTERM → exit (the autopilot writes flight.csv on the way out)
LINE_TIMEOUT_S = 5.0  # an exited child's last lines still in the pipe
PLANT_MARGIN_S = 2.0  # the plant's --duration beyond the autopilot's


@dataclass(frozen=True, slots=True)
class RunResult:
    """One plant + autopilot run, measured over the autopilot's start→exit window."""

    mode: str
    rate_hz: int
    duration_s: float
    sim_s: float
    wall_s: float
    cpu_plant: float
    cpu_plant_whole_life: bool
    cpu_autopilot: float
    cpu_autopilot_whole_life: bool
    final_alt_m: float
    loop_health: dict[str, Any]
    plant: dict[str, Any]
    autopilot_exit_reason: str
    spin_margin_us: int | None = None
    steal_cores: float = 0.0  # hypervisor steal over the run, in cores (placement.host_steal_s)

    @property
    def speed_x(self) -> float:
        """Simulated seconds per wall second of this run alone."""
        return self.sim_s / self.wall_s if self.wall_s > 0 else float("nan")

    def as_json(self) -> dict[str, Any]:
        """The fields and the speed."""
        return asdict(self) | {"speed_x": self.speed_x}


@dataclass(frozen=True, slots=True)
class Marginal:
    """The short and the long lockstep run of one setup: their marginal speed."""

    short: RunResult
    long: RunResult

    @property
    def d_sim_s(self) -> float:
        """Simulated seconds the long run has beyond the short one."""
        return self.long.sim_s - self.short.sim_s

    @property
    def d_wall_s(self) -> float:
        """Wall seconds the long run has beyond the short one."""
        return self.long.wall_s - self.short.wall_s

    @property
    def speed_x(self) -> float:
        """Δsim / Δwall."""
        return self.d_sim_s / self.d_wall_s if self.d_wall_s > 0 else float("nan")

    @property
    def step_us(self) -> float:
        """Marginal wall µs per 4 ms step."""
        return self.d_wall_s / self.d_sim_s * 4000.0 if self.d_sim_s > 0 else float("nan")


@dataclass(frozen=True, slots=True)
class Setup:
    """How a pair is run: CPUs, event loop, busy polling (see ``sitl.placement``), parameters."""

    label: str
    plant_cpu: int | None
    autopilot_cpu: int | None
    event_loop: str
    busy_poll_us: int = 0
    params_toml: str = ""  # parameter values given to the autopilot (``--params``)

    def args(self, who: str) -> list[str]:
        """Command-line options of ``who`` ("plant" or "autopilot") for this setup."""
        cpu = self.plant_cpu if who == "plant" else self.autopilot_cpu
        out = ["--event-loop", self.event_loop, "--busy-poll-us", str(self.busy_poll_us)]
        return out + (["--cpu", str(cpu)] if cpu is not None else [])


def lockstep_setups() -> dict[str, Setup]:
    """The lockstep setups the benchmark knows, in ``sitl run``'s order of preference: on two idle CPUs
    it busy-polls (``two-cpu-busy``), otherwise both share one CPU (``one-cpu``)."""
    one = placement.lockstep_cpu()
    busy = placement.busy_pair_cpus()
    setups: dict[str, Setup] = {}
    if busy is not None:
        setups["two-cpu-busy"] = Setup(
            f"CPUs {busy[0]}/{busy[1]}, busy-poll [sitl run, 2 idle CPUs]",
            busy[0],
            busy[1],
            "uvloop",
            placement.BUSY_POLL_US,
        )
    setups["one-cpu"] = Setup(f"one CPU ({one}) [sitl run, CPUs not idle]", one, one, "uvloop")
    setups["one-cpu-asyncio"] = Setup(f"one CPU ({one}), asyncio loop", one, one, "asyncio")
    setups["unpinned"] = Setup("unpinned, uvloop", None, None, "uvloop")
    return setups


def realtime_setups() -> list[tuple[int, Setup]]:
    """The real-time rows (rate, setup): default clock at 250 and 500 Hz, and 250 Hz with a margin of a
    whole period (never sleeps); unpinned, on the default event loop."""
    loop = runtime.DEFAULT_EVENT_LOOP
    return [
        (250, Setup("250 Hz, default (adaptive spin)", None, None, loop)),
        (500, Setup("500 Hz, default (adaptive spin)", None, None, loop)),
        (250, Setup("250 Hz, LOOP_SPIN_US=4000 (no sleep)", None, None, loop, 0, "LOOP_SPIN_US = 4000\n")),
    ]


def plant_command(
    frame: str, duration_s: float, *, realtime: bool, rate_hz: int, summary_json: Path, setup: Setup
) -> list[str]:
    """``python -m sitl.cli plant …`` of one run (lockstep steps are 4 ms; real time one period)."""
    step_us = round(1e6 / rate_hz) if realtime else 4000
    return python_command(
        "sitl.cli", "plant", "--frame", frame, "--port", "0", "--speed-factor", "1" if realtime else "0",
        "--step-us", str(step_us), "--duration", f"{duration_s + PLANT_MARGIN_S:g}",
        "--summary-json", str(summary_json), *setup.args("plant"),
    )  # fmt: skip


def autopilot_command(
    frame: str, endpoint: str, duration_s: float, *, realtime: bool, rate_hz: int, log_dir: Path, setup: Setup
) -> list[str]:
    """``python -m autopilot.cli …`` of one run (``--params`` when the setup has parameter values)."""
    params = ["--params", str(log_dir / "params.toml")] if setup.params_toml else []
    return python_command(
        "autopilot.cli", "--frame", frame, "--sim", endpoint, "--script", SCRIPT,
        "--clock", "wall" if realtime else "lockstep", "--rate", str(rate_hz),
        "--duration", f"{duration_s:g}", "--log-dir", str(log_dir), *setup.args("autopilot"), *params,
    )  # fmt: skip


def run_pair(
    tree: Tree,
    frame: str,
    duration_s: float,
    *,
    realtime: bool,
    rate_hz: int,
    workdir: Path,
    setup: Setup,
) -> RunResult:
    """Start the plant, then the autopilot, of ``tree``; wait for the autopilot's exit; return the
    measured figures."""
    tag = f"{tree.label}-{'rt' if realtime else 'ls'}-{rate_hz}-{duration_s:g}-{os.urandom(3).hex()}"
    log_dir = workdir / tag
    log_dir.mkdir(parents=True, exist_ok=True)
    plant_json = log_dir / "plant.json"
    if setup.params_toml:
        (log_dir / "params.toml").write_text(setup.params_toml, encoding="utf-8")
    plant_cmd = plant_command(
        frame, duration_s, realtime=realtime, rate_hz=rate_hz, summary_json=plant_json, setup=setup
    )
    flight_timeout_s = 30.0 + (1.5 * duration_s if realtime else 3.0 * duration_s)
    steal0, t0 = placement.host_steal_s(), time.monotonic()
    with children() as kids:
        plant = Child("plant", plant_cmd, cwd=tree.path, env=tree.env())
        kids.append(plant)
        try:  # a pattern matching anything: the first line on stdout
            _, first = plant.wait_line("", STARTUP_TIMEOUT_S, stream="out")
        except ChildError:
            raise BenchError(
                f"plant: no 'listening' line within {STARTUP_TIMEOUT_S:g} s\n{plant.tail()}"
            ) from None
        if not first.startswith("plant listening on "):
            plant.wait(STOP_TIMEOUT_S)
            raise BenchError(f"plant: unexpected first line {first!r}\n{plant.tail()}")
        endpoint = first.removeprefix("plant listening on ").strip()
        if not endpoint.startswith("127.0.0.1:"):
            raise BenchError(f"plant bound {endpoint}, not 127.0.0.1")
        ap_cmd = autopilot_command(
            frame, endpoint, duration_s, realtime=realtime, rate_hz=rate_hz, log_dir=log_dir, setup=setup
        )
        pids: dict[str, int] = {"plant": plant.pid}

        def probe() -> dict[str, float | None]:  # in the reader thread, as the line arrives
            return {name: proc_cpu_s(pid) for name, pid in pids.items()}

        start, end = Mark(re.escape(START_MARK), sample=probe), Mark(re.escape(END_MARK), sample=probe)
        autopilot = Child("autopilot", ap_cmd, cwd=tree.path, env=tree.env(), marks=(start, end))
        pids["autopilot"] = autopilot.pid
        kids.append(autopilot)
        if not autopilot.wait(STARTUP_TIMEOUT_S + flight_timeout_s):
            raise BenchError(
                f"autopilot still running after {STARTUP_TIMEOUT_S + flight_timeout_s:g} s\n"
                f"{autopilot.tail()}\n{plant.tail()}"
            )
        with_marks = True
        try:  # the lines may still be in the pipe
            autopilot.wait_mark(start, LINE_TIMEOUT_S)
            autopilot.wait_mark(end, LINE_TIMEOUT_S)
        except ChildError:
            with_marks = False
        if autopilot.returncode != 0 or not with_marks:
            raise BenchError(
                f"autopilot exited with status {autopilot.returncode} "
                f"(start line seen: {start.seen.is_set()}, exit line seen: {end.seen.is_set()})\n"
                f"{autopilot.tail()}\n{plant.tail()}"
            )
        summary = read_json(log_dir / "summary.json", autopilot)
        plant.terminate()
        if not plant.wait(STOP_TIMEOUT_S):
            raise BenchError(f"plant ignored SIGTERM for {STOP_TIMEOUT_S:g} s\n{plant.tail()}")
        plant_summary = read_json(plant_json, plant)
    steal_cores = (placement.host_steal_s() - steal0) / max(1e-9, time.monotonic() - t0)
    wall_s = end.t_s - start.t_s

    def cpu(kid: Child) -> tuple[float, bool]:
        c0, c1 = start.sampled.get(kid.name), end.sampled.get(kid.name)
        if c0 is not None and c1 is not None:
            return (c1 - c0) / wall_s, False
        life = (kid.t_exit_s or 0.0) - kid.t_spawn_s
        return (kid.rusage_cpu_s or 0.0) / life if life > 0 else float("nan"), True

    cpu_plant, plant_whole_life = cpu(plant)
    cpu_ap, ap_whole_life = cpu(autopilot)
    exit_reason = str(summary.get("exit_reason", "?"))
    if exit_reason != "duration reached":
        raise BenchError(f"autopilot exit reason {exit_reason!r}\n{autopilot.tail()}")
    return RunResult(
        mode="realtime" if realtime else "lockstep",
        rate_hz=rate_hz,
        duration_s=duration_s,
        sim_s=float(summary["sim_time_s"]),
        wall_s=wall_s,
        cpu_plant=cpu_plant,
        cpu_plant_whole_life=plant_whole_life,
        cpu_autopilot=cpu_ap,
        cpu_autopilot_whole_life=ap_whole_life,
        final_alt_m=last_truth_alt(log_dir / "flight.csv"),
        loop_health=dict(summary["loop_health"]),
        plant=plant_summary,
        autopilot_exit_reason=exit_reason,
        spin_margin_us=summary.get("spin_margin_us"),
        steal_cores=steal_cores,
    )


def timer_floor(rate_hz: int, seconds: float) -> tuple[dict[str, Any], float, int]:
    """The same WallClock with the default spin settings, in this process, with no work per tick.

    Shows what this machine's timers allow before any flight code runs: (loop health, CPU, final margin).
    """
    from autopilot.app import loop_wall_clock  # noqa: PLC0415 - only for this measurement
    from autopilot.health import LoopHealth  # noqa: PLC0415
    from autopilot.params import ParamStore  # noqa: PLC0415

    period_us = round(1e6 / rate_hz)

    async def loop() -> tuple[dict[str, Any], float, int]:
        clock = loop_wall_clock(ParamStore(), period_us)
        health = LoopHealth(period_us)
        try:
            cpu0, t0 = time.process_time(), time.monotonic()
            next_us = clock.now_us() + period_us
            for _ in range(round(seconds * rate_hz)):
                await clock.sleep_until(next_us)
                health.record(next_us, clock.now_us())
                next_us += period_us
            cpu = (time.process_time() - cpu0) / (time.monotonic() - t0)
            return asdict(health.report()), cpu, clock.spin.margin_us
        finally:
            clock.close()

    # this process holds the objects of every earlier run: no cyclic collection during the measurement
    # (the autopilot freezes its start-up objects for the same reason, runtime.tune_gc)
    gc.collect()
    gc.disable()
    try:
        return runtime.run(loop())
    finally:
        gc.enable()
