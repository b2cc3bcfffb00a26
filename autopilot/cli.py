"""``autopilot``: the flight-controller process."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import ipaddress
import logging
import os
import signal
import sys
import tomllib
from collections.abc import Mapping
from pathlib import Path

from autopilot import runtime
from autopilot.airframe import Frame, Vehicle, VehicleFileError, load_builtin_vehicle, load_vehicle
from autopilot.app import AppConfig, FlightController
from autopilot.home import ENV_VARS, HomeError, join_home_values, resolve_home
from autopilot.mavlink.link import LinkBindError, LinkConfig
from autopilot.mavlink.signing import SigningKeyError, load_key
from autopilot.params import ParamError, ParamStore, load_params
from autopilot.setpoint_script import ScriptError, parse_script
from autopilot.trajectories import TrajectoryError, parse_trajectory


class CliError(ValueError):
    """Bad command-line input; printed as one line, exit status 2."""


def _host_port(text: str, option: str = "--sim") -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host:
        raise CliError(f"{option} {text!r}: expected HOST:PORT")
    try:
        value = int(port)
    except ValueError:
        raise CliError(f"{option} {text!r}: port must be an integer") from None
    if not 0 < value < 65536:
        raise CliError(f"{option} {text!r}: port out of range")
    return host, value


def _port(value: int | None, default: int, option: str) -> int:
    port = default if value is None else value
    if not 0 <= port < 65536:
        raise CliError(f"{option} {port}: out of range")
    return port


def links_from_args(args: argparse.Namespace) -> tuple[LinkConfig, ...]:
    """The ground links: GCS and API at PX4 SITL's ports (instance offset), plus ``--out`` endpoints."""
    if args.no_mavlink:
        return ()
    n = args.instance
    tlog_dir: Path | None = None if args.no_tlog or args.log_dir is None else args.log_dir

    def tlog(name: str) -> Path | None:
        return None if tlog_dir is None else tlog_dir / f"{name}.tlog"

    secure = set(args.secure_link)
    names = {"gcs", "api", *(f"out{i + 1}" for i in range(len(args.out)))}
    if secure - names:
        raise CliError(
            f"--secure-link {sorted(secure - names)[0]}: no such link (one of {', '.join(sorted(names))})"
        )
    bind = args.bind
    gcs = LinkConfig(
        "gcs",
        (bind, _port(args.gcs_port, 18570 + n, "--gcs-port")),
        (_host_port(args.gcs_remote, "--gcs-remote"),),
        tlog("gcs"),
        "gcs" in secure,
    )
    api_remote = _host_port(args.api_remote, "--api-remote") if args.api_remote else ("127.0.0.1", 14540 + n)
    api = LinkConfig(
        "api",
        (bind, _port(args.api_port, 14580 + n, "--api-port")),
        (api_remote,),
        tlog("api"),
        "api" in secure,
    )
    outs = tuple(
        LinkConfig(
            f"out{i + 1}", (bind, 0), (_host_port(t, "--out"),), tlog(f"out{i + 1}"), f"out{i + 1}" in secure
        )
        for i, t in enumerate(args.out)
    )
    return (gcs, api, *outs)


def load_params_file(path: Path) -> ParamStore:
    """Parameters from a TOML file of ``NAME = value`` lines (validated against the table)."""
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise CliError(f"--params {path}: {exc}") from exc
    store = ParamStore()
    for name, value in data.items():
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise CliError(f"--params {path}: {name} must be a number")
        try:
            store.set(name, float(value))
        except ParamError as exc:
            raise CliError(f"--params {path}: {exc}") from exc
    return store


def vehicle_from_args(vehicle: str | None, frame: str) -> Vehicle:
    """``--vehicle FILE`` wins over ``--frame``."""
    try:
        return load_vehicle(vehicle) if vehicle else load_builtin_vehicle(Frame.parse(frame))
    except (VehicleFileError, ValueError) as exc:
        raise CliError(str(exc)) from exc


def build_parser() -> argparse.ArgumentParser:
    """The ``autopilot`` argument parser."""
    ap = argparse.ArgumentParser(
        prog="autopilot", description="Quadcopter flight controller (PX4-style SITL client)."
    )
    ap.add_argument("--frame", choices=["x", "+"], default="x", help="built-in vehicle (default x)")
    ap.add_argument("--vehicle", help="vehicle TOML file (overrides --frame)")
    ap.add_argument(
        "--instance", type=int, default=0, help="instance N: system id 1+N, simulator port 4560+N"
    )
    ap.add_argument("--sim", help="simulator HOST:PORT (default 127.0.0.1:4560+N)")
    ap.add_argument("--params", type=Path, help="TOML file of parameter values")
    ap.add_argument(
        "--home",
        metavar="LAT,LON,ALT",
        help=(
            "geodetic origin of the local frame [deg, deg, m AMSL] instead of the first GPS fix, like "
            f"PX4's 'commander set_ekf_origin' (default: {'/'.join(ENV_VARS)} if set; "
            "--home=-33.87,151.21,40 and --home -33.87,151.21,40 both work)"
        ),
    )
    ap.add_argument(
        "--clock",
        choices=["lockstep", "wall"],
        default="lockstep",
        help="lockstep: run on simulated time from HIL_SENSOR; wall: run on the wall clock",
    )
    ap.add_argument(
        "--pace-factor",
        type=float,
        default=0.0,
        metavar="F",
        help=(
            "lockstep: the plant's --speed-factor; F > 0 also measures each tick's lateness against "
            "F x real time (summary.json pace_health; sitl run passes it)"
        ),
    )
    ap.add_argument(
        "--rate", type=int, choices=[250, 500, 1000], help="attitude loop rate [Hz] (LOOP_ATT_HZ)"
    )
    ap.add_argument(
        "--ground-truth", action="store_true", help="fly on HIL_STATE_QUATERNION, not the estimator"
    )
    ap.add_argument("--script", help="setpoint script 'T:E,N,U[,YAW];...' (see autopilot.setpoint_script)")
    ap.add_argument(
        "--trajectory",
        metavar="KIND[:NAME=VALUE,...]",
        help=(
            "fly a reference trajectory instead of a script: hover, step, circle or figure8, e.g. "
            "circle:radius_m=1,freq_hz=0.2,alt_m=5,duration_s=30 (see autopilot.trajectories)"
        ),
    )
    ap.add_argument("--duration", type=float, help="simulated seconds to run, then exit")
    ap.add_argument("--log-dir", type=Path, help="write flight.csv, summary.json and the .tlog files here")
    ap.add_argument("--gcs-port", type=int, help="ground-station link UDP port (default 18570+N; 0 = any)")
    ap.add_argument(
        "--gcs-remote", default="127.0.0.1:14550", help="where the GCS link sends (default %(default)s)"
    )
    ap.add_argument("--api-port", type=int, help="offboard/API link UDP port (default 14580+N; 0 = any)")
    ap.add_argument("--api-remote", help="where the API link sends (default 127.0.0.1:14540+N)")
    ap.add_argument(
        "--out", action="append", default=[], metavar="HOST:PORT", help="one more MAVLink endpoint"
    )
    ap.add_argument(
        "--nice",
        type=int,
        help=(
            f"wall clock: niceness of the process (default {runtime.WALL_CLOCK_NICE} where permitted, "
            "see autopilot.runtime.raise_priority; 0 keeps the inherited one)"
        ),
    )
    ap.add_argument("--no-mavlink", action="store_true", help="no ground links at all")
    ap.add_argument("--no-tlog", action="store_true", help="do not write .tlog files")
    ap.add_argument(
        "--bind",
        default="127.0.0.1",
        help="address the ground links bind (default %(default)s: this machine)",
    )
    ap.add_argument(
        "--signing-key",
        type=Path,
        help="MAVLink 2 signing key file (32 bytes, mode 0600); a key set by SETUP_SIGNING is kept there",
    )
    ap.add_argument(
        "--secure-link",
        action="append",
        default=[],
        metavar="NAME",
        help="a link (gcs, api, outN) trusted with the first SETUP_SIGNING key (repeatable)",
    )
    ap.add_argument(
        "--require-signing",
        action="store_true",
        help="refuse to start with a non-loopback --bind and no signing key",
    )
    ap.add_argument(
        "--params-file",
        type=Path,
        help="parameters persist here across restarts (loaded at start, saved on every change)",
    )
    runtime.add_process_arguments(
        ap, busy_poll_help="lockstep: poll the simulator socket this long after a tick before sleeping"
    )
    ap.add_argument("-v", "--verbose", action="store_true")
    return ap


def config_from_args(args: argparse.Namespace, environ: Mapping[str, str] | None = None) -> AppConfig:
    """Validate the arguments (and the ``PX4_HOME_*`` variables of ``environ``, default the process
    environment, when there is no ``--home``) into an :class:`AppConfig`."""
    if args.instance < 0 or args.instance > 200:
        raise CliError("--instance must be in 0..200")
    if args.params and args.params_file:
        raise CliError("--params and --params-file are exclusive")
    if args.params_file:
        try:
            params = load_params(args.params_file)
        except ParamError as exc:
            raise CliError(f"--params-file {args.params_file}: {exc}") from exc
    else:
        params = load_params_file(args.params) if args.params else ParamStore()
    if args.rate is not None:
        params.set("LOOP_ATT_HZ", args.rate)
    host, port = _host_port(args.sim) if args.sim else ("127.0.0.1", 4560 + args.instance)
    try:
        script = parse_script(args.script) if args.script else None
    except ScriptError as exc:
        raise CliError(f"--script: {exc}") from exc
    if args.script and args.trajectory:
        raise CliError("--script and --trajectory: give one of them")
    try:
        trajectory = parse_trajectory(args.trajectory) if args.trajectory else None
    except TrajectoryError as exc:
        raise CliError(f"--trajectory: {exc}") from None
    try:
        runtime.check_busy_poll_us(args.busy_poll_us)
        if args.nice is not None:
            runtime.check_nice(args.nice)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    if args.duration is not None and not args.duration > 0:
        raise CliError("--duration must be > 0")
    if not 0.0 <= args.pace_factor < float("inf"):
        raise CliError(f"--pace-factor must be a number >= 0, got {args.pace_factor}")
    try:
        origin = resolve_home(args.home, os.environ if environ is None else environ)
    except HomeError as exc:
        raise CliError(str(exc)) from None
    return AppConfig(
        vehicle=vehicle_from_args(args.vehicle, args.frame),
        params=params,
        instance=args.instance,
        sim_host=host,
        sim_port=port,
        lockstep=args.clock == "lockstep",
        ground_truth=args.ground_truth,
        script=script,
        trajectory=trajectory,
        duration_s=args.duration,
        log_dir=args.log_dir,
        links=links_from_args(args),
        params_file=args.params_file,
        busy_poll_us=args.busy_poll_us,
        origin_lla=origin,
        signing_key=_signing_key(args),
        pace_factor=args.pace_factor,
    )


def _signing_key(args: argparse.Namespace) -> Path | None:
    """The key file, checked now; a non-loopback bind without one is warned about (or refused)."""
    path: Path | None = args.signing_key
    if path is not None and path.exists():
        try:
            load_key(path)
        except SigningKeyError as exc:
            raise CliError(str(exc)) from None
    keyed = path is not None and path.exists()
    try:
        loopback = ipaddress.ip_address(args.bind).is_loopback
    except ValueError:
        raise CliError(f"--bind {args.bind}: not an IP address") from None
    if not keyed and not loopback:
        if args.require_signing:
            raise CliError(f"--bind {args.bind} without a signing key (--require-signing)")
        logging.getLogger("autopilot").warning(
            "ground links bound to %s without MAVLink signing: anyone on that network can fly the vehicle",
            args.bind,
        )
    return path


async def _main_async(config: AppConfig) -> None:
    app = FlightController(config)
    runtime.tune_gc()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(sig, app.stop)
    with contextlib.suppress(NotImplementedError, RuntimeError):
        loop.add_signal_handler(signal.SIGUSR1, app.start_window)  # summary.json's *_window figures
    await app.run()


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``autopilot`` console script."""
    args = build_parser().parse_args(join_home_values(sys.argv[1:] if argv is None else argv))
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        stream=sys.stderr,
        format="autopilot: %(levelname)s %(message)s",
    )
    try:
        config = config_from_args(args)
    except CliError as exc:
        print(f"autopilot: error: {exc}", file=sys.stderr)
        return 2
    try:
        if args.cpu is not None:
            runtime.pin_to_cpu(args.cpu)
    except ValueError as exc:
        print(f"autopilot: error: --cpu: {exc}", file=sys.stderr)
        return 2
    nice = args.nice if args.nice is not None else runtime.WALL_CLOCK_NICE
    if not config.lockstep and nice != 0:
        if runtime.raise_priority(nice):
            logging.getLogger("autopilot").info("wall clock: niceness %d", nice)
        else:
            logging.getLogger("autopilot").warning(
                "wall clock: could not set niceness %d (needs root or CAP_SYS_NICE); loop timing may suffer",
                nice,
            )
    try:
        runtime.run(_main_async(config), args.event_loop)
    except LinkBindError as exc:  # a port in use (another vehicle on this instance): one line, no traceback
        print(f"autopilot: error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
