"""Benchmark of the two-process SITL: lockstep closed-loop speed and real-time loop health.

Run: ``python tools/bench_sitl.py [--lockstep-seconds S] [--realtime-seconds D] [--frame x|+]
[--setups two-cpu-busy,one-cpu,one-cpu-asyncio,unpinned] [--json FILE]``

Both figures come from real runs of the two console programs, ``python -m sitl.cli plant`` and
``python -m autopilot.cli``, talking UDP on 127.0.0.1, printed side by side with their targets.

**Lockstep speed** (plant ``--speed-factor 0`` with default sensor noise; autopilot ``--clock lockstep``
at 250 Hz on its estimator, script ``0:0,0,10``). Interpreter start-up and imports take seconds and must
not count, so the wall time of a run is taken *inside* the autopilot's life: from the moment its stderr
says ``simulator link …`` (logged just before its tasks start; the plant starts stepping on the first
HEARTBEAT that follows) to the moment it says ``exit (…)`` (logged when the run ends, before it writes
its logs). A reader thread stamps each line with ``time.monotonic()`` when it arrives through the pipe
(the programs' logging flushes every line). Simulated time over the same span is ``sim_time_s`` of the
autopilot's summary.json (first to last HIL_SENSOR). Two runs are made, a short one (10 s, or S/3 if
S < 30) and a long one (S s); the reported speed is the *marginal* one,
``(sim_long − sim_short) / (wall_long − wall_short)``, which also cancels whatever constant remains in
the window (UDP handshake, estimator start, first-call warm-up). Each single run's own ratio is shown too.

**Setups.** The lockstep figure is measured for several ways of running the same pair, side by side
(``--setups``; the first is the one held to the target): ``two-cpu-busy`` one CPU each with
``--busy-poll-us 2000`` (each process polls its socket instead of sleeping, so no wake-up latency, at
the price of two busy cores), what ``sitl run`` does in lockstep when two CPUs are idle, as on this
benchmark's otherwise idle machine; ``one-cpu`` both processes pinned to one CPU with the uvloop event
loop, what it does otherwise; ``one-cpu-asyncio`` the same on plain asyncio's loop; ``unpinned`` left
to the scheduler (cross-core wake-ups). ``autopilot.runtime`` explains the choice.

**Real time** (plant ``--speed-factor 1`` with ``--step-us`` = one control period; autopilot
``--clock wall --rate R`` for D simulated ≈ wall seconds, hovering at 10 m): tick lateness p50/p99/max and
overruns/stalls come from the autopilot's summary.json (``loop_health``), with the clock's final early
wake-up margin (``autopilot.clock.SpinMargin``). Rows: 250 and 500 Hz with the default parameters, and
250 Hz with ``LOOP_SPIN_US = 4000`` (a whole period: the loop never sleeps). The last row, the *timer
floor*, runs the same clock with the default settings in the benchmark's own process with no work at all,
to show what the machine's timers allow.

**CPU use** of each process is (user + system CPU seconds) / wall seconds over the same window as above,
read from ``/proc/<pid>/stat`` at the two marker lines (so start-up and log writing are excluded). Should
a process already be gone at the exit line, its whole-life ``os.wait4`` rusage is used instead and the
figure is flagged with ``*``. 1.00 = one core fully busy.

Children are run by ``sitl.supervisor``. Every child is started with ``sys.executable`` from the
repository root, bound to 127.0.0.1 (the plant with ``--port 0``; its ``plant listening on HOST:PORT``
line is awaited, no fixed sleeps), every wait has a timeout, and every child is terminated (SIGTERM,
then SIGKILL) in ``finally``. The plant gets a ``--duration`` 2 s beyond the autopilot's as a backstop
and is stopped with SIGTERM once the autopilot has exited. The final true altitude (``truth_z_enu_m``
of the last flight.csv row) is shown as a sanity check that the vehicle was hovering.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import re
import signal
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from types import FrameType
from typing import Any

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from autopilot import runtime  # noqa: E402 - after the path set-up
from sitl.supervisor import Child, ChildError, Mark, children, python_command  # noqa: E402

TARGET_LOCKSTEP_X = 25.0  # simulated seconds per wall second
TARGET_P99_US_250 = 300.0  # tick lateness p99 at 250 Hz in real time
SCRIPT = "0:0,0,10"
START_MARK = "simulator link"
END_MARK = "exit ("
STARTUP_TIMEOUT_S = 60.0  # interpreter start + imports of one process
STOP_TIMEOUT_S = 10.0  # SIGTERM → exit (the autopilot writes flight.csv on the way out)
LINE_TIMEOUT_S = 5.0  # an exited child's last lines still in the pipe
PLANT_MARGIN_S = 2.0  # the plant's --duration beyond the autopilot's
_CLK_TCK = os.sysconf("SC_CLK_TCK")


class BenchError(RuntimeError):
    """A run failed (timeout, early exit, missing output); the message says which and shows stderr."""


def proc_cpu_s(pid: int) -> float | None:
    """User + system CPU seconds of ``pid`` from ``/proc/<pid>/stat`` (None once it is gone)."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text(encoding="ascii", errors="replace")
    except OSError:
        return None
    fields = text.rpartition(")")[2].split()  # fields[0] is field 3 (state); utime/stime are 14/15
    return (int(fields[11]) + int(fields[12])) / _CLK_TCK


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
    steal_cores: float = 0.0  # hypervisor steal over the run, in cores (runtime.host_steal_s)

    @property
    def speed_x(self) -> float:
        """Simulated seconds per wall second of this run alone."""
        return self.sim_s / self.wall_s if self.wall_s > 0 else float("nan")


def _last_truth_alt(flight_csv: Path) -> float:
    try:
        lines = flight_csv.read_text(encoding="utf-8").splitlines()
        header = lines[0].split(",")
        return float(lines[-1].split(",")[header.index("truth_z_enu_m")])
    except (OSError, IndexError, ValueError):
        return float("nan")


def _read_json(path: Path, who: Child) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise BenchError(f"{who.name}: no readable {path.name} ({exc})\n{who.tail()}") from exc
    if not isinstance(data, dict):
        raise BenchError(f"{who.name}: {path.name} is not a JSON object")
    return data


@dataclass(frozen=True, slots=True)
class Setup:
    """How a lockstep pair is run: CPUs, event loop, busy polling (see ``autopilot.runtime``)."""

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
    one = runtime.lockstep_cpu()
    busy = runtime.busy_pair_cpus()
    setups: dict[str, Setup] = {}
    if busy is not None:
        setups["two-cpu-busy"] = Setup(
            f"CPUs {busy[0]}/{busy[1]}, busy-poll [sitl run, 2 idle CPUs]",
            busy[0],
            busy[1],
            "uvloop",
            runtime.BUSY_POLL_US,
        )
    setups["one-cpu"] = Setup(f"one CPU ({one}) [sitl run, CPUs not idle]", one, one, "uvloop")
    setups["one-cpu-asyncio"] = Setup(f"one CPU ({one}), asyncio loop", one, one, "asyncio")
    setups["unpinned"] = Setup("unpinned, uvloop", None, None, "uvloop")
    return setups


def run_pair(
    frame: str,
    duration_s: float,
    *,
    realtime: bool,
    rate_hz: int,
    workdir: Path,
    setup: Setup | None = None,
) -> RunResult:
    """Start the plant, then the autopilot; wait for the autopilot's exit; return the measured figures."""
    tag = f"{'rt' if realtime else 'ls'}-{rate_hz}-{duration_s:g}-{os.urandom(3).hex()}"
    log_dir = workdir / tag
    log_dir.mkdir(parents=True, exist_ok=True)
    plant_json = log_dir / "plant.json"
    step_us = round(1e6 / rate_hz) if realtime else 4000
    plant_cmd = python_command(
        "sitl.cli", "plant", "--frame", frame, "--port", "0", "--speed-factor", "1" if realtime else "0",
        "--step-us", str(step_us), "--duration", f"{duration_s + PLANT_MARGIN_S:g}",
        "--summary-json", str(plant_json), *(setup.args("plant") if setup is not None else []),
    )  # fmt: skip
    ap_params: list[str] = []
    if setup is not None and setup.params_toml:
        (log_dir / "params.toml").write_text(setup.params_toml, encoding="utf-8")
        ap_params = ["--params", str(log_dir / "params.toml")]
    flight_timeout_s = 30.0 + (1.5 * duration_s if realtime else 3.0 * duration_s)
    steal0, t0 = runtime.host_steal_s(), time.monotonic()
    with children() as kids:
        plant = Child("plant", plant_cmd, cwd=REPO)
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
        ap_cmd = python_command(
            "autopilot.cli", "--frame", frame, "--sim", endpoint, "--script", SCRIPT,
            "--clock", "wall" if realtime else "lockstep", "--rate", str(rate_hz),
            "--duration", f"{duration_s:g}", "--log-dir", str(log_dir),
            *(setup.args("autopilot") if setup is not None else []), *ap_params,
        )  # fmt: skip
        pids: dict[str, int] = {"plant": plant.pid}

        def probe() -> dict[str, float | None]:  # in the reader thread, as the line arrives
            return {name: proc_cpu_s(pid) for name, pid in pids.items()}

        start, end = Mark(re.escape(START_MARK), sample=probe), Mark(re.escape(END_MARK), sample=probe)
        autopilot = Child("autopilot", ap_cmd, cwd=REPO, marks=(start, end))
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
        summary = _read_json(log_dir / "summary.json", autopilot)
        plant.terminate()
        if not plant.wait(STOP_TIMEOUT_S):
            raise BenchError(f"plant ignored SIGTERM for {STOP_TIMEOUT_S:g} s\n{plant.tail()}")
        plant_summary = _read_json(plant_json, plant)
    steal_cores = (runtime.host_steal_s() - steal0) / max(1e-9, time.monotonic() - t0)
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
        final_alt_m=_last_truth_alt(log_dir / "flight.csv"),
        loop_health=dict(summary["loop_health"]),
        plant=plant_summary,
        autopilot_exit_reason=exit_reason,
        spin_margin_us=summary.get("spin_margin_us"),
        steal_cores=steal_cores,
    )


def _cpus(r: RunResult) -> str:
    """The two CPU columns (plant, autopilot); ``*`` marks a whole-life figure."""
    plant = f"{r.cpu_plant:.2f}{'*' if r.cpu_plant_whole_life else ' '}"
    ap = f"{r.cpu_autopilot:.2f}{'*' if r.cpu_autopilot_whole_life else ' '}"
    return f"{plant:>10s} {ap:>8s}"


def _per_step_us(r: RunResult) -> dict[str, float]:
    """Wall and CPU µs per control tick of a lockstep run (one tick = one plant step)."""
    ticks = max(1, int(r.loop_health["ticks"]))
    wall = r.wall_s / ticks * 1e6
    plant, ap = r.cpu_plant * wall, r.cpu_autopilot * wall
    return {"wall": wall, "plant_cpu": plant, "autopilot_cpu": ap}


@dataclass(frozen=True, slots=True)
class RealtimeCase:
    """One real-time row: a loop rate and the autopilot's parameter values."""

    label: str
    rate_hz: int
    params_toml: str = ""


def realtime_cases() -> list[RealtimeCase]:
    """Default clock at 250 and 500 Hz, and 250 Hz with a margin of a whole period (never sleeps)."""
    return [
        RealtimeCase("250 Hz, default (adaptive spin)", 250),
        RealtimeCase("500 Hz, default (adaptive spin)", 500),
        RealtimeCase("250 Hz, LOOP_SPIN_US=4000 (no sleep)", 250, "LOOP_SPIN_US = 4000\n"),
    ]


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


def _on_sigterm(signum: int, frame: FrameType | None) -> None:  # noqa: ARG001 - signal handler signature
    raise SystemExit(128 + signum)  # unwinds through every finally: the children are stopped


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print the table, optionally write JSON."""
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument(
        "--lockstep-seconds", type=float, default=60.0, help="simulated s of the long lockstep run (60)"
    )
    ap.add_argument(
        "--realtime-seconds", type=float, default=20.0, help="wall s of each real-time run (default 20)"
    )
    ap.add_argument("--frame", choices=["x", "+"], default="x")
    ap.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    known = lockstep_setups()
    ap.add_argument(
        "--setups",
        default=",".join(known),
        help=f"comma-separated lockstep setups; the first is held to the target (default {','.join(known)})",
    )
    args = ap.parse_args(argv)
    chosen = [name.strip() for name in args.setups.split(",") if name.strip()]
    unknown = [name for name in chosen if name not in known]
    if unknown or not chosen:
        ap.error(f"unknown setup(s) {', '.join(unknown) or '(none)'}; known: {', '.join(known)}")
    if not args.lockstep_seconds > 0 or not args.realtime_seconds > 0:
        ap.error("durations must be > 0")
    signal.signal(signal.SIGTERM, _on_sigterm)
    long_s = float(args.lockstep_seconds)
    short_s = min(10.0, long_s / 3.0)
    rt_s = float(args.realtime_seconds)
    version = sys.version.split()[0]
    print(
        f"SITL benchmark, frame {args.frame}, python {version}, {os.cpu_count()} CPUs, "
        f"load {os.getloadavg()[0]:.2f}",
        flush=True,
    )
    try:
        with tempfile.TemporaryDirectory(prefix="bench_sitl-") as tmp:
            work = Path(tmp)
            by_setup = {
                name: [
                    run_pair(args.frame, d, realtime=False, rate_hz=250, workdir=work, setup=known[name])
                    for d in (short_s, long_s)
                ]
                for name in chosen
            }
            cases = realtime_cases()
            rt = [
                run_pair(
                    args.frame,
                    rt_s,
                    realtime=True,
                    rate_hz=case.rate_hz,
                    workdir=work,
                    setup=Setup(case.label, None, None, runtime.DEFAULT_EVENT_LOOP, 0, case.params_toml),
                )
                for case in cases
            ]
            floor_health, floor_cpu, floor_margin = timer_floor(250, rt_s)
    except (BenchError, ChildError) as exc:
        print(f"bench_sitl: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("bench_sitl: interrupted (children stopped)", file=sys.stderr)
        return 130
    marginal: dict[str, tuple[float, float, float]] = {}
    for name, (short, long) in by_setup.items():
        d_sim, d_wall = long.sim_s - short.sim_s, long.wall_s - short.wall_s
        marginal[name] = (d_sim, d_wall, d_sim / d_wall if d_wall > 0 else float("nan"))
    head_name = chosen[0]
    ls = by_setup[head_name]
    d_sim, d_wall, speed = marginal[head_name]
    speed_ratio = speed / TARGET_LOCKSTEP_X

    print()
    print(
        "lockstep closed loop: plant speed factor 0, autopilot lockstep 250 Hz, estimator, noise, flight log"
    )
    print(f"(marginal speed = Δsim / Δwall between the {short_s:g} s and {long_s:g} s runs of each setup)")
    print(
        f"{'setup':52s} {'sim/wall':>9s} {'wall µs/step':>13s} "
        f"{'CPU plant':>10s} {'CPU ap':>8s} {'steal':>6s} {'alt m':>6s}"
    )
    for name in chosen:
        long = by_setup[name][1]
        m_sim, m_wall, m_speed = marginal[name]
        step_us = m_wall / m_sim * 4000.0 if m_sim > 0 else float("nan")
        mark = "  ← held to the target" if name == head_name else ""
        label = known[name].label
        print(
            f"{label:52s} {m_speed:8.2f}× {step_us:13.0f} {_cpus(long)} {long.steal_cores:6.2f} "
            f"{long.final_alt_m:6.2f}{mark}"
        )
    verdict = "meets" if speed >= TARGET_LOCKSTEP_X else "MISSES"
    print(
        f"target ≥ {TARGET_LOCKSTEP_X:g}× ({4000 / TARGET_LOCKSTEP_X:.0f} µs per 4 ms step), "
        f"{known[head_name].label}: {speed:.2f}×, ratio {speed_ratio:.2f}  {verdict}"
    )
    best = max(chosen, key=lambda name: marginal[name][2])
    if best != head_name:
        b_speed = marginal[best][2]
        b_verdict = "meets" if b_speed >= TARGET_LOCKSTEP_X else "MISSES"
        print(
            f"fastest setup, {known[best].label}: {b_speed:.2f}×, "
            f"ratio {b_speed / TARGET_LOCKSTEP_X:.2f}  {b_verdict}"
        )
    per_step = _per_step_us(ls[1])
    print(
        f"per 4 ms step ({known[head_name].label}, {ls[1].duration_s:g} s run): "
        f"wall {per_step['wall']:.0f} µs, CPU plant {per_step['plant_cpu']:.0f} "
        f"+ autopilot {per_step['autopilot_cpu']:.0f} µs"
    )
    print()
    print(f"real time: plant speed factor 1, autopilot wall clock (timerfd), hover {rt_s:g} s")
    print(
        f"{'case':38s} {'ticks':>6s} {'p50 µs':>7s} {'p99 µs':>7s} {'max µs':>8s} {'overruns':>8s} "
        f"{'stalls':>6s} {'CPU plant':>10s} {'CPU ap':>8s} {'margin':>7s} {'steal':>6s} {'alt m':>6s}  target"
    )
    for case, r in zip(cases, rt, strict=True):
        h = r.loop_health
        margin = "?" if r.spin_margin_us is None else f"{r.spin_margin_us}"
        line = (
            f"{case.label:38s} {h['ticks']:6d} {h['late_p50_us']:7.0f} {h['late_p99_us']:7.0f} "
            f"{h['late_max_us']:8.0f} {h['overruns']:8d} {h['stalls']:6d} "
            f"{_cpus(r)} {margin:>7s} {r.steal_cores:6.2f} "
            f"{r.final_alt_m:6.2f}"
        )
        if r.rate_hz == 250:
            ok = "meets" if h["late_p99_us"] <= TARGET_P99_US_250 else "MISSES"
            line += (
                f"  p99 ≤ {TARGET_P99_US_250:g} µs, ratio {h['late_p99_us'] / TARGET_P99_US_250:.2f}  {ok}"
            )
        print(line)
    fh = floor_health
    print(
        f"{'timer floor: clock only, no work, 250 Hz':38s} {fh['ticks']:6d} {fh['late_p50_us']:7.0f} "
        f"{fh['late_p99_us']:7.0f} {fh['late_max_us']:8.0f} {fh['overruns']:8d} {fh['stalls']:6d} "
        f"{'':>10s} {floor_cpu:8.2f} {floor_margin:7d}"
    )
    print("margin = how early the loop woke before a tick at the end of the run [µs] (autopilot.clock)")
    if any(r.cpu_autopilot_whole_life or r.cpu_plant_whole_life for r in (*ls, *rt)):
        print("* process gone before its exit line was read: whole-life CPU (incl. start-up) shown")
    print("CPU = (user + sys CPU s) / wall s over the autopilot's start→exit window; 1.00 = one core")
    print(
        "steal = CPU the hypervisor gave to other guests while this one wanted to run, in cores "
        "(/proc/stat, over the whole run); above 0.05 the figures measure the host as much as this code"
    )
    print(f"load average at the end: {os.getloadavg()[0]:.2f}")

    if args.json is not None:
        report = {
            "python": version,
            "cpus": os.cpu_count(),
            "frame": args.frame,
            "lockstep": {
                "setup": head_name,
                "setups": {
                    name: {
                        "label": known[name].label,
                        "runs": [asdict(r) | {"speed_x": r.speed_x} for r in by_setup[name]],
                        "marginal_speed_x": marginal[name][2],
                    }
                    for name in chosen
                },
                "runs": [asdict(r) | {"speed_x": r.speed_x} for r in ls],
                "marginal_sim_s": d_sim,
                "marginal_wall_s": d_wall,
                "speed_x": speed,
                "target_x": TARGET_LOCKSTEP_X,
                "ratio": speed_ratio,
                "meets_target": speed >= TARGET_LOCKSTEP_X,
                "per_step_us_long_run": per_step,
            },
            "timer_floor_250hz": {"loop_health": floor_health, "cpu": floor_cpu, "margin_us": floor_margin},
            "realtime": {
                case.label: asdict(r)
                | (
                    {
                        "target_p99_us": TARGET_P99_US_250,
                        "ratio": r.loop_health["late_p99_us"] / TARGET_P99_US_250,
                        "meets_target": r.loop_health["late_p99_us"] <= TARGET_P99_US_250,
                    }
                    if r.rate_hz == 250
                    else {}
                )
                for case, r in zip(cases, rt, strict=True)
            },
        }
        args.json.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
