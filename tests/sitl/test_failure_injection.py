"""Failure injection with MAVSDK's real Failure plugin (MAVSDK-Python 4.x), as PX4 SITL users test
their failsafes: the autopilot forwards MAV_CMD_INJECT_FAILURE to the plant, whose sensors then fail
where real ones would, and the estimator and the failsafes meet the failure honestly."""

from __future__ import annotations

import math
from collections.abc import Callable

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.failure import FailureAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.action import ActionError, ActionResult
from mavsdk.plugins.failure import FailureError, FailureResult, FailureType, FailureUnit

from tests.sitl.procs import read_csv, read_json
from tests.sitl.test_mavsdk import Sitl, connect, first, start_vehicle

pytestmark = pytest.mark.sitl


@pytest.fixture
def sitl(sitl_vehicle: Callable[..., Sitl]) -> Sitl:
    # MAVSDK's Failure plugin reads SYS_FAILURE_EN once, when it connects (and then refuses locally with
    # DISABLED), so it is set at start, as PX4 users set it before flying; the refusal when it is 0 is
    # tests/unit/test_command_handlers.py's (DENIED on the wire)
    return start_vehicle(sitl_vehicle, "x", seed=4, params={"SYS_FAILURE_EN": 1})


async def test_gps_failure_lands_and_disarms_and_arming_is_refused_after(sitl: Sitl) -> None:
    """D7: GPS off in flight → no GNSS for EKF2_NOAID_TOUT (5 s) → position lost → Land; disarmed
    within 30 s (PX4's mavsdk_tests criterion); touchdown slow; arming refused while the GPS is off."""
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        system = await connect(sitl, mavsdk)
        telemetry, action = TelemetryAsync(system), ActionAsync(system)
        failure, param = FailureAsync(system), ParamAsync(system)
        assert await param.get_param_int("SYS_FAILURE_EN") == 1
        await action.set_takeoff_altitude(10.0)
        await action.arm()
        await action.takeoff()
        await first(telemetry.subscribe_position(), lambda p: abs(p.relative_altitude_m - 10.0) < 0.3, 60.0)
        await failure.inject(FailureUnit.SENSOR_GPS, FailureType.OFF, 0)
        await first(telemetry.subscribe_flight_mode(), lambda m: m.name == "LAND", 60.0)
        await first(telemetry.subscribe_armed(), lambda a: not a, 60.0)
        health = await first(telemetry.subscribe_health(), lambda h: True, 10.0)
        assert not health.is_global_position_ok
        with pytest.raises(ActionError) as denied:
            await action.arm()
        assert _result(denied.value) is ActionResult.COMMAND_DENIED  # TEMPORARILY_REJECTED
    sitl.stop()
    # the plant applied the failure (its summary) and the truth shows the landing
    fault = read_json(sitl.log_dir / "plant.json")["faults"][0]
    assert fault[:2] == ["GPS", "OFF"]
    lost = _sim_time(sitl, "Failsafe: position lost: land")
    # EKF2_NOAID_TOUT (5 s) after the last fix before the failure (fixes at 10 Hz), to a position period
    assert 4.9 <= lost - fault[3] <= 5.0 + 0.02, lost - fault[3]
    landed = _sim_time(sitl, "Landed")
    truth = read_csv(sitl.log_dir / "truth.csv")
    t, z, vz = truth["time_us"], truth["z_enu_m"], truth["vz_enu_m_s"]
    ground = z[0]
    touch = next(i for i in range(len(z)) if t[i] / 1e6 > lost and z[i] - ground < 0.05)
    touchdown_m_s = max(-vz[j] for j in range(max(0, touch - 25), touch + 1))
    assert landed - lost < 30.0, landed - lost
    assert touchdown_m_s < 1.0, touchdown_m_s
    drift = math.hypot(
        truth["x_enu_m"][touch] - truth["x_enu_m"][0], truth["y_enu_m"][touch] - truth["y_enu_m"][0]
    )
    print(
        f"GPS off at {fault[3]:.2f} s, landing {lost - fault[3]:.2f} s later, "
        f"disarmed {landed - lost:.1f} s after, touchdown {touchdown_m_s:.2f} m/s, {drift:.1f} m from home"
    )


def _result(error: Exception) -> object:
    """The result enum a MAVSDK error carries (4.x: ``error.result``, an enum or an object holding it)."""
    result = getattr(error, "result", None)
    return getattr(result, "result", result)


def _sim_time(sitl: Sitl, event: str) -> float:
    """Simulated time [s] of an autopilot event (its log lines end in ``[t=… s]``)."""
    import re  # noqa: PLC0415

    _, match, _ = sitl.autopilot.wait_match(re.escape(event) + r".*\[t=([0-9.]+) s\]", 5.0)
    return float(match.group(1))


async def test_motor_and_unsupported_failures(sitl: Sitl) -> None:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        system = await connect(sitl, mavsdk)
        failure = FailureAsync(system)
        await failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, 3)
        await failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OK, 0)
        with pytest.raises(FailureError) as unsupported:
            await failure.inject(FailureUnit.SENSOR_AIRSPEED, FailureType.OFF, 0)
        assert _result(unsupported.value) is FailureResult.UNSUPPORTED
    sitl.stop()
    faults = read_json(sitl.log_dir / "plant.json")["faults"]
    assert [f[:3] for f in faults] == [["MOTOR", "OFF", 3], ["MOTOR", "OK", 0]]
