"""``sitl``: the plant process (``sitl plant``) and both processes together (``sitl run``)."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
import math
import os
import signal
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

from autopilot import runtime
from autopilot.airframe import Frame, VehicleFileError, load_builtin_vehicle, load_vehicle
from autopilot.home import HomeError, Lla, join_home_values, resolve_home
from autopilot.mavlink.link import LinkBindError
from sitl import placement
from sitl.bridge import run_plant
from sitl.campaign_cli import add_arguments as add_campaign_arguments
from sitl.campaign_cli import run_campaign
from sitl.demo import add_arguments as add_demo_arguments
from sitl.demo import run_demo
from sitl.faults import Fault, FaultError, parse_fault
from sitl.fleet import MAX_COUNT, fleet_dirs, fleet_params_file, grid_homes, read_homes
from sitl.link_faults import LinkFault, is_link_fault, parse_link_fault
from sitl.plant_config import PlantConfig
from sitl.runner import HOME_HELP, ChildStartError, ProcessPair, start_pair
from sitl.sensors import DEFAULT_HOME, Home, SensorNoise


class CliError(ValueError):
    """Bad command-line input; printed as one line, exit status 2."""


def resolve_home_arg(text: str | None) -> Lla | None:
    """``--home``, else ``PX4_HOME_LAT/LON/ALT``, else None (the default home), checked."""
    try:
        return resolve_home(text, os.environ)
    except HomeError as exc:
        raise CliError(str(exc)) from None


def _home(text: str | None) -> Home:
    home = resolve_home_arg(text)
    return DEFAULT_HOME if home is None else Home(*home)


def _add_common(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--frame", choices=["x", "+"], default="x", help="built-in vehicle (default x)")
    ap.add_argument("--vehicle", help="vehicle TOML file (overrides --frame)")
    ap.add_argument("--instance", type=int, default=0, help="instance N (plant port 4560+N)")
    ap.add_argument("--home", metavar="LAT,LON,ALT", help=HOME_HELP)
    ap.add_argument("--seed", type=int, default=0, help="seed of all sensor noise (bit-for-bit reproducible)")
    ap.add_argument(
        "--speed-factor",
        type=float,
        default=0.0,
        help="1 = real time, 0 = as fast as the controller answers (lockstep)",
    )
    ap.add_argument("--no-noise", action="store_true", help="ideal sensors")
    ap.add_argument("--duration", type=float, help="simulated seconds, then exit")
    ap.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="KIND@T",
        help=(
            "a failure at T simulated seconds, e.g. gps_off@30, motor2_off@12, baro_ok@60; or of the "
            "simulator link: link_loss, link_duplicate, link_late, link_nan, link_ok (repeatable)"
        ),
    )


def build_parser() -> argparse.ArgumentParser:
    """The ``sitl`` argument parser."""
    ap = argparse.ArgumentParser(prog="sitl", description="SITL plant for the quadcopter autopilot.")
    sub = ap.add_subparsers(dest="command", required=True)
    plant = sub.add_parser("plant", help="run the plant process (PX4 simulator protocol over UDP)")
    _add_common(plant)
    plant.add_argument("--port", type=int, help="UDP port to bind on 127.0.0.1 (default 4560+N; 0 = any)")
    plant.add_argument("--step-us", type=int, default=4000, help="lockstep step [µs] (default 4000 = 250 Hz)")
    plant.add_argument("--truth-log", type=Path, help="CSV of the ground-truth trajectory, written at exit")
    plant.add_argument("--summary-json", type=Path, help="JSON of the plant's counters, written at exit")
    plant.add_argument(
        "--wind",
        metavar="E,N,U",
        help="steady wind [m/s, ENU]: the vehicle's drag acts on the air-relative velocity",
    )
    plant.add_argument(
        "--gust",
        type=float,
        default=0.0,
        metavar="SIGMA",
        help="gusts about the mean wind: 1-sigma [m/s] horizontal (half vertical), 2 s correlation, seeded",
    )
    plant.add_argument(
        "--noise-scale",
        type=float,
        default=1.0,
        help="multiply every sensor noise and bias sigma (default 1)",
    )
    plant.add_argument(
        "--truth-out",
        metavar="HOST:PORT",
        help="also send each step's HIL_STATE_QUATERNION (ground truth) there, e.g. to a test harness",
    )
    runtime.add_process_arguments(
        plant,
        busy_poll_help="lockstep: poll the socket this long for the controller's answer before sleeping",
    )
    run = sub.add_parser("run", help="start the plant and the autopilot together")
    _add_common(run)
    run.add_argument("--script", help="setpoint script for the autopilot (see autopilot --help)")
    run.add_argument("--log-dir", type=Path, help="folder for logs (default logs/run-<pid>)")
    run.add_argument(
        "--count",
        type=int,
        default=1,
        help=(
            "vehicles (PX4's instance layout from --instance on: system id i+1, plant 4560+i, API link "
            "14580+i -> 14540+i, GCS link 18570+i -> 14550; homes on a 5 m grid; logs in LOG_DIR/vehicle-i)"
        ),
    )
    run.add_argument("--homes", type=Path, help="--count: one LAT,LON,ALT a line, the home of each vehicle")
    run.add_argument(
        "--autopilot-arg", action="append", default=[], help="extra argument passed to autopilot"
    )
    run.add_argument(
        "--cpu",
        default="auto",
        help=(
            "CPU for both processes: auto (lockstep: one CPU each, busy-polling, when two CPUs are idle, "
            "else one shared CPU; real time: unpinned), none, or a number (default auto)"
        ),
    )
    run.add_argument(
        "--busy-poll",
        action="store_true",
        help="lockstep: one CPU each, both busy-poll their sockets, even if the CPUs are not idle",
    )
    demo = sub.add_parser("demo", help="the main job: fly a MAVSDK survey in SITL and print a summary")
    add_demo_arguments(demo)
    campaign = sub.add_parser("campaign", help="fly every case of scenario files and judge them")
    add_campaign_arguments(campaign)
    return ap


def plant_config(args: argparse.Namespace) -> PlantConfig:
    """Validate ``sitl plant`` arguments."""
    try:
        vehicle = (
            load_vehicle(args.vehicle) if args.vehicle else load_builtin_vehicle(Frame.parse(args.frame))
        )
    except (VehicleFileError, ValueError) as exc:
        raise CliError(str(exc)) from exc
    if args.instance < 0 or args.instance > 200:
        raise CliError("--instance must be in 0..200")
    if not args.speed_factor >= 0.0:
        raise CliError("--speed-factor must be >= 0")
    if args.step_us < 500 or args.step_us > 20000:
        raise CliError("--step-us must be in 500..20000")
    try:
        runtime.check_busy_poll_us(args.busy_poll_us)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    port = args.port if args.port is not None else 4560 + args.instance
    if not 0 <= port < 65536:
        raise CliError("--port out of range")
    try:
        noise = SensorNoise.ideal() if args.no_noise else SensorNoise().scaled(args.noise_scale)
    except ValueError as exc:
        raise CliError(f"--noise-scale: {exc}") from None
    if args.wind or args.gust:
        wind = _vec3(args.wind, "--wind") if args.wind else (0.0, 0.0, 0.0)
        vehicle = replace(vehicle, wind_enu_m_s=wind, options=replace(vehicle.options, wind=True))
    if not (0.0 <= args.gust <= 30.0):
        raise CliError(f"--gust must be in 0..30 m/s, got {args.gust}")
    if args.gust and not vehicle.options.drag:
        raise CliError("--gust: the vehicle has no drag, through which the wind acts")
    return PlantConfig(
        faults=_faults(args.fault),
        link_faults=_link_faults(args.fault),
        vehicle=vehicle,
        home=_home(args.home),
        noise=noise,
        seed=args.seed,
        port=port,
        step_us=args.step_us,
        speed_factor=args.speed_factor,
        duration_s=args.duration,
        truth_log=args.truth_log,
        truth_out=_endpoint(args.truth_out, "--truth-out") if args.truth_out else None,
        summary_json=args.summary_json,
        busy_poll_us=args.busy_poll_us,
        gust_m_s=args.gust,
    )


def _vec3(text: str, option: str) -> tuple[float, float, float]:
    """``A,B,C`` of finite numbers (CliError naming the option otherwise)."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise CliError(f"{option} {text!r}: expected three finite numbers A,B,C")
    return (values[0], values[1], values[2])


def _endpoint(text: str, option: str) -> tuple[str, int]:
    """``HOST:PORT`` of an option (CliError with the option's name otherwise)."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise CliError(f"{option} {text!r}: expected HOST:PORT with a port in 1-65535")
    return host, int(port)


def _faults(texts: list[str]) -> tuple[Fault, ...]:
    try:
        return tuple(parse_fault(t) for t in texts if not is_link_fault(t))
    except FaultError as exc:
        raise CliError(str(exc)) from None


def _link_faults(texts: list[str]) -> tuple[LinkFault, ...]:
    try:
        return tuple(parse_link_fault(t) for t in texts if is_link_fault(t))
    except ValueError as exc:
        raise CliError(str(exc)) from None


def _fleet_homes(args: argparse.Namespace, count: int) -> list[Lla | None]:
    """The home of each vehicle (None: the children's default, for one vehicle without --home)."""
    home = resolve_home_arg(args.home)  # checked here, before any child starts
    if args.homes is not None:
        try:
            return list(read_homes(args.homes, count))
        except HomeError as exc:
            raise CliError(str(exc)) from None
    if count == 1:
        return [home]
    center = home or (DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg, DEFAULT_HOME.alt_amsl_m)
    return list(grid_homes(center, count))


async def _run_both(args: argparse.Namespace) -> int:
    """Start plant then autopilot as child processes (``--count`` pairs); stop all on Ctrl-C/SIGTERM or
    at the end."""
    log_dir: Path = args.log_dir or Path("logs") / f"run-{os.getpid()}"
    lockstep = args.speed_factor == 0.0
    count = args.count
    if not 1 <= count <= MAX_COUNT or args.instance + count > MAX_COUNT + 1:
        raise CliError(f"--count must be in 1..{MAX_COUNT} (instances up to 200)")
    homes = _fleet_homes(args, count)
    _faults(args.fault)
    _link_faults(args.fault)
    try:
        # a fleet shares the CPUs: the scheduler places its pairs (pinning K pairs to one CPU would
        # serialise them); one pair is placed as before
        where = placement.place_pair(args.cpu if count == 1 else "none", lockstep=lockstep,
                                     busy_poll=args.busy_poll)  # fmt: skip
    except ValueError as exc:
        raise CliError(str(exc)) from None
    line = where.describe(lockstep=lockstep)
    if line is not None:
        print(line, flush=True)
    # a user's own --params (in --autopilot-arg, which comes after) replaces the fleet's file
    fleet_args = (f"--params={fleet_params_file(log_dir)}",) if count > 1 else ()
    pairs: list[ProcessPair] = []
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(sig, stop.set)
    try:
        for k, (folder, home) in enumerate(zip(fleet_dirs(log_dir, count), homes, strict=True)):
            pair = await start_pair(
                folder,
                cpu=where.cpu,
                busy_poll=(*where.busy, placement.BUSY_POLL_US) if where.busy is not None else None,
                frame=args.frame,
                vehicle=args.vehicle,
                instance=args.instance + k,
                seed=args.seed + k,
                speed_factor=args.speed_factor,
                home=home,
                no_noise=args.no_noise,
                script=args.script,
                duration_s=args.duration,
                autopilot_args=fleet_args + tuple(args.autopilot_arg),
                ephemeral_links=False,
                faults=tuple(args.fault),
            )
            pairs.append(pair)
            tag = "" if count == 1 else f"[{args.instance + k}] "
            print(f"{tag}plant: {pair.plant_endpoint}   logs: {folder}", flush=True)
            print(f"{tag}autopilot: GCS link 127.0.0.1:{pair.gcs_port}, API link 127.0.0.1:{pair.api_port}",
                  flush=True)  # fmt: skip
            if stop.is_set():
                break
        # until every autopilot's run has ended (its --duration, or it failed), or Ctrl-C
        ended = asyncio.ensure_future(asyncio.gather(*(p.autopilot.wait() for p in pairs)))
        stopper = asyncio.ensure_future(stop.wait())
        waiting: set[asyncio.Future[Any]] = {ended, stopper}
        await asyncio.wait(waiting, return_when=asyncio.FIRST_COMPLETED)
        stopper.cancel()
        ended.cancel()
    finally:
        await asyncio.gather(*(p.stop() for p in pairs))
    print(f"done; logs in {log_dir}", flush=True)
    codes = [p.autopilot.returncode or 0 for p in pairs]
    return max((0 if c == -signal.SIGTERM else c for c in codes), default=0, key=abs)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``sitl`` console script."""
    args = build_parser().parse_args(join_home_values(sys.argv[1:] if argv is None else argv))
    logging.basicConfig(level=logging.INFO, stream=sys.stderr, format="plant: %(levelname)s %(message)s")
    try:
        if args.command == "plant":
            config = plant_config(args)
            if args.cpu is not None:
                try:
                    runtime.pin_to_cpu(args.cpu)
                except ValueError as exc:
                    raise CliError(f"--cpu: {exc}") from None
            runtime.run(run_plant(config), args.event_loop)
            return 0
        if args.command == "demo":
            return asyncio.run(run_demo(args))
        if args.command == "campaign":
            return run_campaign(args)
        return asyncio.run(_run_both(args))
    except CliError as exc:
        print(f"sitl: error: {exc}", file=sys.stderr)
        return 2
    except (ChildStartError, LinkBindError) as exc:  # one line, no traceback
        print(f"sitl: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
