"""Fleet benchmark: how many vehicles this machine flies in real time, and the fleet's lockstep throughput.

Run it under the shared lock (other SITL work on the machine must not overlap it)::

    flock /tmp/fleet.lock python tools/bench_fleet.py [--quick] [--ks 1,2,4] [--seconds S]
        [--lockstep-ks 1,3,10] [--lockstep-seconds S] [--rt-clocks wall,lockstep] [--instance N]

Every figure comes from real runs of ``python -m sitl.cli run --count K`` (K plants + K autopilots,
instances N..N+K-1, default N = 40), each vehicle flying the script ``0:0,0,3`` (take off, hover at 3 m
above its own home): hovering under control is the realistic load. What each process measured is read
from the summaries it writes at exit (``vehicle-i/summary.json`` of the autopilot: ``loop_health``,
``sim_time_s``, ``run_cpu_s``/``run_wall_s`` from its first simulator sample to the end, ``spin_margin_us``;
``vehicle-i/plant.json``: its own ``run_cpu_s``, ``controller_losses``). The ground links' telemetry goes to
a UDP socket of this benchmark that is never read (``--gcs-remote``/``--api-remote``): the autopilots
encode and send it as usual, but it cannot reach another program's ports (by default instance N sends its
API link to 14540+N, which for N >= 40 is instance N-40's own API port).

**Real-time capacity** (``--speed-factor 1``). ``sitl run`` starts its pairs one after the other (each
takes seconds: interpreter, imports, numba's cached kernels), so a fixed ``--duration`` would have the
first vehicles land before the last take off. Instead no duration is given: once every vehicle's
``[N] autopilot:`` line is out, the fleet flies ``--seconds`` more wall seconds all together, then
``sitl run`` gets SIGTERM and stops every pair (the autopilots write their logs). The lateness figures
cover that window only: when the last vehicle is up every autopilot gets SIGUSR1, which starts its
``*_window`` histograms (summary.json), so the start-up of the later pairs (a core each for seconds:
interpreter, imports) does not count against the fleet flying together; ``startup`` says how long that
phase was. The CPU figures cover each process's whole run. On the wall clock
(``--rt-clocks wall``) the autopilots run ``--clock=wall`` at 250 Hz: their tick lateness (p50/p99/max,
overruns) is that of a real flight controller. ``sitl run`` alone leaves the autopilot on its default
lockstep clock even at speed factor 1 (it ticks on each HIL_SENSOR, the plant waits for the answer and
paces itself to the wall clock), the way PX4 runs with Gazebo: on its own clock it is never late, so
``sitl run`` gives it ``--pace-factor 1`` and it reports each tick's start against the real-time
schedule (``pace_health``: against its earliest tick, so plant, delivery and CPU waits all count):
``--rt-clocks lockstep`` measures that configuration with the same budget. Per K: worst and median
p99 across vehicles, worst max lateness, total overruns, how many autopilots ended polling (their spin
margin reached the whole period: ``autopilot.clock.SpinMargin``), the slowest vehicle's sim seconds /
wall seconds, CPU in cores.
K passes when every autopilot's p99 <= 1000 µs, every vehicle kept real time (sim/wall >= 0.99) and no
plant lost its controller; "vehicles at real time" is the largest K that passed with every smaller K
tried. The sweep stops after a K that fails clearly (p99 > 2 ms, sim/wall < 0.95, or a vehicle not up
within 90 s of the previous one: the machine is saturated) or after two failures in a row.

**Lockstep throughput** (``--speed-factor 0``, ``--duration`` S simulated seconds per vehicle): vehicle-
seconds simulated per wall second, K × S / (wall seconds from starting ``sitl run`` until it has exited,
nothing subtracted). Also shown: the start-up time (until the last ``[N] autopilot:`` line), each vehicle's
own speed (sim / its run's wall seconds, median), the mean number of vehicles flying at once, and the CPU
split: CPU seconds of the plants and of the autopilots over their runs, the rest of the whole tree's CPU
(``os.wait4`` of ``sitl run``: start-up, log writing, the supervisor) and the plants' share of the
flight CPU, which bounds what one multi-vehicle plant process could save.

Before anything is measured one short unmeasured flight loads numba's kernel cache (``benchlib.warm_up``).
``sitl run`` is started in a session of its own and its whole process group is stopped on the way out
(``sitl.supervisor``), whatever happens. A full run takes about 11 minutes; ``--quick`` under 2.
"""

from __future__ import annotations

import argparse
import functools
import os
import signal
import socket
import statistics
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

TOOLS = Path(__file__).resolve().parent
REPO = TOOLS.parent
sys.path[:0] = [str(REPO), str(TOOLS)]  # this checkout's packages; benchlib

import benchlib  # noqa: E402 - after the path set-up
from benchlib import BenchError, Tree, last_truth_alt, read_json  # noqa: E402

from sitl.fleet import fleet_dirs  # noqa: E402
from sitl.supervisor import Child, ChildError, children, python_command  # noqa: E402

SCRIPT = "0:0,0,3"  # take off and hover 3 m above the vehicle's home
PERIOD_US = 4000  # 250 Hz
P99_BUDGET_US = 1000.0
CLEAR_FAIL_P99_US = 2000.0
KEEP_UP = 0.99  # sim s / wall s of every vehicle
CLEAR_FAIL_KEEP_UP = 0.95
TARGET_VEHICLES = 10
PAIR_START_TIMEOUT_S = 90.0  # one more pair up (the supervisor starts them one after another)
STOP_TIMEOUT_S = 60.0  # SIGTERM → every pair stopped and sitl run gone
MIN_ALT_M = 1.0  # a hovering vehicle is above this at the end


@dataclass(frozen=True, slots=True)
class Vehicle:
    """One vehicle of a fleet run, from its autopilot's summary.json and its plant's plant.json."""

    up_s: float  # wall seconds from starting sitl run to its "[N] autopilot:" line
    sim_s: float
    run_wall_s: float
    autopilot_cpu_s: float
    plant_cpu_s: float
    p50_us: float
    p99_us: float
    max_us: float
    overruns: int
    stalls: int
    spin_margin_us: int | None
    controller_losses: int
    exit_reason: str
    final_alt_m: float
    paced: bool = False  # lateness from pace_health: lockstep ticks against real time
    windowed: bool = False  # lateness over the measured window only (else over the whole run)

    @property
    def keep_up(self) -> float:
        """Simulated seconds per wall second over the autopilot's run."""
        return self.sim_s / self.run_wall_s if self.run_wall_s > 0 else float("nan")

    @property
    def polling(self) -> bool:
        """The autopilot's spin margin ended at a whole period: it polls instead of sleeping."""
        return self.spin_margin_us is not None and self.spin_margin_us >= PERIOD_US


@dataclass(frozen=True, slots=True)
class FleetRun:
    """One ``sitl run --count K``."""

    k: int
    vehicles: list[Vehicle]
    wall_s: float  # start of sitl run → it has exited
    startup_s: float  # start → last vehicle up
    flying_s: float  # first vehicle up → stop signal (real time) or exit (lockstep)
    total_cpu_s: float  # the whole tree (sitl run and every child it reaped), whole lives

    @property
    def plant_cpu_s(self) -> float:
        return sum(v.plant_cpu_s for v in self.vehicles)

    @property
    def autopilot_cpu_s(self) -> float:
        return sum(v.autopilot_cpu_s for v in self.vehicles)

    @property
    def plant_share(self) -> float:
        """Plants' part of the flight CPU (plants + autopilots over their runs)."""
        both = self.plant_cpu_s + self.autopilot_cpu_s
        return self.plant_cpu_s / both if both > 0 else float("nan")

    def cores(self, cpu_s: float) -> float:
        """CPU seconds as cores averaged over the flying span."""
        return cpu_s / self.flying_s if self.flying_s > 0 else float("nan")


@dataclass(frozen=True, slots=True)
class Verdict:
    """Whether a real-time fleet met the budget, and whether it failed clearly."""

    passed: bool
    clear_fail: bool
    why: str


class NotUpError(BenchError):
    """A vehicle of the fleet did not come up in time."""


class Sink:
    """A UDP socket on 127.0.0.1 the autopilots' ground links send to; never read (the kernel drops
    what overflows its buffer), so their telemetry costs what it costs and reaches no other program."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.endpoint = f"127.0.0.1:{self.sock.getsockname()[1]}"

    def close(self) -> None:
        self.sock.close()


def fleet_command(
    k: int,
    *,
    realtime: bool,
    wall_clock: bool,
    duration_s: float | None,
    instance: int,
    log_dir: Path,
    sink: str,
) -> list[str]:
    """``python -m sitl.cli run --count K …`` of one fleet run."""
    cmd = python_command(
        "sitl.cli", "run", "--count", str(k), "--speed-factor", "1" if realtime else "0",
        "--instance", str(instance), "--log-dir", str(log_dir), "--script", SCRIPT,
        f"--autopilot-arg=--gcs-remote={sink}", f"--autopilot-arg=--api-remote={sink}",
    )  # fmt: skip
    if wall_clock:
        cmd.append("--autopilot-arg=--clock=wall")
    if duration_s is not None:
        cmd += ["--duration", f"{duration_s:g}"]
    return cmd


def _vehicle(folder: Path, up_s: float, who: Child) -> Vehicle:
    summary, plant = read_json(folder / "summary.json", who), read_json(folder / "plant.json", who)
    # a lockstep autopilot paced to real time: its ticks against the wall-clock schedule (sitl run gives it
    # --pace-factor); on its own clock it is never late
    paced = isinstance(summary.get("pace_health"), dict)
    health = summary["pace_health"] if paced else summary["loop_health"]
    # real time: the measured window (SIGUSR1 once every vehicle was up), without the start-up phase
    window = summary.get("pace_health_window" if paced else "loop_health_window")
    windowed = isinstance(window, dict)
    if windowed:
        health = window
    return Vehicle(
        up_s=up_s,
        sim_s=float(summary["sim_time_s"]),
        run_wall_s=float(summary["run_wall_s"]),
        autopilot_cpu_s=float(summary["run_cpu_s"]),
        plant_cpu_s=float(plant["run_cpu_s"]),
        p50_us=float(health["late_p50_us"]),
        p99_us=float(health["late_p99_us"]),
        max_us=float(health["late_max_us"]),
        overruns=int(health["overruns"]),
        stalls=int(health["stalls"]),
        spin_margin_us=summary.get("spin_margin_us"),
        controller_losses=int(plant.get("controller_losses", 0)),
        exit_reason=str(summary.get("exit_reason", "?")),
        final_alt_m=last_truth_alt(folder / "flight.csv"),
        paced=paced,
        windowed=windowed,
    )


def _start_windows(fleet: Child) -> None:
    """SIGUSR1 to every autopilot of the fleet: their lateness figures start afresh (``*_window``)."""
    autopilots = []
    for pid in benchlib.descendants(benchlib.proc_table(), fleet.pid):
        try:
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
        except OSError:
            continue
        if b"autopilot.cli" in cmdline:
            autopilots.append(pid)
    for pid in autopilots:
        os.kill(pid, signal.SIGUSR1)


def run_fleet(
    tree: Tree,
    k: int,
    *,
    realtime: bool,
    wall_clock: bool,
    seconds: float,
    instance: int,
    workdir: Path,
    sink: Sink,
) -> FleetRun:
    """Start ``sitl run --count k``; real time: fly ``seconds`` wall s once all are up, then SIGTERM;
    lockstep: ``--duration seconds``, wait for the exit. Every process of its group is gone on return.

    Raises:
        BenchError: a vehicle did not come up, the run failed, or a summary is missing.
    """
    log_dir = workdir / f"{'rt' if realtime else 'ls'}-{'wall' if wall_clock else 'lock'}-k{k}"
    cmd = fleet_command(
        k,
        realtime=realtime,
        wall_clock=wall_clock,
        duration_s=None if realtime else seconds,
        instance=instance,
        log_dir=log_dir,
        sink=sink.endpoint,
    )
    with children() as kids:
        fleet = Child(f"sitl run --count {k}", cmd, cwd=tree.path, env=tree.env(), new_session=True)
        kids.append(fleet)
        ups: list[float] = []
        since = 0
        try:
            for n in range(instance, instance + k):
                t, _, since = fleet.wait_match(
                    rf"^\[{n}\] autopilot: " if k > 1 else r"^autopilot: ",
                    PAIR_START_TIMEOUT_S,
                    stream="out",
                    since=since,
                )
                ups.append(t - fleet.t_spawn_s)
        except ChildError:
            raise NotUpError(
                f"vehicle {len(ups)} not up within {PAIR_START_TIMEOUT_S:g} s\n{fleet.tail()}"
            ) from None
        if realtime:
            _start_windows(fleet)
            if fleet.wait(seconds):
                raise BenchError(f"{fleet.name} ended during the measured window\n{fleet.tail()}")
            t_stop = time.monotonic()
            fleet.signal(signal.SIGTERM)  # to sitl run alone: it stops each pair, autopilot first
        timeout_s = STOP_TIMEOUT_S + (0.0 if realtime else k * (10.0 + 2.0 * seconds))
        if not fleet.wait_group(timeout_s):
            raise BenchError(f"{fleet.name} still running {timeout_s:g} s on\n{fleet.tail()}")
        assert fleet.t_exit_s is not None
        if fleet.returncode != 0:
            raise BenchError(f"{fleet.name} exit status {fleet.returncode}\n{fleet.tail()}")
        end = t_stop if realtime else fleet.t_exit_s
        vehicles = [
            _vehicle(folder, up, fleet) for folder, up in zip(fleet_dirs(log_dir, k), ups, strict=True)
        ]
    unwindowed = [i for i, v in enumerate(vehicles) if realtime and not v.windowed]
    if unwindowed:
        raise BenchError(f"{fleet.name}: no lateness window from vehicles {unwindowed} (SIGUSR1 missed)")
    wanted = "stopped" if realtime else "duration reached"
    odd = [f"{i}: {v.exit_reason}" for i, v in enumerate(vehicles) if v.exit_reason != wanted]
    if odd:
        raise BenchError(f"{fleet.name}: exit reason not {wanted!r} ({', '.join(odd)})\n{fleet.tail()}")
    return FleetRun(
        k=k,
        vehicles=vehicles,
        wall_s=fleet.t_exit_s - fleet.t_spawn_s,
        startup_s=ups[-1],
        flying_s=end - (fleet.t_spawn_s + ups[0]),
        total_cpu_s=fleet.rusage_cpu_s or float("nan"),
    )


# --- real time ---------------------------------------------------------------------------------------


def judge(run: FleetRun, *, wall_clock: bool) -> Verdict:
    """The budget: every p99 (wall clock, or lockstep against real time), every vehicle keeping real
    time, no controller lost."""
    wall_clock = wall_clock or all(v.paced for v in run.vehicles)
    worst_p99 = max(v.p99_us for v in run.vehicles)
    slowest = min(v.keep_up for v in run.vehicles)
    losses = sum(v.controller_losses for v in run.vehicles)
    why: list[str] = []
    if wall_clock and worst_p99 > P99_BUDGET_US:
        why.append(f"p99 {worst_p99:.0f} µs > {P99_BUDGET_US:.0f}")
    if not slowest >= KEEP_UP:
        why.append(f"sim/wall {slowest:.3f} < {KEEP_UP}")
    if losses:
        why.append(f"{losses} controller losses")
    clear = (wall_clock and worst_p99 > CLEAR_FAIL_P99_US) or not slowest >= CLEAR_FAIL_KEEP_UP
    return Verdict(not why, clear, "; ".join(why) or "ok")


RT_HEAD = (
    f"{'K':>3s} {'startup s':>9s} {'span s':>6s} {'p99 worst':>9s} {'p99 med':>8s} {'p50 med':>8s} "
    f"{'max µs':>8s} {'overruns':>8s} {'polling':>7s} {'sim/wall':>8s} {'CPU ap':>7s} {'CPU plant':>9s} "
    f"{'plant %':>7s} {'alt min':>7s}  verdict"
)


def rt_line(run: FleetRun, verdict: Verdict, *, wall_clock: bool) -> str:
    """One row of the real-time table."""
    vs = run.vehicles
    med = statistics.median
    wall_clock = wall_clock or all(v.paced for v in vs)

    def lat(value: float, width: int) -> str:
        return f"{value:{width}.0f}" if wall_clock else f"{'n/a':>{width}s}"

    return (
        f"{run.k:3d} {run.startup_s:9.1f} {run.flying_s:6.1f} "
        f"{lat(max(v.p99_us for v in vs), 9)} {lat(med(v.p99_us for v in vs), 8)} "
        f"{lat(med(v.p50_us for v in vs), 8)} {lat(max(v.max_us for v in vs), 8)} "
        f"{sum(v.overruns for v in vs):8d} {sum(v.polling for v in vs):3d}/{run.k:<3d} "
        f"{min(v.keep_up for v in vs):8.3f} {run.cores(run.autopilot_cpu_s):7.2f} "
        f"{run.cores(run.plant_cpu_s):9.2f} {100 * run.plant_share:6.0f}% "
        f"{min(v.final_alt_m for v in vs):7.2f}  {'PASS' if verdict.passed else 'FAIL: ' + verdict.why}"
    )


def realtime_sweep(
    run: Callable[[int], FleetRun], ks: Sequence[int], *, wall_clock: bool
) -> tuple[list[tuple[FleetRun, Verdict]], int]:
    """Fly each K in turn, printing its row; stop after a clear failure or two failures in a row.
    Returns the rows and the vehicles at real time (largest K passing with every smaller K tried)."""
    rows: list[tuple[FleetRun, Verdict]] = []
    at_real_time, fails = 0, 0
    for k in ks:
        try:
            fleet = run(k)
        except NotUpError as exc:
            print(f"{k:3d}  FAIL: {str(exc).splitlines()[0]}", flush=True)
            break
        verdict = judge(fleet, wall_clock=wall_clock)
        if any(v.final_alt_m < MIN_ALT_M for v in fleet.vehicles):
            verdict = Verdict(False, verdict.clear_fail, f"{verdict.why}; a vehicle is not hovering")
        rows.append((fleet, verdict))
        print(rt_line(fleet, verdict, wall_clock=wall_clock), flush=True)
        if verdict.passed and fails == 0:
            at_real_time = k
        fails = 0 if verdict.passed else fails + 1
        if verdict.clear_fail or fails >= 2:
            break
    return rows, at_real_time


# --- lockstep -------------------------------------------------------------------------------------------

LS_HEAD = (
    f"{'K':>3s} {'sim s/veh':>9s} {'wall s':>7s} {'startup s':>9s} {'veh-s/s':>8s} {'own x':>6s} "
    f"{'at once':>7s} {'CPU plants s':>12s} {'CPU aps s':>9s} {'other s':>7s} {'plant %':>7s} {'alt min':>7s}"
)


def ls_line(run: FleetRun) -> str:
    """One row of the lockstep table."""
    vs = run.vehicles
    sim = sum(v.sim_s for v in vs)
    own = statistics.median(v.keep_up for v in vs)
    at_once = sum(v.run_wall_s for v in vs) / run.flying_s if run.flying_s > 0 else float("nan")
    other = run.total_cpu_s - run.plant_cpu_s - run.autopilot_cpu_s
    return (
        f"{run.k:3d} {sim / run.k:9.2f} {run.wall_s:7.1f} {run.startup_s:9.1f} {sim / run.wall_s:8.2f} "
        f"{own:6.1f} {at_once:7.2f} {run.plant_cpu_s:12.1f} {run.autopilot_cpu_s:9.1f} {other:7.1f} "
        f"{100 * run.plant_share:6.0f}% {min(v.final_alt_m for v in vs):7.2f}"
    )


# --- main -----------------------------------------------------------------------------------------------


def _ints(text: str) -> list[int]:
    try:
        values = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not values or min(values) < 1 or values != sorted(set(values)):
        raise argparse.ArgumentTypeError(f"expected increasing positive integers, got {text!r}")
    return values


def _clocks(text: str) -> list[str]:
    values = [part.strip() for part in text.split(",") if part.strip()]
    if not values or any(v not in ("wall", "lockstep") for v in values):
        raise argparse.ArgumentTypeError(f"expected wall and/or lockstep, got {text!r}")
    return values


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print its tables."""
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smoke run: K = 1,2 and 1,3; short windows")
    ap.add_argument("--ks", type=_ints, help="real-time fleet sizes (default 1,2,3,4,6,8,10,12)")
    ap.add_argument("--seconds", type=float, help="real time: wall s all vehicles fly together (default 30)")
    ap.add_argument("--lockstep-ks", type=_ints, help="lockstep fleet sizes (default 1,3,10)")
    ap.add_argument("--lockstep-seconds", type=float, help="lockstep: sim s per vehicle (default 60)")
    ap.add_argument(
        "--rt-clocks",
        type=_clocks,
        help="autopilot clocks of the real-time sweeps: wall (250 Hz lateness), lockstep (sitl run's "
        "default; kept real time only); default wall,lockstep (--quick: wall)",
    )
    ap.add_argument("--instance", type=int, default=40, help="first instance (ports 4560+N…; default 40)")
    args = ap.parse_args(argv)
    ks = args.ks or ([1, 2] if args.quick else [1, 2, 3, 4, 6, 8, 10, 12])
    seconds = args.seconds or (8.0 if args.quick else 30.0)
    ls_ks = args.lockstep_ks or ([1, 3] if args.quick else [1, 3, 10])
    ls_seconds = args.lockstep_seconds or (10.0 if args.quick else 60.0)
    clocks = args.rt_clocks or (["wall"] if args.quick else ["wall", "lockstep"])
    if seconds <= 0 or ls_seconds <= 0:
        ap.error("durations must be > 0")
    if args.instance < 1:
        ap.error("--instance must be >= 1")
    signal.signal(signal.SIGTERM, benchlib.on_sigterm)
    t0 = time.monotonic()
    print(
        f"fleet benchmark: python {sys.version.split()[0]}, {os.cpu_count()} CPUs, "
        f"load {os.getloadavg()[0]:.2f}, script {SCRIPT}, instances from {args.instance}",
        flush=True,
    )
    tree = Tree("new", REPO, "this tree")
    try:
        with tempfile.TemporaryDirectory(prefix="bench_fleet-") as tmp:
            sink = Sink()
            try:
                benchlib.warm_up(tree)
                fly = functools.partial(run_fleet, tree, instance=args.instance, workdir=Path(tmp), sink=sink)
                results: dict[str, int] = {}
                for clock in clocks:
                    wall_clock = clock == "wall"
                    print(
                        f"\nreal time: speed factor 1, autopilot {clock} clock 250 Hz, all K flying together"
                    )
                    print(f"for {seconds:g} wall s after the last is up", flush=True)
                    print(RT_HEAD, flush=True)
                    one = functools.partial(fly, realtime=True, wall_clock=wall_clock, seconds=seconds)
                    _, results[clock] = realtime_sweep(one, ks, wall_clock=wall_clock)
                print(f"\nlockstep: speed factor 0, {ls_seconds:g} simulated s per vehicle")
                print(LS_HEAD, flush=True)
                ls_runs: list[FleetRun] = []
                for k in ls_ks:
                    ls_runs.append(fly(k, realtime=False, wall_clock=False, seconds=ls_seconds))
                    print(ls_line(ls_runs[-1]), flush=True)
            finally:
                sink.close()
    except (BenchError, ChildError) as exc:
        print(f"bench_fleet: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("bench_fleet: interrupted (children stopped)", file=sys.stderr)
        return 130
    _legend()
    print()
    for clock, n in results.items():
        what = "p99 <= 1000 µs and real time" + ("" if clock == "wall" else ", ticks against the wall clock")
        met = "target met" if n >= TARGET_VEHICLES else "target NOT met"
        print(f"vehicles at real time, autopilot {clock} clock ({what}): {n}")
        print(f"  target >= {TARGET_VEHICLES}: {met}")
    for run in ls_runs:
        sim = sum(v.sim_s for v in run.vehicles)
        print(
            f"lockstep throughput K={run.k}: {sim / run.wall_s:.2f} vehicle-s per wall s "
            f"(start-up {run.startup_s:.1f} s of {run.wall_s:.1f} s), plants {100 * run.plant_share:.0f}% of "
            "flight CPU"
        )
    print(
        f"benchmark wall time {time.monotonic() - t0:.0f} s, load average at the end {os.getloadavg()[0]:.2f}"
    )
    return 0


def _legend() -> None:
    print()
    print(
        "startup s = wall s from starting sitl run to the last vehicle up; span s = from the first vehicle "
        "up to the stop (real time)"
    )
    print(
        "p99/p50/max = the autopilots' 250 Hz tick lateness over the window all fly together (worst or "
        "median of the K); polling = autopilots whose spin margin ended at a whole period"
    )
    print(
        "sim/wall = slowest vehicle's simulated s per wall s (its autopilot's run); CPU = cores over the "
        "window (autopilots, plants); plant % = plants' share of plant + autopilot CPU"
    )
    print(
        "lockstep: veh-s/s = K × sim s / wall s of the whole run; own x = median vehicle's sim s / its run's "
        "wall s; at once = mean vehicles flying; other s = tree CPU (os.wait4) not in a flight: start-up etc."
    )


if __name__ == "__main__":
    sys.exit(main())
