"""The plant's failure injection (:mod:`sitl.faults`): parsing, scheduling, and what each type does to
the sensor wire values, the GNSS fix and the rotor commands."""

from __future__ import annotations

import pytest

from autopilot.mavlink.hil import ACCEL_BITS, BARO_BITS, GYRO_BITS, MAG_BITS, hil_sensor_values_flu
from autopilot.messages import GpsSample
from sitl.faults import Fault, FaultError, Faults, Kind, Unit, parse_fault

WIRE = hil_sensor_values_flu(1000, [0.1, 0.2, -9.8, 0.01, 0.02, 0.03, 0.2, 0.0, 0.4, 1013.0, 20.0])
FIX = GpsSample(1000, 47.0, 8.0, 500.0, (1.0, 0.0, 0.0), 0.5, 0.8, 3, 10)


def test_parse_fault() -> None:
    assert parse_fault("gps_off@30") == Fault(Unit.GPS, Kind.OFF, 0, 30_000_000)
    assert parse_fault("motor2_off@12.5") == Fault(Unit.MOTOR, Kind.OFF, 2, 12_500_000)
    assert parse_fault("baro_ok@0") == Fault(Unit.BARO, Kind.OK, 0, 0)
    for bad, why in (
        ("gps@3", "expected UNIT_KIND@SECONDS"),
        ("gps_of@3", "unknown kind 'of'"),
        ("lidar_off@3", "unknown unit 'lidar'"),
        ("motor5_off@3", "motors are 1 to 4"),
        ("gps_off@soon", "not a time"),
        ("gps_off@-1", "must be >= 0"),
        ("gps_off@nan", "must be >= 0"),
    ):
        with pytest.raises(FaultError, match=why):
            parse_fault(bad)


def test_nothing_injected_changes_nothing() -> None:
    f = Faults()
    assert not f.any
    assert f.sensor(WIRE, 0) == WIRE
    assert f.gps(FIX, 0) == FIX
    assert f.motors((1.0, 2.0, 3.0, 4.0), 0) == (1.0, 2.0, 3.0, 4.0)


def test_off_clears_the_group_bits_and_ok_restores_them() -> None:
    f = Faults()
    for unit, bits in (
        (Unit.ACCEL, ACCEL_BITS),
        (Unit.GYRO, GYRO_BITS),
        (Unit.MAG, MAG_BITS),
        (Unit.BARO, BARO_BITS),
    ):
        assert f.inject(unit, Kind.OFF, 0)
        assert not int(f.sensor(WIRE, 0)[14]) & bits
        assert f.inject(unit, Kind.OK, 0)
        assert f.sensor(WIRE, 0) == WIRE
    assert not f.any


def test_gps_off_stuck_wrong_garbage() -> None:
    f = Faults(seed=1)
    f.inject(Unit.GPS, Kind.OFF, 0)
    assert f.gps(FIX, 0) is None
    f.inject(Unit.GPS, Kind.OK, 0)
    assert f.gps(FIX, 0) == FIX
    f.inject(Unit.GPS, Kind.STUCK, 0)
    moved = GpsSample(2000, 47.001, 8.0, 500.0, (1.0, 0.0, 0.0), 0.5, 0.8, 3, 10)
    stuck = f.gps(moved, 2000)
    assert stuck is not None
    assert (stuck.timestamp_us, stuck.lat_deg) == (2000, 47.0)  # the last good fix, stamped now
    f.inject(Unit.GPS, Kind.WRONG, 0)
    wrong = f.gps(FIX, 0)
    assert wrong is not None
    assert wrong.lat_deg - FIX.lat_deg == pytest.approx(50.0 / 111_320.0)
    f.inject(Unit.GPS, Kind.GARBAGE, 0)
    garbage = f.gps(FIX, 0)
    assert garbage is not None and garbage.lat_deg != FIX.lat_deg


def test_stuck_sensor_repeats_the_last_good_reading() -> None:
    f = Faults()
    f.inject(Unit.GYRO, Kind.STUCK, 0)
    f.sensor(WIRE, 0)  # the first sample while stuck has nothing older: it passes and is held
    later = (*WIRE[:4], 0.5, 0.5, 0.5, *WIRE[7:])
    assert f.sensor(later, 4000)[4:7] == WIRE[4:7]


def test_intermittent_is_off_every_other_second() -> None:
    f = Faults()
    f.inject(Unit.BARO, Kind.INTERMITTENT, 0)
    assert not int(f.sensor(WIRE, 500_000)[14]) & BARO_BITS
    assert f.sensor(WIRE, 1_500_000) == WIRE


def test_motor_failures_by_instance_and_all() -> None:
    f = Faults()
    speeds = (100.0, 200.0, 300.0, 400.0)
    f.inject(Unit.MOTOR, Kind.OFF, 2)
    assert f.motors(speeds, 0) == (100.0, 0.0, 300.0, 400.0)
    f.inject(Unit.MOTOR, Kind.WRONG, 4)
    assert f.motors(speeds, 0) == (100.0, 0.0, 300.0, 200.0)
    f.inject(Unit.MOTOR, Kind.OK, 0)  # instance 0 clears them all
    assert f.motors(speeds, 0) == speeds
    f.inject(Unit.MOTOR, Kind.OFF, 0)
    assert f.motors(speeds, 0) == (0.0, 0.0, 0.0, 0.0)


def test_scheduled_faults_apply_at_their_time_and_unknown_units_are_refused() -> None:
    f = Faults((parse_fault("gps_ok@20"), parse_fault("gps_off@10")))
    f.update(9_999_999)
    assert f.gps(FIX, 0) == FIX
    f.update(10_000_000)
    assert f.gps(FIX, 0) is None
    f.update(20_000_000)
    assert f.gps(FIX, 0) == FIX
    assert [(x.unit, x.kind, x.at_us) for x in f.injected] == [
        (Unit.GPS, Kind.OFF, 10_000_000),
        (Unit.GPS, Kind.OK, 20_000_000),
    ]
    assert not f.inject(100, Kind.OFF, 0)  # FAILURE_UNIT_SYSTEM_BATTERY: the autopilot's, not the plant's
    assert not f.inject(Unit.GPS, 5, 0)  # FAILURE_TYPE_SLOW: not modelled
