"""Which sensors are giving usable readings: the age of each sensor's last valid sample (pure).

A sensor is *valid* while its last usable sample is younger than :data:`SENSOR_TIMEOUT_US` on the
samples' own timeline. A reading that never arrives (the group missing from HIL_SENSOR) and one that
arrives unusable (NaN, ±Inf: dropped at the MAVLink edge, ``safety-and-security.md`` E4) look the
same here: the sample is absent. SYS_STATUS reports the result per sensor
(:mod:`autopilot.mavlink.telemetry`), as PX4 reports its sensors' health.
"""

from __future__ import annotations

from dataclasses import dataclass

from autopilot.messages import BaroSample, ImuSample, MagSample

SENSOR_TIMEOUT_US = 500_000
"""Age of the last valid sample after which a sensor counts as invalid [µs] (a few of its periods
at the slowest rate, the 50 Hz barometer, and short next to the failsafe's reaction times)."""


@dataclass(frozen=True, slots=True)
class SensorsValid:
    """Whether each sensor has given a usable reading within :data:`SENSOR_TIMEOUT_US`."""

    imu: bool
    mag: bool
    baro: bool


class SensorValidity:
    """The time of each sensor's last valid sample."""

    __slots__ = ("_baro_us", "_imu_us", "_mag_us")

    def __init__(self) -> None:
        self._imu_us: int | None = None
        self._mag_us: int | None = None
        self._baro_us: int | None = None

    def reset(self) -> None:
        """A new timeline (the simulator restarted): nothing seen yet."""
        self._imu_us = self._mag_us = self._baro_us = None

    def seen(self, t_us: int, imu: ImuSample | None, mag: MagSample | None, baro: BaroSample | None) -> None:
        """The usable samples of one sensor message of time ``t_us`` [µs] (None: absent or unusable)."""
        if imu is not None:
            self._imu_us = t_us
        if mag is not None:
            self._mag_us = t_us
        if baro is not None:
            self._baro_us = t_us

    def valid(self, now_us: int) -> SensorsValid:
        """Each sensor's validity at ``now_us`` [µs, the samples' timeline]."""

        def fresh(t_us: int | None) -> bool:
            return t_us is not None and now_us - t_us <= SENSOR_TIMEOUT_US

        return SensorsValid(fresh(self._imu_us), fresh(self._mag_us), fresh(self._baro_us))
