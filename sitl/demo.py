"""``sitl demo``: the main job — plant + autopilot, flown by a MAVSDK script, with a summary.

Starts both processes (lockstep, as fast as they go unless ``--speed-factor`` says otherwise), connects
the real MAVSDK-Python library to the autopilot's API link, and flies: take off to 10 m, a survey of
several waypoints, return to launch, land. Progress is printed while it flies; at the end a summary
gives distance, time, the largest tracking error (distance of the vehicle from the straight line
between consecutive survey points) and the landing error, and the folder with the logs and tlogs.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

from autopilot.geodesy import LocalFrame
from autopilot.home import join_home_values, resolve_home
from sitl import placement
from sitl.runner import HOME_HELP, ProcessPair, start_pair

SURVEY_ENU_M: tuple[tuple[float, float], ...] = (
    (0.0, 30.0),
    (20.0, 30.0),
    (20.0, 0.0),
    (40.0, 0.0),
    (40.0, 30.0),
)
ALTITUDE_M = 10.0


@dataclass
class Track:
    """What the demo measured."""

    distance_m: float = 0.0
    max_tracking_error_m: float = 0.0
    landing_error_m: float = math.nan
    flight_time_s: float = 0.0
    home: tuple[float, float, float] | None = None  # HOME_POSITION as MAVSDK reports it


def _segment_distance(p: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    ax, ay = a
    bx, by = b
    dx, dy = bx - ax, by - ay
    length2 = dx * dx + dy * dy
    t = 0.0 if length2 == 0.0 else max(0.0, min(1.0, ((p[0] - ax) * dx + (p[1] - ay) * dy) / length2))
    return math.hypot(p[0] - (ax + t * dx), p[1] - (ay + t * dy))


async def fly_survey(api_port: int, out: Track) -> None:
    """The MAVSDK script (an example of the public API; see tools/ for more)."""
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(f"udpout://127.0.0.1:{api_port}")
        system = await mavsdk.first_autopilot(timeout_s=30.0)
        if system is None:
            raise RuntimeError("no autopilot answered on the API link")
        telemetry, action, mission = TelemetryAsync(system), ActionAsync(system), MissionAsync(system)
        # stream rates are wall-clock rates: in fast lockstep the default 10 Hz would sample the track
        # every few metres; 200 Hz keeps the tracking-error figure honest
        await telemetry.set_rate_position(200.0)
        print("connected; waiting for a healthy estimate ...", flush=True)
        async with asyncio.timeout(90.0):
            async for ok in telemetry.subscribe_health_all_ok():
                if ok:
                    break
        home = None
        async with asyncio.timeout(30.0):
            async for h in telemetry.subscribe_home():
                home = h
                break
        assert home is not None
        out.home = (home.latitude_deg, home.longitude_deg, home.absolute_altitude_m)
        await action.set_takeoff_altitude(ALTITUDE_M)
        await action.arm()
        t_start = time.monotonic()
        await action.takeoff()
        print(f"armed, taking off to {ALTITUDE_M:.0f} m", flush=True)
        last: tuple[float, float] | None = None
        frame = LocalFrame(home.latitude_deg, home.longitude_deg, home.absolute_altitude_m)

        async def wait_until(pred: object, timeout_s: float) -> tuple[float, float, float]:
            nonlocal last
            async with asyncio.timeout(timeout_s):
                async for p in telemetry.subscribe_position():
                    e, n, u = frame.geodetic_to_enu(p.latitude_deg, p.longitude_deg, p.absolute_altitude_m)
                    here = (float(e), float(n))
                    if last is not None:
                        out.distance_m += math.dist(here, last)
                    last = here
                    if pred((float(e), float(n), float(u))):  # type: ignore[operator]
                        return float(e), float(n), float(u)
            raise RuntimeError("telemetry stream ended")

        await wait_until(lambda p: abs(p[2] - ALTITUDE_M) < 0.3, 120.0)
        # the survey as a mission: upload, start, follow the progress
        items = []
        for e_t, n_t in SURVEY_ENU_M:
            lat, lon, _ = frame.enu_to_geodetic(e_t, n_t, 0.0)
            items.append(
                MissionItem(
                    latitude_deg=float(lat),
                    longitude_deg=float(lon),
                    relative_altitude_m=ALTITUDE_M,
                    speed_m_s=5.0,
                    is_fly_through=False,
                    acceptance_radius_m=0.5,
                )
            )
        await mission.upload_mission(MissionPlan(items))
        print(f"mission of {len(items)} survey waypoints uploaded; starting", flush=True)
        legs = [(0.0, 0.0), *SURVEY_ENU_M]

        def on_leg(p: tuple[float, float, float]) -> bool:
            seg = min(progress["current"], len(SURVEY_ENU_M) - 1)
            a_pt, b_pt = legs[seg], legs[seg + 1]
            out.max_tracking_error_m = max(out.max_tracking_error_m, _segment_distance(p[:2], a_pt, b_pt))
            return False

        progress = {"current": 0}
        follower = asyncio.create_task(wait_until(on_leg, 600.0))
        await mission.start_mission()
        try:
            async with asyncio.timeout(300.0):
                async for pr in mission.subscribe_mission_progress():
                    if pr.current > progress["current"] or pr.current == pr.total:
                        print(f"waypoint {pr.current}/{pr.total} reached", flush=True)
                    progress["current"] = max(progress["current"], pr.current)
                    if pr.current == pr.total:
                        break
        finally:
            follower.cancel()
        print("survey done, returning to launch", flush=True)
        await action.return_to_launch()
        async with asyncio.timeout(300.0):
            async for armed in telemetry.subscribe_armed():
                if not armed:
                    break
        final = await wait_until(lambda _p: True, 10.0)
        out.landing_error_m = math.hypot(final[0], final[1])
        out.flight_time_s = time.monotonic() - t_start
        print("landed and disarmed", flush=True)


async def run_demo(args: argparse.Namespace) -> int:
    """Start the pair, fly, print the summary, stop the pair."""
    log_dir: Path = args.log_dir or Path("logs") / f"demo-{os.getpid()}"
    try:
        # one shared CPU in lockstep: the other is left to MAVSDK, a wall-clock client
        cpu = placement.place_pair(args.cpu, lockstep=args.speed_factor == 0.0, auto_busy=False).cpu
        home = resolve_home(args.home, os.environ)  # checked before any child starts
    except ValueError as exc:  # a bad --cpu, or a HomeError
        print(f"sitl demo: error: {exc}", file=sys.stderr)
        return 2
    pair: ProcessPair = await start_pair(
        log_dir,
        frame=args.frame,
        home=home,
        seed=args.seed,
        speed_factor=args.speed_factor,
        quiet=not args.verbose,
        cpu=cpu,
    )
    track = Track()
    try:
        print(
            f"plant {pair.plant_endpoint}, autopilot API link 127.0.0.1:{pair.api_port}, logs {log_dir}",
            flush=True,
        )
        await fly_survey(pair.api_port, track)
    finally:
        await pair.stop()
    print()
    print("summary")
    print(f"  frame                 {args.frame}")
    if track.home is not None:
        lat, lon, alt = track.home
        print(f"  home                  {lat:.7f}, {lon:.7f}, {alt:.1f} m (HOME_POSITION)")
    print(f"  flight time           {track.flight_time_s:7.1f} s wall (speed factor {args.speed_factor:g})")
    print(f"  distance flown        {track.distance_m:7.1f} m")
    print(f"  max tracking error    {track.max_tracking_error_m:7.2f} m (from the straight survey legs)")
    print(f"  landing error         {track.landing_error_m:7.2f} m from home")
    print(f"  logs and tlogs        {log_dir}")
    from sitl.flight_data import FlightDataError  # noqa: PLC0415 - matplotlib once the flight is over
    from sitl.flight_plot import plot  # noqa: PLC0415

    try:
        print(f"  flight plot           {plot(log_dir, log_dir / 'flight.png')}")
    except FlightDataError as exc:  # the flight log was not written: the autopilot did not exit cleanly
        print(f"  flight plot           none ({exc})")
    return 0


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """Options of ``sitl demo``."""
    ap.add_argument("--frame", choices=["x", "+"], default="x")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--home", metavar="LAT,LON,ALT", help=HOME_HELP)
    ap.add_argument("--speed-factor", type=float, default=0.0, help="0 = lockstep as fast as possible")
    ap.add_argument(
        "--cpu",
        default="auto",
        help="CPU for plant and autopilot: auto (one shared CPU in lockstep), none, or a number",
    )
    ap.add_argument("--log-dir", type=Path)
    ap.add_argument("-v", "--verbose", action="store_true", help="forward the processes' logs")


def main(argv: list[str] | None = None) -> int:
    """``python -m sitl.demo``."""
    ap = argparse.ArgumentParser(prog="sitl demo", description=__doc__.splitlines()[0])
    add_arguments(ap)
    return asyncio.run(run_demo(ap.parse_args(join_home_values(sys.argv[1:] if argv is None else argv))))


if __name__ == "__main__":
    sys.exit(main())
