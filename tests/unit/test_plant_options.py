"""``sitl plant --wind`` and ``--noise-scale`` (what scenario files ask of the plant), and
SensorNoise.scaled."""

from __future__ import annotations

import math

import pytest

from sitl.cli import CliError, build_parser, plant_config
from sitl.sensor_config import SensorNoise


def _config(*args: str):  # type: ignore[no-untyped-def]
    return plant_config(build_parser().parse_args(["plant", *args]))


def test_noise_scale_multiplies_every_sigma_and_keeps_rates() -> None:
    base = SensorNoise()
    double = base.scaled(2.0)
    assert double.accel_noise_density == 2 * base.accel_noise_density
    assert double.gps_horizontal_sigma_m == 2 * base.gps_horizontal_sigma_m
    assert (double.gps_rate_hz, double.gps_eph_m, double.gps_satellites) == (10.0, 0.3, 10)
    assert base.scaled(0.0).is_ideal and base.scaled(1.0) == base
    for bad in (-1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="noise scale"):
            base.scaled(bad)


def test_plant_wind_and_noise_scale_options() -> None:
    config = _config("--wind", "3,-1.5,0", "--noise-scale", "0.5")
    assert config.vehicle.wind_enu_m_s == (3.0, -1.5, 0.0) and config.vehicle.options.wind
    assert config.noise == SensorNoise().scaled(0.5)
    plain = _config()
    assert not plain.vehicle.options.wind and plain.noise == SensorNoise()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--wind", "3,1"), "--wind '3,1': expected three finite numbers"),
        (("--wind", "a,b,c"), "--wind 'a,b,c': expected three finite numbers"),
        (("--wind", "nan,0,0"), "expected three finite numbers"),
        (("--noise-scale", "-2"), "--noise-scale: noise scale must be finite and >= 0"),
    ],
)
def test_bad_plant_options_are_refused(args: tuple[str, ...], message: str) -> None:
    with pytest.raises(CliError, match=message):
        _config(*args)
