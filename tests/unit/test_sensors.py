"""Sensor models of the SITL plant (sitl/sensors.py): truth, frames, rates, noise and reproducibility."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pymap3d
import pytest

from autopilot.airframe import STANDARD_GRAVITY_M_S2, Frame, load_builtin_vehicle
from autopilot.environment import earth_field_enu_gauss, isa_pressure_hpa, isa_temperature_k
from autopilot.rotation import euler_to_quat
from sitl.dynamics import Plant, PlantState
from sitl.sensors import (
    DEFAULT_HOME,
    IDEAL_NOISE,
    Home,
    SensorNoise,
    SensorReadings,
    SensorSuite,
)

STEP_US = 4000  # 250 Hz, the lockstep period


@pytest.fixture(scope="module")
def plant() -> Plant:
    return Plant(load_builtin_vehicle(Frame.X))


@pytest.fixture
def rest(plant: Plant) -> PlantState:
    """Level, at rest on the ground at home, nose East (yaw 0)."""
    return plant.initial_state()


def at(state: PlantState, time_us: int) -> PlantState:
    return dataclasses.replace(state, time_us=time_us)


def ideal_suite(home: Home = DEFAULT_HOME) -> SensorSuite:
    return SensorSuite(home, SensorNoise.IDEAL, seed=0)


# --- configuration ----------------------------------------------------------------------------------


def test_defaults_are_the_documented_figures() -> None:
    n = SensorNoise()
    assert (n.accel_noise_density, n.accel_bias_random_walk, n.accel_bias_initial_sigma) == (
        2.0e-3,
        3.0e-4,
        0.0,
    )
    assert (n.gyro_noise_density, n.gyro_bias_random_walk, n.gyro_bias_initial_sigma) == (1.8e-4, 2.0e-5, 0.0)
    assert (n.mag_noise_sigma_gauss, n.baro_noise_sigma_hpa, n.baro_temperature_noise_c) == (
        0.002,
        0.012,
        0.01,
    )
    assert (n.gps_rate_hz, n.gps_horizontal_sigma_m, n.gps_vertical_sigma_m) == (10.0, 0.1, 0.2)
    assert (n.gps_velocity_sigma_m_s, n.gps_eph_m, n.gps_epv_m, n.gps_satellites) == (0.03, 0.3, 0.4, 10)
    assert Home(47.397742, 8.545594, 488.0) == DEFAULT_HOME
    assert not n.is_ideal


def test_ideal_zeroes_noise_but_keeps_rates_and_reported_figures() -> None:
    assert SensorNoise.IDEAL is IDEAL_NOISE
    assert SensorNoise.IDEAL.is_ideal
    assert SensorNoise.IDEAL.gps_rate_hz == 10.0
    assert SensorNoise.IDEAL.gps_eph_m == 0.3
    slow = SensorNoise.ideal(SensorNoise(gps_rate_hz=5.0, accel_noise_density=1.0))
    assert slow.is_ideal
    assert slow.gps_rate_hz == 5.0
    assert slow.accel_noise_density == 0.0


@pytest.mark.parametrize("rate_hz", [5.0, 7.5, 10.0])
def test_gps_rate_inside_5_to_10_hz_accepted(rate_hz: float) -> None:
    assert SensorNoise(gps_rate_hz=rate_hz).gps_rate_hz == rate_hz


@pytest.mark.parametrize("rate_hz", [4.999, 10.001, 1.0, 50.0, 0.0, -5.0, math.nan, math.inf])
def test_gps_rate_outside_5_to_10_hz_rejected(rate_hz: float) -> None:
    with pytest.raises(ValueError, match="gps_rate_hz"):
        SensorNoise(gps_rate_hz=rate_hz)


def test_negative_or_nonfinite_noise_rejected() -> None:
    with pytest.raises(ValueError, match="accel_noise_density"):
        SensorNoise(accel_noise_density=-1.0e-3)
    with pytest.raises(ValueError, match="gyro_bias_random_walk"):
        SensorNoise(gyro_bias_random_walk=math.nan)
    with pytest.raises(ValueError, match="seed"):
        SensorSuite(DEFAULT_HOME, SensorNoise(), seed=-1)
    with pytest.raises(ValueError, match="lat_deg"):
        Home(91.0, 0.0, 0.0)


# --- ideal sensors reproduce the truth -------------------------------------------------------------------


def test_ideal_imu_level_at_rest_reads_plus_g_up_and_no_rate(rest: PlantState) -> None:
    suite = ideal_suite()
    for k in range(3):
        imu = suite.imu(at(rest, k * STEP_US))
        assert imu.timestamp_us == k * STEP_US
        for got, want in zip(imu.accel_flu_m_s2, (0.0, 0.0, STANDARD_GRAVITY_M_S2), strict=True):
            assert got == pytest.approx(want, abs=1e-9)
        assert imu.gyro_flu_rad_s == (0.0, 0.0, 0.0)
    assert suite.accel_bias_flu_m_s2 == (0.0, 0.0, 0.0)
    assert suite.gyro_bias_flu_rad_s == (0.0, 0.0, 0.0)


def test_ideal_sensors_reproduce_a_moving_state_exactly(plant: Plant) -> None:
    state = plant.initial_state(
        (3.0, -4.0, 12.0),
        q_enu_flu=euler_to_quat(0.2, -0.1, 1.0),
        vel_enu_m_s=(1.5, -0.5, 0.25),
        rate_flu_rad_s=(0.3, -0.2, 0.1),
        rotor_speed_rad_s=(600.0, 600.0, 600.0, 600.0),
        time_us=123_456,
    )
    readings = ideal_suite().sample(state)
    assert isinstance(readings, SensorReadings)
    assert readings.imu.accel_flu_m_s2 == state.specific_force_flu_m_s2
    assert readings.imu.gyro_flu_rad_s == state.rate_flu_rad_s
    assert readings.baro.pressure_hpa == isa_pressure_hpa(DEFAULT_HOME.alt_amsl_m + 12.0)
    assert readings.gps is not None
    assert readings.gps.vel_enu_m_s == state.vel_enu_m_s
    assert readings.gps.alt_amsl_m == pytest.approx(DEFAULT_HOME.alt_amsl_m + 12.0, abs=1e-3)
    assert (readings.gps.fix_type, readings.gps.satellites) == (3, 10)
    assert (readings.gps.eph_m, readings.gps.epv_m) == (0.3, 0.4)
    for sample in (readings.imu, readings.mag, readings.baro, readings.gps):
        assert sample.timestamp_us == 123_456


# --- magnetometer -------------------------------------------------------------------------------------


def test_mag_yaw_0_nose_east_and_yaw_90_nose_north(plant: Plant) -> None:
    b_e, b_n, b_u = earth_field_enu_gauss(DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg, DEFAULT_HOME.alt_amsl_m)
    assert b_n > 0.15  # Zürich: ~0.2 G north, strongly downward
    assert b_u < -0.3
    suite = ideal_suite()
    # yaw 0: nose (x_b) East, left (y_b) North
    east = suite.mag(plant.initial_state(yaw_rad=0.0)).field_flu_gauss
    assert east == pytest.approx((b_e, b_n, b_u), abs=1e-12)
    # yaw 90°: nose North, left West → x_b reads B_north, y_b reads −B_east
    north = suite.mag(plant.initial_state(yaw_rad=math.pi / 2)).field_flu_gauss
    assert north == pytest.approx((b_n, -b_e, b_u), abs=1e-12)
    # upside down (roll 180°): left is now right and up is down
    flipped = suite.mag(plant.initial_state(q_enu_flu=euler_to_quat(math.pi, 0.0, 0.0))).field_flu_gauss
    assert flipped == pytest.approx((b_e, -b_n, -b_u), abs=1e-12)
    assert math.dist(north, (0.0, 0.0, 0.0)) == pytest.approx(math.dist(east, (0.0, 0.0, 0.0)), rel=1e-12)


# --- barometer ----------------------------------------------------------------------------------------


def test_baro_matches_isa_and_decreases_with_altitude(rest: PlantState) -> None:
    suite = ideal_suite()
    pressures = []
    for z_m in (0.0, 10.0, 100.0, 500.0):
        state = dataclasses.replace(rest, pos_enu_m=(0.0, 0.0, z_m))
        baro = suite.baro(state)
        alt = DEFAULT_HOME.alt_amsl_m + z_m
        assert baro.pressure_hpa == pytest.approx(isa_pressure_hpa(alt), rel=1e-12)
        assert baro.temperature_c == pytest.approx(isa_temperature_k(alt) - 273.15, abs=1e-12)
        pressures.append(baro.pressure_hpa)
    assert pressures == sorted(pressures, reverse=True)
    assert 950.0 < pressures[0] < 960.0  # 488 m AMSL: ~955 hPa
    # ~0.12 hPa per metre near the ground: 10 m is ~1.1 hPa
    assert pressures[0] - pressures[1] == pytest.approx(1.12, abs=0.05)


# --- GNSS geodesy -------------------------------------------------------------------------------------


def test_gps_100_m_north_of_home(rest: PlantState) -> None:
    fix = ideal_suite().gps(dataclasses.replace(rest, pos_enu_m=(0.0, 100.0, 0.0)))
    assert fix is not None
    assert fix.lat_deg > DEFAULT_HOME.lat_deg
    assert fix.lat_deg - DEFAULT_HOME.lat_deg == pytest.approx(100.0 / 111_190.0, rel=0.01)
    assert fix.lon_deg == pytest.approx(DEFAULT_HOME.lon_deg, abs=1e-12)
    e, n, u = pymap3d.geodetic2enu(
        fix.lat_deg,
        fix.lon_deg,
        fix.alt_amsl_m,
        DEFAULT_HOME.lat_deg,
        DEFAULT_HOME.lon_deg,
        DEFAULT_HOME.alt_amsl_m,
    )
    assert math.dist((float(e), float(n), float(u)), (0.0, 100.0, 0.0)) < 1e-3


def test_gps_round_trip_of_an_arbitrary_point_and_home(rest: PlantState) -> None:
    home = Home(-33.9, 151.2, 30.0)
    suite = SensorSuite(home, SensorNoise.IDEAL, seed=1)
    fix = suite.gps(dataclasses.replace(rest, pos_enu_m=(-250.0, 40.0, 35.0)))
    assert fix is not None
    enu = pymap3d.geodetic2enu(
        fix.lat_deg, fix.lon_deg, fix.alt_amsl_m, home.lat_deg, home.lon_deg, home.alt_amsl_m
    )
    assert math.dist(tuple(float(c) for c in enu), (-250.0, 40.0, 35.0)) < 1e-3
    assert fix.lon_deg < home.lon_deg  # west
    home_fix = SensorSuite(home, SensorNoise.IDEAL, seed=1).gps(rest)
    assert home_fix is not None
    assert (home_fix.lat_deg, home_fix.lon_deg) == pytest.approx((home.lat_deg, home.lon_deg), abs=1e-12)
    assert home_fix.alt_amsl_m == pytest.approx(home.alt_amsl_m, abs=1e-6)


# --- GNSS schedule ----------------------------------------------------------------------------------------


def fix_times(suite: SensorSuite, state: PlantState, times_us: range | list[int]) -> list[int]:
    out = []
    for t in times_us:
        fix = suite.gps(at(state, t))
        if fix is not None:
            assert fix.timestamp_us == t
            out.append(t)
    return out


@pytest.mark.parametrize(("rate_hz", "count", "period_us"), [(10.0, 100, 100_000), (5.0, 50, 200_000)])
def test_gps_rate_over_10_s_of_4_ms_steps(
    rest: PlantState, rate_hz: float, count: int, period_us: int
) -> None:
    suite = SensorSuite(DEFAULT_HOME, SensorNoise(gps_rate_hz=rate_hz), seed=3)
    times = fix_times(suite, rest, range(0, 10_000_000, STEP_US))
    assert len(times) == count
    assert times[0] == 0
    assert set(np.diff(times).tolist()) == {period_us}


def test_gps_first_call_at_any_time_and_non_multiple_rate(rest: PlantState) -> None:
    # 8 Hz is 125 ms, not a multiple of 4 ms: fixes jitter by < a step but the average rate is exact
    suite = SensorSuite(DEFAULT_HOME, SensorNoise(gps_rate_hz=8.0), seed=3)
    start = 1_234_000
    times = fix_times(suite, rest, range(start, start + 10_000_000, STEP_US))
    assert times[0] == start
    assert len(times) == 80
    assert all(abs(d - 125_000) < STEP_US for d in np.diff(times).tolist())
    assert times[-1] - times[0] == pytest.approx(79 * 125_000, abs=STEP_US)


def test_gps_gap_gives_one_fix_not_a_burst(rest: PlantState) -> None:
    suite = SensorSuite(DEFAULT_HOME, SensorNoise.IDEAL, seed=0)
    times = fix_times(suite, rest, [0, 4000, 100_000, 1_050_000, 1_054_000, 1_100_000, 1_196_000, 1_200_000])
    assert times == [0, 100_000, 1_050_000, 1_100_000, 1_200_000]


def test_time_going_backwards_resets_gps_schedule_and_keeps_working(rest: PlantState) -> None:
    suite = SensorSuite(DEFAULT_HOME, SensorNoise(), seed=5)
    first = fix_times(suite, rest, range(0, 1_000_000, STEP_US))
    assert len(first) == 10
    # controller restart: simulated time starts again from 0.5 s, off the old grid
    restart = fix_times(suite, rest, range(500_000 + 2000, 1_500_000, STEP_US))
    assert restart[0] == 502_000  # the first call after the restart yields a fix
    assert set(np.diff(restart).tolist()) == {100_000}
    assert len(restart) == 10
    # and the other sensors take the step back without crashing or producing non-finite values
    for t in (1_000_000, 0, 0, 4000):
        readings = suite.sample(at(rest, t))
        values = (*readings.imu.accel_flu_m_s2, *readings.imu.gyro_flu_rad_s, *readings.mag.field_flu_gauss)
        assert all(math.isfinite(v) for v in values)
        assert readings.imu.accel_flu_m_s2[2] == pytest.approx(STANDARD_GRAVITY_M_S2, abs=0.5)


def test_imu_bias_does_not_jump_when_time_goes_backwards(rest: PlantState) -> None:
    suite = SensorSuite(
        DEFAULT_HOME, SensorNoise(gyro_bias_random_walk=1.0, accel_bias_random_walk=1.0), seed=2
    )
    for k in range(10):
        suite.imu(at(rest, k * STEP_US))
    before = (suite.accel_bias_flu_m_s2, suite.gyro_bias_flu_rad_s)
    suite.imu(at(rest, 0))
    suite.imu(at(rest, 0))
    assert (suite.accel_bias_flu_m_s2, suite.gyro_bias_flu_rad_s) == before
    suite.imu(at(rest, STEP_US))
    assert suite.gyro_bias_flu_rad_s != before[1]


# --- reproducibility --------------------------------------------------------------------------------------


def run(seed: int, state: PlantState, steps: int = 1000) -> list[SensorReadings]:
    suite = SensorSuite(
        DEFAULT_HOME, SensorNoise(accel_bias_initial_sigma=0.05, gyro_bias_initial_sigma=0.01), seed
    )
    return [suite.sample(at(state, k * STEP_US)) for k in range(steps)]


def test_same_seed_is_bit_identical_and_different_seeds_differ(rest: PlantState) -> None:
    a, b, c = run(42, rest), run(42, rest), run(43, rest)
    assert a == b  # dataclass equality of every float: bit for bit
    assert sum(r.gps is not None for r in a) == 40  # 4 s at 10 Hz
    assert all(x.imu.accel_flu_m_s2 != y.imu.accel_flu_m_s2 for x, y in zip(a, c, strict=True))
    assert all(x.mag.field_flu_gauss != y.mag.field_flu_gauss for x, y in zip(a, c, strict=True))
    assert all(x.baro.pressure_hpa != y.baro.pressure_hpa for x, y in zip(a, c, strict=True))
    gps_a = [r.gps for r in a if r.gps is not None]
    gps_c = [r.gps for r in c if r.gps is not None]
    assert all(x.lat_deg != y.lat_deg for x, y in zip(gps_a, gps_c, strict=True))


def test_imu_noise_does_not_depend_on_other_sensors_being_sampled(rest: PlantState) -> None:
    alone = SensorSuite(DEFAULT_HOME, SensorNoise(), seed=9)
    busy = SensorSuite(DEFAULT_HOME, SensorNoise(), seed=9)
    for k in range(500):
        s = at(rest, k * STEP_US)
        if k % 3 == 0:
            busy.mag(s)
            busy.baro(s)
        busy.gps(s)
        assert alone.imu(s) == busy.imu(s)


# --- noise statistics ----------------------------------------------------------------------------------


def imu_white_noise(rate_hz: float, count: int, seed: int, rest: PlantState) -> tuple[np.ndarray, np.ndarray]:
    """Accel and gyro readings minus truth minus the true bias: the white part only, (count, 3) each."""
    suite = SensorSuite(DEFAULT_HOME, SensorNoise(), seed)
    step_us = round(1e6 / rate_hz)
    truth_a, truth_g = rest.specific_force_flu_m_s2, rest.rate_flu_rad_s
    accel = np.empty((count, 3))
    gyro = np.empty((count, 3))
    for k in range(count):
        imu = suite.imu(at(rest, k * step_us))
        accel[k] = np.subtract(imu.accel_flu_m_s2, truth_a) - suite.accel_bias_flu_m_s2
        gyro[k] = np.subtract(imu.gyro_flu_rad_s, truth_g) - suite.gyro_bias_flu_rad_s
    return accel, gyro


def test_imu_white_noise_std_matches_density_at_250_hz(rest: PlantState) -> None:
    n = SensorNoise()
    accel, gyro = imu_white_noise(250.0, 20_000, seed=11, rest=rest)
    sigma_a = n.accel_noise_density * math.sqrt(250.0)  # 0.0316 m/s²
    sigma_g = n.gyro_noise_density * math.sqrt(250.0)  # 0.00285 rad/s
    for axis in range(3):
        assert accel[:, axis].std(ddof=1) == pytest.approx(sigma_a, rel=0.05)
        assert gyro[:, axis].std(ddof=1) == pytest.approx(sigma_g, rel=0.05)
        assert abs(accel[:, axis].mean()) < 4.0 * sigma_a / math.sqrt(20_000)
    # the raw reading (bias included) has the same spread: the bias walk adds < 1 % over 80 s
    suite = SensorSuite(DEFAULT_HOME, n, seed=11)
    raw = np.array([suite.imu(at(rest, k * STEP_US)).accel_flu_m_s2 for k in range(20_000)])
    assert raw[:, 0].std(ddof=1) == pytest.approx(sigma_a, rel=0.05)
    # white: neighbouring samples are uncorrelated
    assert abs(np.corrcoef(accel[:-1, 0], accel[1:, 0])[0, 1]) < 0.03


def test_imu_white_noise_std_scales_with_sqrt_rate(rest: PlantState) -> None:
    accel_1k, _ = imu_white_noise(1000.0, 5000, seed=12, rest=rest)
    expected = SensorNoise().accel_noise_density * math.sqrt(1000.0)  # twice the 250 Hz figure
    assert accel_1k.std(ddof=1) == pytest.approx(expected, rel=0.05)


def test_gyro_bias_random_walk_variance_grows_linearly(rest: PlantState) -> None:
    rw = 2.0e-5
    noise = SensorNoise(gyro_bias_random_walk=rw)
    step_us, steps = 10_000, 100  # 1 s at 100 Hz
    checkpoints = {25: 0.25, 50: 0.5, 100: 1.0}  # step index → elapsed time [s]
    biases: dict[int, list[float]] = {k: [] for k in checkpoints}
    for seed in range(400):
        suite = SensorSuite(DEFAULT_HOME, noise, seed)
        for k in range(steps + 1):
            suite.imu(at(rest, k * step_us))
            if k in biases:
                biases[k].extend(suite.gyro_bias_flu_rad_s)
    variances = {t: float(np.var(biases[k])) for k, t in checkpoints.items()}  # mean is exactly 0
    for t, var in variances.items():
        assert var == pytest.approx(rw * rw * t, rel=0.15)  # 1200 samples: ~4 % standard error
    assert variances[1.0] / variances[0.5] == pytest.approx(2.0, rel=0.15)
    assert variances[0.5] / variances[0.25] == pytest.approx(2.0, rel=0.2)


def test_initial_bias_sigma(rest: PlantState) -> None:
    noise = SensorNoise(accel_bias_initial_sigma=0.1, gyro_bias_initial_sigma=0.01)
    suites = [SensorSuite(DEFAULT_HOME, noise, seed) for seed in range(500)]
    accel = np.array([s.accel_bias_flu_m_s2 for s in suites])
    gyro = np.array([s.gyro_bias_flu_rad_s for s in suites])
    assert accel.std() == pytest.approx(0.1, rel=0.1)
    assert gyro.std() == pytest.approx(0.01, rel=0.1)
    # the turn-on bias shows in the reading (zero-noise otherwise)
    biased = SensorSuite(
        DEFAULT_HOME, dataclasses.replace(SensorNoise.IDEAL, accel_bias_initial_sigma=0.1), 7
    )
    imu = biased.imu(rest)
    assert imu.accel_flu_m_s2[2] == rest.specific_force_flu_m_s2[2] + biased.accel_bias_flu_m_s2[2]
    assert biased.accel_bias_flu_m_s2 != (0.0, 0.0, 0.0)


def test_mag_baro_and_gps_noise_sigmas(rest: PlantState) -> None:
    noise = SensorNoise()
    suite = SensorSuite(DEFAULT_HOME, noise, seed=21)
    field = np.array(suite.field_enu_gauss)  # yaw 0, level: FLU = ENU
    count = 2000
    mag = np.array([suite.mag(at(rest, k * STEP_US)).field_flu_gauss for k in range(count)]) - field
    baro = [suite.baro(at(rest, k * STEP_US)) for k in range(count)]
    pressure = np.array([b.pressure_hpa for b in baro]) - isa_pressure_hpa(DEFAULT_HOME.alt_amsl_m)
    temperature = np.array([b.temperature_c for b in baro]) - (
        isa_temperature_k(DEFAULT_HOME.alt_amsl_m) - 273.15
    )
    assert mag.std(axis=0, ddof=1) == pytest.approx([noise.mag_noise_sigma_gauss] * 3, rel=0.1)
    assert pressure.std(ddof=1) == pytest.approx(noise.baro_noise_sigma_hpa, rel=0.1)
    assert temperature.std(ddof=1) == pytest.approx(noise.baro_temperature_noise_c, rel=0.1)
    enu = []
    vel = []
    for k in range(1000):
        fix = suite.gps(at(rest, k * 100_000))
        assert fix is not None
        e, n, u = pymap3d.geodetic2enu(
            fix.lat_deg, fix.lon_deg, fix.alt_amsl_m, DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg, 488.0
        )
        enu.append((float(e), float(n), float(u)))
        vel.append(fix.vel_enu_m_s)
    sigmas = np.array(enu).std(axis=0, ddof=1)
    assert sigmas == pytest.approx(
        [noise.gps_horizontal_sigma_m, noise.gps_horizontal_sigma_m, noise.gps_vertical_sigma_m], rel=0.1
    )
    assert np.array(vel).std(axis=0, ddof=1) == pytest.approx([noise.gps_velocity_sigma_m_s] * 3, rel=0.1)


def test_block_draws_give_the_same_stream_as_single_draws() -> None:
    """The sensors' buffered normal draws reproduce numpy's one-call-per-sample stream exactly."""
    from sitl.sensor_kernels import Normals  # noqa: PLC0415 - the helper under test

    single = np.random.default_rng(11)
    buffered = Normals(np.random.default_rng(11), 50)
    for k in (12, 3, 2, 6, 12, 49, 51, 1):
        assert buffered.take(k) == single.standard_normal(k).tolist()


# --- the lockstep bridge's array path -----------------------------------------------------------------


def test_array_path_equals_the_typed_samples_draw_for_draw(plant: Plant) -> None:
    """``sample_array`` on the plant kernel's array gives the same numbers, biases and stream positions
    as ``imu``, ``mag``, ``baro`` in turn; ``gps_schedule`` + ``gps_fix`` are ``gps``: the bridge's fast
    path flies the same sensors as the typed API."""
    from sitl.dynamics import plant_array  # noqa: PLC0415 - the plant side of the same path

    noise = SensorNoise(accel_bias_initial_sigma=0.05, gyro_bias_initial_sigma=0.01)
    typed, fast = SensorSuite(DEFAULT_HOME, noise, seed=9), SensorSuite(DEFAULT_HOME, noise, seed=9)
    rng = np.random.default_rng(4)
    w = plant.vehicle.rotor_speed_max_rad_s
    state = plant.initial_state((0.0, 0.0, 2.0), yaw_rad=0.7)
    fixes = 0
    for k in range(400):
        cmd = [w * (0.62 + 0.05 * x) for x in rng.uniform(-1.0, 1.0, 4)]
        y, t_us = plant.advance_array(state, cmd, STEP_US / 1e6)
        state = plant.state_of(y, t_us)
        if k == 200:  # time standing still: nominal dt, the bias does not walk (both paths alike)
            state = at(state, state.time_us - STEP_US)
            y, t_us = plant_array(state), state.time_us
        imu, mag, baro, gps = typed.imu(state), typed.mag(state), typed.baro(state), typed.gps(state)
        gps_fast = fast.gps_fix(state) if fast.gps_schedule(t_us) else None
        v = fast.sample_array(y, t_us)
        assert (tuple(v[0:3]), tuple(v[3:6])) == (imu.accel_flu_m_s2, imu.gyro_flu_rad_s)
        assert tuple(v[6:9]) == mag.field_flu_gauss
        assert (v[9], v[10]) == (baro.pressure_hpa, baro.temperature_c)
        assert gps_fast == gps
        assert (fast.accel_bias_flu_m_s2, fast.gyro_bias_flu_rad_s) == (
            typed.accel_bias_flu_m_s2,
            typed.gyro_bias_flu_rad_s,
        )
        fixes += gps is not None
    assert fixes == 16  # 10 Hz over 1.6 s: the GNSS schedule ran on both
    assert typed.accel_bias_flu_m_s2 != (0.0, 0.0, 0.0)  # the biases walked
