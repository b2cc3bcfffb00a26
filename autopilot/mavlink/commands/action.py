"""The commands of MAVSDK's Action plugin: arm, disarm, kill, modes, takeoff, land, RTL, goto, speed,
home, reboot.

Each handler answers with COMMAND_ACK (and a STATUSTEXT naming the reason of a refusal); the flight
logic is the commander's and the navigator's. NAV_TAKEOFF is a long action: IN_PROGRESS now, the
final result when the climb ends (:meth:`VehicleService.start_long_action`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as m2

from autopilot.mavlink.commands.request import CommandRequest, Handler
from autopilot.mavlink.encoders import heartbeat
from autopilot.mavlink.frames import yaw_ned_to_enu
from autopilot.mavlink.positions import global_to_enu, home_amsl
from autopilot.mavlink.px4_modes import mode_from_px4, px4_mode_name
from autopilot.mavlink.service import Outgoing

if TYPE_CHECKING:
    from autopilot.mavlink.vehicle import VehicleService

FORCE_MAGIC = 21196  # ARM_DISARM param2: force (MAVLink's magic number)


def arm_disarm(v: VehicleService, req: CommandRequest) -> list[Outgoing]:
    """MAV_CMD_COMPONENT_ARM_DISARM: param1 1 arm, 0 disarm; param2 21196 forces (a kill in the air)."""
    p1, p2, _, _ = req.params
    if p1 not in (0.0, 1.0):
        return req.refuse(f"Arm/disarm: param1 must be 0 or 1, got {p1}")
    force = p2 == FORCE_MAGIC
    commander = v.nav.commander
    if p1 == 1.0:
        return req.outcome(commander.arm(req.now_us, req.state, force=force))
    return req.outcome(commander.disarm(req.now_us, force=force))


def set_mode(v: VehicleService, req: CommandRequest) -> list[Outgoing]:
    """MAV_CMD_DO_SET_MODE with PX4's custom modes (param2 main, param3 sub); the new mode's HEARTBEAT
    goes out at once."""
    p1, p2, p3, _ = req.params
    if not (math.isfinite(p2) and math.isfinite(p1)):
        return req.refuse("Set mode: base mode and main mode must be numbers")
    if not int(p1) & m2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return req.refuse("Set mode: only PX4 custom modes are supported")
    main, sub = int(p2), int(p3) if math.isfinite(p3) else 0
    mode = mode_from_px4(main, sub)
    if mode is None:
        return req.refuse(f"Mode {px4_mode_name(main, sub)} not supported")
    out = req.outcome(v.nav.set_mode(mode, req.now_us, req.state))
    out.append(Outgoing(heartbeat(v.codec, v.snapshot())))
    return out


def takeoff(v: VehicleService, req: CommandRequest) -> list[Outgoing]:
    """MAV_CMD_NAV_TAKEOFF: param7 (COMMAND_INT: z) the altitude AMSL, NaN for ``MIS_TAKEOFF_ALT``."""
    alt = req.msg.z if req.is_int else req.msg.param7
    rel = None
    if math.isfinite(alt):
        snap = v.snapshot()
        home_alt = home_amsl(snap.frame, snap.home)
        if home_alt is None:
            return req.refuse("Takeoff: no home altitude yet", m2.MAV_RESULT_TEMPORARILY_REJECTED)
        rel = alt - home_alt
    outcome = v.nav.takeoff(req.now_us, req.state, rel)
    if not outcome.ok:
        return req.outcome(outcome)
    v.start_long_action(req)
    return [req.ack(m2.MAV_RESULT_IN_PROGRESS, 0)]


def land(v: VehicleService, req: CommandRequest) -> list[Outgoing]:
    """MAV_CMD_NAV_LAND where the vehicle is."""
    return req.outcome(v.nav.land(req.now_us, req.state))


def return_to_launch(v: VehicleService, req: CommandRequest) -> list[Outgoing]:
    """MAV_CMD_NAV_RETURN_TO_LAUNCH."""
    return req.outcome(v.nav.rtl(req.now_us, req.state))


def reposition(v: VehicleService, req: CommandRequest) -> list[Outgoing]:
    """MAV_CMD_DO_REPOSITION (MAVSDK's goto_location): param1 speed, param4 yaw (NED), lat/lon/alt
    (NaN keeps the current one)."""
    lat, lon, alt, frame = req.position()
    state = req.state
    if state is None:
        return req.refuse("Reposition: no position estimate", m2.MAV_RESULT_TEMPORARILY_REJECTED)
    snap = v.snapshot()
    if math.isnan(lat) or math.isnan(lon):
        if snap.frame is None:
            return req.refuse("Reposition: no global position")
        here = snap.frame.enu_to_geodetic(*state.pos_enu_m)
        lat = here[0] if math.isnan(lat) else lat
        lon = here[1] if math.isnan(lon) else lon
    if math.isnan(alt):
        found = global_to_enu(snap.frame, snap.home, lat, lon, 0.0, m2.MAV_FRAME_GLOBAL)
        if isinstance(found, str):
            return req.refuse(f"Reposition: {found}")
        enu = (found[0], found[1], state.pos_enu_m[2])
    else:
        found = global_to_enu(snap.frame, snap.home, lat, lon, alt, frame)
        if isinstance(found, str):
            return req.refuse(f"Reposition: {found}")
        enu = found
    yaw = req.msg.param4
    yaw_enu = yaw_ned_to_enu(yaw) if math.isfinite(yaw) else None
    speed = req.msg.param1
    if math.isfinite(speed) and speed > 0:
        v.nav.change_speed(speed)
    return req.outcome(v.nav.reposition(req.now_us, state, enu, yaw_enu))


def change_speed(v: VehicleService, req: CommandRequest) -> list[Outgoing]:
    """MAV_CMD_DO_CHANGE_SPEED: param2 the horizontal speed [m/s] (−1 restores the cruise speed)."""
    speed = req.params[1]
    if not math.isfinite(speed):
        return req.refuse("Change speed: speed must be a finite number")
    return req.outcome(v.nav.change_speed(speed))


def set_home(v: VehicleService, req: CommandRequest) -> list[Outgoing]:
    """MAV_CMD_DO_SET_HOME: param1 1 here, else the given position."""
    commander = v.nav.commander
    if req.msg.param1 == 1.0:
        if req.state is None:
            return req.refuse("Set home: no position estimate", m2.MAV_RESULT_TEMPORARILY_REJECTED)
        return req.outcome(commander.set_home(req.state.pos_enu_m))
    lat, lon, alt, frame = req.position()
    snap = v.snapshot()
    amsl = frame if frame in (m2.MAV_FRAME_GLOBAL, m2.MAV_FRAME_GLOBAL_INT) else m2.MAV_FRAME_GLOBAL
    found = global_to_enu(snap.frame, snap.home, lat, lon, alt, amsl)
    if isinstance(found, str):
        return req.refuse(f"Set home: {found}")
    return req.outcome(commander.set_home(found))


def flight_termination(v: VehicleService, req: CommandRequest) -> list[Outgoing]:
    """MAV_CMD_DO_FLIGHTTERMINATION: param1 ≥ 0.5 stops the motors at once; arming stays refused until
    a reboot (PX4's termination never clears)."""
    if req.params[0] >= 0.5:
        if not v.nav.armed:
            return req.refuse("Flight termination denied: not armed")
        v.nav.commander.terminate()
        return [req.ack(m2.MAV_RESULT_ACCEPTED)]
    return [req.ack(m2.MAV_RESULT_ACCEPTED)]


def reboot_shutdown(v: VehicleService, req: CommandRequest) -> list[Outgoing]:
    """MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: param1 1 reboots the flight software (disarmed only);
    shutting down is not something a SITL vehicle does."""
    p1 = req.params[0]
    if v.nav.armed:
        return req.refuse("Reboot/shutdown denied while armed")
    if p1 == 1.0:
        out = [req.ack(m2.MAV_RESULT_ACCEPTED), req.statustext("Rebooting")]
        if v.on_reboot is not None:
            v.on_reboot()
        return out
    if p1 == 0.0 or math.isnan(p1):
        return [req.ack(m2.MAV_RESULT_ACCEPTED)]
    return req.refuse("Shutdown is not supported in SITL", m2.MAV_RESULT_UNSUPPORTED)


ACTION: dict[int, Handler] = {
    m2.MAV_CMD_COMPONENT_ARM_DISARM: arm_disarm,
    m2.MAV_CMD_DO_SET_MODE: set_mode,
    m2.MAV_CMD_NAV_TAKEOFF: takeoff,
    m2.MAV_CMD_NAV_LAND: land,
    m2.MAV_CMD_NAV_RETURN_TO_LAUNCH: return_to_launch,
    m2.MAV_CMD_DO_REPOSITION: reposition,
    m2.MAV_CMD_DO_CHANGE_SPEED: change_speed,
    m2.MAV_CMD_DO_SET_HOME: set_home,
    m2.MAV_CMD_DO_FLIGHTTERMINATION: flight_termination,
    m2.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: reboot_shutdown,
}
